"""Where the free decay lies in a slew record: the window ERA identifies from.

- `free_decay_window`: from a command (the last time it exceeds a fraction of its
  peak) or from the signal's envelope (its peak), to the end of the record or to
  where the envelope has fallen by a given fraction.
- `slew_window`: the rule for a closed-loop slew (the peak of the strain envelope
  to the end of the record), with the command rule reported beside it.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .._exceptions import InvalidInput


def free_decay_window(
    t,
    signal,
    command=None,
    *,
    threshold: float = 0.02,
    end_fraction: float | None = None,
) -> tuple[float, float, str]:
    r"""Find the free decay in a slew record.

    Rule for the start:

    - with `command` (e.g. the armature voltage $e_a$): the first sample after the
      last one at which $|e_a| >$ `threshold` $\cdot \max|e_a|$, i.e. the time
      from which the command stays below that fraction of its peak to the end of
      the record;
    - without it (or when it is identically zero): the peak of the signal
      envelope, the sample where $|s - s_\infty|$ is largest, $s_\infty$ the
      median of the last 10 % of the record (each channel scaled by its own
      maximum deviation, the largest over channels taken).

    The end is the last sample unless `end_fraction` is given: then it is the last
    sample at which the envelope still exceeds `end_fraction` times its value at
    the start.

    **Arguments:**

    - `t`: sample times, shape `(T,)`, strictly increasing.
    - `signal`: the measured response, shape `(T,)` or `(T, k)`.
    - `command`: optional command signal, shape `(T,)`.
    - `threshold`: fraction of the command peak, in $(0, 1)$ (default 2 %).
    - `end_fraction`: optional fraction in $(0, 1)$ for trimming a noise tail.

    **Returns:**

    `(t_start, t_end, reason)`: the window in the units of `t`, and a sentence
    saying which rule fixed it.
    """
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 4:
        raise InvalidInput(
            f"t must be a 1-D array of at least 4 sample times; got shape {tt.shape}"
        )
    if not np.all(np.isfinite(tt)) or not np.all(np.diff(tt) > 0):
        raise InvalidInput("t must be finite and strictly increasing")
    sig = np.asarray(signal, dtype=float)
    if sig.ndim == 1:
        sig = sig[:, None]
    if sig.ndim != 2 or sig.shape[0] != tt.size:
        raise InvalidInput(
            f"signal must have shape (T,) or (T, k) with T = len(t) = "
            f"{tt.size}; got shape {np.shape(signal)}"
        )
    if not np.all(np.isfinite(sig)):
        raise InvalidInput("signal contains NaN or inf")
    if not (isinstance(threshold, numbers.Real) and 0 < threshold < 1):
        raise InvalidInput(f"threshold must be a fraction in (0, 1); got {threshold!r}")
    if end_fraction is not None and not (
        isinstance(end_fraction, numbers.Real) and 0 < end_fraction < 1
    ):
        raise InvalidInput(
            f"end_fraction must be a fraction in (0, 1) or None; got {end_fraction!r}"
        )
    T = tt.size
    tail = sig[-max(1, T // 10) :]
    dev = np.abs(sig - np.median(tail, axis=0))
    dmax = dev.max(axis=0)
    scaled = np.where(dmax > 0, dev / np.where(dmax > 0, dmax, 1.0), 0.0)
    env = scaled.max(axis=1)

    i0: int | None = None
    reason = ""
    if command is not None:
        cmd = np.asarray(command, dtype=float)
        if cmd.shape != (T,):
            raise InvalidInput(f"command must have shape (T,) = ({T},); got shape {cmd.shape}")
        if not np.all(np.isfinite(cmd)):
            raise InvalidInput("command contains NaN or inf")
        mag = np.abs(cmd)
        peak = float(mag.max())
        if peak > 0:
            above = np.flatnonzero(mag > threshold * peak)
            last = int(above[-1])
            if last >= T - 2:
                raise InvalidInput(
                    f"no free decay: the command |e| is above {threshold:g} x its "
                    f"peak ({peak:.3g}) until the end of the record (t={tt[last]:.6g})"
                )
            i0 = last + 1
            reason = (
                f"command |e| stays below {threshold:g} x its peak {peak:.3g} from "
                f"t={tt[i0]:.6g} on (last exceedance at t={tt[last]:.6g})"
            )
        else:
            reason = "command is identically zero; "
    if i0 is None:
        if not np.any(env > 0):
            raise InvalidInput("signal is constant: there is no decay to find")
        i0 = int(np.argmax(env))
        if i0 >= T - 2:
            raise InvalidInput("no free decay: the signal envelope peaks at the end of the record")
        reason += (
            f"no command used: started at the peak of the signal envelope "
            f"(largest |signal - settled value|) at t={tt[i0]:.6g}"
        )
    i1 = T - 1
    end_reason = "ends at the end of the record"
    if end_fraction is not None:
        ref = env[i0]
        if ref > 0:
            keep = np.flatnonzero(env[i0:] > end_fraction * ref)
            i1 = max(i0 + int(keep[-1]), i0 + 1) if keep.size else i0 + 1
            end_reason = (
                f"ends at t={tt[i1]:.6g}, the last sample where the envelope exceeds "
                f"{end_fraction:g} x its value at the start"
            )
    return float(tt[i0]), float(tt[i1]), f"{reason}; {end_reason}"


def slew_window(
    t, signals, command=None, *, t_start: float | None = None, t_end: float | None = None
) -> tuple[float, float, str]:
    """The window to identify from in a slew record, and a sentence saying why.

    The closed loop has no input after $t = 0$: the command $e_a$ is feedback (a
    filter state with `torque_shaping`), so every later stretch of the record is a
    free response, and the question is only where the slew's transient ends. The
    rule: the window starts at the peak of the strain envelope (the sample where
    the largest of the scaled deviations $|s - s_\\infty|$ peaks, see
    [`free_decay_window`][] without a command), when the panel's bending is
    largest and from which it decays, and ends at the end of the record. The
    command rule of [`free_decay_window`][] (command below 2 % of its peak) is
    reported for comparison: it never holds in a canonical `torque_shaping`
    record (the command creeps home with the real pole $-0.042$ 1/s), and with
    `output_feedback` it holds only after the first mode has decayed to a few
    percent.

    **Arguments:**

    - `t`: sample times, s.
    - `signals`: the strain channels, `(T,)` or `(T, k)`.
    - `command`: optional $e_a$, only for the comparison sentence.
    - `t_start`, `t_end`: given bounds, s (override the rule).

    **Returns:** `(t_start, t_end, reason)`.
    """
    tt = np.asarray(t, dtype=float)
    given_start = t_start is not None
    if t_start is None:
        t0, _, _ = free_decay_window(tt, signals)
        reason = f"start: the peak of the strain envelope, t={t0:g}"
    else:
        t0 = float(t_start)
        reason = f"start: given, t={t0:g}"
    t1 = float(tt[-1]) if t_end is None else float(t_end)
    reason += "; end: " + ("end of the record" if t_end is None else "given") + f", t={t1:g}"
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise InvalidInput(f"window [{t0!r}, {t1!r}] s: bounds must be finite")
    if not t0 < t1:
        raise InvalidInput(f"window [{t0:g}, {t1:g}] s: need t_start < t_end")
    if t1 <= tt[0] or t0 >= tt[-1]:
        raise InvalidInput(
            f"window [{t0:g}, {t1:g}] s lies outside the record [{tt[0]:g}, {tt[-1]:g}] s"
        )
    if command is not None and not given_start:
        try:
            c0, _, _ = free_decay_window(tt, signals, command)
            reason += f" (the command rule, e_a below 2 % of its peak, would start at t={c0:g})"
        except ValueError:
            reason += " (the command rule, e_a below 2 % of its peak, never holds in this record)"
    return t0, t1, reason


# --------------------------------------------------------------------------- #
# What a window can identify: its length and its channels
# --------------------------------------------------------------------------- #

#: A mode ERA reports as structural has at least this many (damped) periods in the
#: samples the realisation uses: fewer cannot tell its frequency from its decay.
MIN_PERIODS = 2.0

#: A channel whose standard deviation is below this fraction of the largest one
#: among the channels identified from is dead to ERA: its share of the Hankel
#: matrix's energy is below 1e-12, and its samples sit beneath the resolution a
#: recorder (a 24-bit converter spans 1.7e7 steps) gives the channel beside it.
DEAD_RELATIVE_STD = 1e-6


def structural_band(n_samples: int, dt: float) -> tuple[float, float]:
    r"""The frequencies a mode may have for ERA to report it as structural from
    `n_samples` samples at `dt`: from $f_\text{lo} = 2/D$ (two periods in the
    span $D = (n - 1)\Delta t$, [`MIN_PERIODS`][]) to the Nyquist frequency
    $f_\text{N} = 1/(2\Delta t)$, in Hz."""
    span = (n_samples - 1) * dt
    return (MIN_PERIODS / span if span > 0 else math.inf), 0.5 / dt


def check_span(n_samples: int, dt: float, what: str = "the window") -> None:
    r"""Refuse `n_samples` samples at `dt` from which ERA can report no mode.

    The rule: the lowest frequency a mode ERA reports can have is the one with
    two periods in the samples' span, $f_\text{lo} = 2/D$, $D = (n - 1)\Delta t$
    (a shorter mode's frequency and decay are not told apart), and the highest is
    the Nyquist frequency $1/(2\Delta t)$; a span of $D \le 4\Delta t$ (5 samples
    or fewer) leaves $f_\text{lo} \ge f_\text{N}$, no frequency at all, and is
    refused (`InvalidInput`, naming `what`). Longer spans: modes below
    $f_\text{lo}$ are never structural (`jslew.era`).
    """
    if not n_samples - 1 > 2 * MIN_PERIODS:  # f_lo < f_N, in whole intervals
        span = (n_samples - 1) * dt
        held = (
            f"{n_samples} samples ({span:.6g} s at dt = {dt:.6g} s)"
            if n_samples > 1
            else f"{n_samples} sample(s)"
        )
        raise InvalidInput(
            f"window too short: {what}: {held}; a mode ERA reports needs "
            f"{MIN_PERIODS:g} periods in the window (f >= {MIN_PERIODS:g}/span) and a "
            "frequency below the Nyquist frequency 1/(2 dt), so no mode fits: at least "
            "6 samples are needed"
        )


def dead_channels(y, names) -> list[tuple[str, str]]:
    """The channels of `y` (shape `(T, m)`, named by `names`) that carry nothing ERA
    can identify from, each with the rule it breaks; empty when every channel varies.

    A channel is dead when it is

    - constant (all zeros included): no variation at all;
    - within its own quantisation: it takes three or more distinct values (two
      values alone do not tell a resolution from an amplitude, an impulse) and its
      standard deviation is below one step of its resolution, the smallest
      difference between two of them (a dead gauge flickering between a few
      converter levels);
    - negligible against the others: its standard deviation is below
      [`DEAD_RELATIVE_STD`][] times the largest among the channels.

    ERA given such a channel does not fail: it fits the others and reports a mode
    shape with a spurious node there, and the modes' damping and MAC move (an
    all-zero gauge took mode 1's damping from 5.67 % to 9.2 %); hence a refusal.
    """
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    std = arr.std(axis=0)
    top = int(np.argmax(std))
    out: list[tuple[str, str]] = []
    for j, name in enumerate(names):
        col = arr[:, j]
        levels = np.unique(col)
        if levels.size == 1:
            value = float(levels[0])
            what = "all zeros" if value == 0 else f"constant ({value:.6g})"
            out.append((name, f"is {what}: no variation to identify from"))
            continue
        step = float(np.min(np.diff(levels)))
        if levels.size >= 3 and std[j] < step:
            out.append(
                (
                    name,
                    f"varies within its own quantisation: standard deviation "
                    f"{std[j]:.3g} below one step ({step:.3g}) between its "
                    f"{levels.size} levels",
                )
            )
        elif arr.shape[1] > 1 and std[j] < DEAD_RELATIVE_STD * std[top]:
            out.append(
                (
                    name,
                    f"is negligible against {names[top]}: standard deviation "
                    f"{std[j]:.3g} below {DEAD_RELATIVE_STD:g} x {std[top]:.3g}",
                )
            )
    return out

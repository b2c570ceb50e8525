"""ERA's model order: the stabilisation of modes across orders, and the rule that
picks the order (`choose_order`, what `era` uses when no order is given).

Every order is realised from one SVD of $H_0$ (`jslew.analysis._realisation._Realiser`); a
mode is stable at an order when the previous order in the sequence has one of like
frequency and damping. Here too: what ERA refuses before any work (`_check_data`: a
window too short, a dead channel) and what makes a mode noise (`noise_reasons`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .._exceptions import InvalidInput
from ._realisation import (
    DEFAULT_CMI_THRESHOLD,
    EraMode,
    _check_dt,
    _check_int,
    _check_outputs,
    _hankel_sizes,
    _Realiser,
)
from ._windows import MIN_PERIODS, check_span, dead_channels

#: A singular value of $H_0$ counts as signal when it exceeds this multiple of
#: the noise floor (the median of the singular values beyond `max_order`). For a
#: Hankel matrix of white noise with the default sizes ($rm \ll c$) the largest
#: singular value stays within about 2x that median (about 3.5x for a square
#: Hankel matrix, where the stabilisation step of `choose_order` has to absorb
#: the extra noise states).
DEFAULT_NOISE_FACTOR = 3.0

# Damping-ratio floor (as a fraction) in the relative damping-stability test, so
# that a mode with (near) zero damping can still be called stable.
_DAMP_FLOOR = 1e-3

#: A mode grows when its damping ratio is below this, in %: beyond the round-off of
#: an undamped mode (about 1e-12 % for a pure sinusoid).
GROWTH_DAMPING_PCT = -1e-6


def noise_reasons(md: EraMode, span_s: float, cmi_threshold: float, *, pair: bool) -> list[str]:
    """Why the ERA mode `md` is noise, not a structural mode; empty when it is structural.

    The rule: a mode is structural when its CMI is at least `cmi_threshold` (its
    EMAC and MPC say it is consistent), it does not grow (damping at least 0, within
    [`GROWTH_DAMPING_PCT`][]) and, for a pair (`pair`), the `span_s` seconds the
    realisation used hold at least two of its damped periods
    (`jslew.analysis._windows.MIN_PERIODS`): a free decay of a passive structure has
    no growing mode, and a shorter stretch does not tell a frequency from a decay.
    """
    out: list[str] = []
    if not md.cmi >= cmi_threshold:
        out.append(f"CMI {md.cmi:.1f} % < {cmi_threshold:g} %")
    if md.damping_pct < GROWTH_DAMPING_PCT:
        out.append(f"growing: damping {md.damping_pct:.3g} % < 0")
    periods = abs(md.eigenvalue.imag) * span_s / (2 * math.pi)
    if pair and periods < MIN_PERIODS:
        out.append(f"{periods:.2g} of the {MIN_PERIODS:g} periods needed in the window")
    return out


def _span(real: _Realiser) -> float:
    """Seconds of samples the realisation uses: H1 reaches sample rows + cols - 1."""
    return (real.rows + real.cols - 1) * real.dt


def _realise(real: _Realiser, n: int, cmi_threshold: float):
    """`real.realise`, with `is_structural` by [`noise_reasons`][] (the CMI alone
    there)."""
    modes, reals, a, c, x0 = real.realise(n, cmi_threshold)
    span = _span(real)
    modes = [
        replace(md, is_structural=not noise_reasons(md, span, cmi_threshold, pair=True))
        for md in modes
    ]
    reals = [
        replace(md, is_structural=not noise_reasons(md, span, cmi_threshold, pair=False))
        for md in reals
    ]
    return modes, reals, a, c, x0


def _check_data(y, dt):
    """The outputs and the interval, checked; refuses (`InvalidInput`) a window of 5
    samples or fewer (`check_span`) and a dead output (`dead_channels`)."""
    arr = _check_outputs(y)
    dt = _check_dt(dt)
    check_span(arr.shape[0], dt, "y")
    dead = dead_channels(arr, [f"y[:, {j}]" for j in range(arr.shape[1])])
    if dead:
        raise InvalidInput(
            "ERA cannot identify from a dead output: "
            + "; ".join(f"{name} {why}" for name, why in dead)
            + "; leave it out"
        )
    return arr, dt


def _check_hankel_span(rows: int, cols: int, dt: float) -> None:
    """`check_span` of the samples given `rows` and `cols` use (before the SVD)."""
    check_span(rows + cols, dt, f"the Hankel matrices' rows + cols ({rows} + {cols})")


@dataclass(frozen=True)
class StabilisationOrder:
    """The modes identified at one order of a stabilisation run.

    **Fields:**

    - `order`: model order $n$.
    - `modes`: the oscillatory modes, sorted by frequency.
    - `real_poles`: the real poles (not tested for stability).
    - `freq_stable`: per mode, whether the previous order in the sequence has a
      mode within `freq_tol` (relative) in frequency.
    - `damp_stable`: per mode, whether in addition that nearest-frequency mode has
      a damping ratio within `damp_tol` (relative) of this one.
    """

    order: int
    modes: list[EraMode]
    real_poles: list[EraMode]
    freq_stable: list[bool]
    damp_stable: list[bool]

    @property
    def stable(self) -> list[bool]:
        """Per mode: stable in both frequency and damping."""
        return [f and d for f, d in zip(self.freq_stable, self.damp_stable, strict=True)]


def _stability_flags(
    prev: list[EraMode] | None, modes: list[EraMode], freq_tol: float, damp_tol: float
):
    freq_ok: list[bool] = []
    damp_ok: list[bool] = []
    for md in modes:
        if not prev:
            freq_ok.append(False)
            damp_ok.append(False)
            continue
        best = min(prev, key=lambda p: abs(p.frequency_hz - md.frequency_hz))
        f_ref = max(abs(best.frequency_hz), np.finfo(float).tiny)
        fs = abs(md.frequency_hz - best.frequency_hz) <= freq_tol * f_ref
        d_ref = max(abs(best.damping_pct) / 100.0, _DAMP_FLOOR)
        ds = fs and abs(md.damping_pct - best.damping_pct) / 100.0 <= damp_tol * d_ref
        freq_ok.append(bool(fs))
        damp_ok.append(bool(ds))
    return freq_ok, damp_ok


def _run_orders(
    real: _Realiser,
    orders: Sequence[int],
    freq_tol: float,
    damp_tol: float,
    cmi_threshold: float,
) -> list[StabilisationOrder]:
    out: list[StabilisationOrder] = []
    prev: list[EraMode] | None = None
    for n in orders:
        modes, reals, *_ = _realise(real, n, cmi_threshold)
        fs, ds = _stability_flags(prev, modes, freq_tol, damp_tol)
        out.append(StabilisationOrder(n, modes, reals, fs, ds))
        prev = modes
    return out


def _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor=None) -> None:
    for name, val in (("freq_tol", freq_tol), ("damp_tol", damp_tol)):
        if not (isinstance(val, numbers.Real) and math.isfinite(val) and val > 0):
            raise InvalidInput(f"{name} must be a finite relative tolerance > 0; got {val!r}")
    if not (isinstance(cmi_threshold, numbers.Real) and 0 <= cmi_threshold <= 100):
        raise InvalidInput(f"cmi_threshold must be a percentage in [0, 100]; got {cmi_threshold!r}")
    if noise_factor is not None and not (
        isinstance(noise_factor, numbers.Real) and math.isfinite(noise_factor) and noise_factor >= 1
    ):
        raise InvalidInput(f"noise_factor must be a finite number >= 1; got {noise_factor!r}")


def _choose(
    real: _Realiser,
    freq_tol: float,
    damp_tol: float,
    cmi_threshold: float,
    noise_factor: float,
) -> tuple[int, str]:
    n_max = real.n_max
    n_sv, sv_reason = real.sv_order(noise_factor)
    n_sv = min(n_sv, n_max)
    start = n_sv - 2 if n_sv - 2 >= 2 else n_sv
    orders = list(range(start, n_max + 1, 2))
    if len(orders) < 2:
        return n_sv, f"{sv_reason}; only one order <= max_order={n_max}: order = n_sv"
    stab = _run_orders(real, orders, freq_tol, damp_tol, cmi_threshold)
    for prev_entry, entry in zip(stab[:-1], stab[1:], strict=True):
        if entry.order < n_sv:
            continue
        idx = [i for i, md in enumerate(entry.modes) if md.is_structural]
        if idx and all(entry.stable[i] for i in idx):
            return entry.order, (
                f"{sv_reason}; lowest order n >= n_sv (step 2) whose {len(idx)} "
                f"structural mode(s) (CMI >= {cmi_threshold:g} %, not growing, two "
                f"periods in the window) all match order "
                f"{prev_entry.order} within freq_tol={freq_tol:g} and "
                f"damp_tol={damp_tol:g}: order = {entry.order}"
            )
    return n_sv, (
        f"{sv_reason}; no order in {orders[1]}..{orders[-1]} had all structural "
        f"modes stable: fell back to order = n_sv = {n_sv}"
    )


def choose_order(
    y,
    dt: float,
    *,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
    noise_factor: float = DEFAULT_NOISE_FACTOR,
) -> int:
    r"""Pick the ERA model order for a free-decay record; the rule [`era`][] uses
    when `order=None`.

    The rule, in two steps:

    1. **Singular values.** $N = \min(\text{max\_order}, rm, c)$. The noise
       floor is the median of the singular values $\sigma_{N+1}, \sigma_{N+2},
       \dots$ of $H_0$ that no admissible model uses ($\sigma_{\min}$ if there
       are none). Among the $\sigma_k$, $k \le N$, above `noise_factor` times the
       floor, $n_\text{sv}$ is the $k$ after which the log singular values drop
       most, $\arg\max_k \log(\sigma_k/\sigma_{k+1})$ (at least 2; 2 when none
       is above the floor).
    2. **Stability.** Orders $n_\text{sv} - 2, n_\text{sv}, n_\text{sv} + 2,
       \dots \le N$ are realised from the same SVD (the first is left out when
       it is below 2). The chosen order is the lowest $n \ge n_\text{sv}$ in this
       list at which there is at least one structural mode (as in [`era`][]: CMI
       at least `cmi_threshold`, not growing, two periods in the window) and every
       structural mode is stable in both frequency and
       damping against the previous order in the list, as in [`stabilisation`][].
       When no order qualifies, $n_\text{sv}$ is returned.

    Step 2 usually settles one or two pairs above $n_\text{sv}$: the order at
    which a new mode first appears never counts as stable, and the slight
    overspecification absorbs part of the noise into computational modes, which
    the CMI then rejects.

    **Arguments:**

    - `y`, `dt`, `rows`, `cols`, `max_order`: as for [`era`][].
    - `freq_tol`, `damp_tol`: relative stability tolerances, as for
      [`stabilisation`][].
    - `cmi_threshold`: CMI in % at or above which a mode is structural.
    - `noise_factor`: multiple of the noise floor a singular value must exceed.

    **Returns:**

    The order, an integer $\ge 2$.
    """
    return _prepare_and_choose(
        y, dt, rows, cols, max_order, freq_tol, damp_tol, cmi_threshold, noise_factor
    )[0]


def _prepare_and_choose(
    y, dt, rows, cols, max_order, freq_tol, damp_tol, cmi_threshold, noise_factor
):
    arr, dt = _check_data(y, dt)
    max_order = _check_int("max_order", max_order, 2, "the largest order tried")
    _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor)
    T, m = arr.shape
    rows, cols, n_max = _hankel_sizes(T, m, max_order, rows, cols, clip=True)
    _check_hankel_span(rows, cols, dt)
    real = _Realiser(arr, dt, rows, cols, n_max)
    order, reason = _choose(real, freq_tol, damp_tol, cmi_threshold, noise_factor)
    return order, reason, real


def stabilisation(
    y,
    dt: float,
    orders: Sequence[int],
    *,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    rows: int | None = None,
    cols: int | None = None,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
) -> list[StabilisationOrder]:
    r"""ERA at a sequence of orders, with the flags of a stabilisation diagram.

    One SVD of $H_0$ (sized for `max(orders)`) serves every order. A mode at order
    `orders[i]` is *frequency-stable* when the mode of `orders[i-1]` nearest in
    frequency is within `freq_tol` relative, $|f - f'| \le$ `freq_tol`$\,f'$,
    and *damping-stable* when in addition $|\zeta - \zeta'| \le$
    `damp_tol`$\,\max(\zeta', 0.001)$. Modes at the first order are all new.
    Real poles are listed but not flagged.

    **Arguments:**

    - `y`, `dt`, `rows`, `cols`, `cmi_threshold`: as for [`era`][] (the default
      `rows` is sized for `max(orders)`).
    - `orders`: the orders to realise, each $\ge 2$, in the sequence to compare
      (usually increasing, e.g. `range(2, 41, 2)`).
    - `freq_tol`: relative frequency tolerance (default 1 %).
    - `damp_tol`: relative damping tolerance (default 5 %).

    **Returns:**

    A list of [`StabilisationOrder`][], one per entry of `orders`.
    """
    arr, dt = _check_data(y, dt)
    _check_tols(freq_tol, damp_tol, cmi_threshold)
    orders = [
        _check_int("orders", n, 2, "each order; an oscillatory mode needs two states")
        for n in orders
    ]
    if not orders:
        raise InvalidInput("orders must contain at least one order")
    T, m = arr.shape
    rows, cols, n_max = _hankel_sizes(T, m, max(orders), rows, cols, clip=False)
    _check_hankel_span(rows, cols, dt)
    real = _Realiser(arr, dt, rows, cols, n_max)
    return _run_orders(real, orders, freq_tol, damp_tol, cmi_threshold)

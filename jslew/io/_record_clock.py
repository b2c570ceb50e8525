r"""A record's clock against the model's: the slew starts at $t = 0$.

The model's clock starts with the slew: the controller switches on at $t = 0$ with
the hub at rest at $-S$ (MODEL-SPEC sections 1, 5), and every simulation starts
there whatever the first time asked for. A record compared with the model (a fit,
the close-the-loop) must be on that clock. [`align_start`][] checks it and, where
the caller says so, moves the record onto it:

- Without `t_zero` the record must start at $t \le$ [`START_TOLERANCE_STEPS`][]
  sample intervals (its median step): at the slew's start, a sample or two after it
  (a record cut at the trigger may lose its first samples: a DAQ's first sample
  after the trigger, the importer's start rounded to a sample, whose rules are
  accurate to about one), or before it (a pre-trigger stretch at $t < 0$, which a
  fit leaves out). A later start is a clock that is not the model's: fitted as it
  is, the record's slew would be compared with the model's settled tail (issue 33:
  a record whose clock starts at $t = 100$ s gave $C_1 = 9.5 \pm 4 \times 10^7$).
- `t_zero="first"`: the first sample is the slew's start.
- `t_zero="auto"`: the start found as `jslew import --trigger auto` finds it
  (`importers._trigger`: from the command `e_a`, else the pot `e_p`).
- `t_zero=SECONDS`: the slew starts at that time on the record's clock (it may be
  before the first sample: `0` says the clock is already the model's, for a record
  that begins after the slew).

A shifted record loses its samples before the start (as the importer drops a
pre-trigger stretch) and its clock starts there; [`ClockShift`][] says what was done.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._exceptions import InvalidInput
from ._traces import Trace

__all__ = [
    "CLOCK_KEY",
    "START_TOLERANCE_STEPS",
    "late_start",
    "T_ZERO_RULES",
    "ClockShift",
    "align_start",
]

START_TOLERANCE_STEPS = 2
"""How many of its sample intervals after $t = 0$ a record may start without a
`t_zero` (module docstring)."""

CLOCK_KEY = "t_zero"
"""The metadata key of a record whose clock [`align_start`][] set (its value the shift,
s): a fit's experiment (`fitting.Experiment`) checks the clock ([`late_start`][]) of a
record without it."""

T_ZERO_RULES = ("auto", "first")
"""The named values of `t_zero`; any other is a time, s."""


@dataclasses.dataclass(frozen=True)
class ClockShift:
    """What [`align_start`][] did to a record's clock.

    **Fields:**

    - `t_zero`: as asked: `None` (the clock kept, checked), `"auto"`, `"first"` or a
      time, s.
    - `first_t_s`: the record's first time on its own clock, s.
    - `shift_s`: subtracted from the record's clock, s (0 where kept).
    - `samples_dropped`: samples before the slew's start, left out.
    - `rule`: one sentence saying how the start was obtained.
    """

    t_zero: str | float | None
    first_t_s: float
    shift_s: float
    samples_dropped: int
    rule: str

    @property
    def shifted(self) -> bool:
        return self.t_zero is not None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _t_zero(value) -> str | float | None:
    """`value` checked: `None`, a name of [`T_ZERO_RULES`][], or a finite time."""
    if value is None or value in T_ZERO_RULES:
        return value
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = math.nan
    if isinstance(value, bool) or not math.isfinite(seconds):
        raise InvalidInput(
            f"t_zero (--t-zero) = {value!r}: must be 'auto', 'first' or a finite time, s"
        )
    return seconds


def _tolerance(t: np.ndarray) -> float:
    """How late, s, a record of times `t` may start (module docstring)."""
    return START_TOLERANCE_STEPS * float(np.median(np.diff(t)))


def late_start(trace: Trace) -> str | None:
    """Why `trace` is not on the model's clock (its first time later than
    [`START_TOLERANCE_STEPS`][] sample intervals after t = 0), as the first clause of a
    refusal; `None` where it is on it. The one rule of [`align_start`][] (without
    `t_zero`) and of a fit's experiment (`fitting.Experiment`)."""
    t = np.asarray(trace.t, float)
    if t.size < 2 or not t[0] > _tolerance(t):
        return None
    return (
        f"its first time is t = {t[0]:g} s; the model's slew starts at t = 0, so a record "
        f"must start within {START_TOLERANCE_STEPS} sample intervals ({_tolerance(t):g} s) "
        "of t = 0, or before it"
    )


def align_start(trace: Trace, t_zero: str | float | None = None) -> tuple[Trace, ClockShift]:
    """`trace` on the model's clock, whose slew starts at $t = 0$ (module docstring).

    **Arguments:**

    - `trace`: the record.
    - `t_zero`: `None` (check the clock, shift nothing), `"first"`, `"auto"`, or the
      slew's start on the record's clock, s (a string holding a number is read as one).

    **Returns:** `(record, ClockShift)`: the record itself where nothing was shifted.

    **Raises:** `InvalidInput`, one line naming the record: without `t_zero`, a
    first time later than [`START_TOLERANCE_STEPS`][] sample intervals; an unknown
    `t_zero`; `"auto"` on a record without `e_a` or `e_p`, or whose start cannot be
    found; a start at or after the last sample, or that leaves fewer than 2 samples.
    """
    where = trace.source or "the record"
    t = np.asarray(trace.t, float)
    first = float(t[0])
    t_zero = _t_zero(t_zero)
    if t_zero is None:
        late = late_start(trace)
        if late is not None:
            raise InvalidInput(
                f"{where}: {late}; give --t-zero auto, first or SECONDS (t_zero) to shift its clock"
            )
        tol = _tolerance(t)
        rule = (
            f"the record's clock is the model's: it starts at t = {first:g} s, within "
            f"{START_TOLERANCE_STEPS} sample intervals ({tol:g} s) of the slew's start "
            "or before it"
        )
        return trace, ClockShift(None, first, 0.0, 0, rule)
    if t_zero == "first":
        t0, how = first, "the first sample is the slew's start (--t-zero first)"
    elif t_zero == "auto":
        t0, how = _detected(trace, where)
    else:
        t0 = t_zero
        how = f"given: the slew starts at t = {t0:g} s on the record's clock (--t-zero {t0:g})"
    keep = t >= t0 - 1e-9 * max(abs(t0), 1.0)
    if np.count_nonzero(keep) < 2:
        raise InvalidInput(
            f"{where}: the slew's start t = {t0:g} s (--t-zero {t_zero}) leaves "
            f"{np.count_nonzero(keep)} sample(s) of the record ({first:g} .. {t[-1]:g} s); "
            "a record needs at least 2"
        )
    dropped = int(np.count_nonzero(~keep))
    shifted = dataclasses.replace(
        trace,
        t=t[keep] - t0,
        channels={c: np.asarray(y)[keep] for c, y in trace.channels.items()},
        # The clock is now declared the model's (`CLOCK_KEY`): a fit takes the record
        # as it is even where it begins after the slew (`t_zero=0`).
        meta={**trace.meta, CLOCK_KEY: f"{t0:g}"},
    )
    rule = f"{how}: the clock shifted by {-t0:+g} s" + (
        f", the {dropped} sample(s) before the start left out" if dropped else ""
    )
    return shifted, ClockShift(t_zero, first, t0, dropped, rule)


def _detected(trace: Trace, where: str) -> tuple[float, str]:
    """The slew's start by the importer's rules (`importers._trigger`)."""
    from .importers._trigger import command_onset, pot_onset

    try:
        if "e_a" in trace.channels:
            onset = command_onset(trace.t, trace.channels["e_a"], trace.controller)
        elif "e_p" in trace.channels:
            onset = pot_onset(trace.t, trace.channels["e_p"])
        else:
            raise InvalidInput(
                "--t-zero auto finds the slew's start from the command e_a or the pot e_p, "
                "and the record has neither; give --t-zero first or SECONDS"
            )
    except ValueError as e:
        raise InvalidInput(f"{where}: {e}") from None
    return onset.t0, f"found (--t-zero auto): {onset.rule}"

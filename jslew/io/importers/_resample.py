"""A record to another sample rate, with an anti-alias filter.

`scipy.signal.resample_poly`: upsample by `up`, low-pass with a zero-phase FIR
filter (Kaiser window, beta 5, cut-off at the lower Nyquist frequency, half-length
10 x max(up, down) input samples), downsample by `down`. Outside the record the
signal is taken to continue the line through its first and last samples
(`padtype='line'`), so a record that starts at the slew, where the command steps on,
has no edge transient.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np

from ..._exceptions import InvalidInput

# Sample times uniform to this fraction of the median step count as one rate.
UNIFORM_TOL = 1e-3
_MAX_DENOMINATOR = 1000
_MAX_NUMERATOR = 50
_KAISER_BETA = 5.0


@dataclasses.dataclass(frozen=True)
class RateChange:
    """`rate = file_rate * up / down`."""

    file_rate: float
    rate: float
    up: int
    down: int

    def to_dict(self) -> dict:
        return {
            "from_hz": self.file_rate,
            "to_hz": self.rate,
            "up": self.up,
            "down": self.down,
            "filter": "scipy.signal.resample_poly: zero-phase FIR, Kaiser window beta 5, "
            "cut-off at the lower Nyquist frequency, padtype 'line'",
        }


def uniform_step(t: np.ndarray) -> float | None:
    """The sample interval of a uniform clock (steps within `UNIFORM_TOL` of their
    median), else `None`."""
    steps = np.diff(t)
    dt = float(np.median(steps))
    if dt > 0 and np.all(np.abs(steps - dt) <= UNIFORM_TOL * dt):
        return dt
    return None


def rate_change(file_rate: float, rate: float) -> RateChange | None:
    """The ratio `up / down` (small integers) taking `file_rate` to `rate`; `None`
    when they are equal.

    **Raises:** `ValueError` when no ratio with `up <= 50`, `down <= 1000` gives
    `rate` to 1 part in 1e6 (the filter has `20 max(up, down) + 1` taps).
    """
    if math.isclose(file_rate, rate, rel_tol=1e-9):
        return None
    ratio = Fraction(rate / file_rate).limit_denominator(_MAX_DENOMINATOR)
    if not 0 < ratio.numerator <= _MAX_NUMERATOR or not math.isclose(
        file_rate * ratio.numerator / ratio.denominator, rate, rel_tol=1e-6
    ):
        raise InvalidInput(
            f"rate {rate:g} Hz is not the file's {file_rate:g} Hz times a ratio of small "
            f"integers (up/down, up <= {_MAX_NUMERATOR}, down <= {_MAX_DENOMINATOR})"
        )
    return RateChange(file_rate, rate, ratio.numerator, ratio.denominator)


def resample(y: np.ndarray, change: RateChange) -> np.ndarray:
    """`y` (uniform samples at `change.file_rate`) at `change.rate`: sample `k` of
    the result is at the input's first time plus `k / change.rate`."""
    from scipy.signal import resample_poly

    return resample_poly(
        np.asarray(y, float),
        change.up,
        change.down,
        window=("kaiser", _KAISER_BETA),
        padtype="line",
    )

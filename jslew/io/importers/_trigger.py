r"""The slew's start in a record with a pre-trigger stretch.

The model's clock starts with the slew: the controller switches on at $t = 0$ with
the hub at rest at $-S$ (MODEL-SPEC sections 1, 5). A lab record may begin earlier.
Two rules find the start, each from what the physics says about the first moments:

- **command** (`e_a`): the command is 0 V (the DAQ's offset) while the controller is
  off. With output feedback it steps on at the start ($e_a(0) = k_p e_p(0)$): the
  start is the first sample above 10 % of the command's peak. With torque shaping it
  ramps from 0 ($\dot e_a(0) = u(0)$): the start is where the line fitted to the
  command's rise (its samples up to 30 % of the peak) meets the pre-trigger level.
- **pot** (`e_p`): the hub starts from rest, its speed rising to the motor's
  back-EMF-limited speed with a lag: $e_p = e_p^\text{rest} + A\,g((t - t_0)/\tau)$,
  $g(x) = x - 1 + e^{-x}$ for $x > 0$ (0 before), fitted by least squares
  (`scipy.optimize.curve_fit`) to the record up to 20 % of the pot's swing. It
  finds the start late where the command ramps (torque shaping: the hub then starts
  more gently than the lag assumes), so the command is preferred (`docs/import.md`
  has the accuracy of both).

A record whose command is on (or whose pot moves) from its first sample has no
pre-trigger stretch: the start is its first sample.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..._exceptions import InvalidInput

_CMD_ON = 0.10
_CMD_REST = 0.02
_CMD_RAMP_TOP = 0.30
_POT_TOP = 0.20
_POT_EARLY = 0.05
_POT_TAU = 0.3


@dataclasses.dataclass(frozen=True)
class Onset:
    """Where the slew starts.

    **Fields:**

    - `t0`: the start on the file's clock, s.
    - `channel`: the channel it was found from (`e_a`, `e_p`), or `None` when given.
    - `rule`: one sentence saying how.
    """

    t0: float
    channel: str | None
    rule: str


def command_onset(t: np.ndarray, e_a: np.ndarray, controller: str | None) -> Onset:
    """The start from the command (module docstring); `controller` picks step
    (`output_feedback`) or ramp (`torque_shaping`); `None` tells them apart by the
    rise: a step leaves the pre-trigger level within one sample and then grows no
    more than 1.3 times."""
    peak = float(np.max(np.abs(e_a)))
    if peak == 0:
        raise InvalidInput("the command e_a is identically zero: no slew to find")
    if abs(e_a[0]) > _CMD_ON * peak:
        return Onset(float(t[0]), "e_a", "the command is on from the first sample: no pre-trigger")
    i1 = int(np.flatnonzero(np.abs(e_a) > _CMD_ON * peak)[0])
    level = float(np.median(e_a[:i1]))
    d = np.abs(e_a - level)
    rest = np.flatnonzero(d[:i1] <= _CMD_REST * peak)
    j = int(rest[-1]) if rest.size else 0
    kind = {"output_feedback": "step", "torque_shaping": "ramp"}.get(controller or "")
    if kind is None:
        grows = i1 + 1 < t.size and d[i1 + 1] > 1.3 * d[i1]
        kind = "step" if j == i1 - 1 and not grows else "ramp"
    if kind == "step":
        return Onset(
            float(t[i1]),
            "e_a",
            f"the command steps on (output feedback) at t = {t[i1]:.6g} s, the first sample "
            f"above {_CMD_ON:g} x its peak {peak:.4g} V (pre-trigger level {level:.4g} V)",
        )
    top = np.flatnonzero(d[i1:] > _CMD_RAMP_TOP * peak)
    stop = i1 + (int(top[0]) if top.size else 0)
    sel = slice(j, stop + 1)
    slope, icept = np.polyfit(t[sel] - t[j], d[sel], 1)
    root = float(t[j] - icept / slope) if slope > 0 else float(t[j])
    # Not before the last rest sample, less the time the fitted ramp takes to its level.
    earliest = float(t[j] - d[j] / slope) if slope > 0 else float(t[j])
    t0 = float(np.clip(root, earliest, t[i1]))
    return Onset(
        t0,
        "e_a",
        f"the command ramps on (torque shaping): the line through its rise up to "
        f"{_CMD_RAMP_TOP:g} x its peak {peak:.4g} V meets the pre-trigger level {level:.4g} V "
        f"at t = {t0:.6g} s",
    )


def _lag(x: np.ndarray) -> np.ndarray:
    x = np.maximum(x, 0.0)
    return x - 1.0 + np.exp(-x)


def pot_onset(t: np.ndarray, e_p: np.ndarray) -> Onset:
    """The start from the potentiometer (module docstring)."""
    from scipy.optimize import curve_fit

    dev0 = np.abs(e_p - e_p[0])
    swing = float(dev0.max())
    if swing == 0:
        raise InvalidInput("the pot e_p is constant: the hub does not move, no slew to find")
    stop = int(np.flatnonzero(dev0 > _POT_TOP * swing)[0])
    k = int(np.flatnonzero(dev0 > _POT_EARLY * swing)[0])
    sign = float(np.sign(e_p[stop] - e_p[0]))
    guess = [float(np.median(e_p[: max(k // 2, 1)])), sign * swing, float(t[k]), _POT_TAU]

    def model(tt, level, amp, t0, tau):
        return level + amp * _lag((tt - t0) / tau)

    sel = slice(0, stop + 1)
    try:
        (level, _, root, tau), _ = curve_fit(model, t[sel], e_p[sel], p0=guess, maxfev=4000)
    except (RuntimeError, ValueError) as e:
        raise InvalidInput(f"the pot's start could not be fitted ({e})") from None
    if not np.isfinite(root):
        raise InvalidInput("the pot's start could not be fitted (no finite start)")
    if root <= t[0]:
        return Onset(
            float(t[0]),
            "e_p",
            f"the pot moves from the first sample (the fitted start {root:.6g} s is before "
            "it): no pre-trigger",
        )
    return Onset(
        float(root),
        "e_p",
        f"the hub starts from rest: e_p up to {_POT_TOP:g} x its swing {swing:.4g} V fitted "
        f"as rest {level:.4g} V + a velocity lag (tau {abs(tau):.3g} s) from t = "
        f"{root:.6g} s",
    )

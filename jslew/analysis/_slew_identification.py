"""ERA on a slew record, its modes matched to reference frequencies (the linear
analysis), and the compiled simulation of a slew that Table 3 identifies from.

The paper identified from the two strain channels (`e_o1`, `e_o2`: "only two strain
signals ... are recorded ... for transient analysis and modal parameter
identification"), in the window `jslew.slew_window` finds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from .._exceptions import InvalidInput
from ..model._model import SlewModel
from ..solve._solve import simulate
from ..solve._status import OK, STATUS
from ._era import era
from ._realisation import EraResult, uniform_dt
from ._windows import slew_window

#: The channels the paper identified from (root and 22 % strain).
DEFAULT_CHANNELS = ("e_o1", "e_o2")
#: An ERA mode is taken for linear mode k when its frequency is within this
#: fraction of mode k's linear frequency (and its CMI marks it structural).
MATCH_TOL = 0.15


@dataclasses.dataclass(frozen=True)
class SlewIdentification:
    """ERA on one slew record, its modes matched to the linear analysis.

    **Fields:**

    - `modes`: per linear mode $k$, `(frequency_hz, damping_pct)` of the matched
      ERA mode, or `None`.
    - `notes`: per linear mode, how it was matched or why not.
    - `result`: the [`EraResult`][].
    - `window`: `(t_start, t_end, reason)`.
    - `channels`: the channels identified from.
    """

    modes: list[tuple[float, float] | None]
    notes: list[str]
    result: EraResult
    window: tuple[float, float, str]
    channels: tuple[str, ...]


def identify_slew(
    t,
    outputs: Mapping[str, np.ndarray],
    reference_hz: Sequence[float],
    *,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    t_start: float | None = None,
    t_end: float | None = None,
    order: int | None = None,
) -> SlewIdentification:
    """ERA on a slew record, with each identified mode assigned to a reference mode.

    ERA mode $j$ is taken for reference mode $k$ when its CMI marks it structural
    and $|f_j/f_k - 1| <$ 15 %; among several, the one with the largest modal
    amplitude. A reference mode without one is `None`, with the reason.

    **Arguments:**

    - `t`: uniformly spaced sample times, s.
    - `outputs`: channel name -> samples.
    - `reference_hz`: the frequencies to match (e.g. the linear analysis).
    - `channels`: the channels to identify from (default `e_o1`, `e_o2`).
    - `t_start`, `t_end`: window bounds, s; default [`slew_window`][].
    - `order`: ERA order; default ERA's own rule ([`choose_order`][]).
    """
    t = np.asarray(t, dtype=float)
    missing = [c for c in channels if c not in outputs]
    if missing:
        raise InvalidInput(f"channels {missing} not in the record (it has {sorted(outputs)})")
    if not channels:
        raise InvalidInput("channels: need at least one channel to identify from")
    y = np.stack([np.asarray(outputs[c], dtype=float) for c in channels], axis=1)
    strain = [c for c in channels if c.startswith("e_o")] or list(channels)
    sig = np.stack([np.asarray(outputs[c], dtype=float) for c in strain], axis=1)
    window = slew_window(t, sig, outputs.get("e_a"), t_start=t_start, t_end=t_end)
    keep = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    dt = uniform_dt(t[keep], "identify_slew")
    res = era(y[keep], dt, order=order)
    modes, notes = [], []
    for k, f_ref in enumerate(reference_hz):
        cands = [
            md
            for md in res.modes
            if md.is_structural and abs(md.frequency_hz / f_ref - 1) < MATCH_TOL
        ]
        if cands:
            md = max(cands, key=lambda md: md.amplitude * float(np.linalg.norm(md.shape)))
            modes.append((md.frequency_hz, md.damping_pct))
            notes.append(f"ERA mode at {md.frequency_hz:.4g} Hz, CMI {md.cmi:.0f} %")
        else:
            found = ", ".join(
                f"{md.frequency_hz:.3g} Hz (CMI {md.cmi:.0f} %)" for md in res.modes if md.cmi >= 10
            )
            modes.append(None)
            notes.append(
                f"ERA (order {res.order}) found no structural mode within "
                f"{100 * MATCH_TOL:.0f} % of {f_ref:.4g} Hz, so mode {k + 1} is not "
                f"identified in this window (modes with CMI >= 10 %: {found or 'none'})"
            )
    return SlewIdentification(modes, notes, res, window, tuple(channels))


def simulate_slew(model: SlewModel, ts, slew_deg: float = 30.0, rtol=1e-8, atol=1e-10):
    """`simulate` (compiled once per model structure and trace length: tolerances and
    slew are traced); a failed solve is an `InvalidInput` naming its status."""
    sim = simulate(model, ts, slew_deg=slew_deg, rtol=rtol, atol=atol, throw=False)
    if int(sim.status) != OK:
        raise InvalidInput(f"simulation failed: {STATUS[int(sim.status)]}")
    return sim

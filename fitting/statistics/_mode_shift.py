"""How do the model's modes differ from the data's? Modes matched by frequency, with
their frequency shifts and damping differences."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from jslew import InvalidInput


@dataclasses.dataclass(frozen=True)
class ModeShift:
    """One matched mode of `modal_shift`.

    - `mode`: its number, 1-based, in the model's frequency order.
    - `model_frequency_hz`, `data_frequency_hz`: Hz.
    - `relative_shift`: $(f_\\mathrm{data} - f_\\mathrm{model}) / f_\\mathrm{model}$
      (negative: the data's mode is below the model's).
    - `model_damping_pct`, `data_damping_pct`: damping ratios, %.
    - `damping_difference`: data minus model, percentage points.
    """

    mode: int
    model_frequency_hz: float
    data_frequency_hz: float
    relative_shift: float
    model_damping_pct: float
    data_damping_pct: float
    damping_difference: float


@dataclasses.dataclass(frozen=True)
class ModalComparison:
    """`modal_shift`'s result: the matched `pairs` (model order) and the modes of each
    side left unmatched, as `(frequency_hz, damping_pct)`."""

    pairs: list[ModeShift]
    unmatched_model: list[tuple[float, float]]
    unmatched_data: list[tuple[float, float]]


def _as_modes(name: str, modes) -> list[tuple[float, float]]:
    out = []
    for m in modes:
        f, z = (float(v) for v in m)
        if not (math.isfinite(f) and f > 0 and math.isfinite(z)):
            raise InvalidInput(f"{name}: mode {m!r} needs a frequency > 0 and a finite damping")
        out.append((f, z))
    return sorted(out)


def modal_shift(
    model_modes: Sequence[tuple[float, float]],
    data_modes: Sequence[tuple[float, float]],
    max_relative_gap: float = 0.3,
) -> ModalComparison:
    r"""Match the model's modes to the data's by frequency and measure the shifts.

    The modes (e.g. from ERA of the model's output and of the measured trace) are
    `(frequency_hz, damping_pct)`. Pairs are matched greedily by the smallest
    $|\log(f_\mathrm{data}/f_\mathrm{model})|$, each mode used once, none further apart
    than `max_relative_gap` (relative to the model's frequency). For each pair:
    relative frequency shift $(f_d - f_m)/f_m$ and damping difference
    $\zeta_d - \zeta_m$ (percentage points).

    **Arguments:**

    - `model_modes`, `data_modes`: sequences of `(frequency_hz, damping_pct)`.
    - `max_relative_gap`: the largest $|f_d - f_m|/f_m$ that still matches.

    **Returns:** a `ModalComparison`.
    """
    if not max_relative_gap > 0:
        raise InvalidInput(f"max_relative_gap = {max_relative_gap!r} must be > 0")
    mm = _as_modes("model_modes", model_modes)
    dm = _as_modes("data_modes", data_modes)
    cands = sorted(
        (abs(math.log(fd / fm)), i, j)
        for i, (fm, _) in enumerate(mm)
        for j, (fd, _) in enumerate(dm)
        if abs(fd - fm) <= max_relative_gap * fm
    )
    used_m: set[int] = set()
    used_d: set[int] = set()
    pairs = []
    for _, i, j in cands:
        if i in used_m or j in used_d:
            continue
        used_m.add(i)
        used_d.add(j)
        (fm, zm), (fd, zd) = mm[i], dm[j]
        pairs.append(ModeShift(i + 1, fm, fd, (fd - fm) / fm, zm, zd, zd - zm))
    pairs.sort(key=lambda p: p.mode)
    return ModalComparison(
        pairs=pairs,
        unmatched_model=[m for i, m in enumerate(mm) if i not in used_m],
        unmatched_data=[m for j, m in enumerate(dm) if j not in used_d],
    )

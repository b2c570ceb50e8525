"""Readings of the paper's Tables 1-2 tried against its Table 3 analysis rows: the
vacuum linear modes of each reading, and the EI or rho that matches each analysis
frequency (`jslew table3 --readings`, `docs/table3.md`)."""

from __future__ import annotations

import math

import numpy as np

from ..model._parameters import set_parameters
from ..model._presets import CONTROLLER_NAMES, paper
from ._linear import modal_table
from ._table3 import PAPER_TABLE3

#: Readings of Tables 1-2 tried against the paper's analysis rows.
READINGS: tuple[tuple[str, dict[str, float]], ...] = (
    ("canonical (MODEL-SPEC)", {}),
    ("c_s times h/2 (strain, not curvature)", {"c_s": 2.64 * 0.0065 / 2}),
    ("plus sign on the strain rows", {"c_s": -2.64}),
    ("plus sign and h/2", {"c_s": -2.64 * 0.0065 / 2}),
    ("I_m = 4.02e6 as printed", {"I_m": 4.02e6}),
)


def _vacuum_modes(controller, values, n_modes=3):
    model = paper("vacuum", controller, n_modes=n_modes)
    if values:
        model = set_parameters(model, values)
    table = modal_table(model)
    return [(md.frequency_hz, md.damping_pct) for md in table.modes if md.frequency_hz > 1e-3]


def _scale_for(controller, name, base, mode, target_hz, lo=0.05, hi=20.0):
    """The factor s on parameter `name` at which vacuum mode `mode` has
    `target_hz`, by bisection in log s; `None` when not bracketed in [lo, hi]."""

    def f(s):
        modes = _vacuum_modes(controller, {name: base * s})
        return modes[mode - 1][0] - target_hz if len(modes) >= mode else math.nan

    grid = np.geomspace(lo, hi, 25)
    vals = [f(s) for s in grid]
    for i in range(grid.size - 1):
        (s0, v0), (s1, v1) = (grid[i], vals[i]), (grid[i + 1], vals[i + 1])
        if np.isfinite(v0) and np.isfinite(v1) and v0 * v1 <= 0:
            a, b, fa = math.log(s0), math.log(s1), v0
            for _ in range(60):
                mid = 0.5 * (a + b)
                fm = f(math.exp(mid))
                if not np.isfinite(fm):
                    return None
                if fa * fm <= 0:
                    b = mid
                else:
                    a, fa = mid, fm
            return math.exp(0.5 * (a + b))
    return None


def parameter_readings() -> list[dict]:
    """The vacuum linear modes of each reading in [`READINGS`][] and of the EI or
    rho that matches each of the paper's analysis frequencies (0.28, 2.03, 5.99 Hz
    with `output_feedback`; 0.22, 2.14, 6.00 Hz with `torque_shaping`).

    **Returns:** rows with `reading`, `controller`, `parameters` and `modes` (a
    list of `(frequency_hz, damping_pct)`).
    """
    rows = []
    for controller in CONTROLLER_NAMES:
        for name, values in READINGS:
            rows.append(
                {
                    "reading": name,
                    "controller": controller,
                    "parameters": dict(values),
                    "modes": _vacuum_modes(controller, values),
                }
            )
        targets = PAPER_TABLE3[("vacuum", controller)]["analysis"]
        for pname, base in (("EI", 328.3), ("rho", 3.08)):
            for k, (f_target, _) in enumerate(targets, start=1):
                s = _scale_for(controller, pname, base, k, f_target)
                rows.append(
                    {
                        "reading": f"{pname} matching mode {k} = {f_target:g} Hz",
                        "controller": controller,
                        "parameters": {} if s is None else {pname: base * s},
                        "modes": [] if s is None else _vacuum_modes(controller, {pname: base * s}),
                    }
                )
    return rows

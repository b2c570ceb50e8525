r"""The paper's Table 3 on the model: first three closed-loop modes in air and vacuum,
with both controllers, against the paper's analysis and experiment rows.

Three ways to get a mode's frequency $|\lambda|/2\pi$ and damping
$-\mathrm{Re}\,\lambda/|\lambda|$ (MODEL-SPEC section 6):

- `linear_eigenvalues` (vacuum): the eigenvalues of the closed loop linearised at
  rest ([`modal_table`][]). In air they are the same numbers: the quadratic drag
  $C_1 v|v|$ has zero slope at rest and $C_2 = 0$, so no eigenvalue holds it.
- `era_simulated` (air and vacuum): the Eigensystem Realization Algorithm
  ([`era`][]) on the simulated, noise-free 30 deg slew, on the channels the paper
  used for identification (`e_o1`, `e_o2`), in the window [`slew_window`][] finds,
  at the order of the linear closed loop's state (8 with `output_feedback`, 9 with
  `torque_shaping`, for $n = 3$) ([`identify_slew`][]).
- `equivalent_linearisation` (air): [`equivalent_linearisation`][], a linear drag
  $c_k(x)\,v$ per span station, equivalent to $C_1 v|v|$ for the motion of the
  simulated slew (a describing function with the slow hub motion), one linear model
  per mode. See `docs/table3.md`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from .._exceptions import InvalidInput
from ..model._parameters import set_parameters
from ..model._presets import CONTROLLER_NAMES, paper
from ..solve._memory import DEFAULT_MAX_MEMORY, check_memory
from ..solve._solve import simulation_bytes
from ._equivalent_linearisation import equivalent_linearisation
from ._linear import modal_table, state_matrix
from ._realisation import largest_hankel
from ._slew_identification import DEFAULT_CHANNELS, identify_slew, simulate_slew

#: The three ways a figure of [`table3`][] is obtained (module docstring).
METHODS = ("linear_eigenvalues", "era_simulated", "equivalent_linearisation")
#: The paper's Table 3: per (atmosphere, controller), the analysis and experiment
#: rows as (frequency Hz, damping %) for modes 1-3; `None` where the paper has none.
PAPER_TABLE3: dict[tuple[str, str], dict[str, tuple]] = {
    ("air", "output_feedback"): {
        "analysis": ((0.28, 8.4), (2.03, 6.6), (5.99, 2.0)),
        "experiment": ((0.25, 13.9), (2.21, 0.5), None),
    },
    ("vacuum", "output_feedback"): {
        "analysis": ((0.28, 3.7), (2.04, 6.6), (5.99, 2.0)),
        "experiment": ((0.27, 8.6), (2.45, 0.4), None),
    },
    ("air", "torque_shaping"): {
        "analysis": ((0.22, 36.6), (2.13, 6.9), (6.00, 1.4)),
        "experiment": ((0.24, 28.9), (2.14, 1.5), None),
    },
    ("vacuum", "torque_shaping"): {
        "analysis": ((0.22, 33.6), (2.14, 6.4), (6.00, 1.6)),
        "experiment": ((0.23, 32.4), (2.49, 1.6), None),
    },
}


@dataclasses.dataclass(frozen=True)
class Table3Row:
    """One row of [`Table3`][]: one mode of one case by one method, beside the
    paper's analysis and experiment figures (`None` where the paper has none, or
    where the method could not give a figure: `note` says why)."""

    atmosphere: str
    controller: str
    mode: int
    method: str
    frequency_hz: float | None
    damping_pct: float | None
    paper_analysis_frequency_hz: float | None
    paper_analysis_damping_pct: float | None
    paper_experiment_frequency_hz: float | None
    paper_experiment_damping_pct: float | None
    note: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _pct(a, b):
    return None if a is None or b is None else 100.0 * (a / b - 1.0)


def _diff(a, b):
    return None if a is None or b is None else a - b


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


@dataclasses.dataclass(frozen=True)
class Table3:
    """The result of [`table3`][].

    **Fields:**

    - `rows`: the [`Table3Row`][]s, by controller, atmosphere, method, mode.
    - `settings`: what was simulated and identified (drag, sampling, channels,
      parameters).
    - `cases`: per `"atmosphere/controller"`: the ERA window, its reason, the ERA
      order and the equivalent linearisation's amplitudes.
    """

    rows: list[Table3Row]
    settings: dict
    cases: dict

    def json_rows(self) -> list[dict]:
        """The rows as JSON-ready dicts."""
        return [r.as_dict() for r in self.rows]

    def _cells(self, r: Table3Row) -> list[str]:
        return [
            r.atmosphere,
            r.controller,
            str(r.mode),
            r.method,
            _fmt(r.frequency_hz, ".3f"),
            _fmt(r.damping_pct, ".1f"),
            _fmt(r.paper_analysis_frequency_hz, ".2f"),
            _fmt(r.paper_analysis_damping_pct, ".1f"),
            _fmt(_pct(r.frequency_hz, r.paper_analysis_frequency_hz), "+.0f"),
            _fmt(_diff(r.damping_pct, r.paper_analysis_damping_pct), "+.1f"),
            _fmt(r.paper_experiment_frequency_hz, ".2f"),
            _fmt(r.paper_experiment_damping_pct, ".1f"),
            _fmt(_pct(r.frequency_hz, r.paper_experiment_frequency_hz), "+.0f"),
            _fmt(_diff(r.damping_pct, r.paper_experiment_damping_pct), "+.1f"),
        ]

    _HEAD = [
        "atmosphere",
        "controller",
        "mode",
        "method",
        "f Hz",
        "zeta %",
        "an. f",
        "an. zeta",
        "df vs an. %",
        "dzeta vs an.",
        "exp. f",
        "exp. zeta",
        "df vs exp. %",
        "dzeta vs exp.",
    ]

    def text(self) -> str:
        """A plain-text table (differences: frequency in % of the paper's,
        damping in percentage points), then the window, order and notes."""
        cells = [self._HEAD] + [self._cells(r) for r in self.rows]
        widths = [max(len(c[i]) for c in cells) for i in range(len(self._HEAD))]
        lines = ["  ".join(c[i].rjust(widths[i]) for i in range(len(c))) for c in cells]
        lines.insert(1, "  ".join("-" * wd for wd in widths))
        lines.append("")
        lines.extend(self._notes())
        return "\n".join(lines)

    def markdown(self) -> str:
        """The table as GitHub markdown, then the window, order and notes."""
        head = "| " + " | ".join(self._HEAD) + " |"
        sep = "|" + "|".join(["---"] * 4 + ["---:"] * 10) + "|"
        body = ["| " + " | ".join(self._cells(r)) + " |" for r in self.rows]
        notes = [f"- {line}" for line in self._notes()]
        return "\n".join([head, sep, *body, "", *notes]) + "\n"

    def _notes(self) -> list[str]:
        s = self.settings
        out = [
            f"model: preset paper, drag={s['drag']}, n_modes={s['n_modes']}, "
            f"{s['slew_deg']:g} deg slew simulated for {s['t_end']:g} s at {s['rate']:g} Hz"
            + (f", parameters {s['parameters']}" if s["parameters"] else ""),
            f"ERA channels: {', '.join(s['channels'])}; differences: frequency in % of the "
            "paper's, damping in percentage points",
        ]
        for key, case in self.cases.items():
            out.append(
                f"{key}: window [{case['t_start']:g}, {case['t_end']:g}] s "
                f"({case['window_reason']}); ERA order {case['order']} ({case['order_reason']})"
            )
            if "tip_amplitude" in case:
                out.append(
                    f"{key}: equivalent linearisation at mode 1's velocity amplitude at the "
                    "tip (as the drag sees it) "
                    f"{case['tip_amplitude']:.3g} m/s on a slow tip velocity "
                    f"{case['tip_bias']:.3g} m/s at the window start; harmonic-only "
                    "describing function (no slow part) gives mode 1 "
                    f"{case['harmonic_only'][0][0]:.3f} Hz / {case['harmonic_only'][0][1]:.1f} %"
                    + ("" if case["converged"] else " (WARNING: the fixed point did not converge)")
                )
        out.append(
            "paper experiment, mode 3: 'unable to identify' (Table 3, footnote a) in air "
            "with output feedback, blank in the other three cases"
        )
        for r in self.rows:
            if r.frequency_hz is None and r.note:
                out.append(f"{r.atmosphere}/{r.controller} mode {r.mode} {r.method}: {r.note}")
        return out


def _paper(atmosphere, controller, mode):
    ref = PAPER_TABLE3[(atmosphere, controller)]
    an = ref["analysis"][mode - 1]
    ex = ref["experiment"][mode - 1]
    return {
        "paper_analysis_frequency_hz": an[0] if an else None,
        "paper_analysis_damping_pct": an[1] if an else None,
        "paper_experiment_frequency_hz": ex[0] if ex else None,
        "paper_experiment_damping_pct": ex[1] if ex else None,
    }


def table3_bytes(n_samples: int, n_modes: int, drag: str, n_channels: int) -> int:
    """A generous estimate of [`table3`][]'s memory for records of `n_samples`: its
    four cases run one after another, so the largest one's: the simulated slew of the
    torque-shaping model (one more state, `simulation_bytes`), and ERA on at most the
    whole record, its Hankel matrix capped by `largest_hankel` (as `jslew era`
    counts it: $H_0$, $H_1$, the SVD's factors and its workspace, five copies)."""
    model = paper("air", "torque_shaping", n_modes=n_modes, drag=drag)
    n_samples = int(n_samples)
    rows, cols = largest_hankel(max(n_samples, 3), max(int(n_channels), 1))
    return simulation_bytes(model, n_samples) + 5 * 8 * rows * max(int(n_channels), 1) * cols


def table3(
    *,
    drag: str = "full",
    n_modes: int = 3,
    slew_deg: float = 30.0,
    t_end: float = 30.0,
    rate: float = 50.0,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    parameters: Mapping[str, float] | None = None,
    t_start: float | None = None,
    order: int | None = None,
    max_memory: int | None = DEFAULT_MAX_MEMORY,
) -> Table3:
    """The paper's Table 3 on the model (module docstring), side by side with the
    paper's analysis and experiment rows.

    For each controller: the vacuum model's linear eigenvalues; ERA on the
    simulated slew in vacuum and in air; the equivalent linearisation of the
    air drag for the simulated air slew. Modes beyond the third are left out (the
    paper lists three).

    **Arguments:**

    - `drag`: `"full"` (default) or `"reduced"` (the paper's eqs. 11-12).
    - `n_modes`: panel modes in the model ($\\ge 3$).
    - `slew_deg`: the slew, degrees (the paper: about 30).
    - `t_end`, `rate`: simulated duration (s) and sample rate (Hz) of the record
      ERA sees.
    - `channels`: the channels identified from (default `e_o1`, `e_o2`).
    - `parameters`: parameter readings to apply to every model
      ([`set_parameters`][] names, e.g. `{"c_s": 0.00858}`).
    - `t_start`: ERA window start, s; default [`slew_window`][].
    - `order`: ERA order; default the linear closed loop's state dimension.
    - `max_memory`: bytes; a request whose estimate (`table3_bytes`) exceeds it is
      refused before any work (`None`: no limit).

    **Returns:** a [`Table3`][].
    """
    if int(n_modes) != n_modes or n_modes < 3:
        raise InvalidInput(f"n_modes = {n_modes!r}: Table 3 needs at least 3 modes")
    if not (t_end > 0 and rate > 0):
        raise InvalidInput(f"t_end = {t_end!r}, rate = {rate!r}: both must be > 0")
    if not np.isfinite(t_end * rate):
        raise InvalidInput(f"t_end * rate = {t_end * rate!r}: must be finite")
    n = int(round(t_end * rate)) + 1
    check_memory(
        f"table3: {n} samples (t_end {t_end:g} s at rate {rate:g} Hz) per simulated slew",
        table3_bytes(n, n_modes, drag, len(channels)),
        max_memory,
        "lower t_end or rate",
    )
    ts = np.arange(n) / rate
    parameters = dict(parameters or {})
    rows: list[Table3Row] = []
    cases: dict = {}
    for controller in CONTROLLER_NAMES:
        for atmosphere in ("vacuum", "air"):
            model = paper(atmosphere, controller, n_modes=n_modes, drag=drag)
            if parameters:
                model = set_parameters(model, parameters)
            lin = modal_table(model)
            f_ref = [md.frequency_hz for md in lin.modes[:3]]
            if len(f_ref) < 3:
                raise InvalidInput(
                    f"{atmosphere}/{controller}: the linear closed loop has "
                    f"{len(lin.modes)} oscillatory modes; Table 3 needs 3"
                )
            n_state = int(np.asarray(state_matrix(model)[0]).shape[0])
            sim = simulate_slew(model, ts, slew_deg)
            outputs = {k: np.asarray(v) for k, v in sim.outputs.items()}
            ident = identify_slew(
                ts,
                outputs,
                f_ref,
                channels=channels,
                t_start=t_start,
                order=n_state if order is None else order,
            )
            key = f"{atmosphere}/{controller}"
            cases[key] = {
                "t_start": ident.window[0],
                "t_end": ident.window[1],
                "window_reason": ident.window[2],
                "order": ident.result.order,
                "order_reason": (
                    f"the linear closed loop's state dimension 2(n+1) + "
                    f"{n_state - 2 * (n_modes + 1)} controller state(s)"
                    if order is None
                    else "given"
                ),
            }
            results: list[tuple[str, list, list[str]]] = []
            if atmosphere == "vacuum":
                results.append(
                    (
                        "linear_eigenvalues",
                        [(md.frequency_hz, md.damping_pct) for md in lin.modes[:3]],
                        [""] * 3,
                    )
                )
            results.append(("era_simulated", ident.modes, ident.notes))
            if atmosphere == "air":
                eq = equivalent_linearisation(model, sim, t_start=ident.window[0])
                results.append(("equivalent_linearisation", eq.modes[:3], [""] * 3))
                cases[key].update(
                    tip_amplitude=eq.tip_amplitude,
                    tip_bias=eq.tip_bias,
                    harmonic_only=eq.harmonic_only[:3],
                    amplitude_ratio=eq.amplitude_ratio[:3],
                    converged=eq.converged,
                )
            for method, modes, notes in results:
                for k in range(3):
                    fd = modes[k]
                    note = notes[k] if fd is None else ""
                    if fd is None and not note:
                        note = "no figure"
                    rows.append(
                        Table3Row(
                            atmosphere=atmosphere,
                            controller=controller,
                            mode=k + 1,
                            method=method,
                            frequency_hz=None if fd is None else float(fd[0]),
                            damping_pct=None if fd is None else float(fd[1]),
                            note=note,
                            **_paper(atmosphere, controller, k + 1),
                        )
                    )
    settings = {
        "drag": drag,
        "n_modes": n_modes,
        "slew_deg": float(slew_deg),
        "t_end": float(t_end),
        "rate": float(rate),
        "channels": list(channels),
        "parameters": parameters,
    }
    return Table3(rows=rows, settings=settings, cases=cases)

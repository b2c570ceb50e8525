r"""Benchmark: `fitting.close_loop` with its defaults on random virtual-lab cases it has
never seen (issue 32, item 5), so that the loop is judged on truths that differ from
the fit's own code where a real panel does, at seeds no test tuned it on.

    python benchmarks/random_lab.py --seeds 100 101 ... [--json out.jsonl]
        [--timeout S] [--describe]
    python benchmarks/random_lab.py --table out.jsonl

`--describe` draws the cases and classifies their departures (the presence
simulations only, no loop); otherwise each case's loop runs (`close_loop(traces)`,
nothing else given: no `max_rounds`, no `n_modes`, no start count, nothing the truth
knows) and the script prints what is present, what the loop named, whether the case is
right and why not, the error over the true floor, the verdict and the wall time; at the
end the rate of right cases, the confusion table (by class and candidate) and the time
per case. `--json` appends each case's row as it finishes; `--table` prints the summary
of such a file again. `--timeout` runs each case in a child process and stops it after
S seconds (a case stopped so is not right).

**What a case draws** (`draw_case`: `numpy.random.default_rng(seed)`, in this order):

- the controller: `output_feedback` or `torque_shaping`, 1/2 each (both records);
- the records, air and vacuum: a duration U(8, 30) s (to 0.5 s) at a rate drawn from
  `RATES` (50 to 200 Hz), both the same; each record's logged slew U(20, 45) degrees
  (to 0.1); channels `e_p, e_o1, e_o2, e_a`;
- the truth's modes: 3 to 6, uniform (the fit has 3: a truth with more has the
  departure `n_modes`, removed as the 3-mode truth; it is not one of the 0 to 4);
- the drag that the baseline fit frees (not departures): `C1` U(2.4, 3.2),
  `C_v` logU(1e-5, 4e-5);
- 0 to 4 departures, uniform: each draws a class by `CLASS_WEIGHTS`, then a member of
  it not drawn yet (one transmission effect: `gear_compliance` or `backlash`; `a`
  with torque shaping only), at a magnitude of `MAGNITUDES` ("+-": either sign, 1/2
  each; "logU": log-uniform; friction and deadband at a tenth under torque shaping,
  `COMMAND_SCALE`). Every candidate of the loop's library is in `CLASSES`
  but `bending_drag`, a candidate only of `reduced`-drag fits (a `full`-drag truth has
  it already);
- the noise (`jslew.LabNoise`): white at `relative` logU(0.002, 0.01) of each
  channel's rms; with probability 0.35 AR(1) of phi U(0.3, 0.95); with probability
  0.35 mains hum of amplitude logU(0.002, 0.01) at 50 or 60 Hz (1/2 each; the other
  one where the rate is a multiple of it, which would alias the line to a constant
  offset): 60 Hz at 50 Hz sampling is a 10 Hz line, 50 Hz at 100 Hz and 60 Hz at 120
  Hz sit at Nyquist; with probability 0.25 quantisation, the ADC step set so that its
  noise, step/sqrt(12), is U(0.2, 1) % of the rms of the smallest channel;
- the noise's seed (record k's noise from `default_rng([noise_seed, k])`, as
  `jslew.lab_traces` does).

**Where the truth is not the fit's code** (`truth_model`): every smoothed law
(friction's sign, the dead zones of the deadband and the gap) at a width
`TRUTH_WIDTH` (1/100) of its effect's default; the drag integral at `TRUTH_QUADRATURE`
(24 x 6 Gauss points against the fit's 12 x 4); 3 to 6 modes; Dopri8 at rtol 1e-10 /
atol 1e-12 (`TRUTH_SOLVE`: the loop's simulations run at 1e-6 / 1e-8). A record is
simulated here with `jslew.simulate` (`simulate_record`), not `jslew.lab_traces`,
because the lab's solve takes neither a step limit nor a model with its own quadrature:
Coulomb friction at 1/100 of its width against a compliant mesh (the hub held in its
stick phase) takes about 14 000 steps a second of record, past `simulate`'s default
200 000 for a 20 s record.

**Present or indistinguishable** (`lab`): the truth without a departure is the truth
with that departure's parameters at their nulls (an effect stays in the model at its
null: the same compiled program); the departure is *present* where the error figure
of the data against that truth's clean record is above `PRESENT` (1.2) times the true
noise floor (the clean truth's error figure against the data), and *drawn but
indistinguishable* otherwise: neither required nor forbidden to be named.

**A right case** (`judge`, the issue's rule): every departure present is named
(selected, held by a selected one, `HOLDS`, or in an alias group with a selected one:
`benchmarks.realistic.judge_names`), nothing absent is selected outside such a group
(the indistinguishable ones are not absent), the final error is within 1.5x the true
floor and the verdict is "explained" exactly where every departure is in the library
(here all of them are: no case draws an artefact the library lacks).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from benchmarks.realistic import judge_names, loop_row  # noqa: E402

#: The fit's model order (`close_loop`'s default): a truth with more modes departs.
FIT_MODES = 3
#: Sample rates drawn, Hz.
RATES = (50.0, 80.0, 100.0, 120.0, 150.0, 200.0)
RECORDS = ("air", "vacuum")
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")
#: A departure is present where removing it raises the error figure above this
#: multiple of the true noise floor (issue 32, item 5).
PRESENT = 1.2
#: A right case's final error is within this multiple of the true floor.
RIGHT_ERROR = 1.5
#: The truth's smoothing widths as a share of each effect's default (issue 32: at
#: least 100x narrower than the fit's).
TRUTH_WIDTH = 0.01
#: The truth's composite drag rule `(panels, points)`; the fit's is `SlewModel`'s
#: default (12, 4).
TRUTH_QUADRATURE = (24, 6)
#: The truth's solver: tight, with room for the stiff stick phases of near-exact laws.
TRUTH_SOLVE = dict(rtol=1e-10, atol=1e-12, max_steps=2_000_000)

#: The candidate classes (the confusion table's rows) and their members: the loop's
#: library for these records (`fitting.loop._loop.candidate_specs` with the section 7a
#: departures, backlash and the model order) but `bending_drag`. `n_modes` is no draw:
#: it comes from the truth's modes.
CLASSES = {
    "effect": (
        "gear_compliance",
        "backlash",
        "coulomb_friction",
        "motor_deadband",
        "added_mass",
        "sensor_offset",
        "motor_inductance",
    ),
    "structure": ("EI", "rho", "I_m"),
    "calibration": ("c_s_e_o1", "c_s_e_o2", "c_p"),
    "timing": ("delay", "slew_deg"),
    "controller": ("k_p", "k_1", "k_2", "k_3", "a"),
    "point": ("point_mass", "point_spring"),
    "model order": ("n_modes",),
}
#: The chance of each class per draw (the model order is the truth's modes instead).
CLASS_WEIGHTS = {
    "effect": 0.4,
    "structure": 0.12,
    "calibration": 0.12,
    "timing": 0.12,
    "controller": 0.12,
    "point": 0.12,
}
#: The scale of the command-side magnitudes (friction torque, deadband) by controller:
#: torque shaping's command peaks near 0.6 V (its motor torque near 4 N m) against
#: output feedback's 5 V, so a friction or deadband of output feedback's size would
#: hold its slew still.
COMMAND_SCALE = {"output_feedback": 1.0, "torque_shaping": 0.1}
#: What a selected name also names: the backlash effect holds a compliant mesh
#: (`jslew.model.effects._backlash`), so it names `gear_compliance` too.
HOLDS = {"backlash": ("gear_compliance",)}
#: The magnitudes, in words (what `_magnitude` draws; the docstring's contract).
MAGNITUDES = {
    "gear_compliance": "1/k_g logU(2e-4, 1e-3) rad/(N m), c_g U(1, 4) N m s/rad",
    "backlash": "a gap b logU(5e-4, 3e-3) rad in a mesh drawn as gear_compliance's",
    "coulomb_friction": "T_c U(1, 5) N m (x COMMAND_SCALE)",
    "motor_deadband": "e_0 U(0.1, 0.6) V (x COMMAND_SCALE)",
    "added_mass": "mu_a U(0.2, 0.5) kg/m (theory 0.37)",
    "sensor_offset": "1 or 2 of e_p, e_o1, e_o2, each +-logU(1, 8) mV",
    "motor_inductance": "L_a U(0.01, 0.06) H (Table 1: 0.01)",
    "EI": "+-U(2, 6) %",
    "rho": "+-U(2, 6) %",
    "I_m": "+-U(5, 20) %",
    "c_s_e_o1": "+-U(2, 6) %",
    "c_s_e_o2": "+-U(2, 6) %",
    "c_p": "+-U(2, 5) %",
    "k_p": "+-U(3, 10) %",
    "k_1": "+-U(5, 15) %",
    "k_2": "+-U(5, 15) %",
    "k_3": "+-U(5, 15) %",
    "a": "+-U(5, 15) % (torque shaping only)",
    "delay": "air, vacuum or both (1/3 each), each +-U(10, 50) ms",
    "slew_deg": "air, vacuum or both (1/3 each), each made +-U(0.5, 2) deg off the log",
    "point_mass": "m_p U(0.1, 0.5) kg at x/l U(0.6, 1)",
    "point_spring": "k_r logU(5, 50) N m/rad at x/l U(0.2, 1)",
}


def class_of(name: str) -> str:
    return next(k for k, names in CLASSES.items() if name in names)


# --------------------------------------------------------------------------- #
# The draw
# --------------------------------------------------------------------------- #


@dataclasses.dataclass(frozen=True)
class Departure:
    """One drawn departure from the fit's model.

    - `name`: the candidate name the loop gives it (`EI`, `coulomb_friction`, `delay`).
    - `what`: its magnitude in words.
    - `changes`: `(target, value, null)` triples: a target is `("parameter", name)`
      (a `LabTruth` parameter), `("effect", effect, parameter)`, `("record",
      atmosphere, field)` (a `LabExperiment` field) or `("modes",)`. The truth holds
      every departure's values; the truth without this one has its targets at their
      nulls (an effect stays in the model at its null: the same compiled program).
    """

    name: str
    what: str
    changes: tuple

    @property
    def klass(self) -> str:
        return class_of(self.name)


@dataclasses.dataclass(frozen=True)
class Case:
    """A drawn case (`draw_case`): the records, the truth's parts, the noise.

    - `slews`: each record's logged slew, degrees (`RECORDS` order).
    - `drag`: `(name, value)` of the truth's `C1`, `C_v` (the baseline fit frees them).
    - `departures`: what the truth departs by, `n_modes` last where it has more modes
      than the fit.
    - `noise`: `jslew.LabNoise` fields but the ADC step, and `quantum_share`: the
      ADC step's noise over the smallest channel's rms (0: none).
    - `noise_seed`: record k's noise is drawn from `default_rng([noise_seed, k])`.
    """

    seed: int
    controller: str
    duration: float
    rate: float
    slews: tuple[float, ...]
    n_modes: int
    drag: tuple[tuple[str, float], ...]
    departures: tuple[Departure, ...]
    noise: tuple[tuple[str, float], ...]
    noise_seed: int

    def experiments(self, spec: dict | None = None) -> list[jslew.LabExperiment]:
        """The records as `jslew.LabExperiment`s (with `spec`'s delays and slews made:
        default the truth's)."""
        records = (spec or truth_spec(self))["records"]
        return [
            jslew.LabExperiment(
                atm,
                controller=self.controller,
                slew_deg=slew,
                duration=self.duration,
                rate=self.rate,
                channels=CHANNELS,
                **records[atm],
            )
            for atm, slew in zip(RECORDS, self.slews, strict=True)
        ]

    def describe(self) -> str:
        noise = dict(self.noise)
        kinds = [f"white {100 * noise['relative']:.2g} %"]
        if noise["ar1"]:
            kinds.append(f"AR(1) {noise['ar1']:.2f}")
        if noise["hum"]:
            alias = _alias_hz(noise["hum_hz"], self.rate)
            kinds.append(
                f"hum {100 * noise['hum']:.2g} % at {noise['hum_hz']:g} Hz (seen at {alias:g} Hz)"
            )
        if noise["quantum_share"]:
            kinds.append(f"ADC step {100 * noise['quantum_share']:.2g} %")
        return (
            f"{self.controller}, {self.duration:g} s at {self.rate:g} Hz, slews "
            f"{'/'.join(f'{s:g}' for s in self.slews)} deg, {self.n_modes}-mode truth; "
            f"noise {', '.join(kinds)}"
        )


def _alias_hz(f: float, rate: float) -> float:
    """Where a line at `f` Hz appears when sampled at `rate` Hz (0 to Nyquist)."""
    f = f % rate
    return min(f, rate - f)


def _sign(rng) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


def _log_uniform(rng, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _records(rng) -> tuple[str, ...]:
    return (("air",), ("vacuum",), RECORDS)[int(rng.integers(3))]


def _scaled(name: str, preset: float, share: float) -> Departure:
    return Departure(
        name, f"{name} {100 * share:+.1f} %", ((("parameter", name), preset * (1 + share), preset),)
    )


def _magnitude(name: str, rng, controller: str, slews) -> Departure | tuple[Departure, ...]:
    """Departure `name` at a lab magnitude (`MAGNITUDES`); backlash is two, the mesh
    and its gap."""
    preset = jslew.paper("air", controller)

    def share(lo, hi):
        return _sign(rng) * float(rng.uniform(lo, hi)) / 100

    if name in ("EI", "rho", "c_s_e_o1", "c_s_e_o2"):
        s = share(2, 6)
        if name.startswith("c_s_"):
            target = ("effect", "gauge_calibration", name)
            return Departure(name, f"gauge {name[4:]} {100 * s:+.1f} %", ((target, 1 + s, 1.0),))
        return _scaled(name, float(jslew.get_parameter(preset, name)), s)
    if name in ("I_m", "c_p", "k_p", "k_1", "k_2", "k_3", "a"):
        lo, hi = {"I_m": (5, 20), "c_p": (2, 5), "k_p": (3, 10)}.get(name, (5, 15))
        return _scaled(name, float(jslew.get_parameter(preset, name)), share(lo, hi))
    if name in ("gear_compliance", "backlash"):
        c = _log_uniform(rng, 2e-4, 1e-3)
        c_g = float(rng.uniform(1, 4))
        what = f"mesh 1/k_g {c:.2g} rad/(N m), c_g {c_g:.2g}"
        if name == "gear_compliance":
            e = "gear_compliance"
            return Departure(
                name, what, ((("effect", e, "1/k_g"), c, 0.0), (("effect", e, "c_g"), c_g, c_g))
            )
        b = _log_uniform(rng, 5e-4, 3e-3)
        # Two departures: the mesh (removed: rigid, so no gap either) and its gap.
        mesh = Departure(
            "gear_compliance",
            what,
            (
                (("effect", "backlash", "1/k_g"), c, 0.0),
                (("effect", "backlash", "c_g"), c_g, c_g),
                (("effect", "backlash", "b"), b, 0.0),
            ),
        )
        return mesh, Departure(
            "backlash", f"gap b {b:.2g} rad", ((("effect", "backlash", "b"), b, 0.0),)
        )
    if name == "coulomb_friction":
        v = float(rng.uniform(1, 5)) * COMMAND_SCALE[controller]
        return Departure(name, f"T_c {v:.2g} N m", ((("effect", name, "T_c"), v, 0.0),))
    if name == "motor_deadband":
        v = float(rng.uniform(0.1, 0.6)) * COMMAND_SCALE[controller]
        return Departure(name, f"e_0 {v:.2g} V", ((("effect", name, "e_0"), v, 0.0),))
    if name == "added_mass":
        v = float(rng.uniform(0.2, 0.5))
        return Departure(name, f"mu_a {v:.2g} kg/m", ((("effect", name, "mu_a"), v, 0.0),))
    if name == "motor_inductance":
        v = float(rng.uniform(0.01, 0.06))
        return Departure(name, f"L_a {1e3 * v:.3g} mH", ((("effect", name, "L_a"), v, 0.0),))
    if name == "sensor_offset":
        k = 1 + int(rng.integers(2))
        chans = sorted(rng.choice(["e_p", "e_o1", "e_o2"], size=k, replace=False).tolist())
        offs = [_sign(rng) * _log_uniform(rng, 1e-3, 8e-3) for _ in chans]
        what = "offsets " + ", ".join(
            f"{c} {1e3 * o:+.2g} mV" for c, o in zip(chans, offs, strict=True)
        )
        return Departure(
            name,
            what,
            tuple(
                (("effect", name, f"offset_{c}"), o, 0.0) for c, o in zip(chans, offs, strict=True)
            ),
        )
    if name == "delay":
        recs = _records(rng)
        ds = [_sign(rng) * float(rng.uniform(0.01, 0.05)) for _ in recs]
        what = "delay " + ", ".join(f"{r} {1e3 * d:+.0f} ms" for r, d in zip(recs, ds, strict=True))
        return Departure(
            name,
            what,
            tuple((("record", r, "delay"), d, 0.0) for r, d in zip(recs, ds, strict=True)),
        )
    if name == "slew_deg":
        recs = _records(rng)
        logged = dict(zip(RECORDS, slews, strict=True))
        made = [logged[r] + _sign(rng) * float(rng.uniform(0.5, 2.0)) for r in recs]
        what = "slew made " + ", ".join(
            f"{r} {m:.2f} (logged {logged[r]:g})" for r, m in zip(recs, made, strict=True)
        )
        return Departure(
            name,
            what,
            tuple(
                (("record", r, "actual_slew_deg"), m, logged[r])
                for r, m in zip(recs, made, strict=True)
            ),
        )
    if name == "point_mass":
        m, xi = float(rng.uniform(0.1, 0.5)), float(rng.uniform(0.6, 1.0))
        e = "point_mass"
        return Departure(
            name,
            f"{m:.2g} kg at x/l {xi:.2f}",
            ((("effect", e, "m_p"), m, 0.0), (("effect", e, "xi_p"), xi, xi)),
        )
    if name == "point_spring":
        k, xi = _log_uniform(rng, 5.0, 50.0), float(rng.uniform(0.2, 1.0))
        e = "point_spring"
        return Departure(
            name,
            f"{k:.2g} N m/rad at x/l {xi:.2f}",
            ((("effect", e, "k_r"), k, 0.0), (("effect", e, "xi_r"), xi, xi)),
        )
    raise ValueError(f"no magnitude for {name!r}")


def _allowed(name: str, drawn: list[str], controller: str) -> bool:
    transmission = {"gear_compliance", "backlash"}
    if name in drawn or (name in transmission and transmission & set(drawn)):
        return False
    return name != "a" or controller == "torque_shaping"


def draw_case(seed: int) -> Case:
    """The random lab case of `seed` (the module docstring's distributions)."""
    rng = np.random.default_rng(seed)
    controller = ("output_feedback", "torque_shaping")[int(rng.integers(2))]
    duration = float(np.round(rng.uniform(8.0, 30.0) * 2) / 2)
    rate = float(RATES[int(rng.integers(len(RATES)))])
    slews = tuple(float(np.round(rng.uniform(20.0, 45.0), 1)) for _ in RECORDS)
    n_modes = int(rng.integers(FIT_MODES, 7))
    drag = (("C1", float(rng.uniform(2.4, 3.2))), ("C_v", _log_uniform(rng, 1e-5, 4e-5)))
    departures, drawn = [], []
    classes = list(CLASS_WEIGHTS)
    weights = np.array([CLASS_WEIGHTS[c] for c in classes])
    for _ in range(int(rng.integers(5))):
        while True:
            members = CLASSES[classes[int(rng.choice(len(classes), p=weights / weights.sum()))]]
            free = [n for n in members if _allowed(n, drawn, controller)]
            if free:
                break
        name = free[int(rng.integers(len(free)))]
        drawn.append(name)
        d = _magnitude(name, rng, controller, slews)
        departures.extend(d if isinstance(d, tuple) else (d,))
    if n_modes > FIT_MODES:
        departures.append(
            Departure("n_modes", f"a {n_modes}-mode truth", ((("modes",), n_modes, FIT_MODES),))
        )
    relative = _log_uniform(rng, 0.002, 0.01)
    ar1 = float(rng.uniform(0.3, 0.95)) if rng.random() < 0.35 else 0.0
    hum, hum_hz = 0.0, 50.0
    if rng.random() < 0.35:
        hum = _log_uniform(rng, 0.002, 0.01)
        hum_hz = (50.0, 60.0)[int(rng.integers(2))]
        if _alias_hz(hum_hz, rate) == 0:  # a constant: an offset, not hum
            hum_hz = 110.0 - hum_hz
    quantum_share = float(rng.uniform(0.002, 0.01)) if rng.random() < 0.25 else 0.0
    noise = (
        ("relative", relative),
        ("ar1", ar1),
        ("hum", hum),
        ("hum_hz", hum_hz),
        ("quantum_share", quantum_share),
    )
    return Case(
        seed=int(seed),
        controller=controller,
        duration=duration,
        rate=rate,
        slews=slews,
        n_modes=n_modes,
        drag=drag,
        departures=tuple(departures),
        noise=noise,
        noise_seed=int(rng.integers(2**31)),
    )


# --------------------------------------------------------------------------- #
# The truth and its records
# --------------------------------------------------------------------------- #


def truth_spec(case: Case, without: Departure | None = None) -> dict:
    """The truth's parts: `parameters`, `effects` (name -> parameters), `records`
    (atmosphere -> `delay`, `actual_slew_deg`) and `n_modes`; with `without`, that
    departure's targets at their nulls (the truth without it)."""
    spec = {
        "parameters": dict(case.drag),
        "effects": {},
        "records": {
            atm: {"delay": 0.0, "actual_slew_deg": s}
            for atm, s in zip(RECORDS, case.slews, strict=True)
        },
        "n_modes": FIT_MODES,
    }

    def put(target, value):
        kind, *where = target
        if kind == "parameter":
            spec["parameters"][where[0]] = value
        elif kind == "effect":
            spec["effects"].setdefault(where[0], {})[where[1]] = value
        elif kind == "record":
            spec["records"][where[0]][where[1]] = value
        else:
            spec["n_modes"] = int(value)

    for d in case.departures:
        for target, value, _ in d.changes:
            put(target, value)
    if without is not None:
        for target, _, null in without.changes:
            put(target, null)
    return spec


def truth_effects(spec: dict) -> tuple:
    """The spec's effects, every smoothing width (an effect's settings) at
    `TRUTH_WIDTH` of its default."""
    out = []
    for name, params in spec["effects"].items():
        default = jslew.make_effect(name)
        widths = {s: TRUTH_WIDTH * float(getattr(default, s)) for s in type(default).settings}
        out.append(jslew.make_effect(name, **params, **widths))
    return tuple(out)


def truth_model(case: Case, spec: dict, atmosphere: str) -> jslew.SlewModel:
    """The truth of `spec` for one record: `jslew.LabTruth`'s model (the air-only
    parameters in air only) with `TRUTH_QUADRATURE`."""
    truth = jslew.LabTruth(
        effects=truth_effects(spec), parameters=spec["parameters"], n_modes=spec["n_modes"]
    )
    model = truth.model(atmosphere, case.controller)
    return dataclasses.replace(model, drag_quadrature=TRUTH_QUADRATURE)


def simulate_record(model: jslew.SlewModel, exp: jslew.LabExperiment) -> dict:
    """The clean channels of record `exp` on `model`, as `jslew.lab_traces` samples
    them (the trigger delay: the slew at `max(t - delay, 0)`), at `TRUTH_SOLVE`."""
    sim = jslew.simulate(
        model,
        np.maximum(exp.times - exp.delay, 0.0),
        slew_deg=np.asarray(exp.slew_made, float),
        throw=False,
        **TRUTH_SOLVE,
    )
    if int(sim.status) != 0:
        status = jslew.STATUS[int(sim.status)]
        raise RuntimeError(f"the truth's {exp.name} record did not simulate ({status})")
    return {c: np.asarray(sim.outputs[c], float) for c in exp.channels}


def _trace(exp: jslew.LabExperiment, channels: dict) -> jslew.Trace:
    return jslew.Trace(
        t=exp.times,
        channels=channels,
        atmosphere=exp.atmosphere,
        controller=exp.controller,
        slew_deg=exp.slew_deg,
        meta={"origin": "benchmarks/random_lab.py"},
    )


@dataclasses.dataclass(frozen=True)
class Lab:
    """A case's data and what is distinguishable in them (`lab`).

    - `traces`: the noisy records (the loop's input); `clean`: the truth's.
    - `floor`: the true noise floor, the error figure of `clean` against `traces`.
    - `removal`: departure name -> the error figure of the truth without it against
      `traces`, over `floor`.
    - `present`, `indistinguishable`: the departures above and at or below `PRESENT`.
    - `noise`: the `jslew.LabNoise` drawn (the ADC step in volts).
    - `seconds`: the wall time of the simulations.
    """

    traces: list
    clean: list
    floor: float
    removal: dict
    present: tuple[str, ...]
    indistinguishable: tuple[str, ...]
    noise: jslew.LabNoise
    seconds: float


def lab(case: Case) -> Lab:
    """Simulate `case`'s records, add its noise, and classify each departure by its
    removal (the module docstring). A record a removal leaves unchanged is not
    simulated again."""
    t0 = time.perf_counter()
    cache = {}

    def clean_of(spec):
        out = []
        for exp in case.experiments(spec):
            key = (exp.atmosphere, exp.delay, exp.slew_made, spec["n_modes"])
            key += (repr(spec["parameters"]), repr(spec["effects"]))
            if key not in cache:
                cache[key] = simulate_record(truth_model(case, spec, exp.atmosphere), exp)
            out.append((exp, cache[key]))
        return out

    truth = clean_of(truth_spec(case))
    noise_fields = dict(case.noise)
    share = noise_fields.pop("quantum_share")
    quantum = 0.0
    if share:
        rms = min(float(np.std(y)) for _, ch in truth for y in ch.values())
        quantum = share * math.sqrt(12) * rms
    noise = jslew.LabNoise(**noise_fields, quantum=quantum)
    traces, clean = [], []
    for k, (exp, ch) in enumerate(truth):
        rng = np.random.default_rng([case.noise_seed, k])
        traces.append(_trace(exp, {c: noise.apply(y, rng, exp.times) for c, y in ch.items()}))
        clean.append(_trace(exp, ch))
    floor = jslew.error_figure(traces, clean)
    removal = {}
    for d in case.departures:
        without = [_trace(exp, ch) for exp, ch in clean_of(truth_spec(case, without=d))]
        removal[d.name] = jslew.error_figure(traces, without) / floor
    present = tuple(n for n, r in removal.items() if r > PRESENT)
    hidden = tuple(n for n, r in removal.items() if r <= PRESENT)
    return Lab(traces, clean, floor, removal, present, hidden, noise, time.perf_counter() - t0)


# --------------------------------------------------------------------------- #
# The loop and its score
# --------------------------------------------------------------------------- #


def judge(present, indistinguishable, row: dict, in_library: bool = True) -> dict:
    """The issue's rule on a loop's `row` (`benchmarks.realistic.loop_row`): `missing`,
    `spurious` (`judge_names`, with what a selected name holds named too and the
    indistinguishable departures not counted as absent), `right` and `why` not."""
    named = list(row["selected"])
    named += [h for n in row["selected"] for h in HOLDS.get(n, ()) if h not in named]
    missing, spurious = judge_names(present, named, row["alias_sets"])
    spurious = [n for n in spurious if n not in indistinguishable and n in row["selected"]]
    ratio = row["error"] / row["floor"]
    want = "explained" if in_library else "unexplained"
    why = [f"missed {n}" for n in missing] + [f"named {n} (absent)" for n in spurious]
    if ratio > RIGHT_ERROR:
        why.append(f"error {ratio:.2f}x the true floor")
    if row["verdict"] != want:
        why.append(f"verdict {row['verdict']}")
    return dict(missing=missing, spurious=spurious, error_over_floor=ratio, right=not why, why=why)


def lab_row(case: Case, data: Lab) -> dict:
    """The JSON-ready description of a case and its presence classification."""
    return dict(
        seed=case.seed,
        what=case.describe(),
        controller=case.controller,
        duration=case.duration,
        rate=case.rate,
        truth_modes=case.n_modes,
        drawn={d.name: d.what for d in case.departures},
        removal=data.removal,
        present=list(data.present),
        indistinguishable=list(data.indistinguishable),
        floor=data.floor,
        noise=dataclasses.asdict(data.noise),
        lab_s=data.seconds,
    )


def run_case(seed: int, progress=None, on_lab=None) -> dict:
    """Draw the case of `seed`, make its data, run `close_loop` with its defaults on
    them and judge the result; `on_lab` is called with the case's `lab_row` before the
    loop starts."""
    case = draw_case(seed)
    data = lab(case)
    row = lab_row(case, data)
    if on_lab is not None:
        on_lab(row)
    t0 = time.perf_counter()
    try:
        res = jslew_loop(data.traces, progress)
    except jslew.JslewError as exc:  # the loop's refusal is a result, not a crash
        first = str(exc).splitlines()[0]
        why = [f"refused: {first}"]
        wall = time.perf_counter() - t0
        return {**row, "right": False, "why": why, "missing": row["present"], "spurious": []} | {
            "wall_s": wall
        }
    row.update(loop_row(res), wall_s=time.perf_counter() - t0)
    row["final_modes"] = res.final.context.problem.n_modes
    row["rounds"] = [dict(chosen=r.chosen, reasons=list(r.reasons)) for r in res.rounds]
    row["baseline_over_floor"] = res.baseline.error / data.floor
    row.update(judge(row["present"], row["indistinguishable"], row))
    return row


def jslew_loop(traces, progress=None):
    """`fitting.close_loop` as a user runs it: the traces, nothing else (the progress
    lines aside)."""
    from fitting import close_loop

    return close_loop(traces, progress=progress)


def rejudge(row: dict) -> dict:
    """`row` (from `--json`) judged again (a row refused or stopped stays as it is)."""
    if "selected" not in row:
        return row
    return {**row, **judge(row["present"], row["indistinguishable"], row)}


# --------------------------------------------------------------------------- #
# Reports
# --------------------------------------------------------------------------- #


def case_lines(row: dict) -> list[str]:
    if "drawn" not in row:  # a child that left no row
        return [f"seed {row['seed']}: wrong: " + "; ".join(row["why"])]
    hidden = ", ".join(row["indistinguishable"]) or "none"
    lines = [
        f"seed {row['seed']}: {row['what']}",
        "  drawn: " + ("; ".join(f"{n} ({w})" for n, w in row["drawn"].items()) or "nothing"),
        "  present: "
        + (", ".join(f"{n} ({row['removal'][n]:.2f}x)" for n in row["present"]) or "nothing")
        + f"; drawn but indistinguishable: {hidden}"
        + (
            " (" + ", ".join(f"{row['removal'][n]:.2f}x" for n in row["indistinguishable"]) + ")"
            if row["indistinguishable"]
            else ""
        ),
    ]
    if "selected" in row:
        aliases = "; aliases: " + "; ".join(row["aliases"]) if row["aliases"] else ""
        lines.append(
            f"  named: {', '.join(row['selected']) or 'nothing'} ({row['final_modes']} modes)"
            f"{aliases}; error/floor {row['error_over_floor']:.3f} (baseline "
            f"{row['baseline_over_floor']:.2f}); {row['verdict']}; {row['wall_s']:.0f} s; "
            + ("right" if row["right"] else "wrong: " + "; ".join(row["why"]))
        )
    elif "why" in row:
        lines.append("  wrong: " + "; ".join(row["why"]))
    return lines


def describe_summary(rows) -> list[str]:
    """What a set of drawn cases covers."""
    n = len(rows)
    count = {}
    for r in rows:
        for name in r["drawn"]:
            k = class_of(name)
            p = count.setdefault(k, [0, 0])
            p[0] += 1
            p[1] += name in r["present"]
    kinds = {"AR(1)": 0, "hum": 0, "ADC step": 0}
    for r in rows:
        kinds["AR(1)"] += r["noise"]["ar1"] > 0
        kinds["hum"] += r["noise"]["hum"] > 0
        kinds["ADC step"] += r["noise"]["quantum"] > 0
    drawn = [sum(name not in ("n_modes", "backlash") for name in r["drawn"]) for r in rows]
    plain = sum(not (r["noise"]["ar1"] or r["noise"]["hum"]) for r in rows)
    return [
        f"{n} cases: {sum(r['controller'] == 'torque_shaping' for r in rows)} torque shaping; "
        f"durations {min(r['duration'] for r in rows):g}-{max(r['duration'] for r in rows):g} s; "
        f"rates {', '.join(f'{x:g}' for x in sorted({r['rate'] for r in rows}))} Hz; truth modes "
        + ", ".join(f"{m}: {sum(r['truth_modes'] == m for r in rows)}" for m in range(3, 7)),
        "departures drawn a case (besides the modes): "
        + ", ".join(f"{k}: {drawn.count(k)}" for k in range(5)),
        "by class, drawn (present): " + ", ".join(f"{k} {v[0]} ({v[1]})" for k, v in count.items()),
        f"noise: neither AR(1) nor hum {plain}; "
        + ", ".join(f"{k} {v}" for k, v in kinds.items())
        + f"; relative {100 * min(r['noise']['relative'] for r in rows):.2g}-"
        f"{100 * max(r['noise']['relative'] for r in rows):.2g} %",
        f"presence simulations: median {statistics.median(r['lab_s'] for r in rows):.0f} s, "
        f"worst {max(r['lab_s'] for r in rows):.0f} s a case",
    ]


def confusion(rows) -> str:
    """Markdown: per candidate, how often present, named when present, missed; named
    when absent (wrongly); drawn but indistinguishable."""
    stats = {}
    for r in rows:
        for n in r.get("drawn", ()):
            s = stats.setdefault(n, dict(present=0, named=0, missed=0, wrong=0, hidden=0))
            if n in r["indistinguishable"]:
                s["hidden"] += 1
            else:
                s["present"] += 1
                if "selected" in r and n not in r["missing"]:
                    s["named"] += 1
                else:
                    s["missed"] += 1
        for n in r.get("spurious", ()):
            stats.setdefault(n, dict(present=0, named=0, missed=0, wrong=0, hidden=0))["wrong"] += 1
    lines = [
        "| class | candidate | present | named | missed | named wrongly | indistinguishable |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for k, names in CLASSES.items():
        for n in names:
            if n in stats:
                s = stats[n]
                lines.append(
                    f"| {k} | `{n}` | {s['present']} | {s['named']} | {s['missed']} | "
                    f"{s['wrong']} | {s['hidden']} |"
                )
    return "\n".join(lines)


def summary(rows) -> list[str]:
    judged = [r for r in rows if "right" in r]
    right = sum(r["right"] for r in judged)
    timed = [r for r in judged if "wall_s" in r]
    walls = [r["wall_s"] + r["lab_s"] for r in timed]
    out = [f"{right} of {len(judged)} right ({100 * right / max(1, len(judged)):.0f} %)"]
    if walls:
        out.append(
            f"time per case (presence simulations and loop): median "
            f"{statistics.median(walls):.0f} s, "
            f"worst {max(walls):.0f} s; the loop alone: median "
            f"{statistics.median(r['wall_s'] for r in timed):.0f} s, worst "
            f"{max(r['wall_s'] for r in timed):.0f} s"
        )
    return [*out, "", confusion(judged)]


# --------------------------------------------------------------------------- #
# Command line
# --------------------------------------------------------------------------- #


def _child(seed: int, out: str, timeout: float) -> dict:
    """Case `seed` in a child process (its progress lines on stderr; the parent prints
    its row), stopped after `timeout` s: its row, or the presence row with `why` saying
    so."""
    lab_file = out + ".lab"
    cmd = [sys.executable, os.path.abspath(__file__), "--seeds", str(seed), "--json", out]
    cmd += ["--lab-file", lab_file]
    t0 = time.perf_counter()
    try:
        subprocess.run(cmd, timeout=timeout, check=False, stdout=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        pass
    for path, stopped in ((out, False), (lab_file, True)):
        if os.path.exists(path) and os.path.getsize(path):
            with open(path) as f:
                row = json.loads(f.read().splitlines()[-1])
            if stopped:
                wall = time.perf_counter() - t0 - row["lab_s"]
                row.update(right=False, wall_s=wall, missing=row["present"], spurious=[])
                row["why"] = [f"stopped after {timeout:g} s"]
            return row
    return dict(seed=seed, right=False, why=[f"no row from the child within {timeout:g} s"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", nargs="*", type=int, default=[])
    ap.add_argument("--json", default=None, help="append each case's row to this file")
    ap.add_argument("--table", default=None, help="only print the summary of this --json file")
    ap.add_argument("--describe", action="store_true", help="the drawn cases, no loop")
    ap.add_argument("--timeout", type=float, default=None, help="stop a case after S s")
    ap.add_argument("--lab-file", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.table:
        with open(args.table) as f:
            rows = [rejudge(json.loads(line)) for line in f if line.strip()]
        for r in rows:
            print("\n".join(case_lines(r)))
        described = not any("right" in r for r in rows)  # a --describe file
        print("\n".join(describe_summary(rows) if described else summary(rows)))
        return
    if not args.seeds:
        ap.error("give --seeds (or --table)")
    rows = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        if args.describe:
            case = draw_case(seed)
            row = lab_row(case, lab(case))
        elif args.timeout is not None:
            with tempfile.TemporaryDirectory() as tmp:
                row = _child(seed, os.path.join(tmp, "row.json"), args.timeout)
        else:

            def say(line, t0=t0):
                print(f"  [{time.perf_counter() - t0:6.0f} s] {line}", file=sys.stderr, flush=True)

            def keep(row, path=args.lab_file):  # for the parent, should it stop this child
                if path:
                    with open(path, "w") as f:
                        f.write(json.dumps(row) + "\n")

            row = run_case(seed, progress=say, on_lab=keep)
        rows.append(row)
        print("\n".join(case_lines(row)), flush=True)
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(row) + "\n")
    if args.describe:
        print("\n".join(describe_summary(rows)))
    elif not args.lab_file:
        print("\n".join(summary(rows)))


if __name__ == "__main__":
    main()

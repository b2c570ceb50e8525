"""Benchmark: `fitting.close_loop` on realistic virtual-lab cases (issue 14, "Tests"):
each case holds at least two departures from the canonical model at once, at
magnitudes a lab meets (a few percent on parameters, tens of milliseconds of trigger
delay, a degree or two of slew, a few hundred grams at the tip), plus the no-effect
controls with white and with coloured noise.

    python benchmarks/realistic.py [--cases NAME ...] [--seed 1] [--json out.jsonl]

Every case: the virtual lab (`jslew.lab_traces`), air and vacuum records of one
controller, 8 s at 50 Hz unless the case says otherwise, channels `e_p, e_o1, e_o2,
e_a`, a 3-mode truth (C_v = 2e-5, `full` drag) and a 3-mode fit, 0.5 % noise; the
loop with its defaults except one start and no vacuum-from-air check (no
`max_rounds`: the benchmark does not tell the loop how many departures there are).
Cases of one shape share their compiled programs (one process).

Per case it prints what is there, what the loop selected (and its alias groups),
whether every departure present is named (selected, or in an alias group with a
selected one), what is named that is not there, the final error over the true noise
floor (the noise-free truth's error against the noisy data) and over the loop's own
floor, the verdict and the wall time; at the end the table in Markdown. With
`--json` each case's row is appended to that file as it finishes.

A case is *right* when every departure present is named, nothing absent is selected
outside an alias group with a present one, the final error is within 1.5x the true
floor and the verdict is "explained" (every case here is one the candidates can
explain: its departures are all in the library).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from fitting import close_loop  # noqa: E402

TRUTH_C_V = 2e-5
#: The lab's coloured noise: AR(1) 0.6 per sample and 60 Hz hum at 0.3 % of each
#: channel's rms (a 10 Hz line at 50 Hz sampling), beside 0.5 % of noise.
COLOURED = dict(ar1=0.6, hum=0.003, hum_hz=60.0)


@dataclasses.dataclass(frozen=True)
class Case:
    """One realistic case: the truth's departures and the names a right answer gives.

    - `present`: the candidate names of the departures in the truth (what the loop
      should name).
    - `parameters`, `effects`: the truth's parameter values and section 7 / 7a
      effects (`(name, fields)` for `jslew.make_effect`).
    - `air`, `vacuum`: `LabExperiment` fields of each record (`delay`,
      `actual_slew_deg`).
    - `noise`: `LabNoise` fields beside `relative=0.005`.
    """

    what: str
    present: tuple[str, ...]
    parameters: dict = dataclasses.field(default_factory=dict)
    effects: tuple = ()
    air: dict = dataclasses.field(default_factory=dict)
    vacuum: dict = dataclasses.field(default_factory=dict)
    noise: dict = dataclasses.field(default_factory=dict)
    controller: str = "output_feedback"
    duration: float = 8.0
    rate: float = 50.0
    truth_modes: int = 3
    fit_modes: int = 3

    def lab(self):
        """`(experiments, truth)`: the case's two records and its truth for
        `jslew.lab_traces`."""
        exps = [
            jslew.LabExperiment(
                atm,
                controller=self.controller,
                duration=self.duration,
                rate=self.rate,
                **(self.air if atm == "air" else self.vacuum),
            )
            for atm in ("air", "vacuum")
        ]
        truth = jslew.LabTruth(
            parameters={"C_v": TRUTH_C_V, **self.parameters},
            effects=tuple(jslew.make_effect(n, **kw) for n, kw in self.effects),
            n_modes=self.truth_modes,
        )
        return exps, truth

    def traces(self, seed: int):
        """`(noisy traces, the true noise floor)`."""
        exps, truth = self.lab()
        noise = jslew.LabNoise(relative=0.005, **self.noise)
        run = jslew.lab_traces(exps, truth, noise=noise, seed=seed)
        traces = [run.traces[e.name] for e in exps]
        floor = jslew.error_figure(traces, [run.clean[e.name] for e in exps])
        return traces, floor


CASES = {
    "structure+friction": Case(
        "EI -4 %, Coulomb friction 3 N m",
        ("EI", "coulomb_friction"),
        parameters={"EI": 328.3 * 0.96},
        effects=(("coulomb_friction", {"T_c": 3.0}),),
    ),
    "calibration+deadband": Case(
        "gauge e_o1 +4 %, pot c_p -3 %, deadband 0.4 V",
        ("c_s_e_o1", "c_p", "motor_deadband"),
        parameters={"c_p": 0.17 * 0.97},
        effects=(("gauge_calibration", {"c_s_e_o1": 1.04}), ("motor_deadband", {"e_0": 0.4})),
    ),
    "delay+deadband": Case(
        "trigger delay 30 ms (air), deadband 0.4 V",
        ("delay", "motor_deadband"),
        effects=(("motor_deadband", {"e_0": 0.4}),),
        air={"delay": 0.03},
    ),
    "slew+compliance": Case(
        "air slew 31.5 deg logged as 30, gear compliance 7e-4 rad/(N m)",
        ("slew_deg", "gear_compliance"),
        effects=(("gear_compliance", {"1/k_g": 7e-4, "c_g": 2.0}),),
        air={"actual_slew_deg": 31.5},
    ),
    "three effects": Case(
        "Coulomb friction 3 N m, added mass 0.37, offsets 4 mV (e_p, e_o1)",
        ("coulomb_friction", "added_mass", "sensor_offset"),
        effects=(
            ("coulomb_friction", {"T_c": 3.0}),
            ("added_mass", {"mu_a": 0.37}),
            ("sensor_offset", {"offset_e_p": 0.004, "offset_e_o1": 0.004}),
        ),
    ),
    "coloured+added mass": Case(
        "AR(1) 0.6 noise and 60 Hz hum, added mass 0.37",
        ("added_mass",),
        effects=(("added_mass", {"mu_a": 0.37}),),
        noise=COLOURED,
    ),
    "tip mass+k_1 (output feedback)": Case(
        "0.3 kg at the tip, k_1 +10 %",
        ("point_mass", "k_1"),
        parameters={"k_1": 6.5 * 1.1},
        effects=(("point_mass", {"m_p": 0.3, "xi_p": 1.0}),),
    ),
    "tip mass+k_p (torque shaping)": Case(
        "0.3 kg at the tip, k_p +5 %",
        ("point_mass", "k_p"),
        parameters={"k_p": -43.48 * 1.05},
        effects=(("point_mass", {"m_p": 0.3, "xi_p": 1.0}),),
        controller="torque_shaping",
    ),
    "short slow (10 s at 50 Hz)": Case(
        "Coulomb friction 3 N m, gauge e_o2 +3 %",
        ("coulomb_friction", "c_s_e_o2"),
        effects=(("coulomb_friction", {"T_c": 3.0}), ("gauge_calibration", {"c_s_e_o2": 1.03})),
        duration=10.0,
    ),
    "4-mode truth+offset": Case(
        "a 4-mode truth (3-mode fit), offsets 4 mV (e_p, e_o1)",
        ("n_modes", "sensor_offset"),
        effects=(("sensor_offset", {"offset_e_p": 0.004, "offset_e_o1": 0.004}),),
        truth_modes=4,
    ),
    "control (white)": Case("nothing: 0.5 % white noise", ()),
    "control (coloured)": Case("nothing: AR(1) 0.6 noise and 60 Hz hum", (), noise=COLOURED),
}


def loop(case: Case, traces, progress=None, **options):
    """The loop as every case runs it: `close_loop`'s defaults but one start and no
    vacuum-from-air check; nothing the truth knows (no `max_rounds`) (`options`: other
    `close_loop` arguments, e.g. the solver's `rtol`, `atol`)."""
    return close_loop(
        traces,
        n_modes=case.fit_modes,
        starts=1,
        vacuum_from_air=False,
        progress=progress,
        **options,
    )


def judge_names(present, selected, aliases) -> tuple[list[str], list[str]]:
    """`(missing, spurious)`: the departures present that the report does not name,
    and the names it selects that are not there. An alias group is what two candidate
    sets (`aliases`: `(chosen, alternative)` pairs) do not share: a present departure
    in the alternative's part of a group is named (the report states it beside the
    pick), and a selected name in the chosen's part of a group whose alternative part
    holds a present departure is not counted as named wrongly."""
    selected, present = set(selected), set(present)
    groups = [(set(c) - set(a), set(a) - set(c)) for c, a in aliases]
    missing = sorted(
        d for d in present if d not in selected and not any(d in alt for _, alt in groups)
    )
    spurious = sorted(
        n for n in selected - present if not any(n in ch and alt & present for ch, alt in groups)
    )
    return missing, spurious


def judge_case(case: Case, res, floor: float) -> dict:
    """The issue's property on one loop result: what is missing, what is named that
    is not there (`judge_names`), and the errors against the true floor."""
    missing, spurious = judge_names(
        case.present, res.selected, [(a.chosen, a.alternative) for a in res.aliases]
    )
    ratio = res.final.error / floor
    right = not missing and not spurious and ratio <= 1.5 and res.verdict_label == "explained"
    return dict(
        missing=missing,
        spurious=spurious,
        error_over_floor=ratio,
        error_over_loop_floor=res.final.error / res.noise_floor,
        baseline_over_floor=res.baseline.error / floor,
        right=right,
    )


def run_case(name: str, case: Case, seed: int) -> dict:
    t0 = time.perf_counter()
    traces, floor = case.traces(seed)

    def say(line):
        print(f"  [{time.perf_counter() - t0:6.0f} s] {line}", file=sys.stderr, flush=True)

    res = loop(case, traces, progress=say)
    wall = time.perf_counter() - t0
    row = dict(
        case=name,
        seed=seed,
        what=case.what,
        present=list(case.present),
        **loop_row(res),
        floor=floor,
        wall_s=wall,
        **judge_case(case, res, floor),
    )
    return row


def loop_row(res) -> dict:
    """The JSON-ready part of a row that a loop result alone gives (`selected`, the
    aliases in words and as sets for `judge_names`, the re-tests, the verdict, the
    final error and the loop's floor, the estimates); `benchmarks/random_lab.py`
    writes the same."""
    return dict(
        selected=list(res.selected),
        aliases=[
            f"{'+'.join(a.chosen)} ~ {'+'.join(a.alternative)} (dBIC {a.delta_bic:.1f})"
            for a in res.aliases
        ],
        alias_sets=[(list(a.chosen), list(a.alternative)) for a in res.aliases],
        elimination=list(res.elimination),
        verdict=res.verdict_label,
        verdict_text=res.verdict,
        error=res.final.error,
        loop_floor=res.noise_floor,
        estimates={k: float(v) for k, v in res.final.values.items()},
    )


def rejudge(row: dict) -> dict:
    """`row` (from `--json`) with its names judged again by `judge_names`."""
    sets = row.get("alias_sets")
    if sets is None:  # "a+b ~ c+d (dBIC x)"
        sets = [
            [side.split("+") for side in a.rsplit(" (dBIC", 1)[0].split(" ~ ")]
            for a in row["aliases"]
        ]
    missing, spurious = judge_names(row["present"], row["selected"], sets)
    right = (
        not missing
        and not spurious
        and row["error_over_floor"] <= 1.5
        and row["verdict"] == "explained"
    )
    return {**row, "missing": missing, "spurious": spurious, "right": right}


def markdown(rows) -> str:
    head = (
        "| case | there | selected (aliases) | all named | absent named | error / floor "
        "(loop's floor) | verdict | wall |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    )
    lines = [head]
    for r in rows:
        sel = ", ".join(f"`{n}`" for n in r["selected"]) or "nothing"
        if r["aliases"]:
            sel += "; aliases: " + "; ".join(r["aliases"])
        named = "yes" if not r["missing"] else "no: " + ", ".join(r["missing"])
        absent = ", ".join(r["spurious"]) or "none"
        lines.append(
            f"| {r['case']} | {r['what']} | {sel} | {named} | {absent} | "
            f"{r['error_over_floor']:.2f} ({r['error_over_loop_floor']:.2f}) | "
            f"{r['verdict']} | {r['wall_s']:.0f} s |"
        )
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=list(CASES), help="default: all")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default=None, help="append each case's row to this file")
    ap.add_argument("--table", default=None, help="only print the table of this --json file")
    args = ap.parse_args()
    if args.table:
        with open(args.table) as f:
            rows = [rejudge(json.loads(line)) for line in f if line.strip()]
        print(markdown(rows))
        print(f"{sum(r['right'] for r in rows)} of {len(rows)} right")
        return
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        ap.error(f"no case {unknown[0]!r}; the cases are {', '.join(CASES)}")
    rows, refused = [], []
    for name in args.cases:
        print(f"{name}: {CASES[name].what}", file=sys.stderr, flush=True)
        try:
            row = run_case(name, CASES[name], args.seed)
        except jslew.JslewError as exc:  # the loop's refusal is a result, not a crash
            refused.append(name)
            print(f"{name}: refused: {exc}", flush=True)
            continue
        rows.append(row)
        print(
            f"{name}: selected {row['selected']} aliases {row['aliases']}; missing "
            f"{row['missing']} spurious {row['spurious']}; error/floor "
            f"{row['error_over_floor']:.3f} (loop {row['error_over_loop_floor']:.3f}, "
            f"baseline {row['baseline_over_floor']:.2f}); {row['verdict']}; "
            f"{row['wall_s']:.0f} s; right: {row['right']}",
            flush=True,
        )
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(row) + "\n")
    print(markdown(rows))
    print(f"{sum(r['right'] for r in rows)} of {len(rows)} right")
    if refused:
        print(f"refused by the loop (not right): {', '.join(refused)}")


if __name__ == "__main__":
    main()

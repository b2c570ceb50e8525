"""Benchmark: the loop's test family under each controller (issue 15, item 1: "every
loop case of the test family, including backlash with each controller, under 3
minutes on 2 cores").

    python benchmarks/loop_cases.py [--cases NAME ...] [--controllers C ...] [--json out.jsonl]
    python benchmarks/loop_cases.py --table out.jsonl

The cases are `tests/test_loop.py`'s, made and looped as that test does (its `lab`
and `loop`: a 3-mode truth with one section 7 effect, C_v 2e-5, `full` drag, 0.5 %
noise, air and vacuum, 10 s at 40 Hz, 4 channels; the loop on a 3-mode model, 2
rounds, one start, no vacuum-from-air), with the data `tests/test_loop.py` gives each
(`DATA`: the backlash case on data moved by rounding), under `output_feedback` (the
suite's) and `torque_shaping` (not in the suite: its cases cost the suite's budget).
`control` is the case with no effect.

Per case it prints what the loop selected, whether that is right (the effect and
nothing else; error within 1.5x the true floor; explained), the baseline's and the
final error over the true noise floor, the LM steps and seconds of each refit, and
the wall time; at the end a Markdown table. With `--json` each row is appended to
that file as it finishes (so that two processes can share the family).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from tests import test_loop  # noqa: E402

CONTROLLERS = ("output_feedback", "torque_shaping")
NAMES = (*test_loop.CASES, "control")


def run_case(name: str, controller: str, workers: int | None = None) -> dict:
    effect = None if name == "control" else name
    effects = [jslew.make_effect(effect, **test_loop.CASES[effect])] if effect else []
    traces, floor = test_loop.lab(effects, controller=controller, **test_loop.DATA.get(name, {}))
    t0 = time.perf_counter()
    res = test_loop.loop(traces, workers=workers)
    wall = time.perf_counter() - t0
    want = (effect,) if effect else ()
    refits = [
        f"{c.effect} {c.refit.iterations} steps {c.seconds:.0f} s"
        + ("" if c.refit.converged else " (not converged)")
        for r in res.rounds
        for c in r.candidates
        if c.refit is not None
    ]
    return {
        "case": name,
        "controller": controller,
        "selected": list(res.selected),
        "right": bool(
            tuple(res.selected) == want and res.final.error <= 1.5 * floor and res.explained
        ),
        "baseline_over_floor": res.baseline.error / floor,
        "error_over_floor": res.final.error / floor,
        "verdict": res.verdict_label,
        "refits": refits,
        "wall_s": wall,
        "workers": workers,
    }


def markdown(rows) -> str:
    out = [
        "| case | controller | selected | right | error / floor, before -> after | verdict "
        "| wall |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        out.append(
            f"| {r['case']} | {r['controller']} | {', '.join(r['selected']) or '(none)'} | "
            f"{'yes' if r['right'] else '**no**'} | {r['baseline_over_floor']:.1f} -> "
            f"{r['error_over_floor']:.3f} | {r['verdict']} | {r['wall_s']:.0f} s |"
        )
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=list(NAMES), help="default: all")
    ap.add_argument("--controllers", nargs="*", default=list(CONTROLLERS), help="default: both")
    ap.add_argument("--workers", type=int, default=None, help="the loop's (default its own)")
    ap.add_argument("--json", default=None, help="append each case's row to this file")
    ap.add_argument("--table", default=None, help="only print the table of this --json file")
    args = ap.parse_args()
    if args.table:
        with open(args.table) as f:
            rows = [json.loads(line) for line in f if line.strip()]
    else:
        for given, known, what in (
            (args.cases, NAMES, "case"),
            (args.controllers, CONTROLLERS, "controller"),
        ):
            unknown = [c for c in given if c not in known]
            if unknown:
                ap.error(f"no {what} {unknown[0]!r}; the {what}s are {', '.join(known)}")
        rows = []
        for controller in args.controllers:
            for name in args.cases:
                row = run_case(name, controller, args.workers)
                rows.append(row)
                print(
                    f"{name} ({controller}): selected {row['selected']}; error/floor "
                    f"{row['baseline_over_floor']:.2f} -> {row['error_over_floor']:.3f}; "
                    f"{row['verdict']}; {row['wall_s']:.0f} s; right: {row['right']}; "
                    f"refits: {'; '.join(row['refits'])}",
                    flush=True,
                )
                if args.json:
                    with open(args.json, "a") as f:
                        f.write(json.dumps(row) + "\n")
    print(markdown(rows))
    print(
        f"{sum(r['right'] for r in rows)} of {len(rows)} right; slowest "
        f"{max((r['wall_s'] for r in rows), default=0):.0f} s"
    )


if __name__ == "__main__":
    main()

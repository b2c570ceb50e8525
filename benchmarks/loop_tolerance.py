"""Benchmark: the loop's ODE tolerance (`fitting.loop._loop.SOLVE_OPTIONS`): what the
solver's error adds to a fit's cost, and what a looser tolerance saves.

    python benchmarks/loop_tolerance.py [--cases NAME ...] [--rtols 1e-8 1e-7 1e-6 1e-5]
                                        [--loop] [--seed 2]

Error: each case of `benchmarks/realistic.py` (its truth, its two records, 3200
samples), the noise-free traces at each rtol (atol = rtol / 100, Dopri8) against the
same at rtol 1e-12, in noise units: $D^2 = \\sum_i (\\Delta y_i / \\sigma_i)^2$,
$\\sigma$ the lab's noise (0.5 % of each channel's standard deviation). A fit's
cost (twice the negative log-likelihood) moves by $D^2 + 2 \\sum_i r_i \\Delta y_i /
\\sigma_i^2$ where the solution moves by $\\Delta y$: about $2D$ (the cross term's
standard deviation) for $D \\ll 1$, in likelihood-ratio units.

Steps: the accepted steps of the preset's 8 s air slew under output feedback at each
rtol. With `--loop`: each case's loop (`benchmarks.realistic.loop`, seed `--seed`, one
run-ahead worker) at each rtol, all in one process; the tolerances are static in the
compiled programs, so each rtol's loop runs twice and the second run is timed (warm),
with its selection, final error over the true floor and whether it is right.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jslew  # noqa: E402
from benchmarks.realistic import CASES, judge_case, loop  # noqa: E402

CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")


def clean(case, rtol: float) -> list[dict[str, np.ndarray]]:
    """The case's noise-free records at `rtol` (atol = rtol / 100)."""
    exps, truth = case.lab()
    run = jslew.lab_traces(
        exps, truth, noise=jslew.LabNoise(relative=0.005), seed=1, rtol=rtol, atol=rtol * 1e-2
    )
    return [{c: np.asarray(run.clean[e.name].channels[c]) for c in CHANNELS} for e in exps]


def d_squared(case, rtol: float, reference) -> float:
    """$D^2$: the solution's error at `rtol` against `reference`, in noise units."""
    got = clean(case, rtol)
    return float(
        sum(
            np.sum(((b[c] - a[c]) / (0.005 * np.std(a[c]))) ** 2)
            for a, b in zip(reference, got, strict=True)
            for c in CHANNELS
        )
    )


def steps(rtol: float) -> int:
    model = jslew.paper("air", "output_feedback", n_modes=3)
    sim = jslew.simulate(model, np.linspace(0.0, 8.0, 401), rtol=rtol, atol=rtol * 1e-2)
    return int(sim.num_steps)


def timed_loop(case, traces, rtol: float):
    t0 = time.perf_counter()
    res = loop(case, traces, rtol=rtol, atol=rtol * 1e-2)
    return res, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--rtols", nargs="*", type=float, default=[1e-8, 1e-7, 1e-6, 1e-5])
    ap.add_argument("--loop", action="store_true", help="also time each case's loop")
    ap.add_argument("--seed", type=int, default=2)
    args = ap.parse_args()
    import fitting.loop._loop as L

    L.default_workers = lambda: 1  # one thread: the timings are the solver's work
    print("| rtol | " + " | ".join(f"{r:g}" for r in args.rtols) + " |")
    print("| --- |" + " ---: |" * len(args.rtols))
    print("| accepted steps, 8 s slew | " + " | ".join(str(steps(r)) for r in args.rtols) + " |")
    for name in args.cases:
        case = CASES[name]
        ref = clean(case, 1e-12)
        cells = [f"{d_squared(case, r, ref):.2g}" for r in args.rtols]
        print(f"| D^2, {name} | " + " | ".join(cells) + " |", flush=True)
    if not args.loop:
        return
    for name in args.cases:
        case = CASES[name]
        traces, floor = case.traces(seed=args.seed)
        for rtol in args.rtols:
            timed_loop(case, traces, rtol)  # compiles this tolerance's programs
            res, wall = timed_loop(case, traces, rtol)
            row = judge_case(case, res, floor)
            print(
                f"{name} rtol {rtol:g}: {wall:.1f} s warm; selected {list(res.selected)}; "
                f"error/floor {row['error_over_floor']:.6f}; right {row['right']}",
                flush=True,
            )


if __name__ == "__main__":
    main()

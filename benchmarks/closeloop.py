"""Benchmark: the whole residual loop on the bundled example (two 20 s traces at
100 Hz, air and vacuum, an undeclared gear compliance), with where the time goes.

    python benchmarks/closeloop.py [--starts 2] [--refit-top N]

Target (issue 5): under 3 minutes on 2 cores. Every fit of the loop (baseline,
refits, air-only fits) runs inside one composite model (`fitting.optimisation._composite`), so
the compiled programs are one per slot count (4, 8, ...) plus the score test's
Jacobian; the rest is solver steps. Prints the time per stage and per refit.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from fitting import close_loop  # noqa: E402
from fitting.cli._closeloop import example_paths  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--refit-top", type=int, default=None, help="default: every significant one")
    ap.add_argument("--no-vacuum-from-air", action="store_true")
    args = ap.parse_args()
    air, vac = (jslew.read_trace(p) for p in example_paths())
    t0 = time.perf_counter()
    res = close_loop(
        [air, vac],
        starts=args.starts,
        refit_top=args.refit_top,
        vacuum_from_air=not args.no_vacuum_from_air,
    )
    total = time.perf_counter() - t0
    print(
        f"selected: {res.selected}; error {res.baseline.error:.4g} -> {res.final.error:.4g} "
        f"(noise floor {res.noise_floor:.4g})"
    )
    print(f"total wall time: {total:.0f} s (target < 180 s)")
    for k, v in res.timings.items():
        print(f"  {k:28s} {v:7.1f} s")
    for r in res.rounds:
        for c in r.candidates:
            if c.refit is not None:
                print(
                    f"  round {r.index + 1} refit {c.effect:18s} {c.seconds:6.1f} s, "
                    f"{c.refit.iterations} LM steps, converged {c.refit.converged}"
                )


if __name__ == "__main__":
    main()

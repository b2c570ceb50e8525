"""Benchmark: the whole residual loop on the bundled example (two 20 s traces at
100 Hz, air and vacuum, an undeclared gear compliance), with where the time goes.

    python benchmarks/closeloop.py [--starts 2] [--refit-top 4]

Target (issue 5): under 3 minutes on 2 cores. Compilation dominates: every distinct
model structure (baseline, the composite of all candidates, each refitted effect)
compiles its forward-mode Jacobian once.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from fitting import close_loop  # noqa: E402
from jslew._cli_closeloop import example_paths  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--refit-top", type=int, default=4)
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


if __name__ == "__main__":
    main()

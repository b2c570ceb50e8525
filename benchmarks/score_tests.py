"""Benchmark: the score tests' Jacobians at the probes (`fitting.loop._loop._score_all`),
each probe's own columns (`evaluate_columns`) beside every column (`evaluate` of
`score_residuals`, what each probe and each secant's second point cost before), in the
same run.

A round's score tests simulate the current model with a tangent for every coordinate of
the composite model (the nuisance parameters and every candidate tested at the null),
then each probe (the compliant mesh of gear compliance and backlash, the inductance of
motor inductance) and each secant's second point (the gap, the dead zone, the Coulomb
torque). Only the first needs every column. For each probe of the loop's library on a
lab record it times both programs: the first call (compilation and run) and the median
of `--repeats` runs after it, alternating, and checks that the narrow program's columns
are the full Jacobian's.

    python benchmarks/score_tests.py [--controller torque_shaping] [--duration 20]
        [--rate 100] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jslew  # noqa: E402
from fitting import Problem  # noqa: E402
from fitting.loop._loop import (  # noqa: E402
    _composite,
    baseline_parameters,
    candidate_specs,
    library_probes,
    probe_columns,
)
from fitting.optimisation._layout import score_residuals  # noqa: E402
from fitting.optimisation._optimise import evaluate, evaluate_columns  # noqa: E402
from fitting.problem import FreeParameter  # noqa: E402

#: Where the baseline parameters stand (the cost does not depend on a fit): near the
#: lab's truth.
NEAR = {"C1": 2.8, "C2": 1e-3, "C_v": 2e-5}


def _timed(fn):
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    return time.perf_counter() - t, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="torque_shaping")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    experiments = [
        jslew.LabExperiment(
            atmosphere=a,
            controller=args.controller,
            slew_deg=30.0,
            duration=args.duration,
            rate=args.rate,
        )
        for a in ("air", "vacuum")
    ]
    run = jslew.lab_traces(experiments, noise=jslew.LabNoise(relative=0.005), seed=1)
    base = Problem(list(run.traces.values()), baseline_parameters("full"), drag="full")
    specs = candidate_specs(base.channels, "full", base)
    effects, extra, by_name = _composite(base, specs, {})
    free = list(base.free) + [
        FreeParameter(n, transform="identity", initial=v) for n, v in extra.items()
    ]
    prob = base.replace(free=tuple(free), effects=tuple(effects))
    layout = prob.layout()
    here = {f.name: f.initial for f in free}
    here.update({n: v for n, v in NEAR.items() if here.get(n) is None})
    column = {f.name: j for j, f in enumerate(free)}
    probes = library_probes(by_name)
    own = {key: probe_columns(by_name, column, names) for key, names in probes.items()}
    width = max(len(c) for c in own.values())
    print(
        f"{args.controller}, {args.duration:g} s at {args.rate:g} Hz, air + vacuum, "
        f"{base.n_modes} modes; {len(free)} coordinates; probe width {width}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"
    )
    print(
        "| probe | candidates | full: first | full: median | own columns: first | "
        "own columns: median | ratio (medians) | max column difference |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for key, names in probes.items():
        u = jnp.asarray(prob.coordinates({**here, **dict(key)}))
        basis = np.zeros((width, u.shape[0]))
        basis[np.arange(len(own[key])), own[key]] = 1.0
        basis = jnp.asarray(basis)

        def full(u=u):
            return evaluate(score_residuals, u, layout)

        def narrow(u=u, basis=basis):
            return evaluate_columns(u, basis, layout)

        f0, (_, jac, _) = _timed(full)
        n0, (_, sub, _) = _timed(narrow)
        fs, ns = [], []
        for _ in range(args.repeats):
            fs.append(_timed(full)[0])
            ns.append(_timed(narrow)[0])
        jac, sub = np.asarray(jac), np.asarray(sub)
        diff = max(
            float(np.max(np.abs(sub[:, i] - jac[:, c])) / max(np.max(np.abs(jac[:, c])), 1e-300))
            for i, c in enumerate(own[key])
        )
        fm, nm = statistics.median(fs), statistics.median(ns)
        where = ", ".join(f"{n} {v:g}" for n, v in key)
        print(
            f"| {where} | {', '.join(names)} | {f0:.1f} s | {fm:.2f} s | {n0:.1f} s | "
            f"{nm:.2f} s | {fm / nm:.1f}x | {diff:.1e} |"
        )


if __name__ == "__main__":
    main()

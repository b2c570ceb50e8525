"""Benchmark: the close-the-loop search's false-positive rate on data holding no effect,
with coloured noise and mains hum.

    python benchmarks/false_positives.py [--seeds 20] [--ar1 0.6] [--hum 0.003]

The virtual lab records the canonical panel (2 modes, `full` drag, C_v = 2e-5, no
section 7 effect) in air and vacuum, 8 s at 50 Hz, with AR(1) noise (0.5 % of each
channel's rms, lag-one correlation `--ar1`) and 60 Hz hum (`--hum` of the rms; sampled
at 50 Hz it is a 10 Hz line). Per seed, the loop's first stage as `fitting.close_loop`
runs it: the baseline fit (C1, C2, C_v, inside the composite model) and the score test
of every candidate. A seed is a false positive when any candidate's score p-value is
below alpha / candidates (the Bonferroni level at which the loop refits; a refit is
then kept only by its likelihood ratio and BIC). The whole loop is not run per seed
(minutes each): this stage is where a miscalibrated test would send the loop after
effects that are not there.

Printed: the family-wise rate against alpha, and the per-test rates of p below 0.05
and 0.01 over every seed and candidate, for the prewhitened tests (`fitting.statistics._noise`, as
the loop runs them) and for the plain ones (the noise taken as white, as before the
prewhitening) on the same fits.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fitting.loop._loop as loop  # noqa: E402
import jslew  # noqa: E402
from fitting.problem._problem import Problem  # noqa: E402
from fitting.statistics._noise import BlockNoise  # noqa: E402


def white_noise_model(r, dt, mains=None):
    """The plain tests: every block taken as white noise (an orthogonal transform)."""
    return BlockNoise(n=np.asarray(r).size, dt=float(dt), innovation=1.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--ar1", type=float, default=0.6)
    ap.add_argument("--hum", type=float, default=0.003)
    ap.add_argument("--alpha", type=float, default=0.01)
    args = ap.parse_args()
    experiments = [
        jslew.LabExperiment(atmosphere=a, duration=8.0, rate=50.0) for a in ("air", "vacuum")
    ]
    truth = jslew.LabTruth(parameters={"C_v": 2e-5}, n_modes=2)
    noise = jslew.LabNoise(relative=0.005, ar1=args.ar1, hum=args.hum, hum_hz=60.0)
    real = loop.noise_for_tests
    family = {"prewhitened": 0, "plain": 0}
    pvals: dict[str, list[float]] = {"prewhitened": [], "plain": []}
    t_start = time.perf_counter()
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        run = jslew.lab_traces(experiments, truth, noise=noise, seed=seed)
        base = Problem(list(run.traces.values()), loop.baseline_parameters("full"), n_modes=2)
        specs = loop.candidate_specs(base.channels, "full")
        comp = loop._composite_model(base, specs, base.free)
        current = comp.fit(base.free, starts=1, throw=False, rtol=1e-6, atol=1e-8, max_steps=60)
        line = [f"seed {seed:3d}: baseline error {current.error:.4g}"]
        for kind, model in (("prewhitened", real), ("plain", white_noise_model)):
            loop.noise_for_tests = model
            try:
                scores, untestable = loop._score_all(current, base, [], {}, specs)
            finally:
                loop.noise_for_tests = real
            level = args.alpha / max(1, len(scores) + len(untestable))
            ps = {n: sc.p_value for n, (_, sc) in scores.items()}
            pvals[kind] += list(ps.values())
            hit = [n for n, p in ps.items() if p < level]
            family[kind] += bool(hit)
            line.append(f"{kind}: min p {min(ps.values()):.2g}{' ' + ','.join(hit) if hit else ''}")
        print("; ".join(line) + f" ({time.perf_counter() - t0:.1f} s)", flush=True)
    total = time.perf_counter() - t_start
    print(
        f"\nno-effect case, AR(1) {args.ar1}, 60 Hz hum {args.hum} of rms, 8 s at 50 Hz, "
        f"{args.seeds} seeds, {total:.0f} s"
    )
    for kind in ("prewhitened", "plain"):
        p = np.array(pvals[kind])
        print(
            f"  {kind:12s} family-wise false positives {family[kind]}/{args.seeds} "
            f"(nominal alpha {args.alpha:g}); per test p < 0.05: {np.mean(p < 0.05):.3f}, "
            f"p < 0.01: {np.mean(p < 0.01):.3f} over {p.size} tests"
        )


if __name__ == "__main__":
    main()

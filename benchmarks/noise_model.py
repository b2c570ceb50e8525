"""Benchmark: one block's noise model (`fitting.statistics._noise.estimate_noise`), its
hum search's sums by chirp-z transform (this tree) beside the direct sums it used
before, in the same run.

The loop estimates a noise model for every channel of every fit it makes (the score
tests' prewhitening, each refit's noise floor and effective sample size). The hum
search fits a sinusoid at frequencies a tenth of a bin apart within 0.3 Hz of each
mains harmonic; with direct sums that is an (M x N) cosine and sine matrix a window,
which on long, fast-sampled records was most of the noise model's time. For each
record length it times `estimate_noise` on white noise with a 50 Hz line (the median
of `--repeats`, alternating the two), with `_explained` as it is and with the direct
sums put back, and compares the two models' hum lines and variances.

    python benchmarks/noise_model.py [--rate 200] [--durations 8 23.5] [--repeats 5]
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

from fitting.statistics import _noise  # noqa: E402


def direct(x: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """The sums as before: cosine and sine regressors at every frequency, $O(NM)$."""
    ph = 2 * np.pi * np.outer(nu, np.arange(x.size))
    c, s = np.cos(ph), np.sin(ph)
    xc, xs = c @ x, s @ x
    cc, ss, cs = np.sum(c * c, 1), np.sum(s * s, 1), np.sum(c * s, 1)
    det = cc * ss - cs**2
    two = (np.abs(nu - 0.5) > 1e-12) & (ss > 1e-9 * cc) & (det > 1e-9 * cc * ss)
    with np.errstate(divide="ignore", invalid="ignore"):
        full = (ss * xc**2 - 2 * cs * xc * xs + cc * xs**2) / det
    return np.where(two, full, xc**2 / cc)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--durations", type=float, nargs="+", default=[8.0, 23.5])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    fast = _noise._explained
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(
        "| record | samples | direct sums (median) | chirp-z (median) | ratio | same lines, "
        "variance difference |"
    )
    print("|---|---|---|---|---|---|")
    for duration in args.durations:
        n = int(round(duration * args.rate)) + 1
        rng = np.random.default_rng(1)
        t = np.arange(n) / args.rate
        x = rng.normal(size=n) + 0.5 * np.cos(2 * np.pi * 50.0 * t + 0.3)
        dt = 1.0 / args.rate
        times = {"direct": [], "fast": []}
        models = {}
        for _ in range(args.repeats):
            for name, fn in (("direct", direct), ("fast", fast)):
                _noise._explained = fn
                t0 = time.perf_counter()
                models[name] = _noise.estimate_noise(x, dt)
                times[name].append(time.perf_counter() - t0)
        _noise._explained = fast
        a, b = models["direct"], models["fast"]
        same = a.hum_bins == b.hum_bins
        dv = abs(a.variance - b.variance) / a.variance
        md, mf = statistics.median(times["direct"]), statistics.median(times["fast"])
        print(
            f"| {duration:g} s at {args.rate:g} Hz | {n} | {md * 1e3:.0f} ms | "
            f"{mf * 1e3:.0f} ms | {md / mf:.0f}x | {'yes' if same else 'NO'}, {dv:.1e} |"
        )


if __name__ == "__main__":
    main()

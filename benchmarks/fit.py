"""Benchmark: the joint air + vacuum fit of C1, C2, C_v (issue 4, item 8).

jslew (`fitting.fit`: optimistix Levenberg-Marquardt, forward-mode Jacobian through
diffrax, jit-compiled) against `scipy.optimize.least_squares` with a finite-difference
Jacobian over `scipy.integrate.solve_ivp` (DOP853) on the independent numpy model of
`benchmarks/numpy_model.py`, from the same start, same weighting (MODEL-SPEC section
9), same ODE tolerances, in the same run. Prints wall time after compile (minimum of
repeats), compile time, iterations, final cost and the ratios.

The data: the 30 deg `output_feedback` slew in air and in vacuum, `full` drag, n = 3,
at C1 = 2.78, C2 = 0.5, C_v = 2e-5, simulated by jslew at rtol 1e-11 with 0.5 % noise
per channel (seeded), channels e_p, e_o1, e_o2, e_a.

    python benchmarks/fit.py [--t-end 10] [--rate 50] [--repeats 5] [--scipy-repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np
import scipy.optimize

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fitting  # noqa: E402
import jslew  # noqa: E402
from benchmarks import numpy_model as nm  # noqa: E402

TRUTH = {"C1": 2.78, "C2": 0.5, "C_v": 2e-5}
START = {"C1": 2.0, "C2": 0.2, "C_v": 1e-5}
FREE = ("C1", "C2", "C_v")
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")
RTOL, ATOL = 1e-8, 1e-10


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        name = next(
            line.split(":", 1)[1].strip() for line in out.splitlines() if "Model name" in line
        )
    except (OSError, subprocess.CalledProcessError, StopIteration):
        name = platform.processor() or "unknown CPU"
    return f"{name}, {os.cpu_count()} cores"


def data(t_end: float, rate: float, seed: int = 0) -> dict[str, jslew.Trace]:
    n = int(round(t_end * rate))
    ts = np.arange(n + 1) / rate
    rng = np.random.default_rng(seed)
    out = {}
    for atm in ("air", "vacuum"):
        m = jslew.paper(atm, "output_feedback")
        own = {k: v for k, v in TRUTH.items() if atm == "air" or k == "C_v"}
        m = jslew.set_parameters(m, own)
        sim = jslew.simulate(m, ts, rtol=1e-11, atol=1e-13)
        chans = {}
        for c in CHANNELS:
            y = np.asarray(sim.outputs[c])
            chans[c] = y + 0.005 * np.std(y) * rng.standard_normal(y.shape)
        out[atm] = jslew.Trace(
            t=ts, channels=chans, atmosphere=atm, controller="output_feedback", slew_deg=30.0
        )
    return out


def jslew_fit(traces, repeats: int):
    free = [fitting.FreeParameter(n, initial=v) for n, v in START.items()]

    def once():
        problem = fitting.Problem(
            [traces["air"], traces["vacuum"]], free, rtol=RTOL, atol=ATOL, channels=CHANNELS
        )
        t0 = time.perf_counter()
        result = fitting.fit(problem, starts=1)
        return time.perf_counter() - t0, result

    first, result = once()
    times = [once()[0] for _ in range(repeats)]
    return result, first, min(times), times


def scipy_fit(traces, t_end: float, rate: float, repeats: int):
    ys, ws = [], []
    for atm in ("air", "vacuum"):
        y = np.stack([traces[atm].channels[c] for c in CHANNELS])
        s = np.sqrt(np.mean((y - y.mean(axis=1, keepdims=True)) ** 2, axis=1))
        ys.append(y)
        ws.append(1.0 / (s[:, None] * np.sqrt(y.shape[1] * 2 * len(CHANNELS))))
    calls = {"simulations": 0}

    def residuals(x):
        c1, c2, cv = np.exp(x)
        out = []
        for atm, y, w in zip(("air", "vacuum"), ys, ws, strict=True):
            kw = {"C1": c1, "C2": c2} if atm == "air" else {}
            model = nm.build(3, atm, "output_feedback", "full", C_v=cv, **kw)
            _, o, _, _ = nm.simulate(model, 30.0, t_end, rate, RTOL, ATOL)
            calls["simulations"] += 1
            out.append(((np.stack([o[c] for c in CHANNELS]) - y) * w).ravel())
        return np.concatenate(out)

    x0 = np.log([START[n] for n in FREE])
    times = []
    for _ in range(repeats):
        calls["simulations"] = 0
        t0 = time.perf_counter()
        sol = scipy.optimize.least_squares(
            residuals, x0, jac="2-point", method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10
        )
        times.append(time.perf_counter() - t0)
    return sol, min(times), times, calls["simulations"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=50.0)
    p.add_argument("--repeats", type=int, default=5, help="jslew repeats after compiling")
    p.add_argument("--scipy-repeats", type=int, default=3)
    args = p.parse_args()

    print(f"machine: {machine()}; load average {os.getloadavg()[0]:.2f} (start)")
    print(
        f"joint fit of C1, C2, C_v: air + vacuum, {args.t_end:g} s at {args.rate:g} Hz, "
        f"rtol {RTOL:g} / atol {ATOL:g}, start {START}"
    )
    traces = data(args.t_end, args.rate)

    result, first, steady, times = jslew_fit(traces, args.repeats)
    print(
        f"jslew: converged={result.converged}, {result.iterations} LM iterations, "
        f"cost {result.cost:.10e}"
    )
    print(
        f"  wall after compile {steady:.3f} s (min of {args.repeats}: "
        f"{', '.join(f'{t:.3f}' for t in times)}), first call {first:.2f} s, "
        f"compile {first - steady:.2f} s"
    )
    print("  values", {n: f"{v:.6g}" for n, v in result.values.items()})

    sol, wall, stimes, sims = scipy_fit(traces, args.t_end, args.rate, args.scipy_repeats)
    cost = float(sol.fun @ sol.fun)
    print(
        f"scipy least_squares (trf, 2-point FD over solve_ivp DOP853): status {sol.status} "
        f"({sol.message}), {sol.nfev} residual evaluations + {sol.njev} Jacobians "
        f"({sims} ODE solves), cost {cost:.10e}"
    )
    print(f"  wall {wall:.2f} s (min of {len(stimes)}: {', '.join(f'{t:.2f}' for t in stimes)})")
    print("  values", {n: f"{v:.6g}" for n, v in zip(FREE, np.exp(sol.x), strict=True)})

    print(f"load average {os.getloadavg()[0]:.2f} (end)")
    rel = abs(cost - result.cost) / cost
    print(f"final costs agree to {rel:.1e} (relative)")
    print(
        f"ratio scipy / jslew: {wall / steady:.1f}x after compile, "
        f"{wall / first:.1f}x including compile"
    )


if __name__ == "__main__":
    main()

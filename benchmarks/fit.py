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

Then the fit in fresh processes, as a command meets it (issue 15): `fitting.fit` as the
first call of a new process (imports excluded) with no compilation cache, with an empty
one (the CLI's set-up, `jslew.solve._compile`: it writes the programs) and with that one
again (it loads them: the fit's program from jslew's own cache, `jslew.solve._executables`,
without tracing it); and the whole `jslew fit` command on the same traces
(`--starts 1`, from the same start: the joint fit, the air-only fit and the vacuum
predicted from it), wall time of the process, with `--no-cache`, an empty cache and
that cache again.

    python benchmarks/fit.py [--t-end 10] [--rate 50] [--repeats 5] [--scipy-repeats 3]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import tempfile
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


def child_fit(air: str, vacuum: str, cache: str, launched: str) -> None:
    """In a fresh process started at `time.time() == launched`: `fitting.fit` of the
    traces in the files `air`, `vacuum` with the CLI's set-up (`jslew.cli._main.main`: the
    compilation cache in the folder `cache`, `host_checks`, `gc.freeze`), or with `cache
    = "-"` as a library user's script runs it (no cache); prints one JSON line."""
    import gc

    from jax._src import monitoring

    from jslew.solve._compile import host_checks, set_process_flags, use_persistent_cache

    set_process_flags()
    from jslew.solve import _executables as programs

    hits, loaded = [], []
    monitoring.register_event_listener(
        lambda event, **kw: hits.append(event) if event.endswith("/cache_hits") else None
    )
    monitoring.register_event_listener(
        lambda event, **kw: loaded.append(event) if event == programs.LOADED else None
    )
    if cache != "-":
        use_persistent_cache(cache)
        gc.freeze()
    traces = [jslew.read_trace(path) for path in (air, vacuum)]
    free = [fitting.FreeParameter(n, initial=v) for n, v in START.items()]
    imported = time.time() - float(launched)
    with host_checks() if cache != "-" else contextlib.nullcontext():
        problem = fitting.Problem(traces, free, rtol=RTOL, atol=ATOL, channels=CHANNELS)
        t1 = time.perf_counter()
        result = fitting.fit(problem, starts=1)
        first = time.perf_counter() - t1
    print(
        json.dumps(
            {
                "import_s": imported,
                "process_s": time.time() - float(launched),
                "first_s": first,
                "cost": result.cost,
                "iterations": result.iterations,
                "cache_hits": len(hits),
                "programs_loaded": len(loaded),
            }
        )
    )


def _folder_size(folder: str) -> tuple[int, int]:
    files = [os.path.join(d, f) for d, _, names in os.walk(folder) for f in names]
    return len(files), sum(os.path.getsize(f) for f in files)


def fresh_processes(traces, workdir: str) -> dict:
    """The fresh-process measurements (module docstring), in `workdir`."""
    paths = {}
    for atm, trace in traces.items():
        paths[atm] = os.path.join(workdir, f"{atm}.csv")
        jslew.write_trace(paths[atm], trace)
    env = {k: v for k, v in os.environ.items() if k != "JSLEW_NO_CACHE"}
    out: dict = {}

    def child(cache):
        argv = [sys.executable, os.path.abspath(__file__), "--child-fit"]
        argv += [paths["air"], paths["vacuum"], cache, repr(time.time())]
        p = subprocess.run(argv, env=env, capture_output=True, text=True, check=True)
        return json.loads(p.stdout.strip().splitlines()[-1])

    fit_cache = os.path.join(workdir, "fit-cache")
    out["fit no cache"] = child("-")
    out["fit cold"] = child(fit_cache)
    out["fit cold"]["cache_files"], out["fit cold"]["cache_bytes"] = _folder_size(fit_cache)
    out["fit warm"] = child(fit_cache)

    cli_env = dict(env, JSLEW_CACHE_DIR=os.path.join(workdir, "cli-cache"))
    initial = ",".join(f"{k}={v:g}" for k, v in START.items())
    for name, flags in (("cli no cache", ["--no-cache"]), ("cli cold", []), ("cli warm", [])):
        argv = [sys.executable, "-m", "jslew.cli._main", *flags, "fit"]
        argv += ["--air", paths["air"], "--vacuum", paths["vacuum"]]
        argv += ["--starts", "1", "--initial", initial]
        t0 = time.perf_counter()
        subprocess.run(argv, env=cli_env, capture_output=True, text=True, check=True)
        out[name] = {"wall_s": time.perf_counter() - t0}
    return out


def main() -> None:
    if sys.argv[1:2] == ["--child-fit"]:
        child_fit(*sys.argv[2:6])
        return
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

    rel = abs(cost - result.cost) / cost
    print(f"final costs agree to {rel:.1e} (relative)")
    print(
        f"ratio scipy / jslew: {wall / steady:.1f}x after compile, "
        f"{wall / first:.1f}x including compile"
    )

    with tempfile.TemporaryDirectory(prefix="jslew-fit-bench-") as workdir:
        fresh = fresh_processes(traces, workdir)
    print("fresh processes, fitting.fit as the first call (imports excluded):")
    for name in ("fit no cache", "fit cold", "fit warm"):
        r = fresh[name]
        extra = f", {r['cache_hits']} JAX cache hits" if r["cache_hits"] else ""
        if r.get("programs_loaded"):
            extra += f", {r['programs_loaded']} program loaded (no tracing)"
        if "cache_files" in r:
            extra += f", wrote {r['cache_files']} files ({r['cache_bytes'] / 1e6:.2f} MB)"
        print(
            f"  {name[4:]:9s} {r['first_s']:.2f} s (process {r['process_s']:.2f} s, of which "
            f"start-up and imports {r['import_s']:.2f} s; "
            f"{r['iterations']} iterations, cost {r['cost']:.10e}{extra})"
        )
    warm, cold, none = (fresh[f"fit {k}"]["first_s"] for k in ("warm", "cold", "no cache"))
    print(
        f"  ratio scipy / warm first call {wall / warm:.1f}x; cold / no cache "
        f"{cold / none:.2f}; no cache / warm {none / warm:.1f}x"
    )
    print("jslew fit --starts 1 (joint, air-only, vacuum predicted), whole process:")
    print(
        "  "
        + ", ".join(f"{k[4:]} {fresh[k]['wall_s']:.2f} s" for k in fresh if k.startswith("cli"))
    )
    print(f"load average {os.getloadavg()[0]:.2f} (end)")


if __name__ == "__main__":
    main()

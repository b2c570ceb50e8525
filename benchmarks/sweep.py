"""Benchmark: Monte Carlo sweep throughput (issue 6).

Sections (each prints a markdown table; figures in benchmarks/README.md, "sweep"):

- `batch`: trajectories/s of one compiled, vmapped chunk against the batch size
  (1 .. 65536) and the number of modes (3, 5, 8), one device. Batches whose
  predicted time (from the last measured rate) exceeds `--cap-s` are skipped and
  said so: on 2 cores the largest ones would take many minutes.
- `baselines`: the default chunk (`batching = "auto"`: lockstep) and the `vmap`
  one against a loop of scipy `solve_ivp` (DOP853, same tolerances, the numpy model
  of benchmarks/numpy_model.py) and against a minimal fixed-step RK4 in `lax.scan`
  with the same number of steps as the samples' own Dopri8 steps, and with as many
  right-hand-side evaluations (the floor: no error control, no saving, no status),
  with the accuracy of each against a tight reference.
- `memory`: peak resident memory of a 1e5-sample sweep (`run_sweep`, chunks
  sized by the default `memory_mb`), in a fresh process.
- `devices`: 2 host devices (`XLA_FLAGS=--xla_force_host_platform_device_count=2`,
  a subprocess) against 1: `shard_map` against `jit` with a `NamedSharding`.
- `dask`: a sweep on a `LocalCluster` (2 worker processes) against the same sweep
  run locally on 1 and 2 host devices.

Times are the minimum of repeats after compiling (`baselines`: the median of
interleaved repeats, wall and CPU); compile times are printed separately. Run:

    python benchmarks/sweep.py [--quick] [--cap-s 30] [--sections batch,dask]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from jslew.model._vector_field import sensor_signals  # noqa: E402
from jslew.solve._compile import COMPILER_OPTIONS  # noqa: E402
from jslew.sweeps._config import SweepConfig  # noqa: E402
from jslew.sweeps._run import chunk_runner, run_sweep  # noqa: E402

T_END, RATE, RTOL, ATOL = 10.0, 20.0, 1e-8, 1e-10
SECTIONS = ("batch", "baselines", "memory", "devices", "dask")


def config(n_modes=3, n_samples=1024, t_end=T_END, chunk_size=0, **run) -> SweepConfig:
    """The benchmark sweep: a 30 deg output-feedback slew in air, 10 s at 20 Hz,
    rtol 1e-8, with C1 ~ U(2, 3.5) and C_v ~ logU(1e-5, 1e-3)."""
    return SweepConfig.from_dict(
        {
            "model": {"atmosphere": "air", "n_modes": n_modes},
            "simulation": {"t_end": t_end, "rate": RATE, "rtol": RTOL, "atol": ATOL},
            "sampling": {"n_samples": n_samples, "method": "sobol"},
            "parameters": {
                "C1": {"dist": "uniform", "low": 2.0, "high": 3.5},
                "C_v": {"dist": "loguniform", "low": 1e-5, "high": 1e-3},
            },
            "run": {"chunk_size": chunk_size, "plots": False, **run},
        },
        source="benchmark",
    )


def samples(cfg: SweepConfig, n: int, seed: int = 0) -> np.ndarray:
    return jslew.draw_samples(cfg.parameters, n, method="sobol", seed=seed)


def best_of(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def machine() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        name = next(ln.split(":", 1)[1].strip() for ln in out.splitlines() if "Model name" in ln)
    except (OSError, StopIteration):
        name = platform.processor()
    return f"{name}, {os.cpu_count()} cores; jax {jax.__version__}, diffrax {diffrax.__version__}"


# -- batch size x modes --------------------------------------------------------------


def section_batch(modes, sizes, cap_s):
    print("\n### Throughput against batch size (1 device)\n")
    print("| modes | batch | compile s | run s | traj/s | steps mean / max |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    dev = jax.local_devices()[:1]
    for n in modes:
        cfg = config(n_modes=n)
        rate = None
        for b in sizes:
            if rate is not None and b / rate > cap_s:
                print(f"| {n} | {b} | - | - | skipped: predicted {b / rate:.0f} s > cap | - |")
                continue
            runner = chunk_runner(cfg, b, sharding="none", devices=dev)
            p = samples(cfg, b)
            t0 = time.perf_counter()
            out = runner(p)  # compiled ahead of time: the first call is steady state
            t = time.perf_counter() - t0
            if t < 2:
                t = min(t, best_of(lambda r=runner, p=p: r(p), 3))
            rate = b / t
            s = out["num_steps"]
            print(
                f"| {n} | {b} | {runner.compile_s:.1f} | {t:.3f} | {rate:.0f} | "
                f"{s.mean():.0f} / {s.max()} |",
                flush=True,
            )


# -- baselines -----------------------------------------------------------------------


def rk4_program(cfg: SweepConfig, n_steps: int, small_products: str = "dot"):
    """A minimal fixed-step RK4 of the same vector field in `lax.scan`: returns the
    peak root strain (at every step) and the final angle. The floor of the work,
    compiled as the sweep's chunks are (`COMPILER_OPTIONS`, `small_products` `"dot"`:
    in a batch of 256, `"fused"` runs this floor 6x slower)."""
    base = jslew.paper("air", n_modes=cfg.n_modes)
    base = dataclasses.replace(base, small_products=small_products)
    h = cfg.t_end / n_steps

    def one(theta):
        m = jslew.set_parameters(base, {"C1": theta[0], "C_v": theta[1]})
        sys_ = jslew.assemble(m)

        def f(y):
            return jslew.vector_field(0.0, y, sys_)

        def axpy(a, x, y):
            return jax.tree_util.tree_map(lambda u, v: v + a * u, x, y)

        def step(y, _):
            k1 = f(y)
            k2 = f(axpy(h / 2, k1, y))
            k3 = f(axpy(h / 2, k2, y))
            k4 = f(axpy(h, k3, y))
            y = jax.tree_util.tree_map(
                lambda y, a, b, c, d: y + h / 6 * (a + 2 * b + 2 * c + d), y, k1, k2, k3, k4
            )
            return y, jnp.abs(sensor_signals(sys_, y["w"])[1][0])

        y, e = jax.lax.scan(step, jslew.initial_state(m, cfg.slew_deg), None, length=n_steps)
        return jnp.max(e), y["w"][0]

    return jax.jit(jax.vmap(one), compiler_options=COMPILER_OPTIONS)


def section_baselines(batch: int, n_scipy: int, repeats: int = 5):
    from benchmarks import numpy_model

    print("\n### Against scipy and a fixed-step RK4 floor (3 modes, 1 device)\n")
    cfg = config(n_modes=3)
    p = samples(cfg, batch, seed=5)

    def scipy_run(theta, rtol, atol):
        m = numpy_model.build(3, "air", "output_feedback", "full", C_v=theta[1], C1=theta[0])
        t, out, states, _ = numpy_model.simulate(
            m, 30.0, t_end=cfg.t_end, rate=RATE, rtol=rtol, atol=atol
        )
        return np.max(np.abs(out["e_o1"])), states[-1, 0]

    n_ref = 8
    ref = np.array([scipy_run(th, 1e-12, 1e-14) for th in p[:n_ref]])

    def err(peak, angle):
        k = min(n_ref, len(peak))
        return max(
            np.max(np.abs(peak[:k] - ref[:k, 0]) / np.abs(ref[:k, 0])),
            np.max(np.abs(angle[:k] - ref[:k, 1]) / np.abs(ref[:k, 1])),
        )

    dev = jax.local_devices()[:1]
    default = chunk_runner(cfg, batch, sharding="none", devices=dev)
    vmapped = chunk_runner(cfg.replace(batching="vmap"), batch, sharding="none", devices=dev)
    out_d, out_v = default(p), vmapped(p)
    steps = int(round(out_v["num_steps"].mean()))  # each sample's own steps
    rk = {}
    for n_steps in (steps, 3 * steps):
        t0 = time.perf_counter()
        program = rk4_program(cfg, n_steps)
        res = jax.block_until_ready(program(p))
        rk[n_steps] = (program, time.perf_counter() - t0, res)
    runs = {
        "default": lambda: default(p),
        "vmap": lambda: vmapped(p),
        **{n: (lambda f=f: jax.block_until_ready(f(p))) for n, (f, _, _) in rk.items()},
    }
    wall, cpu = interleaved(runs, repeats)
    rows = [
        (
            f"jslew sweep chunk, default: batching = {cfg.resolved_batching} "
            f"(Dopri8, rtol {RTOL:g}, summaries; {int(out_d['num_steps'][0])} shared steps)",
            default.compile_s,
            wall["default"],
            cpu["default"],
            err(out_d["peak_root_strain"], out_d["residual_angle"]),
        ),
        (
            f"jslew sweep chunk, batching = vmap ({steps} steps mean, "
            f"{int(out_v['num_steps'].max())} max)",
            vmapped.compile_s,
            wall["vmap"],
            cpu["vmap"],
            err(out_v["peak_root_strain"], out_v["residual_angle"]),
        ),
    ]
    t0 = time.perf_counter()
    sc = np.array([scipy_run(th, RTOL, ATOL) for th in p[:n_scipy]])
    t_scipy = (time.perf_counter() - t0) / n_scipy * batch
    rows.append((f"scipy solve_ivp DOP853 loop ({n_scipy} traj)", 0.0, t_scipy, None, err(*sc.T)))
    for label, n_steps in (
        (f"RK4 lax.scan, {steps} steps (= Dopri8's own steps)", steps),
        (f"RK4 lax.scan, {3 * steps} steps (= their RHS evaluations): the floor", 3 * steps),
    ):
        _, compile_s, res = rk[n_steps]
        e = err(np.asarray(res[0]), np.asarray(res[1]))
        rows.append((label, compile_s, wall[n_steps], cpu[n_steps], e))
    floor_wall, floor_cpu = wall[3 * steps], cpu[3 * steps]
    print(f"batch {batch}; times: median of {repeats} interleaved runs after compiling (wall")
    print("and process CPU time); error: max relative error of peak root strain and final")
    print(f"angle against scipy DOP853 at rtol 1e-12 on {n_ref} samples.\n")
    print("| method | compile s | traj/s | time / floor (wall) | time / floor (CPU) | error |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for label, c, t, tc, e in rows:
        ratio_cpu = "-" if tc is None else f"{tc / floor_cpu:.2f}"
        print(
            f"| {label} | {c:.1f} | {batch / t:.0f} | {t / floor_wall:.2f} | {ratio_cpu} | "
            f"{e:.1e} |"
        )


def interleaved(runs: dict, repeats: int):
    """`(wall, cpu)`: the median wall and process CPU seconds of each of `runs` over
    `repeats` rounds, each round running every one in turn (so that a busy spell of
    the machine falls on all of them)."""
    wall = {k: [] for k in runs}
    cpu = {k: [] for k in runs}
    for _ in range(repeats):
        for k, f in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    return (
        {k: float(np.median(v)) for k, v in wall.items()},
        {k: float(np.median(v)) for k, v in cpu.items()},
    )


# -- memory --------------------------------------------------------------------------


MEMORY_CHILD = """
import json, resource, sys, time
sys.path.insert(0, {root!r})
from benchmarks.sweep import config
from jslew.sweeps._run import run_sweep
cfg = config(n_samples={n}, t_end={t_end})
t0 = time.perf_counter()
df = run_sweep(cfg, {out!r}, progress=False)
wall = time.perf_counter() - t0
m = json.load(open({out!r} + "/manifest.json"))
# VmHWM, not ru_maxrss: Linux carries ru_maxrss over from the forking parent.
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM")]
maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
rss = int(hwm[0].split()[1]) / 1024 if hwm else maxrss / 1024
failed = int((df.status != 0).sum())
print(json.dumps({{"rss_mb": rss, "wall_s": wall, "chunk": m["chunk_size"], "failed": failed}}))
"""


def section_memory(n: int, t_end: float):
    print(f"\n### Peak memory of a {n:.0e}-sample sweep\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as d:
        code = MEMORY_CHILD.format(root=root, n=n, t_end=t_end, out=d + "/sweep")
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if proc.returncode:
            print(proc.stderr[-2000:])
            return
        r = json.loads(proc.stdout.strip().splitlines()[-1])
    print(
        f"{n} samples, t_end {t_end:g} s at {RATE:g} Hz, 3 modes, default memory_mb "
        f"(chunk {r['chunk']}): peak RSS {r['rss_mb']:.0f} MB, wall {r['wall_s']:.0f} s "
        f"({n / r['wall_s']:.0f} traj/s incl. compile), {r['failed']} failed."
    )


# -- devices -------------------------------------------------------------------------


DEVICES_CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
import jax
from benchmarks.sweep import config, samples, best_of
from jslew.sweeps._run import chunk_runner, run_sweep
assert jax.local_device_count() == 2
cfg = config(n_modes=3)
p = samples(cfg, {batch})
res = {{}}
for mode, devs in (("none", jax.local_devices()[:1]), ("shard_map", None), ("jit", None)):
    r = chunk_runner(cfg, {batch}, sharding=mode, devices=devs)
    r(p)
    res[mode] = {{"compile_s": r.compile_s, "run_s": best_of(lambda: r(p), 2)}}
# The Dask section's sweep, locally on both devices (warm, second run timed).
sw = config(n_samples={n_dask}, chunk_size={chunk})
run_sweep(sw, {out!r} + "/warm", progress=False)
t0 = time.perf_counter(); run_sweep(sw, {out!r} + "/timed", progress=False)
res["sweep_s"] = time.perf_counter() - t0
print(json.dumps(res))
"""


def section_devices(batch: int, n_dask: int, chunk: int):
    print("\n### 2 host devices against 1 (3 modes)\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    with tempfile.TemporaryDirectory() as d:
        code = DEVICES_CHILD.format(root=root, batch=batch, n_dask=n_dask, chunk=chunk, out=d)
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        if proc.returncode:
            print(proc.stderr[-2000:])
            return None
        r = json.loads(proc.stdout.strip().splitlines()[-1])
    base = r["none"]["run_s"]
    print(f"batch {batch}\n")
    print("| devices | sharding | compile s | run s | traj/s | speed-up |")
    print("| ---: | --- | ---: | ---: | ---: | ---: |")
    for mode, ndev in (("none", 1), ("shard_map", 2), ("jit", 2)):
        m = r[mode]
        label = "NamedSharding jit" if mode == "jit" else mode
        print(
            f"| {ndev} | {label} | {m['compile_s']:.1f} | {m['run_s']:.2f} | "
            f"{batch / m['run_s']:.0f} | {base / m['run_s']:.2f} |"
        )
    return r["sweep_s"]


# -- dask ----------------------------------------------------------------------------


def section_dask(n: int, chunk: int, local2_s: float | None):
    from distributed import Client, LocalCluster

    print(f"\n### Dask LocalCluster against the local run ({n} samples, chunks of {chunk})\n")
    cfg = config(n_samples=n, chunk_size=chunk)
    with tempfile.TemporaryDirectory() as d:
        run_sweep(cfg, d + "/local-warm", progress=False)
        t0 = time.perf_counter()
        run_sweep(cfg, d + "/local", progress=False)
        local_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with (
            LocalCluster(
                n_workers=2,
                processes=True,
                threads_per_worker=1,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster,
            Client(cluster) as client,
        ):
            start_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_sweep(cfg, d + "/dask-cold", scheduler=client, progress=False)
            cold_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_sweep(cfg, d + "/dask", scheduler=client, progress=False)
            dask_s = time.perf_counter() - t0
    print("| run | wall s | traj/s | vs local, 1 device |")
    print("| --- | ---: | ---: | ---: |")
    print(f"| local, 1 device (compiled) | {local_s:.1f} | {n / local_s:.0f} | 1.00 |")
    if local2_s is not None:
        print(
            f"| local, 2 host devices, shard_map (compiled) | {local2_s:.1f} | "
            f"{n / local2_s:.0f} | {local_s / local2_s:.2f} |"
        )
    print(
        f"| Dask, 2 workers, first sweep (workers compile) | {cold_s:.1f} | "
        f"{n / cold_s:.0f} | {local_s / cold_s:.2f} |"
    )
    print(
        f"| Dask, 2 workers (compiled) | {dask_s:.1f} | {n / dask_s:.0f} | {local_s / dask_s:.2f} |"
    )
    print(f"\nLocalCluster start: {start_s:.1f} s.")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    ap.add_argument(
        "--cap-s",
        type=float,
        default=30.0,
        help="skip a batch predicted to take longer than this (s)",
    )
    ap.add_argument("--sections", default=",".join(SECTIONS))
    args = ap.parse_args()
    sections = args.sections.split(",")
    for s in sections:
        if s not in SECTIONS:
            ap.error(f"--sections: {s!r} is not one of {', '.join(SECTIONS)}")
    print(f"machine: {machine()}")
    print(
        f"sweep: 30 deg output-feedback slew in air, {T_END:g} s at {RATE:g} Hz, Dopri8, "
        f"rtol {RTOL:g}, atol {ATOL:g}; C1 ~ U(2, 3.5), C_v ~ logU(1e-5, 1e-3), Sobol"
    )
    q = args.quick
    if "batch" in sections:
        sizes = [1, 16, 256] if q else [1, 16, 256, 1024, 4096, 65536]
        section_batch([3] if q else [3, 5, 8], sizes, args.cap_s)
    if "baselines" in sections:
        section_baselines(64 if q else 256, 4 if q else 16)
    if "memory" in sections:
        section_memory(2000 if q else 100_000, 1.0)
    n_dask, chunk = (256, 64) if q else (2048, 256)
    local2 = None
    if "devices" in sections:
        local2 = section_devices(128 if q else 1024, n_dask, chunk)
    if "dask" in sections:
        section_dask(n_dask, chunk, local2)


if __name__ == "__main__":
    main()

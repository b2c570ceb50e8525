"""Benchmark: one 20 s air slew and a vmapped batch, jslew (diffrax) against scipy
`solve_ivp` (DOP853) on the same model written in numpy (benchmarks/numpy_model.py).

Prints compile time, steady-state time (median and min of repeats after compiling),
steps, accuracy against a tight reference, and the ratio. Run:

    python benchmarks/simulate.py [--batch 1024] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from benchmarks import numpy_model  # noqa: E402

T_END, RATE, RTOL = 20.0, 100.0, 1e-8
ATOL = RTOL * 1e-2
TS = np.arange(int(T_END * RATE) + 1) / RATE
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")


def rel_err(out, ref):
    """Max over channels of max|out - ref| / max|ref|."""
    return max(
        float(np.max(np.abs(np.asarray(out[c]) - ref[c])) / np.max(np.abs(ref[c])))
        for c in CHANNELS
    )


def timed(f, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def machine():
    try:
        with open("/proc/cpuinfo") as f:
            name = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        name = platform.processor()
    return f"{name}, {os.cpu_count()} cores; jax {jax.__version__}, diffrax {diffrax.__version__}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scipy-loop", type=int, default=16, help="scipy trajectories timed")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(
        f"problem: 30 deg air slew, output_feedback, full drag, n=3, {T_END:g} s, "
        f"{len(TS)} samples, rtol={RTOL:g}, atol={ATOL:g}\n"
    )

    base = jslew.paper("air", "output_feedback", n_modes=3, drag="full")
    ref = jslew.simulate(base, TS, rtol=1e-13, atol=1e-15, max_steps=10**6)
    ref = {c: np.asarray(ref.outputs[c]) for c in CHANNELS}
    nm = numpy_model.build(3, "air", "output_feedback", "full")

    # --- scipy single -------------------------------------------------------------
    t0 = time.perf_counter()
    _, out_sp, _, nfev = numpy_model.simulate(nm, t_end=T_END, rate=RATE, rtol=RTOL, atol=ATOL)
    sp_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        numpy_model.simulate(nm, t_end=T_END, rate=RATE, rtol=RTOL, atol=ATOL)
        sp_times.append(time.perf_counter() - t0)
    sp_med = float(np.median(sp_times))
    sp_err = rel_err(out_sp, ref)
    print(
        f"scipy DOP853   : {sp_med * 1e3:8.1f} ms/trajectory (median), nfev {nfev}, "
        f"rel. error {sp_err:.1e}"
    )

    results = {}
    # tight solves of the first three batch members, for the lockstep accuracy
    rng = np.random.default_rng(0)
    c1r = rng.uniform(2.0, 3.5, args.batch)[:3]
    cvr = (10 ** rng.uniform(-6, -4, args.batch))[:3]
    sb_ref = {c: [] for c in CHANNELS}
    for a, b in zip(c1r, cvr, strict=True):
        r = jslew.simulate(
            jslew.set_parameters(base, {"C1": a, "C_v": b}),
            TS,
            rtol=1e-13,
            atol=1e-15,
            max_steps=10**6,
        )
        for c in CHANNELS:
            sb_ref[c].append(np.asarray(r.outputs[c]))
    for name, solver in (("Dopri8", diffrax.Dopri8()), ("Tsit5", diffrax.Tsit5())):

        @eqx.filter_jit
        def one(m, solver=solver):
            return jslew.simulate(m, TS, rtol=RTOL, atol=ATOL, solver=solver, throw=False)

        t0 = time.perf_counter()
        s = jax.block_until_ready(one(base))
        compile_s = time.perf_counter() - t0
        med, mn = timed(lambda one=one: one(base).outputs["e_o1"], args.repeats)
        err = rel_err(s.outputs, ref)
        print(
            f"jslew {name:7s}  : {med * 1e3:8.1f} ms/trajectory (median, min {mn * 1e3:.1f}), "
            f"steps {int(s.num_steps)}, rel. error {err:.1e}, compile+first run {compile_s:.1f} s"
        )

        # --- vmapped batch over parameter sets -----------------------------------
        rng = np.random.default_rng(0)
        c1 = jnp.asarray(rng.uniform(2.0, 3.5, args.batch))
        cv = jnp.asarray(10 ** rng.uniform(-6, -4, args.batch))

        @eqx.filter_jit
        def batch(c1, cv, one=one):
            return jax.vmap(lambda a, b: one(jslew.set_parameters(base, {"C1": a, "C_v": b})))(
                c1, cv
            )

        @eqx.filter_jit
        def lockstep(c1, cv, solver=solver):
            models = jax.vmap(lambda a, b: jslew.set_parameters(base, {"C1": a, "C_v": b}))(c1, cv)
            return jslew.simulate_batch(models, TS, rtol=RTOL, atol=ATOL, solver=solver)

        t0 = time.perf_counter()
        sl = jax.block_until_ready(lockstep(c1, cv))
        lcompile = time.perf_counter() - t0
        lmed, lmin = timed(
            lambda lockstep=lockstep, c1=c1, cv=cv: lockstep(c1, cv).outputs["e_o1"],
            max(2, args.repeats // 2),
        )
        lerr = max(
            rel_err(
                {c: sl.outputs[c][k] for c in CHANNELS},
                {c: np.asarray(sb_ref[c][k]) for c in CHANNELS},
            )
            for k in range(3)
        )
        print(
            f"  lockstep x{args.batch}: {lmed:.2f} s/batch (median, min {lmin:.2f}) = "
            f"{lmed / args.batch * 1e6:.0f} us/trajectory; "
            f"{int(np.sum(np.asarray(sl.status) == 0))}/{args.batch} ok; compile+first "
            f"{lcompile:.1f} s; steps {int(sl.num_steps[0])}; rel. error vs own tight solve "
            f"(3 members) {lerr:.1e}"
        )
        results[name + " lockstep"] = (lmed / args.batch, err, compile_s, lcompile)

        t0 = time.perf_counter()
        sb = jax.block_until_ready(batch(c1, cv))
        bcompile = time.perf_counter() - t0
        bmed, bmin = timed(
            lambda batch=batch, c1=c1, cv=cv: batch(c1, cv).outputs["e_o1"],
            max(2, args.repeats // 2),
        )
        per = bmed / args.batch
        ok = int(np.sum(np.asarray(sb.status) == 0))
        results[name] = (per, err, compile_s, bcompile)
        print(
            f"  vmapped x{args.batch}: {bmed:.2f} s/batch (median, min {bmin:.2f}) = "
            f"{per * 1e6:.0f} us/trajectory; {ok}/{args.batch} ok; compile+first {bcompile:.1f} s; "
            f"max steps in batch {int(np.max(sb.num_steps))}"
        )

    # scipy over the same parameter sets (a loop: what a scipy user would write)
    rng = np.random.default_rng(0)
    c1 = rng.uniform(2.0, 3.5, args.scipy_loop)
    cv = 10 ** rng.uniform(-6, -4, args.scipy_loop)
    t0 = time.perf_counter()
    for a, b in zip(c1, cv, strict=True):
        m = numpy_model.build(3, "air", "output_feedback", "full", C1=a, C_v=b)
        numpy_model.simulate(m, t_end=T_END, rate=RATE, rtol=RTOL, atol=ATOL)
    sp_loop = (time.perf_counter() - t0) / args.scipy_loop
    print(
        f"\nscipy loop over parameter sets: {sp_loop * 1e3:.1f} ms/trajectory "
        f"({args.scipy_loop} timed)"
    )
    # Equal accuracy: tighten the lockstep batch until its error is at most scipy's.
    for rtol in (RTOL / 2, RTOL / 4, RTOL / 10):

        @eqx.filter_jit
        def tuned(c1, cv, rtol=rtol):
            models = jax.vmap(lambda a, b: jslew.set_parameters(base, {"C1": a, "C_v": b}))(c1, cv)
            return jslew.simulate_batch(models, TS, rtol=rtol, atol=rtol * 1e-2)

        c1b = jnp.asarray(np.random.default_rng(0).uniform(2.0, 3.5, args.batch))
        cvb = jnp.asarray(10 ** np.random.default_rng(0).uniform(-6, -4, args.batch))
        one_err = rel_err(jslew.simulate(base, TS, rtol=rtol, atol=rtol * 1e-2).outputs, ref)
        jax.block_until_ready(tuned(c1b, cvb))
        tmed, _ = timed(lambda t=tuned, a=c1b, b=cvb: t(a, b).outputs["e_o1"], 3)
        print(
            f"equal accuracy: lockstep Dopri8 at rtol={rtol:.1e}: {tmed / args.batch * 1e6:.0f} "
            f"us/trajectory, error {one_err:.1e} (scipy {sp_err:.1e}) -> ratio "
            f"{sp_loop / (tmed / args.batch):.0f}x"
        )
        if one_err <= sp_err:
            break
    for name, (per, err, _c, _bc) in results.items():
        print(
            f"ratio scipy-loop / jslew-{name} per trajectory (x{args.batch}): "
            f"{sp_loop / per:.0f}x  (jslew error {err:.1e} vs scipy {sp_err:.1e})"
        )


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()

"""Benchmark: where a backlash or gear-compliance case spends its solver steps, and
whether an implicit solver or a change of the mesh probe takes fewer.

    python benchmarks/stiff.py [--implicit-seconds 0.5] [--repeats 3]

The data are `tests/test_loop.py`'s backlash case with 4 modes (the suite's has 3): the
virtual lab's 4-mode panel (`full` drag, C_v = 2e-5) with a gap b = 2e-3 rad in a mesh
of compliance 3e-4 rad/(N m) and damping 2 N m s/rad, air and vacuum,
`output_feedback`, 10 s at 40 Hz, 0.5 % noise. Every solve here is at the fits'
settings (Dopri8, rtol 1e-8, atol 1e-10) unless it says otherwise.

1. **Stiffness** (`jslew.state_matrix`): the fastest eigenvalue of the fit model at the
   points the loop solves: the rigid baseline, the truth, the mesh probe of the score
   tests (the transmission candidates' `probe`, `fitting.loop._loop.BACKLASH`) at its
   old damping (100 N m s/rad) and its new one (10), and the gear-compliance refit's
   estimate on these data (c_g ~ 44: the mesh damping stands in for the gap's losses).
2. **Steps** (`jslew.simulate`, accepted steps of the air slew) at the same points,
   and with the gap open (the backlash truth; the gap's secant at the probe,
   b = 1e-4).
3. **The loop's score-test and refit stage** on these data, as `fitting.close_loop`'s
   first round runs it: the baseline fit (C1, C2, C_v, from near the truth), the score
   tests of every candidate (`_score_all`) with the probe at c_g = 100 and at 10 (each
   timed after a warm-up call, median of `--repeats`), the score statistics, p-values
   and one-step estimates of the two mesh candidates under each, and the refit of
   gear_compliance from each probe's one-step estimate (time, LM steps, estimates with
   their standard errors).
4. **Implicit against explicit** in the lockstep engine with forward sensitivities
   (`jslew.internal.lockstep`, 2 members, 5 tangents: C1, C_v, 1/k_g, c_g, b), over the
   first `--implicit-seconds` s (the implicit solves are too slow for the whole 10 s):
   `diffrax.Kvaerno5` (ESDIRK, order 5) against Dopri8 at the stiff probe and at the
   truth: steps, compile, run time, and the agreement of the outputs and tangents.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import fitting.loop._loop as loop  # noqa: E402
import jslew  # noqa: E402
from fitting.problem._problem import Problem  # noqa: E402
from jslew.internal import lockstep  # noqa: E402
from tests import test_loop  # noqa: E402

#: The measurements in benchmarks/README.md (stiff) are of 4-mode data and models
#: (`tests/test_loop.py`'s cases had 4 modes then; 3 now).
N_MODES = 4
C_V = test_loop.TRUTH_C_V
TRUTH = test_loop.CASES["backlash"]
OLD_PROBE = {"1/k_g": 1e-4, "c_g": 100.0}
NEW_PROBE = {"1/k_g": 1e-4, "c_g": 10.0}
FIT = dict(rtol=1e-6, atol=1e-8, max_steps=60)  # close_loop's fit settings

#: label -> (b, 1/k_g, c_g) of the backlash effect (b = 0 with a compliance is
#: gear_compliance exactly; 1/k_g = 0 is the rigid baseline).
POINTS = {
    "rigid baseline": (0.0, 0.0, 0.0),
    "truth (gap closed)": (0.0, TRUTH["1/k_g"], TRUTH["c_g"]),
    "truth (gap open)": (TRUTH["b"], TRUTH["1/k_g"], TRUTH["c_g"]),
    "probe c_g 100 (old)": (0.0, OLD_PROBE["1/k_g"], OLD_PROBE["c_g"]),
    "probe c_g 10 (new)": (0.0, NEW_PROBE["1/k_g"], NEW_PROBE["c_g"]),
    "gap secant at old probe": (1e-4, OLD_PROBE["1/k_g"], OLD_PROBE["c_g"]),
    "gap secant at new probe": (1e-4, NEW_PROBE["1/k_g"], NEW_PROBE["c_g"]),
    "gear refit estimate": (0.0, 5.5e-4, 44.0),
}


def model(atmosphere, b, compliance, c_g):
    effect = jslew.make_effect("backlash", **{"b": b, "1/k_g": compliance, "c_g": c_g})
    m = jslew.paper(atmosphere, "output_feedback", n_modes=N_MODES, effects=(effect,))
    return jslew.set_parameters(m, {"C_v": C_V})


def lab():
    """`tests/test_loop.py`'s backlash case (its experiments, truth and noise, seed 1)."""
    return test_loop.lab([jslew.make_effect("backlash", **TRUTH)], n_modes=N_MODES)[0]


def stiffness_and_steps():
    print("## 1-2. stiffness and steps (air slew, 10 s, Dopri8 rtol 1e-8)")
    ts = np.linspace(0.0, 10.0, 401)
    for label, (b, comp, cg) in POINTS.items():
        m = model("air", b, comp, cg)
        ev = np.linalg.eigvals(np.asarray(jslew.state_matrix(m)[0]))
        fast = ev[np.argmax(np.abs(ev))]
        sim = jslew.simulate(m, ts, max_steps=200_000)
        zeta = -100 * fast.real / abs(fast)
        print(
            f"  {label:26s} fastest eigenvalue |{abs(fast):7.0f}| 1/s "
            f"(zeta {zeta:5.1f} %), {int(sim.num_steps):5d} steps"
        )


def implicit_against_explicit(seconds):
    print(f"## 4. lockstep with 5 tangents, first {seconds:g} s: Kvaerno5 against Dopri8")
    ts = jnp.linspace(0.0, seconds, int(round(40 * seconds)) + 1)
    names = ("C1", "C_v", "b", "1/k_g", "c_g")
    air = model("air", 0.0, 0.0, 0.0)
    members = jax.tree.map(lambda *x: jnp.stack(x), air, air)
    c1 = jnp.array([2.78, 0.0])  # the second member in still air: a vacuum stand-in

    @eqx.filter_jit
    def solve(point, solver):
        def setup(u):
            def one(m, c):
                vals = {n: point[i] + u[i] for i, n in enumerate(names)}
                return jslew.set_parameters(m, {**vals, "C1": c + u[0]}, check=False)

            return jax.vmap(one)(members, c1)

        out = lockstep(
            setup,
            jnp.zeros(len(names)),
            ts,
            jnp.array([30.0, 30.0]),
            jslew.SolveOptions(rtol=1e-8, atol=1e-10, solver=solver, max_steps=100_000),
            sensitivities=True,
            adjoint=diffrax.ForwardMode(),
        )
        return out.num_steps, out.outputs["e_o1"], out.tangents["e_o1"], out.status

    for label in ("probe c_g 100 (old)", "truth (gap open)"):
        b, comp, cg = POINTS[label]
        point = jnp.array([2.78, C_V, b, comp, cg])
        got = {}
        for name, solver in (("Dopri8", diffrax.Dopri8()), ("Kvaerno5", diffrax.Kvaerno5())):
            t0 = time.perf_counter()
            compiled = solve.lower(point, solver).compile()
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            got[name] = jax.block_until_ready(compiled(point, solver))
            run = time.perf_counter() - t0
            steps, _, _, status = got[name]
            print(
                f"  {label:22s} {name:8s} {int(steps):5d} steps, run {run:8.3f} s, "
                f"compile {compile_s:6.1f} s, status {np.asarray(status).tolist()}",
                flush=True,
            )
        (_, y_e, s_e, _), (_, y_i, s_i, _) = got["Dopri8"], got["Kvaerno5"]
        dy = float(jnp.max(jnp.abs(y_i - y_e)) / jnp.max(jnp.abs(y_e)))
        ds = np.asarray(
            jnp.max(jnp.abs(s_i - s_e), axis=(0, 1)) / jnp.max(jnp.abs(s_e), axis=(0, 1))
        )
        cols = ", ".join(f"{n} {x:.1e}" for n, x in zip(names, ds, strict=True))
        print(f"    outputs agree to {dy:.1e} of their peak; tangents per column: {cols}")


def timed(fn, repeats):
    fn()  # warm-up: compiles
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def loop_stage(repeats):
    print("## 3. the loop's round 1 on the backlash data: score tests and the mesh refit")
    t0 = time.perf_counter()
    traces = lab()
    base = Problem(traces, loop.baseline_parameters("full"), n_modes=N_MODES, drag="full")
    specs = loop.candidate_specs(base.channels, "full")
    comp = loop._composite_model(base, specs, base.free)
    near = {"C1": 2.78, "C2": 0.0, "C_v": C_V}
    free = [dataclasses.replace(p, initial=near[p.name]) for p in base.free]
    current = comp.fit(free, starts=1, throw=False, **FIT)
    print(
        f"  baseline fit: error {current.error:.4g}, {current.iterations} LM steps "
        f"({time.perf_counter() - t0:.1f} s with the lab and the compile)"
    )
    gc = next(s for s in specs if s.name == "gear_compliance")
    # A refit from the spec's default start compiles the 8-slot program first, so that
    # the two timed refits below run the same compiled program.
    t0 = time.perf_counter()
    warm = comp.fit(
        current.context.problem.free
        + tuple(loop._refit_parameter(gc, n, v) for n, v in gc.refit.items()),
        {"gear_compliance": {}},
        starts=1,
        throw=False,
        **FIT,
    )
    print(
        f"  warm-up refit (compile included): {time.perf_counter() - t0:.1f} s, "
        f"{warm.iterations} LM steps, error {warm.error:.5g}"
    )
    rows = {}
    for label, probe in (("c_g 100 (old)", OLD_PROBE), ("c_g 10 (new)", NEW_PROBE)):
        # The transmission's probe is on its candidates (`fitting.loop._candidate`):
        # the library with the mesh probe swapped on every candidate that has one.
        swapped = [
            dataclasses.replace(s, probe={**s.probe, **probe}) if "c_g" in s.probe else s
            for s in specs
        ]
        (scores, failed), seconds = timed(
            lambda swapped=swapped: loop._score_all(current, base, [], {}, swapped), repeats
        )
        assert not failed, failed
        sc = scores["gear_compliance"][1]
        mesh = next(s for s in swapped if s.name == "gear_compliance")
        t0 = time.perf_counter()
        refit = loop._refit(comp, current, mesh, sc, {}, 1, **FIT)
        rows[label] = (scores, seconds, refit, time.perf_counter() - t0)
    for label, (scores, seconds, refit, refit_s) in rows.items():
        print(f"  probe {label}: score tests {seconds:.2f} s (median of {repeats})")
        for name in ("gear_compliance", "backlash"):
            sc = scores[name][1]
            est = ", ".join(f"{x:.3g}" for x in np.asarray(sc.constrained_direction))
            print(
                f"    {name:16s} statistic {float(sc.statistic):10.4g}, p {sc.p_value:.3g}, "
                f"one-step estimate {est}"
            )
        ranked = sorted(scores, key=lambda n: (scores[n][1].p_value, -scores[n][1].statistic))
        print(f"    ranked: {', '.join(ranked)}")
        vals = ", ".join(
            f"{n} {refit.values[n]:.5g} +- {refit.stderr[n]:.2g}"
            for n in ("C1", "C_v", "1/k_g", "c_g")
        )
        print(
            f"    gear_compliance refit: {refit_s:.1f} s, {refit.iterations} LM steps, "
            f"error {refit.error:.5g}, {vals}"
        )
    (_, _, old, _), (_, _, new, _) = rows.values()
    worst = max(abs(new.values[n] - old.values[n]) / old.stderr[n] for n in old.stderr)
    print(f"  refits agree within {worst:.2g} standard errors (largest over the parameters)")
    (_, old_s, _, _), (_, new_s, _, _) = rows.values()
    print(f"  score tests: old / new probe {old_s / new_s:.2f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--implicit-seconds", type=float, default=0.5, help="0: skip section 4")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"jax {jax.__version__}, diffrax {diffrax.__version__}, {os.cpu_count()} CPUs")
    stiffness_and_steps()
    loop_stage(args.repeats)
    if args.implicit_seconds > 0:
        implicit_against_explicit(args.implicit_seconds)


if __name__ == "__main__":
    main()

"""Benchmark: what each class of close-the-loop candidate (MODEL-SPEC sections 7 and
7a) adds to the loop's time: the score test's cost (its columns in the one Jacobian
of the composite) and one refit's cost, on virtual-lab data holding a departure of
that class (air and vacuum, output feedback, 8 s at 50 Hz, 0.5 % noise, a 3-mode
truth and fit).

    python benchmarks/closeloop_departures.py [--duration 8] [--rate 50]

Score tests: the library grows class by class (effects only, then + structure,
+ calibration, + controller, + timing, + point mass / spring); each library is its
own composite (its own compiled score program), timed warm (the minimum of two runs
after a first that compiles) and cold (the first). Refits: each class's refit in the
full library's composite (the 4- or 8-slot program shared with every other refit),
timed warm, with the LM steps it took; the model order refit (n + 1 modes) is a
different structure and is timed cold and warm.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jslew  # noqa: E402
from fitting.loop import _loop as L  # noqa: E402
from fitting.loop._departures import refit_model_order  # noqa: E402
from fitting.problem._problem import Problem  # noqa: E402

CLASSES = {
    "structure": ("EI", "rho", "I_m"),
    "calibration": ("c_s_e_o1", "c_s_e_o2", "c_s_e_o3", "c_p"),
    "controller": ("k_p", "k_1", "k_2", "k_3", "a"),
    "timing": ("delay", "slew_deg"),
    "library": ("point_mass", "point_spring"),
}
CASES = {
    "structure": ("EI", dict(parameters={"EI": 328.3 * 0.96})),
    "calibration": (
        "c_s_e_o1",
        dict(effects=(jslew.make_effect("gauge_calibration", c_s_e_o1=1.04),)),
    ),
    "controller": ("k_1", dict(parameters={"k_1": 6.5 * 1.1})),
    "timing": ("delay", dict(air={"delay": 0.03})),
    "library": (
        "point_mass",
        dict(effects=(jslew.make_effect("point_mass", m_p=0.3, xi_p=1.0),)),
    ),
}
OPTIONS = dict(rtol=1e-6, atol=1e-8, max_steps=60)


def data(duration, rate, air=None, n_modes=3, **truth):
    exps = [
        jslew.LabExperiment("air", duration=duration, rate=rate, **(air or {})),
        jslew.LabExperiment("vacuum", duration=duration, rate=rate),
    ]
    params = {"C_v": 1e-5, **truth.pop("parameters", {})}
    run = jslew.lab_traces(
        exps,
        jslew.LabTruth(parameters=params, n_modes=n_modes, **truth),
        noise=jslew.LabNoise(relative=0.005),
        seed=1,
    )
    return [run.traces[e.name] for e in exps]


def baseline(traces, specs):
    base = Problem(traces, L.baseline_parameters("full"), n_modes=3)
    comp = L._composite_model(base, specs, base.free)
    start = {"C1": 2.78, "C2": 0.0, "C_v": 1e-5}
    free = [dataclasses.replace(p, initial=start[p.name]) for p in base.free]
    return base, comp, comp.fit(free, starts=1, throw=False, **OPTIONS)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--rate", type=float, default=50.0)
    args = ap.parse_args()
    plain = data(args.duration, args.rate)
    base = Problem(plain, L.baseline_parameters("full"), n_modes=3)
    full = L.candidate_specs(base.channels, "full", base)
    effects = [s for s in full if s.name in jslew.EFFECTS and s.holder() == s.name]
    effects = [s for s in effects if s.name not in ("point_mass", "point_spring")]
    print("score tests (no departure in the data): library, columns, cold s, warm s")
    library, last = list(effects), None
    for cls in (None, *CLASSES):
        if cls is not None:
            library += [s for s in full if s.name in CLASSES[cls]]
        b, comp, fit = baseline(plain, library)
        columns = len({n for s in library for n in s.refit}) + len(b.names)
        _, cold = timed(lambda b=b, fit=fit, lib=library: L._score_all(fit, b, [], {}, lib))
        warm = min(
            timed(lambda b=b, fit=fit, lib=library: L._score_all(fit, b, [], {}, lib))[1]
            for _ in range(2)
        )
        added = "" if last is None else f" (+{warm - last:.1f} s)"
        print(
            f"  {cls or 'section 7 effects'}: {columns} columns, {cold:.1f} s, {warm:.1f} s{added}"
        )
        last = warm
    print(
        "refits in the full library's composite (warm): class, candidate, s, LM steps, error/floor"
    )
    for cls, (name, truth) in CASES.items():
        air = truth.pop("air", None)
        traces = data(args.duration, args.rate, air, **truth)
        b, comp, fit = baseline(traces, full)
        scores, _ = L._score_all(fit, b, [], {}, full)
        spec, sc = scores[name]
        L._refit(comp, fit, spec, sc, {}, 1, **OPTIONS)  # a first run compiles if needed
        refit, dt = timed(
            lambda comp=comp, fit=fit, spec=spec, sc=sc: L._refit(
                comp, fit, spec, sc, {}, 1, **OPTIONS
            )
        )
        ratio = refit.error / L.noise_floor(refit)
        print(f"  {cls}: {name}, {dt:.1f} s, {refit.iterations} steps, {ratio:.3f}")
    traces = data(args.duration, args.rate, n_modes=4)
    b, comp, fit = baseline(traces, full)
    refit, cold = timed(lambda: refit_model_order(fit, {}, starts=1, **OPTIONS))
    _, warm = timed(lambda: refit_model_order(fit, {}, starts=1, **OPTIONS))
    ratio = refit.error / L.noise_floor(refit)
    print(f"  model order: n_modes 3 -> 4, cold {cold:.1f} s, warm {warm:.1f} s, "
          f"{refit.iterations} steps, {ratio:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()

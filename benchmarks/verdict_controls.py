"""Benchmark: the close-the-loop verdict on no-effect controls under each noise kind
users have, and the noise floor on deliberately bad fits (issue 32 item 4).

    python benchmarks/verdict_controls.py [--seeds 50] [--first-seed 1000]
        [--bad-seeds 20] [--kinds white,ar1_0.5,...] [--no-bad]

**Controls.** The canonical panel (3 modes, `full` drag, no section 7 effect) is
simulated once per sample rate by the virtual lab (`jslew.lab_traces`, rtol 1e-9,
no noise; an air and a vacuum slew of 30 deg, 8 s), and per seed this script adds
one noise kind to the clean channels itself (so that a coarse ADC can sit on one
channel only). The loop's baseline (`C1`, `C2`, `C_v` free, 3 modes: the truth's own
model) is fitted with the loop's fit options, and `fitting.loop._verdict.judge` is
asked as `close_loop` asks it (model-order check on). A control is a false
"unexplained" when the verdict says unexplained. Every seed draws its noise level
(0.2 to 1 % of each channel's rms), the hum's level (0.2 to 0.6 % of the rms) and
phase, the quantised channel and its step (2 to 12 noise standard deviations):

| kind | record | noise |
| --- | --- | --- |
| `white` | 50 Hz | white |
| `ar1_0.5`, `ar1_0.8`, `ar1_0.95` | 50 Hz | AR(1), lag-one correlation 0.5 / 0.8 / 0.95 |
| `hum50_100`, `hum60_100` | 100 Hz | white + 50 Hz hum (at Nyquist) / 60 Hz (at 40 Hz) |
| `hum50_200`, `hum60_200` | 200 Hz | white + 50 / 60 Hz hum |
| `quant` | 50 Hz | white, one channel on an ADC grid (step 2 to 12 sigma) |
| `ar_hum` | 100 Hz | AR(1) 0.8 + 50 or 60 Hz hum |

**Bad fits.** The same noise on traces that the baseline cannot fit: `missing_mode`
(a 3-mode truth fitted with 2 modes) and `missing_effect` (the truth's panel 3 %
heavier, `rho`, with Coulomb friction 0.05 N m, fitted by the baseline without
them). Printed: the loop's floor (`fitting.statistics._noise.noise_floor`) over the
true one, $\\sqrt{\\mathrm{mean}_c\\,\\sigma_c^2/\\mathrm{var}(y_c)}$ with
$\\sigma_c^2$ the mean square of the noise this script added to channel $c$ of that
record (Gaussian part, hum, rounding: the record's own noise, which a perfect model
leaves), and the error over the true floor (how bad the fit is).

The compiled fit is shared by every seed of one record shape (the same options and
shapes: one compile per sample rate and model order).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time

import numpy as np
import scipy.signal

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fitting  # noqa: E402
import fitting.loop._loop as loop  # noqa: E402
import jslew  # noqa: E402
from fitting.loop._verdict import judge  # noqa: E402
from fitting.problem._problem import Problem  # noqa: E402
from fitting.statistics._noise import noise_floor  # noqa: E402

DURATION = 8.0

#: kind -> (sample rate Hz, AR(1) coefficient, mains Hz or None, quantised channel?)
KINDS = {
    "white": (50.0, 0.0, None, False),
    "ar1_0.5": (50.0, 0.5, None, False),
    "ar1_0.8": (50.0, 0.8, None, False),
    "ar1_0.95": (50.0, 0.95, None, False),
    "hum50_100": (100.0, 0.0, 50.0, False),
    "hum60_100": (100.0, 0.0, 60.0, False),
    "hum50_200": (200.0, 0.0, 50.0, False),
    "hum60_200": (200.0, 0.0, 60.0, False),
    "quant": (50.0, 0.0, None, True),
    "ar_hum": (100.0, 0.8, "either", False),
}
BAD_KINDS = ("white", "ar1_0.8", "ar1_0.95", "hum60_100", "quant", "ar_hum")


def experiments(rate: float):
    return [
        jslew.LabExperiment(atmosphere=a, duration=DURATION, rate=rate) for a in ("air", "vacuum")
    ]


_CLEAN: dict = {}


def clean_traces(rate: float, truth_name: str):
    """The noiseless traces of a truth, simulated once per (rate, truth)."""
    key = (rate, truth_name)
    if key not in _CLEAN:
        if truth_name == "canonical":
            truth = jslew.LabTruth(n_modes=3)
        else:  # missing_effect
            truth = jslew.LabTruth(
                n_modes=3,
                parameters={"rho": 3.08 * 1.03},
                effects=(jslew.make_effect("coulomb_friction", T_c=0.05),),
            )
        _CLEAN[key] = jslew.lab_traces(experiments(rate), truth, seed=0).clean
    return _CLEAN[key]


def add_noise(traces: dict, kind: str, seed: int):
    """The traces with one seed's draw of `kind`'s noise, and the true floor: of the
    noise this record holds (its mean square per channel), and expected (the noise
    kind's variance; an AR(1) 0.95 record's own spreads by about 30 % about it)."""
    rate, phi, mains, quant = KINDS[kind]
    rng = np.random.default_rng([seed, 32])
    rel = rng.uniform(0.002, 0.01)
    hum_rel = rng.uniform(0.002, 0.006) if mains else 0.0
    f_hum = (50.0 if rng.uniform() < 0.5 else 60.0) if mains == "either" else mains
    step_in_sigma = rng.uniform(2.0, 12.0)
    names = [(name, c) for name, tr in traces.items() for c in tr.channels]
    quant_at = names[rng.integers(len(names))] if quant else None
    out, ratios = [], []
    for name, tr in traces.items():
        channels = {}
        for c, y in tr.channels.items():
            y = np.asarray(y, float)
            rms = float(np.std(y))
            sigma = rel * rms
            w = rng.standard_normal(y.size)
            if phi > 0:
                w[1:] = scipy.signal.lfilter(
                    [math.sqrt(1 - phi**2)], [1.0, -phi], w[1:], zi=[phi * w[0]]
                )[0]
            noisy = y + sigma * w
            var = sigma**2
            if mains:
                h = hum_rel * rms
                t = np.asarray(tr.t, float)
                hum = h * np.sin(2 * math.pi * f_hum * t + rng.uniform(0, 2 * math.pi))
                noisy = noisy + hum
                # The hum's power is that of its samples: h^2/2, except at Nyquist,
                # where the line is (-1)^k h sin(phase).
                var += float(np.mean(hum**2))
            if (name, c) == quant_at:
                q = step_in_sigma * sigma
                noisy = q * np.round(noisy / q)
                var += q**2 / 12
            channels[c] = noisy
            realised = float(np.mean((noisy - y) ** 2))
            ratios.append((var / float(np.var(noisy)), realised / float(np.var(noisy))))
        out.append(dataclasses.replace(tr, channels=channels))
    expected, realised = np.sqrt(np.mean(ratios, axis=0))
    return out, float(realised), float(expected)


def fit(traces, n_modes: int):
    problem = Problem(traces, loop.baseline_parameters("full"), n_modes=n_modes)
    return fitting.fit(problem, options=loop.FIT_OPTIONS, throw=False)


def controls(kinds, seeds, first):
    print(f"controls: {seeds} seeds from {first}, 8 s records", flush=True)
    rows = []
    for kind in kinds:
        rate = KINDS[kind][0]
        clean = clean_traces(rate, "canonical")
        t0 = time.perf_counter()
        n_un = n_grey = n_floor = 0
        ratios, errs = [], []
        for seed in range(first, first + seeds):
            traces, true_floor, _ = add_noise(clean, kind, seed)
            res = fit(traces, 3)
            if not res.converged:
                print(f"  {kind} seed {seed}: fit did not converge", flush=True)
            v = judge(res, res, ())
            floor = noise_floor(res)
            ratios.append(floor / true_floor)
            errs.append(res.error / floor)
            n_un += not v.explained
            n_grey += not v.white
            n_floor += res.error > 1.5 * floor
            if not v.explained:
                print(f"  {kind} seed {seed}: {v.sentence[:300]}", flush=True)
        dt = time.perf_counter() - t0
        ratios = np.array(ratios)
        rows.append(
            (kind, seeds, n_un, n_grey, n_floor, np.median(ratios), ratios.min(), ratios.max(), dt)
        )
        print(
            f"{kind:10s} unexplained {n_un}/{seeds} ({100 * n_un / seeds:.0f} %), "
            f"not white {n_grey}, error > 1.5 floor {n_floor}; floor/true median "
            f"{np.median(ratios):.3f} [{ratios.min():.3f}, {ratios.max():.3f}]; "
            f"error/floor max {max(errs):.3f} ({dt:.0f} s)",
            flush=True,
        )
    return rows


def bad_fits(kinds, seeds, first):
    print(f"\nbad fits: {seeds} seeds from {first}", flush=True)
    for case, truth, n_modes in (
        ("missing_mode", "canonical", 2),
        ("missing_effect", "missing_effect", 3),
    ):
        for kind in kinds:
            rate = KINDS[kind][0]
            clean = clean_traces(rate, truth)
            t0 = time.perf_counter()
            ratios, bad, explained = [], [], 0
            for seed in range(first, first + seeds):
                traces, true_floor, _ = add_noise(clean, kind, seed)
                res = fit(traces, n_modes)
                ratios.append(noise_floor(res) / true_floor)
                bad.append(res.error / true_floor)
                explained += judge(res, res, (), model_order=False).explained
            ratios = np.array(ratios)
            print(
                f"{case:15s} {kind:10s} floor/true median {np.median(ratios):.3f} "
                f"[{ratios.min():.3f}, {ratios.max():.3f}], within 20 %: "
                f"{np.mean(np.abs(ratios - 1) <= 0.2) * 100:.0f} %; error/true floor "
                f"median {np.median(bad):.2f}; explained {explained}/{seeds} "
                f"({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--bad-seeds", type=int, default=20)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--bad-kinds", default=",".join(BAD_KINDS))
    ap.add_argument("--no-bad", action="store_true")
    ap.add_argument("--no-controls", action="store_true")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if not args.no_controls:
        controls(args.kinds.split(","), args.seeds, args.first_seed)
    if not args.no_bad:
        bad_fits(args.bad_kinds.split(","), args.bad_seeds, args.first_seed)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

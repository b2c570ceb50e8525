"""The verdict (`fitting.loop._verdict.judge`) on synthetic fits, no ODE (issue 32 item
4): a model that is the truth is "explained" under each noise kind users have (white,
AR(1) up to 0.95, hum at Nyquist and aliased, a coarse ADC on one channel, AR(1) with
hum); a structured misfit is "unexplained", and the noise floor stays the noise's
whatever the misfit. The whole-loop measurement on lab controls is
`benchmarks/verdict_controls.py`."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal

from fitting.loop._verdict import judge
from fitting.statistics._noise import noise_floor

RATE = 100.0
T = np.arange(801) / RATE  # 8 s at 100 Hz


def response(t, scale, mode_hz):
    """A slew-like channel: a step response and a decaying mode."""
    step = 1 - np.exp(-0.8 * t) * (np.cos(2.1 * t) + 0.4 * np.sin(2.1 * t))
    return scale * (step + 0.2 * np.exp(-0.3 * t) * np.sin(2 * np.pi * mode_hz * t))


CLEAN = {
    (atm, c): response(T, s, f)
    for atm in ("air", "vacuum")
    for c, s, f in (("e_p", 1.0, 2.7), ("e_o1", 0.5, 3.3), ("e_a", 2.0, 2.7))
}


def noise(kind: str, y: np.ndarray, rng, quantise: bool):
    """One channel's noise of `kind` (relative 0.5 % of its rms), its data and the
    noise's realised mean square (an AR(1) 0.95 record's own varies by +-30 % about
    its expected variance: the floor is that record's)."""
    sigma = 0.005 * np.std(y)
    phi = {"ar95": 0.95, "ar_hum": 0.8}.get(kind, 0.0)
    w = rng.standard_normal(y.size)
    if phi:
        w[1:] = scipy.signal.lfilter([math.sqrt(1 - phi**2)], [1, -phi], w[1:], zi=[phi * w[0]])[0]
    data = y + sigma * w
    if kind in ("hum_nyquist", "hum_alias", "ar_hum"):
        f = {"hum_nyquist": 50.0, "hum_alias": 60.0, "ar_hum": 60.0}[kind]
        hum = 0.6 * sigma * math.sqrt(2) * np.sin(2 * np.pi * f * T + rng.uniform(0, 2 * np.pi))
        data = data + hum
    if quantise:
        q = 6 * sigma
        data = q * np.round(data / q)
    return data, float(np.mean((data - y) ** 2))


def fake_fit(kind: str, seed: int, misfit=None):
    rng = np.random.default_rng([seed, 41])
    quantised = ("air", "e_p") if kind == "quant" else None
    experiments, ratios = [], []
    for atm in ("air", "vacuum"):
        measured, model = {}, {}
        for (a, c), y in CLEAN.items():
            if a != atm:
                continue
            data, var = noise(kind, y, rng, (a, c) == quantised)
            measured[c] = data
            model[c] = y if misfit is None else y + misfit(c) * np.std(y)
            ratios.append(var / np.var(data))
        experiments.append(
            SimpleNamespace(
                held_out=False,
                experiment=SimpleNamespace(label=atm, atmosphere=atm),
                measured=SimpleNamespace(t=T, channels=measured),
                model=SimpleNamespace(channels=model),
            )
        )
    res = SimpleNamespace(experiments=experiments)
    res.error = float(
        np.sqrt(
            np.mean(
                [
                    np.mean((e.model.channels[c] - y) ** 2) / np.var(y)
                    for e in experiments
                    for c, y in e.measured.channels.items()
                ]
            )
        )
    )
    return res, math.sqrt(np.mean(ratios))


KINDS = ["white", "ar95", "hum_nyquist", "hum_alias", "quant", "ar_hum"]


def explained_and_floor(kind: str, seeds: range):
    unexplained, ratios = 0, []
    for seed in seeds:
        res, truth = fake_fit(kind, seed)
        v = judge(res, res, (), model_order=False)
        unexplained += not v.explained
        ratios.append(noise_floor(res) / truth)
    return unexplained, np.array(ratios)


@pytest.mark.parametrize("kind", KINDS)
def test_the_truth_is_explained_under_each_noise_kind(kind):
    """Three draws each: none "unexplained" (the tests' own level is 1 %; before
    issue 32 an AR(1) 0.95 residual was unexplained 18 times in 20), and the floor
    within 15 % of the noise's own."""
    unexplained, ratios = explained_and_floor(kind, range(3))
    assert unexplained == 0, (kind, unexplained)
    assert max(abs(ratios - 1)) < 0.15, ratios


@pytest.mark.family
@pytest.mark.parametrize("kind", KINDS)
def test_the_truth_is_explained_under_each_noise_kind_many_draws(kind):
    """Twenty draws each: at most one "unexplained", the floor within 15 %."""
    unexplained, ratios = explained_and_floor(kind, range(100, 120))
    assert unexplained <= 1, (kind, unexplained)
    assert max(abs(ratios - 1)) < 0.15, ratios


def ring(c):
    """A missing mode: a line at 6.1 Hz the model lacks, 3 % of the channel."""
    return 0.03 * np.exp(-0.2 * T) * np.sin(2 * np.pi * 6.1 * T)


def slow(c):
    """A broad misfit where the panel responds (a mis-stated damping): 8 %."""
    return 0.08 * np.exp(-0.6 * T) * np.sin(2.1 * T + 0.3)


@pytest.mark.parametrize("kind", ["white", "hum_nyquist", "quant"])
@pytest.mark.parametrize("misfit", [ring, slow], ids=["missing_mode", "broad"])
def test_a_misfit_is_unexplained_and_its_floor_is_the_noise(kind, misfit):
    """The misfit is several times the floor: "unexplained" every time, and the floor,
    estimated from the misfitted residual, within 20 % of the noise's own."""
    for seed in range(2):
        res, truth = fake_fit(kind, 100 + seed, misfit)
        floor = noise_floor(res)
        assert res.error > 2 * truth, (res.error, truth)
        assert abs(floor / truth - 1) < 0.2, (kind, misfit.__name__, floor / truth)
        v = judge(res, res, ("added_mass",), model_order=False)
        assert not v.explained and "an imitation, not a finding" in v.sentence, v.sentence

"""The close-the-loop search's selection and verdict (issue 14 items 3-6), on small
problems that need no loop: backward elimination, aliases, the coloured-noise floor
and prewhitened score tests, the verdict and the residual's signature."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

import jslew
from fitting.loop._policy import DEFAULT_POLICY
from fitting.loop._selection import (
    Removal,
    aliases,
    backward_eliminate,
    exchange_aliases,
    separation,
)
from fitting.loop._verdict import judge
from fitting.statistics._noise import (
    blocks,
    estimate_noise,
    noise_floor,
    noise_for_tests,
    whiten,
    whiteness,
)
from fitting.statistics._score import bic, keep_effect, score_test

T = np.arange(401) / 50.0  # 8 s at 50 Hz
CLEAN = np.sin(2 * np.pi * 0.4 * T) * np.exp(-0.2 * T)


# --------------------------------------------------------------------------------------
# Backward elimination and aliases, on linear least squares.
# --------------------------------------------------------------------------------------

REGRESSORS = {
    "base": np.ones_like(T),
    "b": np.exp(-0.3 * T) * np.sin(2 * np.pi * 1.1 * T),
    "c": np.cos(2 * np.pi * 0.7 * T) * np.exp(-0.1 * T),
}
# An imitation of b: half of it plus a slow trend, found first because it also
# explains the trend in the data below.
REGRESSORS["a"] = 0.5 * REGRESSORS["b"] + 0.3 * T / T[-1]


def linear_fit(y, names):
    x = np.stack([REGRESSORS[n] for n in ("base", *names)], axis=1)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ coef
    return SimpleNamespace(names=tuple(names), cost=float(r @ r), coef=coef)


def removal_rule(y, n_candidates=3):
    def removal(name, state):
        rest = [n for n in state.names if n != name]
        reduced = linear_fit(y, rest)
        dec = keep_effect(
            reduced.cost, state.cost, y.size, 1, 1 + len(rest), n_candidates=n_candidates
        )
        return Removal(not dec.keep, dec.lr.statistic, dec.reason, reduced)

    return removal


def test_backward_elimination_removes_a_pick_made_redundant_by_a_later_one():
    """`a` (half of `b` plus a trend) is kept first; once `b` is in, `a` is an
    imitation of it and goes, unless the data hold the trend too. Found the other way
    round (`b` first), `a` is never kept: the same final set."""
    rng = np.random.default_rng(3)
    noise = 0.05 * rng.standard_normal(T.size)
    trend = T / T[-1]
    imitated = 2.0 * REGRESSORS["b"] + noise
    both = imitated + 0.6 * trend
    for y in (imitated, both):
        assert keep_effect(linear_fit(y, []).cost, linear_fit(y, ["a"]).cost, y.size, 1, 1).keep
    survivors, state, reasons = backward_eliminate(
        ["a", "b"], ["b"], linear_fit(imitated, ["a", "b"]), removal_rule(imitated)
    )
    assert survivors == ["b"], reasons
    assert state.names == ("b",)
    assert any(x.startswith("a removed") for x in reasons), reasons
    survivors, _, reasons = backward_eliminate(
        ["a", "b"], ["b"], linear_fit(both, ["a", "b"]), removal_rule(both)
    )
    assert survivors == ["a", "b"], reasons
    after_b = keep_effect(
        linear_fit(imitated, ["b"]).cost, linear_fit(imitated, ["b", "a"]).cost, T.size, 1, 2
    )
    assert not after_b.keep, after_b.reason


def test_two_candidates_that_fit_alike_are_aliases_and_a_worse_one_is_not():
    rng = np.random.default_rng(5)
    y = REGRESSORS["b"] + 0.05 * rng.standard_normal(T.size)
    REGRESSORS["b_alike"] = REGRESSORS["b"] + 1e-3 * np.sin(2 * np.pi * 5.0 * T)
    try:
        fits = {n: linear_fit(y, [n]) for n in ("b", "b_alike", "c")}
        bics = {n: bic(f.cost, y.size, 2) for n, f in fits.items()}
        best = min(bics, key=bics.get)
        found = aliases(bics, best)
        other = "b_alike" if best == "b" else "b"
        assert set(found) == {other}, (bics, found)
        assert 0 <= found[other] < 10
    finally:
        REGRESSORS.pop("b_alike")


def test_an_alias_that_fits_the_final_model_better_is_exchanged_for_the_pick():
    """`a` imitates `b` and part of `c` together, so beside nothing else it beats `b`
    (found first, `b` its alias); once `c` is in, `b` is what the data hold: swapped
    into the final fit it lowers the BIC, replaces `a`, and `a` is no alias (far
    worse). Where the data hold `a` itself, the swap does not pay and nothing moves.
    Over noise seeds, and with the swap's BIC difference checked against the rule."""
    REGRESSORS["a_mix"] = (
        REGRESSORS["b"] + 0.8 * REGRESSORS["c"] + 0.1 * np.sin(2 * np.pi * 2.3 * T)
    )
    try:
        for seed in range(5):
            noise = 0.05 * np.random.default_rng(10 + seed).standard_normal(T.size)
            for truth, exchanged in ((["b", "c"], True), (["a_mix", "c"], False)):
                y = sum(REGRESSORS[n] for n in truth) + noise
                fit_a, fit_b = linear_fit(y, ["a_mix"]), linear_fit(y, ["b"])

                def delta_bic(other, state, y=y):
                    return bic(other.cost, y.size, 1 + len(other.names)) - bic(
                        state.cost, y.size, 1 + len(state.names)
                    )

                if exchanged:  # the round's comparison, beside nothing else
                    assert 0 < delta_bic(fit_b, fit_a), seed
                calls = []

                def swap(changes, state, picks, y=y, calls=calls):
                    ((chosen, alt, _),) = changes  # one pair: no joint swap
                    calls.append((chosen, alt, picks))
                    return linear_fit(y, [alt if n == chosen else n for n in picks])

                final = linear_fit(y, ["a_mix", "c"])
                found = [("a_mix", "b", fit_b, delta_bic(fit_b, fit_a), fit_a)]
                picks, state, settled, reasons, pairs = exchange_aliases(
                    found, ["a_mix", "c"], final, swap, delta_bic
                )
                assert calls[0] == ("a_mix", "b", ("a_mix", "c")), calls
                swapped = linear_fit(y, ["b", "c"])
                if exchanged:
                    assert delta_bic(swapped, final) <= -DEFAULT_POLICY.exchange_bic, seed
                    assert picks == ["b", "c"] and state.names == ("b", "c"), (seed, picks)
                    assert len(reasons) == 1 and reasons[0].startswith("exchange: b"), reasons
                    # a is measured against the new model without another swap: far worse.
                    assert len(calls) == 1 and settled == [], (calls, settled)
                    back = [p for p in pairs if p[:2] == ("b", "a_mix")]
                    assert len(back) == 1 and back[0][3] >= DEFAULT_POLICY.exchange_bic, pairs
                    assert back[0][2] is final and back[0][4] is state
                else:
                    assert delta_bic(swapped, final) > 0, seed
                    assert picks == ["a_mix", "c"] and state is final and reasons == []
                    assert all(s[3] >= 10 for s in settled) or settled == [], settled
    finally:
        REGRESSORS.pop("a_mix")


def test_two_imitations_that_only_pay_swapped_together_are_exchanged_jointly():
    """The refused torque-shaping case of benchmarks/realistic.py, as BICs: the rounds
    picked a filter pole `a` (alias: the gain `k_p`, picked later), then a mass scale
    `rho` (alias: `point_mass`). Neither swap pays alone (dropping `a`, or the point
    mass beside `a`), together they do: the joint exchange takes them, says so, and
    measures the replaced picks again as aliases of the new set. Where the joint set
    is no better, nothing moves."""
    for gain, moves in ((-500.0, True), (5.0, False)):
        bics = {
            frozenset({"a", "rho", "k_p"}): 0.0,
            frozenset({"a", "point_mass", "k_p"}): 8.0,
            frozenset({"rho", "k_p"}): 60.0,
            frozenset({"point_mass", "k_p"}): gain,
        }
        calls = []

        def swap(changes, state, picks, calls=calls):
            new = {c: a for c, a, _ in changes}
            calls.append(tuple((c, a) for c, a, _ in changes))
            return frozenset(new.get(n, n) for n in picks)

        def delta_bic(other, state, bics=bics):
            return bics.get(other, 100.0) - bics.get(state, 100.0)

        start = frozenset({"a", "rho", "k_p"})
        found = [("a", "k_p", None, 7.7, None), ("rho", "point_mass", None, 8.5, None)]
        picks, state, settled, reasons, pairs = exchange_aliases(
            found, ["a", "rho", "k_p"], start, swap, delta_bic
        )
        # The single swap that is not a removal is measured first; the pair whose
        # alternative is a pick only joins the joint swap.
        assert calls[0] == (("rho", "point_mass"),), calls
        assert (("a", "k_p"), ("rho", "point_mass")) in calls, calls
        if moves:
            assert sorted(picks) == ["k_p", "point_mass"] and state == set(picks), picks
            assert len(reasons) == 1 and reasons[0].startswith("joint exchange:"), reasons
            assert "a dropped (k_p is in)" in reasons[0], reasons
            assert "point_mass in place of rho" in reasons[0], reasons
            back = {p[:2]: p for p in pairs}
            assert back[("point_mass", "rho")][4] == state, pairs  # re-measured
            assert settled == [], settled  # both far worse than the new set
        else:
            assert picks == ["a", "rho", "k_p"] and state == start and reasons == []
            assert [s[:2] for s in settled] == [("rho", "point_mass")], settled


def fake_fit(label_channels, error=None):
    """A `FitResult`-like record: experiments with measured and model channels."""
    experiments = []
    for (atm, label), chans in label_channels.items():
        experiments.append(
            SimpleNamespace(
                held_out=False,
                experiment=SimpleNamespace(label=label, atmosphere=atm),
                measured=SimpleNamespace(t=T, channels={c: m for c, (m, _) in chans.items()}),
                model=SimpleNamespace(channels={c: f for c, (_, f) in chans.items()}),
            )
        )
    res = SimpleNamespace(experiments=experiments)
    bs = blocks(res)
    res.error = (
        error
        if error is not None
        else float(np.sqrt(np.mean([np.mean(b.r**2) / np.var(b.y) for b in bs])))
    )
    return res


def test_separation_names_where_two_aliases_differ():
    rng = np.random.default_rng(0)
    clean = np.sin(2 * np.pi * 0.4 * T) * np.exp(-0.8 * T)  # settled by t = 3 s
    y = clean + 0.005 * rng.standard_normal(T.size)
    late = (T > 4).astype(float)
    a = fake_fit({("air", "air"): {"e_o1": (y, clean), "e_p": (y, clean)}})
    b = fake_fit(
        {("air", "air"): {"e_o1": (y, clean), "e_p": (y, clean + 0.02 * late * np.sin(9 * T))}}
    )
    words = separation("coulomb_friction", "motor_deadband", a, b)
    assert "air e_p after it" in words[0], words
    assert any(w.startswith("coulomb_friction:") for w in words)
    assert any(w.startswith("motor_deadband:") for w in words)


# --------------------------------------------------------------------------------------
# Coloured noise: the floor, the prewhitened score test, whiteness.
# --------------------------------------------------------------------------------------

NOISE = jslew.LabNoise(relative=0.005, ar1=0.6, hum=0.004, hum_hz=60.0)


def test_lab_noise_is_coloured_as_asked_and_white_as_before():
    rng = np.random.default_rng([1, 0])
    white = jslew.LabNoise(relative=0.005).apply(CLEAN, rng, T)
    rng = np.random.default_rng([1, 0])
    expected = CLEAN + jslew.LabNoise(relative=0.005).sigma(CLEAN) * rng.standard_normal(T.size)
    np.testing.assert_array_equal(white, expected)
    long_t = np.arange(20001) / 50.0
    clean = np.sin(2 * np.pi * 0.4 * long_t)
    n = jslew.LabNoise(relative=0.005, ar1=0.6).apply(clean, np.random.default_rng(2)) - clean
    assert abs(np.corrcoef(n[1:], n[:-1])[0, 1] - 0.6) < 0.03
    assert abs(np.std(n) / jslew.LabNoise(relative=0.005).sigma(clean) - 1) < 0.05
    with pytest.raises(ValueError, match=r"LabNoise\.ar1 = 1\.0: must be in \[0, 1\)"):
        jslew.LabNoise(ar1=1.0)
    with pytest.raises(ValueError, match="hum needs the sample times"):
        jslew.LabNoise(hum=0.01).apply(clean, np.random.default_rng(0))


def test_coloured_noise_floor_and_score_p_values_are_calibrated():
    """Pure AR(1) + 60 Hz hum (a 10 Hz alias at 50 Hz) on 8 s records: the floor is the
    true one, and the prewhitened score test of smooth candidate columns rejects at
    its nominal rate, where the plain test rejects several times too often."""
    J = np.stack([np.exp(-0.3 * T), np.sin(2 * np.pi * 1.1 * T) * np.exp(-0.2 * T), T / 8], 1)
    Jb = np.stack([np.ones_like(T), np.cos(2 * np.pi * 0.4 * T)], 1)
    ratios, plain, white, hum_found = [], [], [], []
    for seed in range(200):
        y = NOISE.apply(CLEAN, np.random.default_rng(seed), T)
        r = y - CLEAN
        nm = noise_for_tests(r, 0.02)  # as the loop's score tests whiten
        hum_found.append(any(abs(f - 10.0) < 0.3 for f in nm.hum_hz))
        if seed < 40:
            res = fake_fit({("air", "air"): {"e_o1": (y, CLEAN)}})
            ratios.append(noise_floor(res) / NOISE.noise_floor(CLEAN))
        plain.append(score_test(r, Jb, J, float(r @ r) / (r.size - 2)).p_value)
        rw = whiten(r, nm)
        white.append(score_test(rw, whiten(Jb, nm), whiten(J, nm), rw @ rw / (rw.size - 2)).p_value)
    assert all(hum_found)
    assert abs(np.mean(ratios) - 1) < 0.05, np.mean(ratios)
    assert max(abs(np.array(ratios) - 1)) < 0.2, ratios
    plain, white = np.array(plain), np.array(white)
    assert np.mean(plain < 0.05) > 0.15  # uncorrected: miscalibrated (measured 0.25)
    assert np.mean(white < 0.05) < 0.09, np.mean(white < 0.05)  # nominal 0.05
    assert np.mean(white < 0.01) < 0.03, np.mean(white < 0.01)


def test_tests_keep_the_colour_only_where_it_describes_the_residual():
    """The score tests' noise model (`noise_for_tests`): on AR(1) noise with hum the
    colour is kept (lag-one 0.6 truth); where a broad misfit dominates white noise,
    the residual's own AR(1) fit is the misfit's spectrum (phi far from the truth 0)
    and the tests take the noise as white."""
    kept = []
    for seed in range(40):
        r = NOISE.apply(CLEAN, np.random.default_rng(seed), T) - CLEAN
        kept.append(noise_for_tests(r, 0.02).phi)
    assert np.mean(np.abs(np.array(kept) - 0.6) < 0.15) >= 0.95, kept
    slow = np.sin(2 * np.pi * 0.42 * T + 0.2) * np.exp(-0.25 * T) - CLEAN
    ring = 0.3 * np.sin(2 * np.pi * 3.1 * T) * np.exp(-0.4 * T)
    for amp, seed in itertools.product((0.05, 0.2), range(5)):
        white = jslew.LabNoise(relative=0.005).apply(CLEAN, np.random.default_rng(seed)) - CLEAN
        r = white + amp * (slow + ring)
        assert estimate_noise(r, 0.02).phi > 0.2, (amp, seed)
        assert noise_for_tests(r, 0.02).phi == 0.0, (amp, seed)


def test_prewhitened_whiteness_passes_coloured_noise_and_fails_a_misfit():
    passed = []
    for seed in range(20):
        y = NOISE.apply(CLEAN, np.random.default_rng(seed), T)
        passed.append(whiteness(blocks(fake_fit({("air", "air"): {"e_o1": (y, CLEAN)}}))).white)
    assert np.mean(passed) >= 0.85, passed
    y = NOISE.apply(CLEAN, np.random.default_rng(0), T)
    misfit = CLEAN + 0.01 * np.sin(2 * np.pi * 3.0 * T) * np.exp(-0.3 * T)
    assert not whiteness(blocks(fake_fit({("air", "air"): {"e_o1": (y, misfit)}}))).white


# --------------------------------------------------------------------------------------
# The verdict.
# --------------------------------------------------------------------------------------


def test_verdict_is_unexplained_with_its_signature_where_the_library_cannot_explain():
    """Lab traces of a heavier panel (rho + 15 %), scored unfitted against the
    canonical model (a misfit in both atmospheres): the verdict says unexplained,
    names the strain channels, both atmospheres, the transient, and labels the
    selected effect an imitation. The canonical model against its own noisy traces is explained."""
    experiments = [
        jslew.LabExperiment(atmosphere=a, duration=8.0, rate=50.0, channels=("e_p", "e_o1"))
        for a in ("air", "vacuum")
    ]
    noise = jslew.LabNoise(relative=0.005)
    truth = jslew.lab_traces(
        experiments, jslew.LabTruth(parameters={"rho": 3.08 * 1.15}, n_modes=3), noise=noise
    )
    canon = jslew.lab_traces(experiments, jslew.LabTruth(n_modes=3), noise=noise, seed=4)

    def result(measured):
        return fake_fit(
            {
                (e.atmosphere, e.name): {
                    c: (measured.traces[e.name].channels[c], canon.clean[e.name].channels[c])
                    for c in e.channels
                }
                for e in experiments
            }
        )

    baseline = SimpleNamespace(error=1.0)
    bad = result(truth)
    v = judge(bad, baseline, ("added_mass",), model_order=False)
    assert not v.explained and v.label == "unexplained", v.sentence
    assert v.sentence.startswith("unexplained")
    assert "an imitation, not a finding" in v.sentence
    assert v.best_imitation["effects"] == ["added_mass"]
    sig = v.signature
    assert {c["channel"] for c in sig["channels"]} >= {"e_o1"}
    assert sig["atmospheres"] == ["air", "vacuum"]
    assert sig["frequencies_hz"], sig
    assert sig["timing"] != "not measured"
    assert sig["words"]
    good = judge(result(canon), baseline, (), model_order=False)
    assert good.explained and good.label == "explained", good.sentence


def test_report_states_aliases_intervals_signature_and_the_imitation():
    from fitting.reports._loop_report import report_markdown, unit

    rep = {
        "verdict": "unexplained: ...",
        "error_before": 0.5,
        "error_after": 0.02,
        "noise_floor": 0.005,
        "selected_effects": ["coulomb_friction"],
        "selected_details": [
            {
                "effect": "coulomb_friction",
                "parameters": [
                    {
                        "parameter": "T_c",
                        "unit": unit("T_c"),
                        "estimate": 2.9,
                        "stderr": 0.1,
                        "interval_95": [2.7, 3.1],
                    }
                ],
            }
        ],
        "signature": {"words": "structure beyond the noise in air e_o1"},
        "best_imitation": {
            "effects": ["coulomb_friction"],
            "error_before": 0.5,
            "error_after": 0.02,
        },
        "aliases": [
            {
                "chosen": ["coulomb_friction"],
                "alternative": ["motor_deadband"],
                "delta_bic": 3.8,
                "evidence": "BIC difference 3.8: positive but weak evidence for the chosen set",
                "separation": ["the two fits differ most in air e_p after it"],
            }
        ],
        "elimination": ["re-test of added_mass beside the later picks: drop added_mass: ..."],
        "params_before": {"C1": 2.7},
        "params_after": {"C1": 2.8, "T_c": 2.9},
        "stderr_before": {"C1": 0.1},
        "stderr_after": {"C1": 0.1, "T_c": 0.1},
        "rounds": [],
        "model": {
            "n_modes": 3,
            "drag": "full",
            "channels": ["e_p", "e_o1"],
            "ode_solver": "Dopri8",
            "rtol": 1e-6,
            "atol": 1e-8,
        },
    }
    md = report_markdown(rep)
    assert "coulomb_friction: T_c = 2.9 ± 0.1 N m (95 %: 2.7 .. 3.1)" in md
    assert "model: 3 modes, full drag, channels e_p, e_o1; every simulation by Dopri8 at " in md
    assert "rtol 1e-06, atol 1e-08" in md
    assert "best imitation (not a finding): coulomb_friction" in md
    assert "## Aliases" in md and "coulomb_friction or motor_deadband" in md
    assert "to separate them: the two fits differ most in air e_p after it" in md
    assert "## Re-tests of earlier picks" in md
    assert unit("offset_e_o1") == "V" and unit("1/k_g") == "rad/(N m)"

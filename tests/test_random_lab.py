"""The random lab family's generator (`benchmarks/random_lab.py`, issue 32 item 5): its
draws are the seed's alone and within the distributions its docstring states, they
cover the loop's whole candidate library, its truths differ from the fit's code
(narrower smoothing, more modes, a finer drag rule, a tight solver), a departure's
removal changes only that departure, and presence is decided by removal. No loop
runs here; one short case is simulated."""

import dataclasses

import jax
import numpy as np
import pytest

import jslew
from benchmarks import random_lab as R
from fitting import Problem
from fitting.loop._loop import baseline_parameters, candidate_specs

SEEDS = range(1000, 1300)  # 300 draws, no simulation: about a second


@pytest.fixture(scope="module")
def cases():
    return [R.draw_case(s) for s in SEEDS]


def test_a_case_is_its_seed_alone(cases):
    assert R.draw_case(SEEDS[0]) == cases[0]
    assert R.draw_case(SEEDS[7]) == cases[7]
    assert len({repr(c) for c in cases}) == len(cases)  # no two seeds draw the same


#: What a departure's targets may hold: (lo, hi) of |value - null|, over the null
#: where the null is a preset (`relative`), by target (the docstring's `MAGNITUDES`).
RELATIVE = {"EI": (2, 6), "rho": (2, 6), "I_m": (5, 20), "c_p": (2, 5), "k_p": (3, 10)}
ABSOLUTE = {
    "1/k_g": (2e-4, 1e-3),
    "b": (5e-4, 3e-3),
    "T_c": (1, 5),
    "e_0": (0.1, 0.6),
    "mu_a": (0.2, 0.5),
    "L_a": (0.01, 0.06),
    "m_p": (0.1, 0.5),
    "k_r": (5, 50),
    "delay": (0.01, 0.05),
    "actual_slew_deg": (0.5, 2.0),
}


def _inside(x, lo, hi):
    return lo * (1 - 1e-12) <= x <= hi * (1 + 1e-12)


def test_draws_within_the_stated_distributions(cases):
    assert {c.controller for c in cases} == {"output_feedback", "torque_shaping"}
    assert {c.n_modes for c in cases} == {3, 4, 5, 6}
    assert set(c.rate for c in cases) == set(R.RATES)
    counts = set()
    seen = set()
    for c in cases:
        assert 8 <= c.duration <= 30 and c.duration * 2 == int(c.duration * 2)
        assert all(20 <= s <= 45 for s in c.slews)
        drawn = [d.name for d in c.departures if d.name not in ("n_modes", "backlash")]
        counts.add(len(drawn))
        assert len(set(drawn)) == len(drawn)
        assert ("n_modes" in [d.name for d in c.departures]) == (c.n_modes > R.FIT_MODES)
        assert not {"gear_compliance", "backlash"} <= set(drawn)  # one transmission
        assert "a" not in drawn or c.controller == "torque_shaping"
        for d in c.departures:
            seen.add(d.name)
            for target, value, null in d.changes:
                key = target[-1]
                if key.startswith("c_s_"):
                    assert _inside(abs(value - 1), 0.02, 0.06), (d, value)
                elif key.startswith("offset_"):
                    assert _inside(abs(value), 1e-3, 8e-3), (d, value)
                elif key in ("k_1", "k_2", "k_3", "a"):
                    assert _inside(abs(value / null - 1), 0.05, 0.15), (d, value)
                elif key in RELATIVE:
                    lo, hi = RELATIVE[key]
                    assert _inside(abs(value / null - 1), lo / 100, hi / 100), (d, value)
                elif key in ("T_c", "e_0"):  # the command's scale
                    lo, hi = (x * R.COMMAND_SCALE[c.controller] for x in ABSOLUTE[key])
                    assert _inside(value, lo, hi), (d, value)
                elif key in ABSOLUTE:
                    assert _inside(abs(value - null), *ABSOLUTE[key]), (d, value)
                elif key in ("xi_p", "xi_r", "c_g"):
                    assert value == null  # a station or a damping: stays at removal
                else:
                    assert target == ("modes",) and value == c.n_modes and null == R.FIT_MODES
        noise = dict(c.noise)
        assert _inside(noise["relative"], 0.002, 0.01)
        assert noise["ar1"] == 0 or _inside(noise["ar1"], 0.3, 0.95)
        assert noise["hum"] == 0 or _inside(noise["hum"], 0.002, 0.01)
        if noise["hum"]:  # a line, never aliased to a constant
            assert noise["hum_hz"] in (50.0, 60.0) and R._alias_hz(noise["hum_hz"], c.rate) > 0
        assert noise["quantum_share"] == 0 or _inside(noise["quantum_share"], 0.002, 0.01)
    assert counts == {0, 1, 2, 3, 4}
    assert seen == {n for names in R.CLASSES.values() for n in names}  # every candidate
    for kind in ("ar1", "hum", "quantum_share"):
        assert 0 < sum(dict(c.noise)[kind] > 0 for c in cases) < len(cases)
    humming = [c for c in cases if dict(c.noise)["hum"]]
    nyquist = [c for c in humming if R._alias_hz(dict(c.noise)["hum_hz"], c.rate) == c.rate / 2]
    aliased = [c for c in humming if dict(c.noise)["hum_hz"] > c.rate / 2]
    assert nyquist and aliased


def test_the_classes_are_the_loops_library(cases):
    """Every candidate the loop would test on a case's records (torque shaping, so that
    the filter pole `a` is one), backlash (nested in gear compliance) and the model
    order are a class member; only `bending_drag`, a candidate of reduced-drag fits
    alone, is not."""
    case = next(c for c in cases if c.controller == "torque_shaping")
    traces = [
        R._trace(e, {ch: np.sin(e.times + i) for i, ch in enumerate(e.channels)})
        for e in case.experiments()
    ]
    problem = Problem(traces, baseline_parameters("full"), n_modes=R.FIT_MODES)
    library = {s.name for s in candidate_specs(problem.channels, "full", problem)}
    members = {n for names in R.CLASSES.values() for n in names}
    assert members == library | {"backlash", "n_modes"}
    reduced = {s.name for s in candidate_specs(problem.channels, "reduced", problem)}
    assert reduced - library == {"bending_drag"}


def test_truths_differ_from_the_fits_code(cases):
    """Every smoothed law of a truth at 1/100 of its default width (or narrower), a finer
    drag rule than the fit's, modes beyond the fit's and a tight solver."""
    narrowed = set()
    for c in cases[:60]:
        for e in R.truth_effects(R.truth_spec(c)):
            default = jslew.make_effect(type(e).name)
            for s in type(e).settings:
                assert float(getattr(e, s)) <= float(getattr(default, s)) / 100
                narrowed.add(type(e).name)
    assert narrowed == {"coulomb_friction", "motor_deadband", "backlash"}
    case = cases[0]
    truth = R.truth_model(case, R.truth_spec(case), "air")
    fit = jslew.paper("air", case.controller, n_modes=R.FIT_MODES)
    assert np.prod(truth.drag_quadrature) > np.prod(fit.drag_quadrature)
    assert truth.n_modes == case.n_modes
    assert max(c.n_modes for c in cases) > R.FIT_MODES
    assert R.TRUTH_SOLVE["rtol"] <= 1e-10


def _leaves(spec):
    flat = {("parameter", k): v for k, v in spec["parameters"].items()}
    for e, fields in spec["effects"].items():
        flat |= {("effect", e, k): v for k, v in fields.items()}
    for r, fields in spec["records"].items():
        flat |= {("record", r, k): v for k, v in fields.items()}
    return flat | {("modes",): spec["n_modes"]}


def test_removal_sets_only_that_departure_to_its_null(cases):
    """The truth without a departure differs from the truth at that departure's targets
    alone, each at its null, and keeps the truth's compiled structure (its effects stay,
    at their nulls) unless it is the model order."""
    checked = 0
    for c in cases[:25]:
        truth = R.truth_spec(c)
        for d in c.departures:
            without = R.truth_spec(c, without=d)
            changed = {k for k, v in _leaves(truth).items() if _leaves(without)[k] != v}
            assert changed == {t for t, v, null in d.changes if v != null}, d
            assert all(_leaves(without)[t] == null for t, _, null in d.changes)
            if d.name != "n_modes":
                for atm in R.RECORDS:
                    a = jax.tree_util.tree_structure(R.truth_model(c, truth, atm))
                    b = jax.tree_util.tree_structure(R.truth_model(c, without, atm))
                    assert a == b, d
            checked += 1
    assert checked > 25


def test_presence_is_decided_by_removal():
    """A short case with a plain departure (EI -10 %) and one far below the noise (c_p
    +1e-6 relative): the first's removal raises the error figure past 1.2x the true
    floor, the second's does not. The floor of white noise is its level."""
    base = R.draw_case(5)
    case = dataclasses.replace(
        base,
        controller="output_feedback",
        duration=3.0,
        rate=50.0,
        n_modes=3,
        departures=(R._scaled("EI", 328.3, -0.10), R._scaled("c_p", 0.17, 1e-6)),
        noise=(("relative", 0.005), ("ar1", 0.0), ("hum", 0.0), ("hum_hz", 50.0))
        + (("quantum_share", 0.0),),
    )
    data = R.lab(case)
    assert data.present == ("EI",) and data.indistinguishable == ("c_p",)
    assert data.removal["EI"] > R.PRESENT >= data.removal["c_p"]
    assert data.floor == pytest.approx(0.005, rel=0.1)
    row = R.lab_row(case, data)
    assert row["present"] == ["EI"] and row["indistinguishable"] == ["c_p"]


def _row(selected, aliases=(), error=1.0, verdict="explained"):
    return dict(selected=list(selected), alias_sets=list(aliases), error=error, floor=1.0) | {
        "verdict": verdict
    }


def test_the_score_is_the_issues_rule():
    present, hidden = ["gear_compliance", "backlash", "EI"], ["c_p"]
    # backlash holds the mesh; an indistinguishable departure named is not wrong
    assert R.judge(present, hidden, _row(["backlash", "EI", "c_p"]))["right"]
    # the mesh without its gap misses the gap
    j = R.judge(present, hidden, _row(["gear_compliance", "EI"]))
    assert j["missing"] == ["backlash"] and not j["right"]
    # a present departure in an alias group with a selected one is named
    assert R.judge(["EI"], [], _row(["rho"], [(["rho"], ["EI"])]))["right"]
    # an absent one selected, an error over 1.5x, a wrong verdict: each is wrong
    j = R.judge(["EI"], [], _row(["EI", "k_1"], error=1.6, verdict="unexplained"))
    assert j["spurious"] == ["k_1"] and not j["right"] and len(j["why"]) == 3
    assert R.judge([], [], _row([], verdict="unexplained"), in_library=False)["right"]

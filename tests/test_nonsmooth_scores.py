"""Score tests at the non-smooth nulls are robust (issue 11).

The gap `b`, the dead zone `e_0` and the Coulomb torque `T_c` are tested at 0, where
their laws switch. The loop's score column there is a one-sided secant of the
residuals (`fitting.loop._loop._score_all`), which converges with the solver's tolerance;
the forward sensitivity (the derivative of the discrete solution) did not, and at the
gap's null a move of the data by rounding gave the gap's score either sign.

Here the data move as they would between machines and builds: the virtual lab's
traces computed with `"dot"` and `"fused"` small products, at two simulation
tolerances, each combination with its own noise seed. For every variant the decision
the loop takes at the non-smooth null must be the same:

- backlash data, after gear compliance is fitted (the loop's second round): the gap
  ranks first, is significant, and its one-step estimate is the truth's order;
- deadband and friction data at the baseline: the true effect is significant (so it
  is refitted; the refits, not derivatives, choose between the two).

`tests/test_loop.py` runs the whole backlash loop on the last of these variants.

The magnitudes and experiments are `tests/test_loop.py`'s, so the compiled programs
are shared with its cases.
"""

import dataclasses
import itertools

import numpy as np
import pytest

import jslew
from fitting.loop import _loop as L
from fitting.problem._problem import Problem
from tests.helpers import LOOP_FIT_OPTIONS
from tests.test_loop import CASES, N_MODES, TRUTH_C_V, lab

#: The ways the data move: the four combinations of small products and the lab's
#: simulation rtol, each with its own noise seed (the first is the lab's default data;
#: `tests/test_loop.py` runs the whole backlash loop on the last).
VARIANTS = [
    (*combo, seed)
    for combo, seed in zip(
        itertools.product(("fused", "dot"), (1e-9, 1e-10)), range(1, 5), strict=True
    )
]
OPTIONS = LOOP_FIT_OPTIONS
ALPHA = 0.01


def traces(effect, small_products, rtol, seed):
    effects = [jslew.make_effect(effect, **CASES[effect])]
    return lab(effects, seed=seed, small_products=small_products, rtol=rtol)[0]


def setting(data):
    base = Problem(
        data, L.baseline_parameters("full"), n_modes=N_MODES, drag="full", options=L.SOLVE_OPTIONS
    )
    specs = L.candidate_specs(base.channels, "full")
    return base, specs, L._composite_model(base, specs, base.free)


def start(base):
    """The baseline's parameters from near the truth (few solver steps)."""
    return [
        dataclasses.replace(p, initial={"C1": 2.78, "C2": 0.0, "C_v": TRUTH_C_V}[p.name])
        for p in base.free
    ]


def ranked(scores):
    return sorted(scores, key=lambda n: (scores[n][1].p_value, -scores[n][1].statistic))


@pytest.mark.slow
def test_gap_score_after_gear_compliance_is_the_same_for_every_variant():
    decisions = []
    for sp, rtol, seed in VARIANTS:
        base, specs, comp = setting(traces("backlash", sp, rtol, seed))
        gc = next(s for s in specs if s.name == "gear_compliance")
        free = start(base) + [
            L._refit_parameter(gc, "1/k_g", 5e-4),
            L._refit_parameter(gc, "c_g", 40.0),
        ]
        fit = comp.fit(free, {"gear_compliance": {}}, starts=1, throw=False, **OPTIONS)
        assert fit.converged, (sp, rtol, seed, fit.status)
        values = {"gear_compliance": L._effect_values(fit, gc.refit)}
        scores, failed = L._score_all(fit, base, ["gear_compliance"], values, specs)
        assert not failed, failed
        order = ranked(scores)
        gap = scores["backlash"][1]
        b = float(np.asarray(gap.constrained_direction)[0])
        decisions.append((sp, rtol, seed, order[0], gap.p_value, b))
    for *_, top, p, b in decisions:
        assert top == "backlash", decisions
        assert p < ALPHA / 6, decisions  # Bonferroni over the round's candidates
        assert 0.25 < b / CASES["backlash"]["b"] < 4, decisions


@pytest.mark.slow
@pytest.mark.parametrize(  # the dead zone's variants: the family's (`-m family`)
    "effect", [pytest.param("motor_deadband", marks=pytest.mark.family), "coulomb_friction"]
)
def test_dead_zone_and_friction_scores_are_significant_for_every_variant(effect):
    decisions = []
    for sp, rtol, seed in VARIANTS:
        base, specs, comp = setting(traces(effect, sp, rtol, seed))
        fit = comp.fit(start(base), starts=1, throw=False, **OPTIONS)
        assert fit.converged, (sp, rtol, seed, fit.status)
        scores, failed = L._score_all(fit, base, [], {}, specs)
        assert not failed, failed
        sc = scores[effect][1]
        decisions.append((sp, rtol, seed, sc.p_value, float(sc.statistic)))
    for *_, p, _ in decisions:
        assert p < ALPHA / 7, decisions

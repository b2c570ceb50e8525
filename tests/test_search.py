"""The loop as a search (issue 32): its moves as pure steps, its one policy object, and
no branch on a candidate's name in `fitting/loop`.

The moves on real data (forward, the model order growing twice, the joint refit of a
nested candidate whose parent fails) are `tests/test_search_moves.py`'s; here each
selection step runs on callbacks whose numbers the test makes up, so that what is
asserted is the step's rule, not a fit.
"""

from __future__ import annotations

import ast
import math
import pathlib

import pytest

from fitting.loop import RefitPolicy
from fitting.loop._candidate import (
    CandidateSpec,
    DepartureCandidate,
    EffectCandidate,
    ModelOrderCandidate,
)
from fitting.loop._selection import Removal, backward_eliminate, exchange_aliases
from jslew import InvalidInput

LOOP = pathlib.Path(__file__).resolve().parents[1] / "fitting" / "loop"


# ---------------------------------------------------------------------------------
# Backward and exchange steps on made-up costs
# ---------------------------------------------------------------------------------


def _removal_by_cost(cost, threshold):
    """A removal rule on a made-up additive model: `cost[n]` is what dropping pick `n`
    adds to the fit's cost; it goes where that is below `threshold`."""

    def removal(n, state):
        extra = cost[n](state)
        return Removal(extra < threshold, extra, f"{n}: {extra:g}", state - {n})

    return removal


def test_backward_step_drops_the_pick_a_later_one_made_redundant():
    """`a` was an imitation of `c`: beside `c` its removal costs nothing; `b` stays.
    The weakest goes first, and the others are tested again without it (`b`'s cost
    depends on whether `a` is there: it must not go with it)."""
    cost = {
        "a": lambda s: 0.1,
        "b": lambda s: 50.0 if "a" not in s else 0.5,  # weak only while a holds part of it
        "c": lambda s: 100.0,
    }
    survivors, state, reasons = backward_eliminate(
        ["a", "b", "c"], ["c"], frozenset({"a", "b", "c"}), _removal_by_cost(cost, 1.0)
    )
    assert survivors == ["b", "c"], reasons
    assert state == frozenset({"b", "c"})
    assert any("a removed" in r for r in reasons), reasons


def test_backward_step_keeps_every_pick_that_pays():
    cost = {n: (lambda s: 10.0) for n in "abc"}
    survivors, _, _ = backward_eliminate(
        ["a", "b", "c"], [], frozenset("abc"), _removal_by_cost(cost, 1.0)
    )
    assert survivors == ["a", "b", "c"]


def test_exchange_step_replaces_a_pick_its_alias_beats_in_the_final_fit():
    """Found early, `x` beat its alias `y` by a BIC of 3; in the final model `y` is
    lower by 5 (past the exchange's 2): `y` replaces `x`, and `x` becomes its alias.
    An alias that loses there by 4 stays an alias, measured against the new model."""
    part = {"x": 50.0, "y": 45.0, "z": 50.0, "w": 54.0}  # an additive BIC: x + z = 100

    def bic_of(picks):
        return sum(part[n] for n in picks)

    def swap(changes, state, picks):
        new = set(picks)
        for chosen, alt, _ in changes:
            new.discard(chosen)
            new.add(alt)
        return frozenset(new)

    def delta(other, state):
        return bic_of(other) - bic_of(state)

    start = frozenset({"x", "z"})
    found = [("x", "y", None, 3.0, None), ("z", "w", None, 4.0, None)]
    picks, state, settled, reasons, _ = exchange_aliases(found, ["x", "z"], start, swap, delta)
    assert sorted(picks) == ["y", "z"], reasons
    assert state == frozenset({"y", "z"})
    assert any("exchange: y in place of x" in r for r in reasons), reasons
    pairs = {(c, a): (f, d) for c, a, f, d in settled}
    assert pairs[("y", "x")][1] == pytest.approx(5.0)  # x is y's alias now
    # z's alias is measured again against the new model (w in place of z beside y).
    assert pairs[("z", "w")] == (frozenset({"y", "w"}), pytest.approx(4.0))


def test_exchange_step_keeps_picks_no_alias_beats():
    bic = {frozenset({"x"}): 100.0, frozenset({"y"}): 99.0}  # lower by 1 < 2: no evidence

    def swap(changes, state, picks):
        return frozenset({changes[0][1]})

    picks, state, settled, reasons, _ = exchange_aliases(
        [("x", "y", None, 3.0, None)],
        ["x"],
        frozenset({"x"}),
        swap,
        lambda o, s: bic[o] - bic[s],
    )
    assert picks == ["x"] and not reasons
    assert settled[0][3] == pytest.approx(-1.0)


# ---------------------------------------------------------------------------------
# The policy: one object, its rules checked where they enter
# ---------------------------------------------------------------------------------


def test_policy_refuses_values_that_break_its_rules():
    for bad in (
        dict(pass_over=0.9),
        dict(alias_share=1.5),
        dict(material_excess=-0.1),
        dict(small_start_steps=0),
        dict(search_limit=True),
        dict(pass_over=math.inf),
        dict(floor_factor=0.5),
        dict(near_top=1.2),
        dict(alias_bic=-1.0),
        dict(exchange_bic=math.nan),
        dict(joint_pairs=0),
        dict(more_modes=1.5),
        dict(line_alarm=0.0 - 1e-3),
    ):
        with pytest.raises(InvalidInput, match=next(iter(bad))):
            RefitPolicy(**bad)


def test_practical_significance_needs_both_shares():
    """A refit matters only where it removes a share of what is left above the floor
    *and* of the floor's own sum of squares: a rounding of an almost-explained model
    (0.02005 -> 0.02004 at a floor of 0.02: 20 % of the excess, 0.1 % of the floor) is
    negligible; so is 1 % of a large excess; a departure at 1.2x the floor is not."""
    p = RefitPolicy()
    assert "negligible" in p.negligible(0.02005, 0.02004, 0.02)
    assert "negligible" in p.negligible(0.1, 0.0995, 0.02)
    assert p.negligible(1.2 * 0.02, 0.0201, 0.02) is None
    # At or below the floor nothing is left to explain.
    assert "negligible" in p.negligible(0.0199, 0.0198, 0.02)
    assert RefitPolicy(material_excess=0, material_floor=0).negligible(0.1, 0.0995, 0.02) is None


# ---------------------------------------------------------------------------------
# Candidates: what differs is data on them, never a branch on a name
# ---------------------------------------------------------------------------------


def test_the_candidate_classes_are_abstract_declares_final_fills():
    with pytest.raises(TypeError):
        CandidateSpec("x", (), {}, {})  # abstract
    effect = EffectCandidate("coulomb_friction", ("T_c",), {"T_c": 0.0}, {"T_c": 0.1})
    departure = DepartureCandidate("c_s_e_o1", ("c_s_e_o1",), {}, {}, effect="gauge_calibration")
    order = ModelOrderCandidate("n_modes", (), {}, {})
    assert effect.holder() == "coulomb_friction" and departure.holder() == "gauge_calibration"
    assert order.structural() and not effect.structural() and not departure.structural()
    assert effect.switched_on({"T_c": 0.2}, {}) == {}
    assert departure.switched_on({"c_s_e_o1": 1.02}, {}) == {"c_s_e_o1": 1.02}


def test_a_nested_candidate_is_probed_until_its_family_is_selected():
    from fitting.loop._loop import BACKLASH, GEAR_COMPLIANCE

    assert GEAR_COMPLIANCE.carrier is BACKLASH and BACKLASH.parent == GEAR_COMPLIANCE.name
    probe = BACKLASH.probe_at(())
    assert probe and all(v != 0 for v in probe.values())
    assert GEAR_COMPLIANCE.probe_at(()) == probe
    for picked in (["gear_compliance"], ["backlash"]):
        assert BACKLASH.probe_at(picked) == {} and GEAR_COMPLIANCE.probe_at(picked) == {}
    assert BACKLASH.probe_at(["coulomb_friction"]) == probe


def _library_names() -> set[str]:
    import jslew

    return set(jslew.EFFECTS) | {
        "n_modes",
        "EI",
        "rho",
        "I_m",
        "c_p",
        "k_p",
        "k_1",
        "k_2",
        "k_3",
        "a",
        "delay",
        "slew_deg",
    }


def test_no_branch_on_a_candidates_name_in_the_loop():
    """No comparison (`==`, `!=`, `in`, `not in`) of anything with a candidate's name
    as a string constant, nor a dict keyed by one, in `fitting/loop`'s code (the
    separation sentences' table, `_selection.SIGNATURES`, is words for the report)."""
    names = _library_names()
    found = []
    for path in sorted(LOOP.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            consts = []
            for side in [node.left, *node.comparators]:
                if isinstance(side, ast.Constant):
                    consts.append(side.value)
                elif isinstance(side, (ast.Tuple, ast.List, ast.Set)):
                    consts += [e.value for e in side.elts if isinstance(e, ast.Constant)]
            hit = [c for c in consts if isinstance(c, str) and c in names]
            if hit:
                found.append(f"{path.name}:{node.lineno}: {hit}")
    assert not found, found

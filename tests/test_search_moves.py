"""The search's moves on virtual-lab data (issue 32): a forward step that names a
departure, the model order growing twice (and no further than the data carry modes),
and a failed parent refit leading to the joint refit of the nested candidate.

Short records (6 s at 40 Hz, the air slew of output feedback, 30 degrees, 0.5 %
noise), so that each loop is a few compiled programs; the loop is called with its
defaults but one start and no vacuum-from-air check: nothing the truth knows (no
`max_rounds`; the model order is the fit's own choice of a start, not the truth's).
The family's (`-m family`): each case compiles its own model orders.
"""

from __future__ import annotations

import dataclasses

import pytest

import fitting.loop._loop as L
import jslew
from fitting import close_loop

pytestmark = [pytest.mark.slow, pytest.mark.family]


def _lab(effects=(), n_modes=3, seed=11, parameters=None):
    experiments = tuple(
        jslew.LabExperiment(
            atmosphere=atm,
            controller="output_feedback",
            slew_deg=30.0,
            duration=6.0,
            rate=40.0,
            channels=("e_p", "e_o1", "e_o2", "e_a"),
        )
        for atm in ("air", "vacuum")
    )
    truth = jslew.LabTruth(
        effects=tuple(effects),
        parameters={"C_v": 2e-5, **(parameters or {})},
        n_modes=n_modes,
        drag="full",
    )
    run = jslew.lab_traces(
        experiments, truth, noise=jslew.LabNoise(relative=0.005), seed=seed, rtol=1e-10
    )
    traces = list(run.traces.values())
    return traces, jslew.error_figure(traces, list(run.clean.values()))


def _loop(traces, n_modes=3, **kw):
    return close_loop(traces, n_modes=n_modes, starts=1, vacuum_from_air=False, **kw)


def test_the_model_order_grows_twice_and_stops_where_the_records_resolve_no_more():
    """A 4-mode truth against a 2-mode fit: the model order grows to 3 and then to 4
    in two rounds, neither counted as a pick; the fifth mode (near 22 Hz) lies above
    the records' 20 Hz Nyquist frequency, where the spectrum cannot place it: it is
    tried by simulating the current estimate with 5 modes, and not refitted (the truth
    has none)."""
    traces, floor = _lab(n_modes=4)
    res = _loop(traces, n_modes=2)
    grown = [r.chosen for r in res.rounds if r.chosen == "n_modes"]
    assert len(grown) >= 2, [r.reasons for r in res.rounds]
    assert res.final.context.problem.n_modes == 4, [r.reasons for r in res.rounds]
    last = [c for c in res.rounds[-1].candidates if c.effect == "n_modes"]
    assert last and "Nyquist" in last[0].decision, [c.decision for c in last]
    assert last[0].refit is None and "simulated with 5 modes" in last[0].decision, last[0]
    assert res.final.error <= 1.5 * floor, (res.final.error, floor)
    assert not any("limit" in w for w in res.warnings), res.warnings


def test_a_failed_parent_refit_leads_to_the_joint_refit_of_the_nested_candidate(monkeypatch):
    """Backlash data: where gear compliance's refit alone does not converge (made so
    here: its refits get one step), backlash is refitted jointly with it, every
    parameter of the larger law free, and kept (the forward step names it)."""
    traces, floor = _lab([jslew.make_effect("backlash", b=2e-3, **{"1/k_g": 3e-4, "c_g": 2.0})])
    original = L._refit_candidate

    def failing_parent(comp, current, spec, score, values, options, policy=L.DEFAULT_POLICY, **kw):
        if spec is L.GEAR_COMPLIANCE:
            options = dataclasses.replace(options, max_steps=1)
        return original(comp, current, spec, score, values, options, policy, **kw)

    monkeypatch.setattr(L, "_refit_candidate", failing_parent)
    res = _loop(traces)
    rows = {c.effect: c for c in res.rounds[0].candidates}
    assert rows["gear_compliance"].error_if_added_method == "refit did not converge", rows
    assert "jointly with gear_compliance" in rows["backlash"].error_if_added_method, rows[
        "backlash"
    ].decision
    assert "backlash" in res.selected, [r.reasons for r in res.rounds]
    assert not any(u.startswith("backlash") for u in res.unestablished), res.unestablished

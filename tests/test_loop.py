"""Close the loop on data holding an effect the data do not declare (issue 5).

Each case: virtual-lab traces (truth: 3 modes, `full` drag, C_v = 2e-5, 0.5 % noise,
10 s at 40 Hz, air and vacuum) holding one section 7 effect; the loop, on a 3-mode
model, must select that effect and no other, bring the error to within 1.5x the noise
floor (the error of the noise-free truth against the noisy data) from at least 3x it,
and recover C1 and C_v within 10 %. A control with no effect selects nothing. The
fit model has the truth's modes: with one fewer, the truncation error alone is above
the floor (2.2x, a 3-mode fit of a 4-mode truth, measured), so no effect could pass;
3 rather than 4 because the fourth mode doubles the solver's steps (265 against 521
accepted steps of a 10 s air slew at the loop's rtol 1e-6) and so the cases' time,
and it is the order of the realistic cases (`benchmarks/realistic.py`) and of
`tests/test_departures.py`. The magnitudes are
chosen so that each effect is visible (error before >= 3x the floor, asserted) yet
physical: a mesh compliance that lowers the first mode a few per cent, a gap of 0.1
degree, friction of a few per cent of the stall torque, a 0.4 V dead zone, the
potential-flow added mass of Table 1's panel, 4 mV offsets, and five times Table 1's
inductance. Every case has the same trace shapes and the same composite fit model,
so the compiled programs are shared by all of them.
"""

import numpy as np
import pytest

import jslew
from fitting import close_loop
from fitting.loop._loop import SOLVE_OPTIONS
from tests.helpers import EXAMPLES

TRUTH_C_V = 2e-5


def experiments(controller="output_feedback"):
    """The cases' records: air and vacuum, a 30 degree slew of `controller`."""
    return tuple(
        jslew.LabExperiment(
            atmosphere=atm,
            controller=controller,
            slew_deg=30.0,
            duration=10.0,
            rate=40.0,
            channels=("e_p", "e_o1", "e_o2", "e_a"),
        )
        for atm in ("air", "vacuum")
    )


N_MODES = 3

CASES = {  # the longest first (see conftest.py)
    "backlash": {"b": 2e-3, "1/k_g": 3e-4, "c_g": 2.0},
    "gear_compliance": {"1/k_g": 7e-4, "c_g": 2.0},
    "coulomb_friction": {"T_c": 3.0},
    "motor_deadband": {"e_0": 0.4},
    "added_mass": {"mu_a": 0.37},
    "sensor_offset": {"offset_e_p": 0.004, "offset_e_o1": 0.004},
    "motor_inductance": {"L_a": 0.05},
}


def lab(
    effects,
    seed=1,
    parameters=None,
    small_products=None,
    rtol=1e-9,
    n_modes=N_MODES,
    drag="full",
    controller="output_feedback",
):
    truth = jslew.LabTruth(
        effects=tuple(effects),
        parameters={"C_v": TRUTH_C_V, **(parameters or {})},
        n_modes=n_modes,
        drag=drag,
    )
    run = jslew.lab_traces(
        experiments(controller),
        truth,
        noise=jslew.LabNoise(relative=0.005),
        seed=seed,
        rtol=rtol,
        atol=rtol * 1e-2,
        small_products=small_products,
    )
    traces = list(run.traces.values())
    floor = jslew.error_figure(traces, list(run.clean.values()))
    return traces, floor


def loop(traces, drag="full", workers=None):
    return close_loop(
        traces,
        n_modes=N_MODES,
        drag=drag,
        max_rounds=2,
        starts=1,
        vacuum_from_air=False,
        workers=workers,
    )


def check_recovered(res, floor, effect):
    why = [r.reasons for r in res.rounds]
    assert res.selected == ((effect,) if effect else ()), why
    if effect:
        assert res.baseline.error >= 3 * floor, (res.baseline.error, floor)
    assert res.final.error <= 1.5 * floor, (res.final.error, floor)
    # The loop's own floor (from its final residual) is the true one.
    assert abs(res.noise_floor / floor - 1) < 0.15, (res.noise_floor, floor)
    assert res.explained, res.verdict
    assert abs(res.final.values["C1"] / 2.78 - 1) < 0.10, res.final.values
    assert abs(res.final.values["C_v"] / TRUTH_C_V - 1) < 0.10, res.final.values


#: The data of a case made another way than the lab's default: the backlash case on
#: data moved by rounding (`"dot"` products, the lab's rtol 1e-10, another seed). The
#: gap's score at its non-smooth null must not depend on rounding;
#: `tests/test_nonsmooth_scores.py` checks that decision on the default products and
#: four other variants, so the whole loop runs once, on this one.
DATA = {"backlash": dict(seed=4, small_products="dot", rtol=1e-10)}


#: The README's command runs the loop once per behaviour: a smooth effect, a
#: non-smooth law and the no-effect control; the other effects are the family's
#: (`python -m pytest -q -m family`, which CI runs too).
EVERY_RUN = ("gear_compliance", "coulomb_friction", None)


@pytest.mark.slow
@pytest.mark.parametrize(
    "effect",
    [e if e in EVERY_RUN else pytest.param(e, marks=pytest.mark.family) for e in [*CASES, None]],
)
def test_loop_finds_the_undeclared_effect(effect):
    effects = [jslew.make_effect(effect, **CASES[effect])] if effect else []
    traces, floor = lab(effects, **DATA.get(effect, {}))
    res = loop(traces)
    check_recovered(res, floor, effect)
    # The loop simulates at its own settings where the caller gives none.
    cfg = res.problem_config
    assert (cfg["rtol"], cfg["atol"]) == (SOLVE_OPTIONS.rtol, SOLVE_OPTIONS.atol), cfg
    if effect == "backlash":  # refitted from both starts, the report says which won
        method = next(
            c.error_if_added_method
            for r in res.rounds
            for c in r.candidates
            if c.effect == "backlash" and c.refit is not None
        )
        assert "probe mesh" in method and "gear_compliance's estimate" in method, method
    if effect == "motor_inductance":  # the alias check's mesh damping runs to its bound
        gc = next(
            c
            for r in res.rounds
            for c in r.candidates
            if c.effect == "gear_compliance" and c.refit is not None
        )
        assert not gc.refit.converged and gc.refit.iterations < 60, gc.decision
        assert "ended at a bound: c_g (at its upper bound 150)" in gc.decision, gc.decision
    for name, value in CASES.get(effect, {}).items():
        if name.startswith("offset_") or name == "c_g":
            continue  # a fraction of the floor / weakly determined
        assert abs(res.final.values[name] / value - 1) < 0.2, (name, res.final.values)


@pytest.mark.slow
def test_loop_finds_bending_drag_for_a_reduced_drag_model():
    """The truth's drag is `full`; a `reduced` fit model lacks the bending velocity in
    the quadratic drag: `bending_drag` (kappa = 1 is `full`) is what it misses. The
    reduced baseline puts the drag in C2 and takes C1 negative; the loop must still
    find kappa and restore C1."""
    traces, floor = lab([])
    res = loop(traces, drag="reduced")
    assert res.baseline.values["C1"] < 0  # the reduced model's failure, as measured
    check_recovered(res, floor, "bending_drag")
    assert abs(res.final.values["kappa"] - 1) < 0.1, res.final.values


@pytest.mark.slow
def test_a_baseline_whose_linear_drag_runs_to_zero_is_refitted_signed():
    """Air data with no linear drag (C1 = 0, the quadratic C2 of `full` drag at 0 too):
    C1's log coordinate has no minimum, so Levenberg-Marquardt runs it towards 0 and
    the baseline does not converge (a tip mass under torque shaping does the same with
    C1 > 0 in the truth). The loop refits the baseline with C1 signed, says so, and
    goes on: here with nothing to find, C1 at its truth within its standard errors."""
    traces, floor = lab([], parameters={"C1": 0.0})
    res = close_loop(traces, n_modes=N_MODES, max_rounds=1, starts=1, vacuum_from_air=False)
    assert any("refitted with C1 signed" in w for w in res.warnings), res.warnings
    assert res.baseline.converged
    c1, se = res.baseline.values["C1"], res.baseline.stderr["C1"]
    assert abs(c1) < 4 * se, (c1, se)
    assert res.selected == (), [r.reasons for r in res.rounds]
    assert res.final.error <= 1.5 * floor and res.explained, res.verdict


@pytest.mark.slow
def test_effect_outside_the_library_is_not_a_confident_wrong_answer():
    """Air drag that ignores the panel's bending velocity (the `reduced` law in the
    truth) against a `full` fit model: no candidate of a `full` model changes the drag
    law (`bending_drag` is offered to `reduced` models, whose law lacks the term), so
    the data must come out as unexplained, with the residual's signature, and any
    effect selected labelled the library's best imitation. (A heavier panel, rho +
    15 %, this test's truth before the section 7a departures joined the library, is
    inside it now: on these data the loop selects `rho` and ends at the floor.)"""
    traces, floor = lab([], seed=3, drag="reduced")
    # One round, the two best candidates refitted: every candidate is significant
    # here and none reaches the floor, so refitting all would only cost time.
    res = close_loop(
        traces, n_modes=N_MODES, max_rounds=1, starts=1, refit_top=2, vacuum_from_air=False
    )
    assert not res.explained
    assert res.final.error > 1.5 * floor
    assert res.verdict_label == "unexplained"
    assert res.verdict.startswith("unexplained") and "does not explain" in res.verdict
    if res.selected:  # labelled an imitation, not a finding
        assert "an imitation, not a finding" in res.verdict
        assert res.best_imitation["effects"] == list(res.selected)
    assert res.signature["channels"] and res.signature["words"]
    assert np.isfinite(res.noise_floor)


def test_noise_floor_is_the_white_level_of_the_residual_despite_lines_and_drift():
    """The median of the residual's periodogram ignores a misfit's spectral lines and
    low-frequency drift: the estimate is the white noise's error figure (property of
    `fitting.loop._loop.noise_floor`, on synthetic residuals of known level)."""
    from types import SimpleNamespace

    from fitting.loop._loop import noise_floor

    rng = np.random.default_rng(0)
    t = np.arange(2000) / 40.0
    experiments, ratios = [], []
    for sigma, amp in ((0.01, 0.05), (0.003, 0.02)):
        y = np.sin(2 * np.pi * 0.4 * t) * np.exp(-0.1 * t)
        misfit = amp * (np.sin(2 * np.pi * 2.6 * t) + np.sin(2 * np.pi * 7.3 * t) + 0.02 * t)
        measured = y + sigma * rng.standard_normal(t.size)
        experiments.append(
            SimpleNamespace(
                held_out=False,
                experiment=None,
                measured=SimpleNamespace(t=t, channels={"e_o1": measured}),
                model=SimpleNamespace(channels={"e_o1": y + misfit}),
            )
        )
        ratios.append(sigma**2 / np.var(measured))
    truth = np.sqrt(np.mean(ratios))
    estimate = noise_floor(SimpleNamespace(experiments=experiments))
    assert abs(estimate / truth - 1) < 0.1, (estimate, truth)
    # The misfit is large: the residual's plain rms is far above the floor.
    assert (
        np.std(experiments[0].model.channels["e_o1"] - experiments[0].measured.channels["e_o1"])
        > 3 * 0.01
    )


def test_solver_settings_given_twice_that_disagree_are_refused():
    """`close_loop`'s `rtol` and `options.rtol` are one setting: two different values are
    one clear refusal naming both, before anything is fitted."""
    traces = [jslew.read_trace(EXAMPLES / f) for f in ("air.csv", "vacuum.csv")]
    with pytest.raises(jslew.InvalidInput, match="rtol = 1e-07 and options.rtol = 1e-06"):
        close_loop(traces, options=jslew.SolveOptions(rtol=1e-6), rtol=1e-7)

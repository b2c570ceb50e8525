"""Tests of the modal calibration (issue 4, item 6): the trace-fitting machinery on
closed-loop frequencies and damping (no ODE: cheap to compile)."""

import math

import numpy as np
import pytest

import fitting
import jslew

FREE = ("EI", "rho", "1/k_g")


def _targets_from(model_values, effects, controllers=("output_feedback", "torque_shaping")):
    out = []
    for ctrl in controllers:
        m = jslew.set_parameters(jslew.paper("vacuum", ctrl, effects=effects), model_values)
        for mode in jslew.modal_table(m).modes[:2]:
            out.append(
                fitting.ModalTarget(ctrl, "vacuum", mode.mode, mode.frequency_hz, mode.damping_pct)
            )
    return out


def test_modal_recovery_noise_free():
    truth = {"EI": 400.0, "rho": 3.5, "1/k_g": 3e-3}
    effects = (jslew.GearCompliance(),)
    problem = fitting.ModalProblem(_targets_from(truth, effects), FREE, effects=effects)
    fit = fitting.fit_modal(problem)
    assert fit.result.converged
    for n, v in truth.items():
        assert fit.result.values[n] == pytest.approx(v, rel=1e-6)
    for target, (f, d) in zip(problem.targets, fit.fitted, strict=True):
        assert f == pytest.approx(target.frequency_hz, rel=1e-8)
        assert d == pytest.approx(target.damping_pct, abs=1e-6)
    # The same profile machinery as trace fits: on exact data the profile rises on both
    # sides of the truth.
    prof = fitting.profile(fit.result, "EI", values=[380.0, 390.0, 410.0, 420.0])
    assert prof.converged.all()
    np.testing.assert_allclose(prof.values, [380.0, 390.0, 410.0, 420.0], rtol=1e-6)
    assert np.all(prof.cost > 1e3 * fit.result.cost)
    assert prof.cost[0] > prof.cost[1] and prof.cost[3] > prof.cost[2]


def test_modal_unidentifiable_flagged():
    # Modal figures see k_t and R_a only as k_t / R_a.
    targets = _targets_from({}, (), controllers=("output_feedback",))
    problem = fitting.ModalProblem(targets, [fitting.FreeParameter("k_t", initial=0.04), "R_a"])
    fit = fitting.fit_modal(problem, starts=2)
    assert any("k_t * R_a" in w for w in fit.result.warnings), fit.result.warnings
    assert fit.result.values["k_t"] / fit.result.values["R_a"] == pytest.approx(
        0.0297 / 4.1, rel=1e-5
    )


def test_table3_calibration():
    fit = fitting.calibrate_table3()
    r = fit.result
    assert r.converged
    rows = fit.rows()
    assert len(rows) == 4 and {row["mode"] for row in rows} == {1, 2}
    # The literal preset's first mode is far above the measured one, its second close.
    preset = {(row["controller"], row["mode"]): row["preset"] for row in rows}
    assert preset[("output_feedback", 1)][0] == pytest.approx(0.378, abs=2e-3)
    assert preset[("output_feedback", 2)][0] == pytest.approx(2.404, abs=2e-3)
    # A root compliance brings both modes near the experiment.
    for row in rows:
        f_meas, f_fit = row["measured"][0], row["fitted"][0]
        assert abs(f_fit / f_meas - 1) < 0.1, row
    assert r.error < r.error_before
    assert math.isfinite(r.stderr["1/k_g"]) and r.values["1/k_g"] > 0
    assert "controller" in fit.table()
    d = fit.to_dict()
    assert d["rows"][0]["measured"] == [0.27, 8.6]
    with pytest.raises(ValueError, match="no 'analysis' rows"):
        fitting.table3_targets("analysis", "vacuum", modes=(4,))


def test_modal_bad_input():
    with pytest.raises(ValueError, match="unknown"):
        fitting.ModalTarget("pid", "vacuum", 1, 0.3, 5.0)
    with pytest.raises(ValueError, match="must be > 0"):
        fitting.ModalTarget("output_feedback", "vacuum", 1, -0.3, 5.0)
    t = [fitting.ModalTarget("output_feedback", "vacuum", 1, 0.3, 5.0)]
    with pytest.raises(ValueError, match="does not exist"):
        fitting.ModalProblem(t, ["EJ"])
    with pytest.raises(ValueError, match="cannot determine 3"):
        fitting.ModalProblem(t[:1] * 1, ["EI", "rho", "k_p"])
    assert np.isfinite(fitting.ModalProblem(t, ["EI"]).initial).all()

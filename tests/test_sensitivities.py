"""The fits' Jacobian: forward sensitivities integrated with the states
(`jslew.internal.lockstep`) against `jax.jacfwd` through diffrax (`diffrax.ForwardMode`) of
the same residuals, and the solver's stopping rule.

Short traces (3 s at 20 Hz) and two modes keep the four compilations cheap.
"""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import fitting
import jslew
from fitting.optimisation._layout import score_columns, score_jacobian, score_residuals
from fitting.optimisation._optimise import StepStopped, make_solver, run_starts

KW = dict(n_modes=2, rtol=1e-8, atol=1e-10, max_ode_steps=4096)


def _traces(controller, effects=(), parameters=None):
    experiments = [
        jslew.LabExperiment(
            atmosphere=atm, controller=controller, slew_deg=30.0, duration=3.0, rate=20.0
        )
        for atm in ("air", "vacuum")
    ]
    truth = jslew.LabTruth(parameters=parameters or {"C_v": 2e-5}, n_modes=2, effects=effects)
    run = jslew.lab_traces(experiments, truth, noise=jslew.LabNoise(relative=0.005), seed=3)
    return list(run.traces.values())


def _jacobians(problem, values):
    layout = problem.layout()
    u = jnp.asarray(problem.coordinates(values))
    ref = jax.jit(lambda v, lay: jax.jacfwd(lambda w: score_residuals(w, lay)[0])(v))(u, layout)
    r0, _ = jax.jit(score_residuals)(u, layout)
    r, jac, aux = jax.jit(score_jacobian)(u, layout)
    return np.asarray(r0), np.asarray(ref), np.asarray(r), np.asarray(jac), aux


def test_sensitivities_agree_with_jacfwd_through_diffrax():
    """Air + vacuum stacked in one lockstep group, output feedback, C1 (air only), C2
    and C_v (shared), away from the data's parameters: the same steps, so the same
    residuals and the same derivative of the discrete solution."""
    problem = fitting.Problem(_traces("output_feedback"), ("C1", "C2", "C_v"), **KW)
    assert len(problem.layout().groups) == 1
    r0, ref, r, jac, aux = _jacobians(problem, {"C1": 2.2, "C2": 0.3, "C_v": 4e-5})
    assert np.all(np.asarray(aux["status"]) == 0)
    np.testing.assert_array_equal(r, r0)
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(scale > 0)  # every column is felt
    assert np.max(np.abs(jac - ref) / scale) < 1e-10
    # C1 does not act in vacuum: its column is exactly 0 on the vacuum rows.
    rows = fitting.optimisation._fit.experiment_rows(problem.layout(), 1)
    assert np.all(jac[rows, 0] == 0.0)


def test_sensitivities_with_effect_and_controller_states():
    """Torque shaping (a controller state) and a compliant gear mesh (two effect
    states), with the mesh compliance free."""
    effects = (jslew.make_effect("gear_compliance"),)
    params = {"C_v": 2e-5, "1/k_g": 7e-4, "c_g": 2.0}
    traces = _traces("torque_shaping", effects, params)
    problem = fitting.Problem(
        traces,
        ("C1", "C_v", "1/k_g"),
        effects=effects,
        fixed={"c_g": 2.0},
        **KW,
    )
    _, ref, r, jac, aux = _jacobians(problem, {"C1": 2.5, "C_v": 3e-5, "1/k_g": 5e-4})
    assert np.all(np.asarray(aux["status"]) == 0)
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(scale > 0)
    assert np.max(np.abs(jac - ref) / scale) < 1e-10


def test_a_jacobians_chosen_columns_are_its_columns():
    """`score_columns` (the score tests' probes, `fitting.loop._loop._score_all`): with
    one-hot rows picking columns 2 and 0 and a zero row padding the width, the same
    residuals, the picked columns of `score_jacobian` to rounding (its steps are the
    states' alone) and an exact zero column for the padding."""
    effects = (jslew.make_effect("gear_compliance"),)
    params = {"C_v": 2e-5, "1/k_g": 7e-4, "c_g": 2.0}
    problem = fitting.Problem(
        _traces("torque_shaping", effects, params),
        ("C1", "C_v", "1/k_g"),
        effects=effects,
        fixed={"c_g": 2.0},
        **KW,
    )
    layout = problem.layout()
    u = jnp.asarray(problem.coordinates({"C1": 2.5, "C_v": 3e-5, "1/k_g": 5e-4}))
    r, jac, _ = jax.jit(score_jacobian)(u, layout)
    basis = np.zeros((3, 3))
    basis[0, 2] = basis[1, 0] = 1.0
    rc, cols, aux = jax.jit(score_columns)(u, jnp.asarray(basis), layout)
    assert np.all(np.asarray(aux["status"]) == 0)
    jac, cols = np.asarray(jac), np.asarray(cols)
    np.testing.assert_allclose(np.asarray(rc), np.asarray(r), rtol=0, atol=1e-13)
    scale = np.max(np.abs(jac), axis=0)
    assert np.max(np.abs(cols[:, 0] - jac[:, 2])) < 1e-10 * scale[2]
    assert np.max(np.abs(cols[:, 1] - jac[:, 0])) < 1e-10 * scale[0]
    assert np.all(cols[:, 2] == 0.0)


def test_stopping_rule_ends_the_rejected_step_tail():
    """At the minimum the residuals of an adaptive solve move in their last digits, so
    optimistix's test on every residual can fail while the trust region shrinks; the
    step test stops there at the same estimate, in no more steps (measured: 7 steps
    where optimistix's own rule takes 13)."""
    problem = fitting.Problem(_traces("output_feedback"), ("C1", "C_v"), **KW)
    layout = problem.layout()
    u0 = problem.coordinates({"C1": 2.0, "C_v": 1e-5})[None]

    plain = run_starts(
        score_residuals,
        fitting.optimisation._layout.row_scale,
        optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10),
        u0,
        layout,
        100,
    )
    ours = run_starts(
        score_residuals,
        fitting.optimisation._layout.row_scale,
        StepStopped(optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10)),
        u0,
        layout,
        100,
    )
    assert plain.ok and ours.ok
    assert ours.steps[0] <= plain.steps[0]
    np.testing.assert_allclose(ours.u[0], plain.u[0], rtol=0, atol=1e-7)
    assert ours.cost[0] == pytest.approx(plain.cost[0], rel=1e-10)


@pytest.mark.parametrize("name", ["gauss_newton", "dogleg", "bfgs"])
def test_other_solvers_by_name_reach_the_same_estimate(name):
    """Every solver `fitting.fit` takes by name finds Levenberg-Marquardt's estimate;
    the Gauss-Newton-type ones carry the step stopping rule, the minimiser evaluates
    its start on its own (`fitting.optimisation._optimise.multistart`)."""
    problem = fitting.Problem(_traces("output_feedback"), ("C1", "C_v"), **KW)
    lm = fitting.fit(problem, starts=1)
    other = fitting.fit(problem, starts=1, solver=name, max_steps=200)
    assert lm.converged and other.converged, other.status
    assert other.solver == name and lm.solver == "levenberg_marquardt"
    assert isinstance(make_solver(name), StepStopped) == (name != "bfgs")
    for n in lm.names:
        assert other.values[n] == pytest.approx(lm.values[n], rel=1e-5), (n, other.values)
    assert other.error_before == pytest.approx(lm.error_before, rel=1e-9)


def test_lockstep_invalid_member_fails_but_a_signed_coordinate_may_cross_its_bound():
    """Issue 12 item 3: the fits' lockstep gives a member whose parameters break a
    physical rule the status `invalid_parameter` (a failed trial point); a fit's signed
    coordinate (`C_v` in the loop's baseline) keeps only its finiteness."""
    from jslew.internal import lockstep

    base = jslew.paper("air", n_modes=2)
    ts = jnp.linspace(0.0, 2.0, 21)
    ei = jnp.array([float(base.panel.EI), -1.0])

    def setup(u):
        return jax.vmap(lambda e: jslew.set_parameters(base, {"EI": e, "C_v": u[0]}))(ei)

    @jax.jit
    def status(u):
        options = jslew.SolveOptions(rtol=1e-8, atol=1e-10, max_steps=16_384)
        out = lockstep(setup, u, ts, jnp.full(2, 30.0), options, signed=("C_v",))
        return out.outputs, out.status

    outputs, codes = status(jnp.array([-1e-7]))
    assert [jslew.STATUS[int(c)] for c in codes] == ["ok", "invalid_parameter"]
    assert np.all(np.isfinite(outputs["e_o1"][0])) and np.all(np.isnan(outputs["e_o1"][1]))
    _, codes = status(jnp.array([jnp.nan]))  # a signed coordinate must still be finite
    assert [jslew.STATUS[int(c)] for c in codes] == ["invalid_parameter"] * 2

"""Simulation: physics, convergence, derivatives, vmap, failure status (issue 2)."""

import dataclasses
import re

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jslew
from benchmarks import numpy_model
from tests.helpers import TS_SHORT, model, sim

TS20 = np.linspace(0.0, 20.0, 401)  # 20 s at 20 Hz


def test_matches_independent_numpy_model():
    s = sim(model("air", "output_feedback"), TS20, rtol=1e-10, atol=1e-12)
    ref = numpy_model.build(3, "air", "output_feedback", "full")
    _, out, _, _ = numpy_model.simulate(ref, t_end=20.0, rate=20.0, rtol=1e-11, atol=1e-13)
    for k in ("e_p", "e_o1", "e_o2", "e_o3", "e_a"):
        scale = np.max(np.abs(out[k]))
        assert np.max(np.abs(np.asarray(s.outputs[k]) - out[k])) < 1e-7 * scale, k


def test_initial_condition_and_recorded_command():
    s = sim(model("air", "output_feedback"), TS_SHORT)
    assert np.isclose(s.outputs["e_p"][0], -0.17 * np.pi / 6)
    assert np.isclose(s.outputs["e_a"][0], -43.48 * 0.17 * (-np.pi / 6))  # 3.870 V
    s = sim(model("air", "torque_shaping"), TS_SHORT)
    assert s.outputs["e_a"][0] == 0.0  # eq. 22: e_a(0) = 0


def test_energy_conserved_without_control_or_damping():
    """Vacuum, no motor torque or back-EMF (k_t = 0), no C_v: T + V is constant."""
    m = jslew.set_parameters(model("vacuum", "output_feedback"), {"k_t": 0.0})
    y0 = jslew.initial_state(m, 0.0)
    y0["w"] = y0["w"].at[1].set(0.05).at[2].set(-0.01)
    y0["w_dot"] = y0["w_dot"].at[0].set(0.2)
    ts = np.linspace(0, 10, 201)
    s = jslew.simulate(m, ts, rtol=1e-11, atol=1e-13, y0=y0)
    sys = jslew.assemble(m)
    energy = np.asarray(jax.vmap(lambda y: jslew.mechanical_energy(sys, y))(s.states))
    assert energy[0] > 0
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-8
    # ...and C_v dissipates it.
    m2 = jslew.set_parameters(m, {"C_v": 1e-4})
    s2 = jslew.simulate(m2, ts, rtol=1e-11, atol=1e-13, y0=y0)
    e2 = np.asarray(jax.vmap(lambda y: jslew.mechanical_energy(sys, y))(s2.states))
    assert np.all(np.diff(e2) <= 1e-12 * e2[0]) and e2[-1] < 0.9 * e2[0]


def test_convergence_in_solver_tolerance():
    m = model("air", "output_feedback")
    ref = np.asarray(sim(m, TS_SHORT, rtol=1e-12, atol=1e-14).outputs["e_o1"])
    rtols = [1e-5, 1e-7, 1e-9]
    errs = [
        np.max(np.abs(np.asarray(sim(m, TS_SHORT, rtol=r, atol=r * 1e-2).outputs["e_o1"]) - ref))
        for r in rtols
    ]
    assert errs[0] > errs[1] > errs[2]
    slope = np.polyfit(np.log(rtols), np.log(errs), 1)[0]
    assert 0.5 < slope < 1.5, (errs, slope)


def test_full_drag_quadrature_converges_across_the_kink():
    m = model("air", "output_feedback")
    w_dot = jnp.array([0.1, 0.0, 0.0, 0.0]).at[1].set(-0.3)  # v changes sign on the span

    def force(panels):
        mm = dataclasses.replace(m, drag_quadrature=(int(panels), 4))
        return np.asarray(jslew.drag_force(jslew.assemble(mm), w_dot))

    ref = force(800)
    hs = np.array([6, 12, 24, 48])
    errs = np.array([np.max(np.abs(force(p) - ref)) for p in hs])
    assert np.all(np.diff(errs) < 0)
    slope = np.polyfit(np.log(1 / hs), np.log(errs), 1)[0]
    assert slope > 2.0, (errs, slope)
    # the default rule is converged far below the drag's own size
    assert np.max(np.abs(force(m.drag_quadrature[0]) - ref)) < 1e-5 * np.max(np.abs(ref))


def test_reduced_equals_full_when_bending_velocity_is_negligible():
    """x theta_dot >> y_dot: the two drag models agree, and the gap grows with y_dot."""
    full = jslew.assemble(model("air", drag="full"))
    red = jslew.assemble(model("air", drag="reduced"))
    gaps = []
    for ratio in (0.0, 1e-3, 1e-2, 1e-1):
        w_dot = jnp.array([0.2, 0.2 * 3.9 * ratio / 2, 0.0, 0.0])
        f, r = jslew.drag_force(full, w_dot), jslew.drag_force(red, w_dot)
        gaps.append(float(jnp.max(jnp.abs(f - r)) / jnp.max(jnp.abs(r))))
    assert gaps[0] < 1e-10  # rounding: both integrate x^3 exactly
    assert gaps[1] < 3e-3 and gaps[1] < gaps[2] < gaps[3]


def test_reduced_drag_fails_for_output_feedback_slew():
    """MODEL-SPEC section 2: strain channels differ ~75 % (output feedback) but
    ~4 % with torque shaping. Measured here as the section 9 error figure."""
    figures = {}
    for ctrl in ("output_feedback", "torque_shaping"):
        f = sim(model("air", ctrl, drag="full"), TS20)
        r = sim(model("air", ctrl, drag="reduced"), TS20)
        figures[ctrl] = np.sqrt(
            np.mean(
                [
                    (np.sqrt(np.mean((r.outputs[c] - f.outputs[c]) ** 2)) / np.std(f.outputs[c]))
                    ** 2
                    for c in ("e_o1", "e_o2")
                ]
            )
        )
    assert 0.6 < figures["output_feedback"] < 0.9
    assert figures["torque_shaping"] < 0.08


def _settling(ts, e):
    e = np.abs(np.asarray(e))
    above = np.nonzero(e > 0.05 * e.max())[0]
    return ts[above[-1]]


def test_air_settles_faster_than_vacuum_with_output_feedback():
    """The paper's observation (its Fig. 2): the time to damp is shorter in air."""
    air = _settling(TS20, sim(model("air"), TS20).outputs["e_o1"])
    vac = _settling(TS20, sim(model("vacuum"), TS20).outputs["e_o1"])
    assert air < 0.75 * vac, (air, vac)


NAMES = ("C1", "C_v", "EI")
X0 = np.array([2.78, 2e-5, 328.3])


def _summary(values, adjoint):
    base = model("air", "output_feedback")
    m = jslew.set_parameters(base, dict(zip(NAMES, values, strict=True)))
    s = jslew.simulate(m, TS_SHORT, rtol=1e-11, atol=1e-13, adjoint=adjoint)
    return jnp.sum(s.outputs["e_o1"] ** 2) + jnp.sum(s.outputs["e_p"] ** 2)


@pytest.fixture(scope="module")
def derivatives():
    x = jnp.asarray(X0)
    fwd = eqx.filter_jit(jax.jacfwd(lambda v: _summary(v, diffrax.ForwardMode())))(x)
    rev = eqx.filter_jit(jax.grad(lambda v: _summary(v, None)))(x)
    f = eqx.filter_jit(lambda v: _summary(v, None))
    # Central differences; step ~ cbrt(eps) * scale balances truncation against the
    # adaptive solver's tolerance-level noise.
    fd = []
    for i in range(len(NAMES)):
        h = 6e-6 * abs(X0[i])
        e = np.zeros(len(NAMES))
        e[i] = h
        fd.append((float(f(x + e)) - float(f(x - e))) / (2 * h))
    return np.asarray(fwd), np.asarray(rev), np.asarray(fd)


def test_forward_and_reverse_mode_agree(derivatives):
    fwd, rev, _ = derivatives
    assert np.allclose(fwd, rev, rtol=1e-6)


def test_gradients_match_central_differences(derivatives):
    fwd, rev, fd = derivatives
    assert np.all(fd != 0)
    assert np.allclose(fwd, fd, rtol=2e-4), (fwd, fd)
    assert np.allclose(rev, fd, rtol=2e-4), (rev, fd)


def test_vmap_equals_loop():
    base = model("air", "output_feedback")
    c1 = jnp.array([1.5, 2.78, 4.0])
    cv = jnp.array([0.0, 1e-5, 5e-5])

    def one(a, b):
        return sim(jslew.set_parameters(base, {"C1": a, "C_v": b}), TS_SHORT)

    batched = eqx.filter_jit(jax.vmap(one))(c1, cv)
    for i in range(3):
        single = one(c1[i], cv[i])
        for k in single.outputs:
            assert np.allclose(batched.outputs[k][i], single.outputs[k], rtol=1e-10, atol=1e-13)
    assert np.all(np.asarray(batched.status) == 0)


def test_failed_solve_raises_eagerly_and_is_a_status_under_vmap():
    m = model("air", "output_feedback")
    with pytest.raises(Exception, match="max_steps"):
        jslew.simulate(m, TS_SHORT, max_steps=10)
    # Inside the caller's jit the status is not known on the host: the solve raises.
    with pytest.raises(Exception, match="jslew.simulate: the solver reached max_steps"):
        eqx.filter_jit(lambda mm: jslew.simulate(mm, TS_SHORT, max_steps=10).outputs)(m)
    # An unstable loop (positive angle feedback) diverges: a status, never silent NaN.
    base = model("vacuum", "output_feedback")
    kp = jnp.array([-43.48, 4000.0])

    def one(k):
        mm = jslew.set_parameters(base, {"k_p": k})
        return jslew.simulate(mm, TS_SHORT, throw=False, divergence_bound=1e3)

    out = jax.vmap(one)(kp)
    status = np.asarray(out.status)
    assert status[0] == 0 and jslew.STATUS[status[1]] == "diverged"
    assert np.all(np.isfinite(out.outputs["e_o1"][0]))
    assert np.all(np.isnan(out.outputs["e_o1"][1]))
    with pytest.raises(Exception, match="diverged"):
        one_eager = jslew.set_parameters(base, {"k_p": 4000.0})
        jslew.simulate(one_eager, TS_SHORT, divergence_bound=1e3)


def test_slew_angle_is_differentiable_and_vmappable():
    m = model("vacuum", "output_feedback")

    def peak(s):
        return jnp.max(jnp.abs(jslew.simulate(m, TS_SHORT, slew_deg=s, throw=False).outputs["e_p"]))

    vals = jax.vmap(peak)(jnp.array([10.0, 20.0]))
    # Vacuum is linear: outputs scale with the slew.
    assert np.isclose(vals[1], 2 * vals[0], rtol=1e-6)


def test_lockstep_batch_equals_single_solves_and_isolates_a_diverging_member():
    base = model("vacuum", "output_feedback")
    c_v = jnp.array([0.0, 1e-5, 0.0])
    k_p = jnp.array([-43.48, -43.48, 4000.0])  # the third member is unstable

    @eqx.filter_jit
    def batch(c_v, k_p):
        ms = jax.vmap(lambda a, b: jslew.set_parameters(base, {"C_v": a, "k_p": b}))(c_v, k_p)
        return jslew.simulate_batch(ms, TS_SHORT, rtol=1e-10, atol=1e-12, divergence_bound=1e3)

    out = batch(c_v, k_p)
    assert [jslew.STATUS[int(s)] for s in out.status] == ["ok", "ok", "diverged"]
    assert np.all(np.isnan(out.outputs["e_o1"][2]))
    for i in range(2):
        m = jslew.set_parameters(base, {"C_v": c_v[i], "k_p": k_p[i]})
        single = sim(m, TS_SHORT, rtol=1e-10, atol=1e-12)
        for k in single.outputs:
            # different (shared) steps: equal to the solver tolerance
            assert np.allclose(out.outputs[k][i], single.outputs[k], rtol=1e-7, atol=1e-9)


def test_simulate_batch_nan_parameter_is_a_status_not_a_frozen_trace():
    """Issue 12 item 2: a NaN member of a lockstep batch was status 0 with a trace
    frozen at its initial value."""
    base = model("air", "output_feedback", n_modes=2)
    ms = jax.vmap(lambda c: jslew.set_parameters(base, {"C1": c}))(jnp.array([2.78, jnp.nan]))
    out = jslew.simulate_batch(ms, TS_SHORT)
    assert [jslew.STATUS[int(s)] for s in out.status] == ["ok", "invalid_parameter"]
    assert np.all(np.isnan(out.outputs["e_o1"][1])) and np.all(np.isnan(out.states["w"][1]))
    single = sim(jslew.set_parameters(base, {"C1": 2.78}), TS_SHORT)
    np.testing.assert_allclose(out.outputs["e_o1"][0], single.outputs["e_o1"], atol=1e-8)


def test_traced_invalid_parameter_is_refused_under_jit_and_vmap():
    """Issue 12 item 3: `set_parameters` under jit skips its construction checks, and a
    negative EI then simulated as 'ok'. The same rules now hold on traced values."""
    base = model("air", "output_feedback", n_modes=2)
    bad = jax.jit(lambda e: jslew.set_parameters(base, {"EI": e}))(-1.0)
    with pytest.raises(Exception, match=r"invalid parameter: Panel\.EI: must be finite and > 0"):
        jslew.simulate(bad, TS_SHORT)

    def one(ei, c2):
        m = jslew.set_parameters(base, {"EI": ei, "C2": c2})
        return jslew.simulate(m, TS_SHORT, throw=False)

    ei = jnp.array([float(base.panel.EI), -1.0, float(base.panel.EI), jnp.inf])
    c2 = jnp.array([0.0, 0.0, -0.5, 0.0])
    out = jax.jit(jax.vmap(one))(ei, c2)
    names = [jslew.STATUS[int(s)] for s in out.status]
    assert names == ["ok", "invalid_parameter", "invalid_parameter", "invalid_parameter"]
    assert np.all(np.isfinite(out.outputs["e_o1"][0]))
    assert np.all(np.isnan(out.outputs["e_o1"][1:]))
    # An invalid member is held still: it cannot stall the vmapped loop.
    assert np.all(np.asarray(out.num_steps[1:]) < int(out.num_steps[0]))


def test_status_is_an_enumeration_whose_codes_are_the_files():
    """`jslew.Status` is an `eqx.Enumeration` with a message per member; the integer
    codes (`STATUS[code]`, what JSON, CSV and Parquet files hold) are a contract, and a
    failed solve raises its member's message as a `jslew.SolveError`."""
    assert issubclass(jslew.Status, eqx.Enumeration)
    assert jslew.STATUS == (
        "ok", "max_steps_reached", "diverged", "step_size_collapsed", "nonfinite",
        "invalid_parameter",
    )  # fmt: skip
    for code, name in enumerate(jslew.STATUS):
        assert jslew.Status[getattr(jslew.Status, name)] == jslew.STATUS_MESSAGES[code]
    m = model("air", "output_feedback", n_modes=2)
    out = jslew.simulate(m, TS_SHORT, max_steps=10, throw=False)
    assert jslew.STATUS[int(out.status)] == "max_steps_reached"
    assert bool(out.result == jslew.Status.max_steps_reached) and not bool(out.ok)
    message = jslew.Status[jslew.Status.max_steps_reached]
    with pytest.raises(jslew.SolveError, match=re.escape(message)):
        jslew.simulate(m, TS_SHORT, max_steps=10)
    assert issubclass(jslew.SolveError, jslew.JslewError)
    assert issubclass(jslew.SolveError, eqx.EquinoxRuntimeError)


def test_solve_options_are_the_keywords_as_one_object():
    """`options=jslew.SolveOptions(...)` solves as the keywords do; a keyword equal to
    its option is accepted, two values for one setting are refused in one line."""
    m = model("air", "output_feedback", n_modes=2)
    options = jslew.SolveOptions(rtol=1e-7, atol=1e-9, divergence_bound=1e5)
    by_options = jslew.simulate(m, TS_SHORT, options=options)
    by_keywords = jslew.simulate(m, TS_SHORT, rtol=1e-7, atol=1e-9, divergence_bound=1e5)
    assert int(by_options.num_steps) == int(by_keywords.num_steps)
    for k in by_keywords.outputs:
        np.testing.assert_array_equal(by_options.outputs[k], by_keywords.outputs[k])
    same = jslew.simulate(m, TS_SHORT, options=options, rtol=1e-7)
    np.testing.assert_array_equal(same.outputs["e_o1"], by_options.outputs["e_o1"])
    with pytest.raises(
        jslew.InvalidInput, match=r"^simulate: rtol = 1e-06 and options.rtol = 1e-07 disagree"
    ):
        jslew.simulate(m, TS_SHORT, options=options, rtol=1e-6)
    ms = jax.vmap(lambda c: jslew.set_parameters(m, {"C1": c}))(jnp.array([2.0, 3.0]))
    with pytest.raises(jslew.InvalidInput, match=r"^simulate_batch: max_steps = 20 and"):
        jslew.simulate_batch(ms, TS_SHORT, options=jslew.SolveOptions(max_steps=10), max_steps=20)
    with pytest.raises(jslew.InvalidInput, match=r"SolveOptions.max_steps = 0: must be an"):
        jslew.SolveOptions(max_steps=0)

"""The section 7 effect library: every effect exactly canonical at its
null, composing with the others, both controllers and both drag models; smoothed laws
converging as their width shrinks, with finite gradients; each effect's physical sign;
clear errors for bad parameters.

Few jit compilations: the forward solves go through `tests.helpers.sim` (one
compilation per model structure, shared with the other test files), the gradients
through one compiled `summary_grad` on one composed model; per-controller checks of
every effect are made on the vector field, eagerly.
"""

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jslew
from jslew.model.effects._added_mass import theory_mu_a
from jslew.model.effects._smooth import dead_zone, dead_zone_slope, smooth_clip
from tests.helpers import TS_SHORT, model, sim

CONTROLLERS = ("output_feedback", "torque_shaping")
NEW = (
    "backlash",
    "coulomb_friction",
    "motor_deadband",
    "added_mass",
    "sensor_offset",
    "bending_drag",
)


def _f(x):
    return jnp.asarray(x, dtype=float)


def _drag(name):
    return "reduced" if name == "bending_drag" else "full"


def _max_gap(a, b):
    return max(
        float(np.max(np.abs(np.asarray(a.outputs[k]) - np.asarray(b.outputs[k]))))
        for k in b.outputs
    )


def _composition(
    b=0.0,
    compliance=0.0,
    c_g=0.0,
    T_c=0.0,
    e_0=0.0,
    mu_a=0.0,
    backlash_width=1e-5,
    friction_width=1e-3,
    deadband_width=1e-3,
    controller="output_feedback",
    drag="full",
    bending=False,
):
    """Backlash + Coulomb friction + deadband + added mass + offsets + inductance
    (+ bending drag), all at their null by default; one structure for every value."""
    effects = (
        jslew.Backlash(b=b, compliance=compliance, c_g=c_g, width=backlash_width),
        jslew.CoulombFriction(T_c=T_c, width=friction_width),
        jslew.MotorDeadband(e_0=e_0, width=deadband_width),
        jslew.AddedMass(mu_a=mu_a),
        jslew.SensorOffset(),
        jslew.MotorInductance(L_a=_f(0.0)),
    )
    if bending:
        effects = effects + (jslew.BendingDrag(),)
    return jslew.paper("air", controller, drag=drag, effects=effects)


# Active values of the smoothed effects: a 0.1 deg gap in a mesh that softens the
# first mode ~3 %, 1 N m of dry friction (the motor stalls at ~26 N m), a 0.1 V
# deadband (commands of ~4 V).
ACTIVE = dict(b=2e-3, compliance=2e-4, c_g=3.0, T_c=1.0, e_0=0.1)
GRAD_NAMES = ("b", "T_c", "e_0", "mu_a", "offset_e_o1", "1/k_g")
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")
# Gradients over the slew's first 2 s, where the hub drives through the mesh. Later,
# as the loop settles, the motor floats in the gap and the teeth graze its edges:
# there the exact law's sensitivity to b (and to sticking friction) is singular and
# the smoothed gradient converges only once the width is far below the grazing
# depth, so not monotonically in a short sequence of widths.
TS_GRAD = TS_SHORT[TS_SHORT <= 2.0 + 1e-12]


@eqx.filter_jit
def summary_grad(m):
    """Value and gradient of a scalar summary of the traces (mean squares of the
    channels over `TS_GRAD`) with respect to the effects' parameters `GRAD_NAMES`.

    Forward mode (`jax.jacfwd` of the scalar, `diffrax.ForwardMode`): the same
    gradient as `jax.grad` (they agree to ~1e-8 here) at half the compile time."""

    def f(p):
        mm = jslew.set_parameters(m, dict(zip(GRAD_NAMES, p, strict=True)))
        s = jslew.simulate(
            mm, TS_GRAD, rtol=1e-8, atol=1e-10, throw=False, adjoint=diffrax.ForwardMode()
        )
        value = sum(jnp.mean(s.outputs[k] ** 2) for k in CHANNELS)
        return value, value

    p0 = jnp.stack([jnp.asarray(jslew.get_parameter(m, k), float) for k in GRAD_NAMES])
    grad, value = jax.jacfwd(f, has_aux=True)(p0)
    return value, grad


# --------------------------------------------------------------------------- #
# Exactly canonical at the null
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("name", NEW)
def test_each_effect_traces_exactly_canonical_at_null(name):
    """Output feedback, whole trace: equal to 1e-12 and the same solver steps."""
    drag = _drag(name)
    base = sim(model("air", "output_feedback", drag=drag), TS_SHORT)
    m = jslew.paper("air", drag=drag, effects=(jslew.make_effect(name),))
    s = sim(m, TS_SHORT)
    assert int(s.status) == 0
    assert _max_gap(s, base) < 1e-12
    assert int(s.num_steps) == int(base.num_steps)


def _random_state(m, rng):
    """A random state with every effect's states where its null puts them (a rigid
    mesh's motor angle and speed equal the root's)."""
    n = m.n_modes
    w = rng.normal(size=n + 1) * np.r_[0.3, 1e-2 * np.ones(n)]
    w_dot = rng.normal(size=n + 1) * np.r_[0.2, 3e-2 * np.ones(n)]
    y = {"w": jnp.asarray(w), "w_dot": jnp.asarray(w_dot)}
    if m.controller.n_states:
        y["controller"] = jnp.asarray(rng.normal(size=m.controller.n_states))
    stateful = [e for e in m.effects if isinstance(e, jslew.AbstractStatefulEffect)]
    if stateful:
        y["effects"] = {
            e.name: jnp.asarray([w[0], w_dot[0]])
            if isinstance(e, jslew.AbstractTransmissionEffect)
            else jnp.zeros(e.n_states)
            for e in stateful
        }
    return y


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_every_effect_vector_field_exactly_canonical_at_null(controller):
    """Every registered effect, both controllers: the vector field and the record
    are bit-for-bit the canonical ones at the null (eager, at random states)."""
    rng = np.random.default_rng(1)
    for name in jslew.EFFECTS:
        drag = _drag(name)
        m0 = model("air", controller, drag=drag)
        m1 = jslew.paper("air", controller, drag=drag, effects=(jslew.make_effect(name),))
        sys0, sys1 = jslew.assemble(m0), jslew.assemble(m1)
        for _ in range(2):
            y1 = _random_state(m1, rng)
            y0 = {k: v for k, v in y1.items() if k != "effects"}
            dy0 = jslew.vector_field(0.0, y0, sys0)
            dy1 = jslew.vector_field(0.0, y1, sys1)
            for k in dy0:
                np.testing.assert_array_equal(dy1[k], dy0[k], err_msg=name)
            for k, eff in dy1.get("effects", {}).items():
                # A null effect's own states stay put or follow the root exactly.
                e = m1.effect(k)
                want = (
                    np.r_[y1["w_dot"][0], dy0["w_dot"][0]]
                    if isinstance(e, jslew.AbstractTransmissionEffect)
                    else np.zeros(e.n_states)
                )
                np.testing.assert_array_equal(eff, want, err_msg=name)
            r0 = jslew.recorded_outputs(sys0, y0)
            r1 = jslew.recorded_outputs(sys1, y1)
            for k in r0:
                np.testing.assert_array_equal(r1[k], r0[k], err_msg=name)


@pytest.mark.parametrize(
    "controller,drag", [("output_feedback", "full"), ("torque_shaping", "reduced")]
)
def test_composition_at_null_traces_canonical(controller, drag):
    """Seven effects at once (bending drag with the reduced model), at their nulls:
    the canonical trace, under either controller and drag model."""
    base = sim(model("air", controller, drag=drag), TS_SHORT)
    m = _composition(controller=controller, drag=drag, bending=drag == "reduced")
    s = sim(m, TS_SHORT)
    assert int(s.status) == 0
    assert _max_gap(s, base) < 1e-12
    assert int(s.num_steps) == int(base.num_steps)


def test_composition_active_runs_and_differs():
    base = sim(model("air"), TS_SHORT)
    s = sim(_composition(**ACTIVE, mu_a=0.37), TS_SHORT)
    assert int(s.status) == 0
    assert _max_gap(s, base) > 1e-3


def test_backlash_without_gap_is_gear_compliance_exactly():
    gc = jslew.GearCompliance(compliance=_f(2e-4), c_g=_f(3.0))
    s_gc = sim(jslew.paper("air", effects=(gc,)), TS_SHORT)
    bl = jslew.Backlash(b=0.0, compliance=2e-4, c_g=3.0)
    s_bl = sim(jslew.paper("air", effects=(bl,)), TS_SHORT)
    assert _max_gap(s_bl, s_gc) < 1e-12
    assert int(s_bl.num_steps) == int(s_gc.num_steps)
    # A gap changes the slew.
    s_gap = sim(jslew.paper("air", effects=(dataclasses.replace(bl, b=_f(2e-3)),)), TS_SHORT)
    assert int(s_gap.status) == 0
    assert _max_gap(s_gap, s_gc) > 1e-3


def test_bending_drag_at_one_is_full_drag():
    full = sim(model("air", drag="full"), TS_SHORT)
    m = jslew.paper("air", drag="reduced", effects=(jslew.BendingDrag(kappa=1.0),))
    assert _max_gap(sim(m, TS_SHORT), full) < 1e-9


def test_bending_drag_refuses_full_drag_model():
    m = jslew.paper("air", drag="full", effects=(jslew.BendingDrag(kappa=0.5),))
    y = jslew.initial_state(m, 30.0)
    with pytest.raises(ValueError, match="bending_drag needs a model with drag='reduced'"):
        jslew.vector_field(0.0, y, jslew.assemble(m))


# --------------------------------------------------------------------------- #
# Smoothed laws: convergence, finite gradients
# --------------------------------------------------------------------------- #

WIDTHS = {
    "backlash": ("backlash_width", (4e-4, 1e-4, 2.5e-5, 6.25e-6), "b"),
    "coulomb_friction": ("friction_width", (4e-2, 1e-2, 2.5e-3, 6.25e-4), "T_c"),
    "motor_deadband": ("deadband_width", (4e-2, 1e-2, 2.5e-3, 6.25e-4), "e_0"),
}


@pytest.mark.parametrize("name", list(WIDTHS))
def test_smoothed_law_converges_as_width_shrinks(name):
    """Traces and the gradient w.r.t. the effect's parameter (at an active value)
    converge as the smoothing width shrinks 4x at a time: the successive
    differences decrease."""
    key, widths, param = WIDTHS[name]
    index = GRAD_NAMES.index(param)
    outs, grads = [], []
    for width in widths:
        m = _composition(**ACTIVE, **{key: width})
        s = sim(m, TS_SHORT)
        assert int(s.status) == 0
        outs.append(np.concatenate([np.asarray(s.outputs[k]) for k in CHANNELS]))
        _, g = summary_grad(m)
        grads.append(float(g[index]))
    d_out = np.array([np.max(np.abs(outs[i + 1] - outs[i])) for i in range(3)])
    d_grad = np.abs(np.diff(grads))
    assert np.all(np.isfinite(grads))
    assert np.all(np.diff(d_out) < 0), d_out
    assert np.all(np.diff(d_grad) < 0), d_grad
    assert d_out[-1] < 0.5 * d_out[0] and d_grad[-1] < 0.5 * d_grad[0]


def test_gradients_finite_at_null():
    """At the nulls (gap 0 in a compliant mesh, no friction, no deadband, no added
    mass, no offset) every gradient is finite, and those of the friction torque and
    deadband are the nonzero smoothed sign laws."""
    m = _composition(compliance=2e-4, c_g=3.0)
    value, g = summary_grad(m)
    assert np.isfinite(float(value))
    assert np.all(np.isfinite(np.asarray(g)))
    assert abs(float(g[GRAD_NAMES.index("T_c")])) > 0
    assert abs(float(g[GRAD_NAMES.index("e_0")])) > 0


def test_bending_drag_gradient_finite_at_null():
    m = jslew.paper("air", drag="reduced", effects=(jslew.BendingDrag(),))
    w_dot = jnp.asarray([0.2, 0.01, -0.003, 0.001])
    zero = jnp.asarray(0.0)
    s = jslew.Signals(
        t=zero, w=jnp.zeros(4), w_dot=w_dot, e_command=zero, e_input=zero, omega_m=zero
    )
    d = jax.jacfwd(lambda k: jslew.BendingDrag(kappa=k).hub_forces(None, s, m))(_f(0.0))
    assert np.all(np.isfinite(d)) and np.max(np.abs(d)) > 0


def test_smoothing_helpers():
    x = jnp.linspace(-1.0, 1.0, 801)
    b, eps = 0.3, 1e-4
    exact = x - jnp.clip(x, -b, b)
    assert float(jnp.max(jnp.abs(dead_zone(x, b, eps) - exact))) <= eps / 2 + 1e-15
    # Exactly the identity at a zero gap, whatever the width.
    np.testing.assert_array_equal(dead_zone(x, 0.0, 0.1), x)
    np.testing.assert_array_equal(dead_zone_slope(x, 0.0, 0.1), np.ones_like(x))
    np.testing.assert_array_equal(smooth_clip(x, 0.0, 0.1), np.zeros_like(x))
    slope = dead_zone_slope(x, b, eps)
    assert float(jnp.min(slope)) >= 0 and float(jnp.max(slope)) <= 1
    np.testing.assert_allclose(
        slope, jax.vmap(jax.grad(dead_zone), (0, None, None))(x, b, eps), atol=1e-12
    )


# --------------------------------------------------------------------------- #
# Physical signs
# --------------------------------------------------------------------------- #


def test_coulomb_friction_dissipates_energy():
    """The friction's power is <= 0 at any state, and it is exactly the change it
    makes to the rate of mechanical energy."""
    rng = np.random.default_rng(2)
    m0 = model("vacuum", "output_feedback")
    fr = jslew.CoulombFriction(T_c=2.0, width=1e-2)
    m1 = jslew.paper("vacuum", effects=(fr,))
    sys0, sys1 = jslew.assemble(m0), jslew.assemble(m1)
    m_bar = np.linalg.inv(np.asarray(sys0.mass_inv))
    k = np.asarray(sys0.structure.stiffness)
    for theta_dot in (-0.3, -1e-3, 0.0, 2e-3, 0.2):
        y0 = _random_state(m0, rng)
        y0["w_dot"] = y0["w_dot"].at[0].set(theta_dot)
        y1 = dict(y0, effects={"coulomb_friction": jnp.zeros(0)})
        w, w_dot = np.asarray(y0["w"]), np.asarray(y0["w_dot"])

        def rate(sys, y, w=w, w_dot=w_dot):
            w_ddot = np.asarray(jslew.vector_field(0.0, y, sys)["w_dot"])
            return w_dot @ m_bar @ w_ddot + w @ k @ w_dot

        power = float(fr.torque(theta_dot)) * theta_dot
        assert power <= 0
        np.testing.assert_allclose(rate(sys1, y1) - rate(sys0, y0), power, atol=1e-10)
    assert float(fr.torque(0.5)) == pytest.approx(-2.0, rel=1e-12)


def test_added_mass_lowers_first_mode_in_air_only():
    mu = float(theory_mu_a(model("air")))
    assert mu == pytest.approx(0.373, abs=2e-3)

    def first(atmosphere, mu_a):
        m = jslew.paper(atmosphere, effects=(jslew.AddedMass(mu_a=mu_a),))
        return jslew.modal_table(m).modes[0].frequency_hz

    assert first("air", mu) < 0.97 * first("air", 0.0)
    assert first("vacuum", mu) == first("vacuum", 0.0)


def test_gear_compliance_lowers_first_mode():
    def first(c):
        gc = jslew.GearCompliance(compliance=_f(c), c_g=_f(0.0))
        return jslew.modal_table(jslew.paper("vacuum", effects=(gc,))).modes[0]

    assert first(7e-4).frequency_hz < 0.92 * first(0.0).frequency_hz


def test_deadband_reduces_effective_command():
    db = jslew.MotorDeadband(e_0=0.2, width=1e-3)
    e = jnp.linspace(-4.0, 4.0, 8001)
    out = np.asarray(db.command(e, None))
    e = np.asarray(e)
    assert np.all(np.abs(out) <= np.abs(e) + 1e-15)
    assert np.all(out * np.sign(e) >= -1e-15)  # never reverses the command
    inside = np.abs(e) < 0.2 - 0.01
    outside = np.abs(e) > 0.2 + 0.01
    assert np.max(np.abs(out[inside])) < 1e-4
    np.testing.assert_allclose(out[outside], e[outside] - 0.2 * np.sign(e[outside]), atol=1e-4)


def test_sensor_offset_shifts_each_channel_mean_exactly():
    base = sim(model("air"), TS_SHORT)
    offsets = {"e_p": 0.01, "e_o1": -2e-3, "e_o2": 5e-4, "e_o3": 0.0, "e_a": 0.05}
    s = sim(jslew.paper("air", effects=(jslew.SensorOffset(**offsets),)), TS_SHORT)
    assert int(s.num_steps) == int(base.num_steps)
    for k, o in offsets.items():
        shift = np.asarray(s.outputs[k]) - np.asarray(base.outputs[k])
        np.testing.assert_allclose(shift, o, atol=1e-12)
        assert float(np.mean(s.outputs[k]) - np.mean(base.outputs[k])) == pytest.approx(
            o, abs=1e-12
        )


def test_backlash_gap_transmits_nothing_and_damps_only_in_contact():
    bl = jslew.Backlash(b=1e-3, compliance=1e-4, c_g=5.0, width=1e-6)
    gc = jslew.GearCompliance(compliance=_f(1e-4), c_g=_f(5.0))
    w = jnp.zeros(4)
    for delta, rate in [(0.0, 0.3), (5e-4, -0.2), (-9e-4, 0.1)]:  # inside the gap
        state = jnp.asarray([delta, rate])
        assert abs(float(bl.mesh_torque(state, w, w))) < 1e-3
    for delta, rate in [(3e-3, 0.3), (-2e-3, -0.1)]:  # in contact
        state = jnp.asarray([delta, rate])
        want = (delta - 1e-3 * np.sign(delta)) / 1e-4 + 5.0 * rate
        assert float(bl.mesh_torque(state, w, w)) == pytest.approx(want, rel=1e-6)
    # No gap: gear compliance's law, bit for bit.
    bl0 = dataclasses.replace(bl, b=_f(0.0))
    for delta, rate in [(3e-3, 0.3), (0.0, 0.0), (-4e-4, 0.2)]:
        state = jnp.asarray([delta, rate])
        assert float(bl0.mesh_torque(state, w, w)) == float(gc.mesh_torque(state, w, w))


# --------------------------------------------------------------------------- #
# Registry and errors
# --------------------------------------------------------------------------- #


def test_registry_names_every_section7_effect():
    assert set(jslew.EFFECTS) == {
        "gear_compliance",
        "backlash",
        "coulomb_friction",
        "motor_deadband",
        "added_mass",
        "sensor_offset",
        "motor_inductance",
        "bending_drag",
        # MODEL-SPEC section 7a
        "gauge_calibration",
        "point_mass",
        "point_spring",
    }
    # Nulls that are not 0: a calibration scale's 1; a station (any value is the null
    # once its mass or stiffness is 0).
    nulls = {"c_s_e_o1": 1.0, "c_s_e_o2": 1.0, "c_s_e_o3": 1.0, "xi_p": 1.0, "xi_r": 1.0}
    for name, cls in jslew.EFFECTS.items():
        assert cls.name == name
        e = jslew.make_effect(name)
        d = jslew.describe_effect(e)
        assert all(v == nulls.get(k, 0) for k, v in d["parameters"].items()), name
        again = jslew.make_effect(name, **d["parameters"], **d["settings"])
        assert jslew.describe_effect(again) == d


def test_effects_are_final_classes_that_fill_what_their_stages_declare():
    """equinox's abstract/final pattern: every registered effect instantiates (no hook
    or class variable left abstract), and no class of an effect's lineage overrides a
    concrete method of an ancestor (abstract classes declare, final classes fill)."""
    for name, cls in jslew.EFFECTS.items():
        cls()
        lineage = [k for k in cls.__mro__ if issubclass(k, jslew.AbstractEffect)]
        for i, k in enumerate(lineage):
            for base in lineage[i + 1 :]:
                for attr, value in vars(base).items():
                    if attr.startswith("__") or not callable(value):
                        continue
                    if getattr(value, "__isabstractmethod__", False):
                        continue
                    assert attr not in vars(k), (
                        f"{name}: {k.__name__}.{attr} overrides the concrete {base.__name__}.{attr}"
                    )
        assert not cls.__name__.startswith("Abstract"), name


def test_parameters_by_section7_name():
    e = jslew.make_effect("backlash", b=1e-3, **{"1/k_g": 2e-4}, c_g=1.0, width=1e-6)
    assert (float(e.b), float(e.compliance), float(e.width)) == (1e-3, 2e-4, 1e-6)
    m = jslew.paper(
        "air",
        effects=(
            e,
            jslew.make_effect("sensor_offset", offset_e_o2=0.1),
            jslew.CoulombFriction(),
            jslew.MotorDeadband(),
            jslew.AddedMass(),
        ),
    )
    names = jslew.parameter_names(m)
    for k in ("b", "1/k_g", "c_g", "offset_e_p", "offset_e_o2", "T_c", "e_0", "mu_a"):
        assert k in names
    assert "width" not in names  # a setting, not a fitted parameter
    assert float(jslew.get_parameter(m, "offset_e_o2")) == 0.1
    m2 = jslew.set_parameters(m, {"T_c": 0.5, "offset_e_a": -0.1})
    assert float(jslew.get_parameter(m2, "T_c")) == 0.5
    assert float(m2.effect("sensor_offset").e_a) == -0.1


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: jslew.Backlash(b=-1e-3, compliance=1e-4), r"Backlash\.b = -0\.001"),
        (lambda: jslew.Backlash(b=1e-3), "needs a compliant mesh"),
        (lambda: jslew.Backlash(width=0.0), r"Backlash\.width = 0\.0: must be > 0"),
        (lambda: jslew.Backlash(c_g=-1.0), r"Backlash\.c_g"),
        (lambda: jslew.CoulombFriction(T_c=-1.0), r"CoulombFriction\.T_c"),
        (lambda: jslew.CoulombFriction(width=-1e-3), r"CoulombFriction\.width"),
        (lambda: jslew.MotorDeadband(e_0=-0.1), r"MotorDeadband\.e_0"),
        (lambda: jslew.MotorDeadband(width=0.0), r"MotorDeadband\.width"),
        (lambda: jslew.AddedMass(mu_a=-0.3), r"AddedMass\.mu_a = -0\.3: must be >= 0"),
        (lambda: jslew.SensorOffset(e_p=float("nan")), r"SensorOffset\.e_p.*finite"),
        (lambda: jslew.BendingDrag(kappa=-0.5), r"BendingDrag\.kappa"),
        (lambda: jslew.make_effect("stiction"), "effect 'stiction' is unknown"),
        (lambda: jslew.make_effect("backlash", gap=1.0), "has no parameter 'gap'"),
        (
            lambda: jslew.set_parameters(
                jslew.paper("air", effects=(jslew.CoulombFriction(),)), {"T_c": -2.0}
            ),
            r"CoulombFriction\.T_c = -2\.0",
        ),
    ],
)
def test_bad_effect_parameters_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()

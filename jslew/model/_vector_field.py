r"""The closed-loop vector field $(t, y, \text{args}) \mapsto \dot y$ (eqs. 14-22).

State `y` is a dict: `"w"` $= (\theta, q_1..q_n)$, `"w_dot"`, `"controller"` (the
torque-shaping filter's $e_a$, absent for output feedback) and `"effects"` (a dict
of each effect's states, absent when there are none).

$\bar m\ddot w = b\,\tau_{hub} - d_a\dot w - k w + Q_{drag} + Q_{effects}$ with, for
the rigid mesh, $\bar m = m + I_m N_g^2 e_1e_1^T$ and
$\tau_{hub} = (N_g k_t/R_a)e_a - (k_t k_b/R_a + C_v)N_g^2\dot\theta$ (eqs. 15, 18, 21).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

from ._drag import drag_force
from ._model import Assembled, SlewModel
from ._small import matvec
from .effects._base import (
    AbstractCommandEffect,
    AbstractForceEffect,
    AbstractRecorderEffect,
    AbstractSensorEffect,
    AbstractStatefulEffect,
    Signals,
)


def sensor_signals(sys: Assembled, w: Float[Array, " n+1"]):
    """The sensor signals (eq. 16): $e_p = c_p\\theta$ and
    $e_{oj} = -c_s\\sum_i\\phi_i''(x_j)q_i$, then each effect's `sensed` hook (a
    gauge's own calibration): what the controller and the recorder see."""
    s = sys.model.sensors
    e_p, e_o = s.c_p * w[0], -s.c_s * matvec(sys.strain, w[1:], sys.model.small_products)
    for e in sys.model.effects:
        if isinstance(e, AbstractSensorEffect):
            e_p, e_o = e.sensed(e_p, e_o, sys.model)
    return e_p, e_o


def command(sys: Assembled, y: PyTree) -> Float[Array, ""]:
    """The controller's command $e_a$ (the recorded one, before any deadband)."""
    ctrl = sys.model.controller
    e_p, e_o = sensor_signals(sys, y["w"])
    return ctrl.command(y.get("controller"), ctrl.feedback(e_p, e_o))


def initial_state(model: SlewModel, slew_deg) -> PyTree:
    """$\\theta(0) = -S\\pi/180$, every other state zero, mesh relaxed
    (MODEL-SPEC sections 1, 5, 7)."""
    n = model.n_modes
    theta0 = -jnp.asarray(slew_deg, float) * jnp.pi / 180
    w0 = jnp.zeros(n + 1).at[0].set(theta0)
    y = {"w": w0, "w_dot": jnp.zeros(n + 1)}
    if model.controller.n_states:
        y["controller"] = jnp.zeros(model.controller.n_states)
    stateful = [e for e in model.effects if isinstance(e, AbstractStatefulEffect)]
    if stateful:
        y["effects"] = {e.name: e.initial_state(w0, model) for e in stateful}
    return y


def vector_field(t, y: PyTree, sys: Assembled) -> PyTree:
    """$\\dot y$ of the closed loop. Pure; `sys` is `assemble(model)`."""
    model = sys.model
    motor = model.motor
    ctrl = model.controller
    w, w_dot = y["w"], y["w_dot"]
    ys = dict(y.get("effects", {}))
    for e in model.effects:  # stateless effects carry no (zero-size) state leaf
        ys.setdefault(e.name, jnp.zeros((0,)))

    e_p, e_o = sensor_signals(sys, w)
    u = ctrl.feedback(e_p, e_o)
    e_cmd = ctrl.command(y.get("controller"), u)
    e_in = e_cmd
    for e in model.effects:
        if isinstance(e, AbstractCommandEffect):
            e_in = e.command(e_in, model)

    trans = model.role("transmission")
    elec = model.role("electrical")
    omega_m = w_dot[0] if trans is None else trans.motor_speed(ys[trans.name], w_dot, model)
    s = Signals(t=t, w=w, w_dot=w_dot, e_command=e_cmd, e_input=e_in, omega_m=omega_m)
    if elec is None:
        tau_em = motor.static_torque(e_in, omega_m)
    else:
        tau_em = elec.motor_torque(ys[elec.name], s, model)
    tau_m = tau_em - motor.viscous_damping * omega_m
    s = Signals(
        t=t,
        w=w,
        w_dot=w_dot,
        e_command=e_cmd,
        e_input=e_in,
        omega_m=omega_m,
        tau_motor=tau_m,
    )
    if trans is None:
        tau_hub, mass_inv = tau_m, sys.mass_inv
    else:
        tau_hub = trans.hub_torque(ys[trans.name], s, model)
        mass_inv = jnp.where(trans.rigid(), sys.mass_inv, sys.mass_inv_free)

    force = drag_force(sys, w_dot) - matvec(sys.structure.stiffness, w, model.small_products)
    force = force.at[0].add(tau_hub)
    for e in model.effects:
        if isinstance(e, AbstractForceEffect):
            force = force + e.hub_forces(ys[e.name], s, model)
    w_ddot = matvec(mass_inv, force, model.small_products)

    dy = {"w": w_dot, "w_dot": w_ddot}
    if ctrl.n_states:
        dy["controller"] = ctrl.state_derivative(y["controller"], u)
    if "effects" in y:
        s = Signals(
            t=t,
            w=w,
            w_dot=w_dot,
            e_command=e_cmd,
            e_input=e_in,
            omega_m=omega_m,
            tau_motor=tau_m,
            w_ddot=w_ddot,
        )
        dy["effects"] = {
            e.name: e.state_derivative(ys[e.name], s, model)
            for e in model.effects
            if isinstance(e, AbstractStatefulEffect)
        }
    return dy


def recorded_outputs(sys: Assembled, y: PyTree) -> dict[str, Array]:
    """The recorded channels `e_p, e_o1.., e_a` at one state (eq. 16, then each
    effect's `recorded` hook, e.g. a recorder offset)."""
    e_p, e_o = sensor_signals(sys, y["w"])
    out = {"e_p": e_p}
    for j in range(e_o.shape[0]):
        out[f"e_o{j + 1}"] = e_o[j]
    out["e_a"] = command(sys, y)
    for e in sys.model.effects:
        if isinstance(e, AbstractRecorderEffect):
            out = e.recorded(out, sys.model)
    return out


def mechanical_energy(sys: Assembled, y: PyTree) -> Float[Array, ""]:
    """$\\tfrac12\\dot w^T\\bar m\\dot w + \\tfrac12 w^T k w$ (rigid mesh), J."""
    m_bar = jnp.linalg.inv(sys.mass_inv)
    w, w_dot = y["w"], y["w_dot"]
    return 0.5 * w_dot @ m_bar @ w_dot + 0.5 * w @ sys.structure.stiffness @ w

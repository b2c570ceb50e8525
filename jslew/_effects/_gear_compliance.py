r"""`gear_compliance`: a torsional mesh spring and damper (MODEL-SPEC section 7).

The motor-side inertia $J_m = I_m N_g^2$ and the beam root are joined by the mesh
torque $\tau_g = k_g(\theta_m - \theta) + c_g(\dot\theta_m - \dot\theta)$:

$J_m\ddot\theta_m = (N_g k_t/R_a)e_a - (k_t k_b/R_a + C_v)N_g^2\dot\theta_m - \tau_g$,
and $\tau_g$ replaces eq. 15's $\tau$ on the beam. States
$(\theta_m, \dot\theta_m)$, output-referred; a slew starts with the mesh relaxed.

At the null, compliance $1/k_g = 0$, the mesh is rigid and the model is exactly the
canonical one: $\theta_m$ then follows $\theta$ to the last bit.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractEffect, Signals


class GearCompliance(AbstractEffect):
    """Torsional mesh compliance between rotor and beam root.

    **Fields:**

    - `compliance`: $1/k_g$, rad/(N m), output side (null 0: rigid).
    - `c_g`: mesh damping, N m s/rad, output side (acts only when compliant).
    """

    compliance: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    c_g: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "gear_compliance"
    parameters: ClassVar[dict[str, str]] = {"1/k_g": "compliance", "c_g": "c_g"}
    role: ClassVar[str | None] = "transmission"
    n_states: ClassVar[int] = 2

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("compliance", "c_g")

    def initial_state(self, w0, model) -> Array:
        return jnp.stack([w0[0], jnp.zeros_like(w0[0])])

    def rigid(self):
        return self.compliance <= 0

    def motor_speed(self, state, w_dot, model):
        return state[1]

    def mesh_torque(self, state, w, w_dot):
        safe = jnp.where(self.rigid(), 1.0, self.compliance)
        return (state[0] - w[0]) / safe + self.c_g * (state[1] - w_dot[0])

    def hub_torque(self, state, s: Signals, model):
        return jnp.where(self.rigid(), s.tau_motor, self.mesh_torque(state, s.w, s.w_dot))

    def state_derivative(self, state, s: Signals, model):
        j_m = model.motor.output_inertia
        compliant = (s.tau_motor - self.mesh_torque(state, s.w, s.w_dot)) / j_m
        # Rigid: the motor shaft is the root, theta_m follows theta exactly.
        accel = jnp.where(self.rigid(), s.w_ddot[0], compliant)
        rate = jnp.where(self.rigid(), s.w_dot[0], state[1])
        return jnp.stack([rate, accel])

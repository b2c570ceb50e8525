r"""A compliant gear mesh: what `gear_compliance` and `backlash` share (MODEL-SPEC
section 7).

The motor-side inertia $J_m = I_m N_g^2$ and the beam root are joined by the mesh
torque $\tau_g$, a function of the deflection $\delta = \theta_m - \theta$ and its
rate:

$J_m\ddot\theta_m = (N_g k_t/R_a)e_a - (k_t k_b/R_a + C_v)N_g^2\dot\theta_m - \tau_g$,
and $\tau_g$ replaces eq. 15's $\tau$ on the beam. States $(\theta_m, \dot\theta_m)$,
output-referred; a slew starts with the mesh relaxed ($\theta_m = \theta$). At
compliance $1/k_g = 0$ the mesh is rigid: $\theta_m$ follows $\theta$ to the last bit
and the model is exactly the canonical one.

A final class says how the teeth meet: `mesh_spring` (the deflection the spring
$k_g$ sees) and `mesh_damping` (the damper's torque), with
$\tau_g = k_g\,\mathrm{spring}(\delta) + \mathrm{damping}(\delta, \dot\delta)$.
"""

# No `from __future__ import annotations` here: equinox reads `AbstractVar` from
# evaluated annotations only.

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._base import AbstractTransmissionEffect, Signals


class AbstractCompliantMesh(AbstractTransmissionEffect):
    """A transmission-role effect with a compliant gear mesh (module docstring).

    **Fields** (declared by the final class):

    - `compliance`: $1/k_g$, rad/(N m), output side (0: rigid).
    - `c_g`: mesh damping, N m s/rad, output side.
    """

    compliance: eqx.AbstractVar[Float[Array, ""]]
    c_g: eqx.AbstractVar[Float[Array, ""]]

    n_states: ClassVar[int] = 2

    @abc.abstractmethod
    def mesh_spring(self, delta):
        """The deflection the mesh spring sees at the deflection `delta`, rad."""

    @abc.abstractmethod
    def mesh_damping(self, delta, rate):
        """The mesh damper's torque at the deflection `delta` and its `rate`, N m."""

    def initial_state(self, w0, model) -> Array:
        return jnp.stack([w0[0], jnp.zeros_like(w0[0])])

    def rigid(self):
        return self.compliance <= 0

    def motor_speed(self, state, w_dot, model):
        return state[1]

    def mesh_torque(self, state, w, w_dot):
        """$\\tau_g$ from the mesh deflection $\\delta = \\theta_m - \\theta$ and its
        rate (compliant mesh)."""
        safe = jnp.where(self.rigid(), 1.0, self.compliance)
        delta = state[0] - w[0]
        return self.mesh_spring(delta) / safe + self.mesh_damping(delta, state[1] - w_dot[0])

    def hub_torque(self, state, s: Signals, model):
        return jnp.where(self.rigid(), s.tau_motor, self.mesh_torque(state, s.w, s.w_dot))

    def state_derivative(self, state, s: Signals, model):
        j_m = model.motor.output_inertia
        compliant = (s.tau_motor - self.mesh_torque(state, s.w, s.w_dot)) / j_m
        # Rigid: the motor shaft is the root, theta_m follows theta exactly.
        accel = jnp.where(self.rigid(), s.w_ddot[0], compliant)
        rate = jnp.where(self.rigid(), s.w_dot[0], state[1])
        return jnp.stack([rate, accel])

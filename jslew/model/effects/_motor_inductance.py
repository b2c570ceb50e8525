r"""`motor_inductance`: the armature current as a state (MODEL-SPEC section 7).

$L_a\,di/dt = e_a - R_a i - k_b N_g\dot\theta_m$, and the electromagnetic torque
at the output is $N_g k_t i$ (eq. 15 is the limit $L_a \to 0$). Table 1 lists
$L_a$ = 10 mH.

At the null $L_a = 0$ the current is the static $i = (e_a - k_b N_g\dot\theta_m)/R_a$
and the state stays 0, so the model is exactly the canonical one.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractElectricalEffect, Signals


class MotorInductance(AbstractElectricalEffect):
    """Armature inductance.

    **Fields:**

    - `L_a`: armature inductance, H (null 0; Table 1: 0.010).
    """

    L_a: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "motor_inductance"
    parameters: ClassVar[dict[str, str]] = {"L_a": "L_a"}
    settings: ClassVar[tuple[str, ...]] = ()
    n_states: ClassVar[int] = 1

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("L_a")

    def initial_state(self, w0, model) -> Array:
        """The armature current at $t = 0$: 0, the circuit at rest when the slew
        starts."""
        return jnp.zeros((self.n_states,))

    def motor_torque(self, state, s: Signals, model):
        m = model.motor
        on = self.L_a > 0
        return jnp.where(on, m.N_g * m.k_t * state[0], m.static_torque(s.e_input, s.omega_m))

    def state_derivative(self, state, s: Signals, model):
        m = model.motor
        on = self.L_a > 0
        safe = jnp.where(on, self.L_a, 1.0)
        di = (s.e_input - m.R_a * state[0] - m.k_b * m.N_g * s.omega_m) / safe
        return jnp.stack([jnp.where(on, di, 0.0)])

r"""The geared DC motor (paper eq. 15). The armature inductance $L_a$ is neglected
(MODEL-SPEC section 3); the `MotorInductance` effect adds it.

$\tau = (N_g k_t/R_a) e_a - (k_t k_b/R_a + C_v) N_g^2\dot\theta - I_m N_g^2\ddot\theta$.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from . import _validation as v


class Motor(eqx.Module):
    r"""Armature-controlled DC gearmotor at the root (Table 1, "Motor"; eq. 15).

    **Fields:**

    - `k_t`: torque constant, N m/A.
    - `k_b`: back-EMF constant, V s/rad.
    - `R_a`: armature resistance, ohm.
    - `I_m`: motor (rotor) inertia, kg m^2, motor side; $I_m N_g^2$ at the output.
    - `N_g`: overall gear ratio (motor turns per output turn).
    - `C_v`: gear-train viscous drag, N m s/rad, motor side ($C_v N_g^2$ at the
      output): the backlash-related damping the fits estimate. Table 1 has none:
      the preset uses 0.
    """

    k_t: Float[Array, ""]
    k_b: Float[Array, ""]
    R_a: Float[Array, ""]
    I_m: Float[Array, ""]
    N_g: Float[Array, ""]
    C_v: Float[Array, ""]

    rules: ClassVar[tuple[v.Rule, ...]] = v.positive("R_a", "N_g") + v.non_negative(
        "k_t", "k_b", "I_m", "C_v"
    )

    def __check_init__(self):
        v.enforce(self)

    @property
    def output_inertia(self) -> Float[Array, ""]:
        """$I_m N_g^2$, kg m^2: the rotor inertia seen at the output shaft."""
        return self.I_m * self.N_g**2

    @property
    def voltage_gain(self) -> Float[Array, ""]:
        """$N_g k_t / R_a$, N m/V: stall torque per volt at the output."""
        return self.N_g * self.k_t / self.R_a

    @property
    def back_emf_damping(self) -> Float[Array, ""]:
        """$k_t k_b N_g^2 / R_a$, N m s/rad at the output (eq. 15)."""
        return self.k_t * self.k_b * self.N_g**2 / self.R_a

    @property
    def viscous_damping(self) -> Float[Array, ""]:
        """$C_v N_g^2$, N m s/rad at the output (eq. 15)."""
        return self.C_v * self.N_g**2

    def static_torque(self, e_a, omega_m) -> Float[Array, ""]:
        r"""Electromagnetic torque at the output with $L_a$ neglected (eq. 15):
        $(N_g k_t/R_a)e_a - (k_t k_b/R_a)N_g^2\omega_m$, N m."""
        return self.voltage_gain * e_a - self.back_emf_damping * omega_m

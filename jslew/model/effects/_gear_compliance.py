r"""`gear_compliance`: a torsional mesh spring and damper (MODEL-SPEC section 7).

The compliant mesh of `jslew.model.effects._mesh` with the linear law
$\tau_g = k_g(\theta_m - \theta) + c_g(\dot\theta_m - \dot\theta)$:

$J_m\ddot\theta_m = (N_g k_t/R_a)e_a - (k_t k_b/R_a + C_v)N_g^2\dot\theta_m - \tau_g$,
and $\tau_g$ replaces eq. 15's $\tau$ on the beam. States
$(\theta_m, \dot\theta_m)$, output-referred; a slew starts with the mesh relaxed.

At the null, compliance $1/k_g = 0$, the mesh is rigid and the model is exactly the
canonical one: $\theta_m$ then follows $\theta$ to the last bit.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._mesh import AbstractCompliantMesh


class GearCompliance(AbstractCompliantMesh):
    """Torsional mesh compliance between rotor and beam root.

    **Fields:**

    - `compliance`: $1/k_g$, rad/(N m), output side (null 0: rigid).
    - `c_g`: mesh damping, N m s/rad, output side (acts only when compliant).
    """

    compliance: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    c_g: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "gear_compliance"
    parameters: ClassVar[dict[str, str]] = {"1/k_g": "compliance", "c_g": "c_g"}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("compliance", "c_g")

    def mesh_spring(self, delta):
        return delta

    def mesh_damping(self, delta, rate):
        return self.c_g * rate

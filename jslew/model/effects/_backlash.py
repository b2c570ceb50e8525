r"""`backlash`: free play in the gear mesh (MODEL-SPEC section 7).

The mesh of `gear_compliance` with a gap of total width $2b$ (output side, rad):
with the mesh deflection $\delta = \theta_m - \theta$, the spring transmits nothing
inside the gap and the damper acts only in contact,

$\tau_g = k_g\,\mathrm{dz}_b(\delta) + c_g\,\mathrm{dz}_b'(\delta)\,\dot\delta$,
$\quad\mathrm{dz}_b(\delta) = \delta - \mathrm{clip}(\delta, -b, b)$,

so $c_g\,\mathrm{dz}_b'\dot\delta = c_g\,\tfrac{d}{dt}\mathrm{dz}_b(\delta)$ damps the
penetration of the teeth. The motor side obeys
$J_m\ddot\theta_m = (N_g k_t/R_a)e_a - (k_t k_b/R_a + C_v)N_g^2\dot\theta_m - \tau_g$,
$J_m = I_m N_g^2$, and $\tau_g$ acts on the beam root. States
$(\theta_m, \dot\theta_m)$, output-referred; a slew starts centred in the gap
($\delta = 0$) with the mesh relaxed.

Backlash implies gear compliance, so this one effect holds both (only one effect may
play the transmission role): the compliance $1/k_g$ and damping $c_g$ are its
parameters too. A gap needs a compliant mesh: $b > 0$ with $1/k_g = 0$ is refused.

**Smoothing.** The dead zone is smoothed over `width` $\varepsilon$ (rad, a setting):
$\mathrm{dz}_b(\delta) \approx
\delta - \tfrac12(|\delta+b|_\varepsilon - |\delta-b|_\varepsilon)$,
$|z|_\varepsilon = \sqrt{z^2+\varepsilon^2}$ (`jslew.model.effects._smooth`); the contact
torque is then within $k_g\varepsilon/2$ of the exact law at the gap's edges and
$O(k_g\varepsilon^2/|\delta \mp b|)$ elsewhere. Default $\varepsilon = 10^{-5}$ rad.

**Null.** At $b = 0$ the law is exactly `gear_compliance`'s (to the last bit, any
$\varepsilon$); at $b = 0$ and $1/k_g = 0$ the mesh is rigid and the model is exactly
the canonical one. The derivative with respect to $b$ at $b = 0$ (compliant mesh) is
the smoothed $-k_g\,\mathrm{sgn}(\delta)$: finite.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._mesh import AbstractCompliantMesh
from ._smooth import dead_zone, dead_zone_slope


class Backlash(AbstractCompliantMesh):
    """Free play of total width $2b$ in a compliant gear mesh.

    **Fields:**

    - `b`: half-width of the gap, rad, output side (null 0).
    - `compliance`: mesh compliance $1/k_g$ in contact, rad/(N m), output side
      (0: rigid; then `b` must be 0).
    - `c_g`: mesh damping in contact, N m s/rad, output side.
    - `width`: smoothing width $\\varepsilon$ of the gap's edges, rad (a setting,
      not fitted; > 0).
    """

    b: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    compliance: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    c_g: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    width: Float[Array, ""] = eqx.field(default=1e-5, converter=as_float)

    name: ClassVar[str] = "backlash"
    parameters: ClassVar[dict[str, str]] = {
        "b": "b",
        "1/k_g": "compliance",
        "c_g": "c_g",
    }
    settings: ClassVar[tuple[str, ...]] = ("width",)

    rules: ClassVar[tuple[v.Rule, ...]] = (
        v.non_negative("b", "compliance", "c_g")
        + v.positive("width")
        + (
            v.Relation(
                ("b", "compliance"),
                "a gap needs a compliant mesh (compliance > 0), or b must be 0",
                lambda b, c: (b <= 0) | (c > 0),
            ),
        )
    )

    def mesh_spring(self, delta):
        return dead_zone(delta, self.b, self.width)

    def mesh_damping(self, delta, rate):
        return self.c_g * dead_zone_slope(delta, self.b, self.width) * rate

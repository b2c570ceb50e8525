r"""`coulomb_friction`: dry friction in the gear train (MODEL-SPEC section 7).

A torque $-T_c\,\mathrm{sgn}(\dot\theta)$ at the beam root (output side), added to
the generalised force on $\theta$. Its power $-T_c\dot\theta\,\mathrm{sgn}(\dot\theta)
\le 0$: it only dissipates.

**Smoothing.** $\mathrm{sgn}(\dot\theta) \approx \tanh(\dot\theta/\varepsilon)$ with
`width` $\varepsilon$ (rad/s, a setting; default $10^{-3}$ rad/s, about 0.5 % of the
30 deg slew's peak rate): within $2T_c e^{-2|\dot\theta|/\varepsilon}$ of the exact
law. Near rest the smoothed law is a viscous damper of rate $T_c/\varepsilon$, so
the hub creeps where the exact law would stick; the creep vanishes as
$\varepsilon \to 0$. The power stays $\le 0$ for every $\varepsilon$.

**Null.** At $T_c = 0$ the force is exactly zero and the model the canonical one;
the derivative with respect to $T_c$ there is $-\tanh(\dot\theta/\varepsilon)$.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractForceEffect, Signals
from ._smooth import smooth_sign


class CoulombFriction(AbstractForceEffect):
    """Gear-train dry friction at the beam root.

    **Fields:**

    - `T_c`: friction torque, N m, output side (null 0).
    - `width`: smoothing width $\\varepsilon$ of $\\mathrm{sgn}(\\dot\\theta)$,
      rad/s (a setting, not fitted; > 0).
    """

    T_c: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    width: Float[Array, ""] = eqx.field(default=1e-3, converter=as_float)

    name: ClassVar[str] = "coulomb_friction"
    parameters: ClassVar[dict[str, str]] = {"T_c": "T_c"}
    settings: ClassVar[tuple[str, ...]] = ("width",)

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("T_c") + v.positive("width")

    def torque(self, theta_dot) -> Array:
        """$-T_c\\tanh(\\dot\\theta/\\varepsilon)$, N m."""
        return -self.T_c * smooth_sign(theta_dot, self.width)

    def hub_forces(self, state, s: Signals, model):
        return jnp.zeros_like(s.w).at[0].set(self.torque(s.w_dot[0]))

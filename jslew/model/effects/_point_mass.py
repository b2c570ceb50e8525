r"""`point_mass`: a concentrated mass on the panel (MODEL-SPEC section 7a).

A mass $m$ at span station $x_m = \xi_m l$ (a tip target, a sensor mount, a cable
clamp) moves with the panel: its kinetic energy
$\tfrac12 m\,(x_m\dot\theta + \dot y(x_m))^2$, $\dot y(x_m) = \sum_i \phi_i(x_m)\dot q_i$,
adds to eq. 14's Rayleigh-Ritz mass matrix the outer product $m\,b\,b^\top$ of
$b = (x_m, \phi_1(x_m), \dots, \phi_n(x_m))$:

- $m_{00} \mathrel{+}= m x_m^2$ (the hub's rotary inertia),
- $m_{0i} \mathrel{+}= m x_m\phi_i(x_m)$ (the rigid-body coupling),
- $m_{ij} \mathrel{+}= m\,\phi_i(x_m)\phi_j(x_m)$.

It carries no stiffness, no drag and no gravity (the slew is horizontal).

**Station.** On the panel, $0 \le \xi_m \le 1$, or on a rigid bracket past its free
tip up to `PAST_TIP`: at the free end $\phi_i'' = \phi_i''' = 0$, so the beam
functions continued past $\xi = 1$ are the bracket's rigid motion
$\phi_i(l) + (x - l)\phi_i'(l)$ to third order in the overhang. A fitted station
then has the tip (a target) inside its range: with the range ending at the tip, a
fit of a tip mass walks into the rule and stops there, short of the minimum.

**Null.** $m = 0$ adds 0 to every entry: exactly the canonical model, at any
station (the station is then not determined: the score test takes $m$ at the tip).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._modes import mode_shapes
from .._validation import as_float
from ._base import AbstractStructureEffect

#: The farthest station of a concentrated mass or spring, as a fraction of the span:
#: 5 % past the tip, on a rigid bracket (module docstring).
PAST_TIP = 1.05

if TYPE_CHECKING:
    from .._model import SlewModel
    from .._panel import Structure


class PointMass(AbstractStructureEffect):
    """A concentrated mass at one span station.

    **Fields:**

    - `mass`: $m$, kg (null 0; parameter `m_p`).
    - `xi`: its station as a fraction $x_m/l$ of the span, in [0, `PAST_TIP`] (past 1:
      on a rigid bracket beyond the tip; default 1: the tip; parameter `xi_p`).
    """

    mass: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    xi: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)

    name: ClassVar[str] = "point_mass"
    parameters: ClassVar[dict[str, str]] = {"m_p": "mass", "xi_p": "xi"}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("mass") + (
        v.Bound(
            "xi",
            0.0,
            PAST_TIP,
            text=f"the mass must sit on the panel or a bracket at its tip: x_m/l in "
            f"[0, {PAST_TIP:g}]",
        ),
    )

    def structure(self, structure: Structure, model: SlewModel) -> Structure:
        x = self.xi * model.panel.length
        b = jnp.concatenate([x[None], mode_shapes(model.n_modes, self.xi[None])[:, 0]])
        mass = structure.mass + self.mass * jnp.outer(b, b)
        return eqx.tree_at(lambda s: s.mass, structure, mass)

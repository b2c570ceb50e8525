r"""`point_spring`: a concentrated rotational spring on the panel (MODEL-SPEC
section 7a).

A rotational spring $k_r$ at span station $x_r = \xi_r l$ (a cable, a stiffener, a
clamp) resists the slope there: its potential energy $\tfrac12 k_r\,y'(x_r)^2$,
$y'(x_r) = \sum_i \phi_i'(x_r) q_i$, adds to eq. 14's stiffness matrix
$k_{ij} \mathrel{+}= k_r\,\phi_i'(x_r)\phi_j'(x_r)$ (the hub row and column stay 0:
the spring bends the panel, it does not hold the hub).

**Null.** $k_r = 0$ adds 0: exactly the canonical model, at any station (the score
test takes $k_r$ at the tip, where the clamped-free slopes are largest).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._modes import beta_roots, mode_slopes
from .._validation import as_float
from ._base import AbstractStructureEffect
from ._point_mass import PAST_TIP

if TYPE_CHECKING:
    from .._model import SlewModel
    from .._panel import Structure


class PointSpring(AbstractStructureEffect):
    """A concentrated rotational spring at one span station.

    **Fields:**

    - `k_r`: its stiffness, N m/rad (null 0; parameter `k_r`).
    - `xi`: its station as a fraction $x_r/l$ of the span, in [0, `PAST_TIP`] (past 1:
      on a rigid bracket beyond the tip, whose slope is the tip's: the beam functions'
      slopes continue so to third order, `jslew.model.effects._point_mass`; default 1:
      the tip; parameter `xi_r`).
    """

    k_r: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    xi: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)

    name: ClassVar[str] = "point_spring"
    parameters: ClassVar[dict[str, str]] = {"k_r": "k_r", "xi_r": "xi"}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("k_r") + (
        v.Bound(
            "xi",
            0.0,
            PAST_TIP,
            text=f"the spring must sit on the panel or a bracket at its tip: x_r/l in "
            f"[0, {PAST_TIP:g}]",
        ),
    )

    def structure(self, structure: Structure, model: SlewModel) -> Structure:
        n = model.n_modes
        slope = mode_slopes(n, self.xi[None])[:, 0] * beta_roots(n) / model.panel.length
        add = self.k_r * jnp.outer(slope, slope)
        stiffness = structure.stiffness.at[1:, 1:].add(add)
        return eqx.tree_at(lambda s: s.stiffness, structure, stiffness)

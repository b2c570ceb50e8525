r"""`added_mass`: air moving with the panel, its virtual mass (MODEL-SPEC section 7).

In air, $\rho \to \rho + \mu_a$ in every mass integral of eq. 14 (hub rotation,
coupling and modal masses alike); in vacuum nothing changes. Potential-flow theory
for a flat plate of width $W$ moving normal to itself gives
$\mu_a = \tfrac{\pi}{4}\rho_a W^2$, about 0.37 kg/m for Table 1's panel and air
(`theory_mu_a`). Added mass lowers the natural frequencies; drag, not this, damps.

**Null.** At $\mu_a = 0$, $\rho + 0 = \rho$ exactly: the canonical model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractMassEffect

if TYPE_CHECKING:
    from .._model import SlewModel


class AddedMass(AbstractMassEffect):
    """Virtual mass of the air, in air only.

    **Fields:**

    - `mu_a`: added mass per length, kg/m (null 0; theory
      $\\tfrac{\\pi}{4}\\rho_a W^2 \\approx 0.37$).
    """

    mu_a: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "added_mass"
    parameters: ClassVar[dict[str, str]] = {"mu_a": "mu_a"}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("mu_a")

    def mass_per_length(self, rho, model: SlewModel):
        if model.atmosphere.name != "air":
            return rho
        return rho + self.mu_a


def theory_mu_a(model: SlewModel) -> Array:
    """$\\tfrac{\\pi}{4}\\rho_a W^2$, kg/m: the flat plate's potential-flow added mass
    in `model`'s atmosphere."""
    return jnp.pi / 4 * model.atmosphere.rho_a * model.panel.width**2

r"""`bending_drag`: the reduced drag with part of the bending velocity (MODEL-SPEC
section 7).

For a model that starts from `reduced` drag (eqs. 11-12, the quadratic drag sees only
$v = x\dot\theta$), the quadratic drag sees $v_\kappa = x\dot\theta + \kappa\dot y$:
$\kappa = 0$ is `reduced`, $\kappa = 1$ is `full` (eqs. 8-9). The effect adds the
difference as a generalised force,

$Q_\kappa - Q_0$, with
$Q_\kappa = -C_1\int_0^l v_\kappa|v_\kappa|\,(x, \phi_1..\phi_n)\,dx$,

integrated by the model's composite `drag_quadrature` (the integrand has a kink,
MODEL-SPEC section 2). With $\kappa = 1$ the drag equals `full` to the difference
between the reduced drag's rule and the composite one for the smooth integrals
$\int x^2(x, \phi_i)dx$ (converged: about 1e-12 relative).

A model with `full` drag already has $\kappa = 1$: the effect refuses it (a
`ValueError` when the model is traced, e.g. by `simulate`).

**Null.** At $\kappa = 0$, $v_\kappa = v_0$ to the last bit and the added force is
exactly 0: the `reduced` canonical model. The derivative with respect to $\kappa$
there is $-2C_1\int|x\dot\theta|\,\dot y\,(x, \phi_i)\,dx$: finite.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..._exceptions import InvalidInput
from .. import _validation as v
from .._quadrature import drag_rule
from .._small import matvec, vecmat
from .._validation import as_float
from ._base import AbstractForceEffect, Signals


class BendingDrag(AbstractForceEffect):
    """Share $\\kappa$ of the bending velocity in the quadratic drag of a `reduced`
    model.

    **Fields:**

    - `kappa`: $\\kappa$, dimensionless, $\\ge 0$ (null 0: `reduced`; 1: `full`).
    """

    kappa: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "bending_drag"
    parameters: ClassVar[dict[str, str]] = {"kappa": "kappa"}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("kappa")

    def hub_forces(self, state, s: Signals, model) -> Array:
        if model.drag != "reduced":
            raise InvalidInput(
                f"bending_drag needs a model with drag='reduced', got "
                f"drag={model.drag!r} (full drag already sees the whole bending "
                "velocity, kappa = 1)"
            )
        # The `full` drag's rule: basis [xi; phi_1..phi_n] at the nodes, weights on
        # [0, 1] (numpy constants, shared across a batch).
        basis, weights = drag_rule(model.n_modes, *model.drag_quadrature)
        length = model.panel.length
        v0 = (length * s.w_dot[0]) * basis[0]
        vk = v0 + vecmat(self.kappa * s.w_dot[1:], basis[1:], model.small_products)
        q = matvec(basis, (vk * jnp.abs(vk) - v0 * jnp.abs(v0)) * weights, model.small_products)
        # Q_0 = -l^2 int C1 (..) xi dxi,  Q_i = -l int C1 (..) phi_i dxi
        scale = (model.atmosphere.C1 * length) * jnp.concatenate(
            [length[None], jnp.ones(model.n_modes)]
        )
        return -scale * q

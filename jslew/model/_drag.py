r"""Air drag as generalised forces on $w = (\theta, q_1..q_n)$ (paper eqs. 4-14,
MODEL-SPEC section 2).

Per unit length the air pushes with $-(C_1 v|v| + C_2 v)$, $v = x\dot\theta + \dot y$.
Its virtual work (eq. 7) gives the generalised forces

- `full` (eqs. 8-9): $Q_0 = -\int (C_1 v|v| + C_2 v)\,x\,dx$,
  $Q_i = -\int (C_1 v|v| + C_2 v)\,\phi_i\,dx$;
- `reduced` (eqs. 11-12, 14, valid when $x\dot\theta \gg \dot y$):
  $Q = -d_a\dot w - f\,\dot\theta|\dot\theta|$.

The $C_2$ part is linear and the same in both: $-d_a\dot w$. The $C_1$ part of
`full` is integrated by the composite rule of `SlewModel.drag_quadrature`. A drag
that sees $v = x\dot\theta + \kappa\dot y$ (the `bending_drag` effect) is the
`full` integral with $\kappa\dot y$; `reduced` is its $\kappa = 0$.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ._model import Assembled
from ._quadrature import drag_rule
from ._small import matvec, vecmat


def drag_force(sys: Assembled, w_dot: Float[Array, " n+1"], kappa=None) -> Float[Array, " n+1"]:
    """Generalised drag force on $w$.

    **Arguments:**

    - `sys`: the assembled model.
    - `w_dot`: $\\dot w = (\\dot\\theta, \\dot q)$.
    - `kappa`: share of the bending velocity the quadratic drag sees; `None` for the
      model's own drag (`full`: 1, `reduced`: 0).
    """
    how = sys.model.small_products
    linear = -matvec(sys.linear_drag, w_dot, how)
    theta_dot = w_dot[0]
    if kappa is None and sys.model.drag == "reduced":
        return linear - sys.quad_drag * theta_dot * jnp.abs(theta_dot)
    model = sys.model
    basis, weights = drag_rule(model.n_modes, *model.drag_quadrature)
    length = sys.length
    rates = jnp.concatenate([(length * theta_dot)[None], w_dot[1:]])
    if kappa is not None:
        rates = rates * jnp.concatenate([jnp.ones(1), jnp.full(model.n_modes, kappa)])
    v = vecmat(rates, basis, how)  # v(xi) = l theta_dot xi + kappa sum_i q_dot_i phi_i(xi)
    # Q_0 = -l^2 int_0^1 C1 v|v| xi dxi,  Q_i = -l int_0^1 C1 v|v| phi_i dxi
    q = matvec(basis, v * jnp.abs(v) * weights, how)
    scale = (model.atmosphere.C1 * length) * jnp.concatenate(
        [length[None], jnp.ones(model.n_modes)]
    )
    return linear - scale * q

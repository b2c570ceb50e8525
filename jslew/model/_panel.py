"""The flexible panel and its Rayleigh-Ritz structure matrices (eqs. 1-2, 13-14)."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import _validation as v


class Panel(eqx.Module):
    r"""A uniform cantilevered panel (Table 1, "Flexible panel").

    **Fields:**

    - `length`: $l$, m, from the hub axis (root) to the tip.
    - `width`: $W$, m, the panel's chord (enters only the added-mass theory).
    - `EI`: bending rigidity, N m^2 (eq. 2).
    - `rho`: mass per unit length $\rho$, kg/m (eq. 1).
    - `thickness`: $h$, m (documentation only: eq. 16's $c_s$ multiplies the
      curvature, MODEL-SPEC section 4).
    """

    length: Float[Array, ""]
    width: Float[Array, ""]
    EI: Float[Array, ""]
    rho: Float[Array, ""]
    thickness: Float[Array, ""]

    rules: ClassVar[tuple[v.Rule, ...]] = v.positive("length", "width", "EI", "rho", "thickness")

    def __check_init__(self):
        v.enforce(self)


class Structure(eqx.Module):
    r"""The structure matrices of eq. 14 for $w = (\theta, q_1..q_n)$.

    - `mass`: $m$, with $m_{00} = I_b = \int\rho x^2$, $m_{0i} = \int \rho x\phi_i$,
      $m_{ij} = \int\rho\phi_i\phi_j$.
    - `stiffness`: $k$, with $k_{ij} = \int EI\,\phi_i''\phi_j''$ and a zero hub row.
    """

    mass: Float[Array, "n+1 n+1"]
    stiffness: Float[Array, "n+1 n+1"]


def assemble_structure(length, rho, EI, xi, wq, phi, curv_unit, curv_scale) -> Structure:
    r"""Rayleigh-Ritz assembly by quadrature (eq. 14).

    **Arguments:**

    - `length`, `rho`, `EI`: panel length, mass per length (possibly with added
      mass), bending rigidity.
    - `xi`, `wq`: quadrature nodes and weights on [0, 1].
    - `phi`: $\phi_i(\xi l)$ at the nodes, `(n, Q)`.
    - `curv_unit`: $\phi_i'' l^2/\beta_i^2$ at the nodes, `(n, Q)`.
    - `curv_scale`: $(\beta_i/l)^2$, `(n,)`.
    """
    x = length * xi
    w = length * wq
    basis = jnp.concatenate([x[None, :], phi], axis=0)  # (n+1, Q): x and phi_i
    mass = rho * (basis * w) @ basis.T
    curv = curv_unit * curv_scale[:, None]
    kq = EI * (curv * w) @ curv.T
    n = phi.shape[0]
    stiffness = jnp.zeros((n + 1, n + 1)).at[1:, 1:].set(kq)
    return Structure(mass=mass, stiffness=stiffness)

"""The slewing model: panel + motor + sensors + controller + air + effects."""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._exceptions import InvalidInput
from ._atmosphere import Atmosphere
from ._controllers import AbstractController
from ._modes import beta_roots, curvature_scale, mode_curvatures, mode_shapes
from ._motor import Motor
from ._panel import Panel, Structure, assemble_structure
from ._quadrature import composite_gauss_legendre
from ._sensors import Sensors
from ._small import SmallProducts
from .effects._base import ROLES, AbstractEffect, AbstractMassEffect, AbstractStructureEffect

DragModel = Literal["full", "reduced"]


class SlewModel(eqx.Module):
    """The canonical slewing model of MODEL-SPEC sections 1-6, with optional effects
    (section 7).

    **Fields:**

    - `panel`, `motor`, `sensors`, `controller`, `atmosphere`: the physical parts.
    - `effects`: a tuple of `AbstractEffect`s, each at most once.
    - `n_modes`: number of clamped-free modes $n$ (static).
    - `drag`: `"full"` (eqs. 8-9, the true $v = x\\dot\\theta + \\dot y$) or
      `"reduced"` (eqs. 11-12, $x\\dot\\theta \\gg \\dot y$) (static).
    - `drag_quadrature`: `(panels, points)` of the composite Gauss-Legendre rule
      for the `full` drag integrals (static; the integrand has a kink).
    - `structure_quadrature`: `(panels, points)` for the smooth mass, stiffness and
      reduced-drag integrals (static; default grows with `n_modes`).
    - `small_products`: how the vector field multiplies its small matrices (static):
      `"fused"` (default; best for single solves and a few members with tangents, the
      fits) or `"dot"` (best in large batches: `simulate_batch` and the sweeps use
      it). See `jslew.model._small`.
    """

    panel: Panel
    motor: Motor
    sensors: Sensors
    controller: AbstractController
    atmosphere: Atmosphere
    effects: tuple[AbstractEffect, ...] = ()
    n_modes: int = eqx.field(static=True, default=3)
    drag: DragModel = eqx.field(static=True, default="full")
    drag_quadrature: tuple[int, int] = eqx.field(static=True, default=(12, 4))
    structure_quadrature: tuple[int, int] | None = eqx.field(static=True, default=None)
    small_products: SmallProducts = eqx.field(static=True, default="fused")

    def __check_init__(self):
        if not isinstance(self.n_modes, (int, np.integer)) or self.n_modes < 1:
            raise InvalidInput(f"SlewModel.n_modes = {self.n_modes!r}: must be an integer >= 1")
        if self.drag not in ("full", "reduced"):
            raise InvalidInput(f"SlewModel.drag = {self.drag!r}: must be 'full' or 'reduced'")
        if self.small_products not in ("dot", "fused"):
            raise InvalidInput(
                f"SlewModel.small_products = {self.small_products!r}: must be 'dot' or 'fused'"
            )
        composite_gauss_legendre(*self.drag_quadrature)
        if self.structure_quadrature is not None:
            composite_gauss_legendre(*self.structure_quadrature)
        n_gauges = np.shape(self.sensors.gauge_xi)[0]
        n_gains = np.shape(self.controller.k_o)[-1] if np.ndim(self.controller.k_o) else 0
        if n_gains != n_gauges:
            raise InvalidInput(
                f"controller.k_o has {n_gains} gains but sensors.gauge_xi has "
                f"{n_gauges} gauges: need one strain gain per gauge"
            )
        names = [e.name for e in self.effects]
        if len(set(names)) != len(names):
            raise InvalidInput(f"SlewModel.effects = {names}: each effect at most once")
        for role, family in ROLES.items():
            claim = [e.name for e in self.effects if isinstance(e, family)]
            if len(claim) > 1:
                raise InvalidInput(
                    f"SlewModel.effects: {claim} all play the {role} role; at most one may"
                )

    def effect(self, name: str) -> AbstractEffect | None:
        """The effect called `name`, or `None`."""
        for e in self.effects:
            if e.name == name:
                return e
        return None

    def role(self, role: str) -> AbstractEffect | None:
        """The effect playing `role` (`"electrical"` or `"transmission"`), or
        `None`."""
        for e in self.effects:
            if isinstance(e, ROLES[role]):
                return e
        return None

    @property
    def beta(self) -> np.ndarray:
        return beta_roots(self.n_modes)

    @property
    def mass_per_length(self) -> Float[Array, ""]:
        """$\\rho$ as every mass integral sees it (effects such as added mass
        included)."""
        rho = self.panel.rho
        for e in self.effects:
            if isinstance(e, AbstractMassEffect):
                rho = e.mass_per_length(rho, self)
        return rho


class Assembled(eqx.Module):
    """A `SlewModel` with its matrices computed once per solve (the `args` of the
    vector field).

    **Fields:**

    - `model`: the model.
    - `structure`: $m$ and $k$ of eq. 14.
    - `mass_inv`: $\\bar m^{-1}$ with the rotor inertia on $\\theta$ (rigid mesh).
    - `mass_inv_free`: $m^{-1}$ without it (compliant mesh), or `None`.
    - `linear_drag`: $d_a$ of eq. 14 ($C_2$ terms).
    - `quad_drag`: $f$ of eq. 14 ($C_1$ terms of the reduced drag).
    - `length`: $l$, m (the `full` drag rule's nodes are $x = l\\xi$; its tables of
      $\\xi$, weights and $\\phi_i(\\xi)$ are constants, see
      `jslew.model._quadrature.drag_rule`, so that they are shared, not copied, across a
      vmapped batch).
    - `strain`: $c_\\epsilon$ of eq. 16 without $c_s$: $\\phi_i''(x_j)$, `(g, n)`.
    """

    model: SlewModel
    structure: Structure
    mass_inv: Float[Array, "n+1 n+1"]
    mass_inv_free: Float[Array, "n+1 n+1"] | None
    linear_drag: Float[Array, "n+1 n+1"]
    quad_drag: Float[Array, " n+1"]
    length: Float[Array, ""]
    strain: Float[Array, "g n"]


def structure_rule(model: SlewModel) -> tuple[int, int]:
    if model.structure_quadrature is not None:
        return model.structure_quadrature
    return (max(8, model.n_modes), 8)


def assemble(model: SlewModel) -> Assembled:
    """Compute the matrices of eqs. 14-18 for `model` (differentiable)."""
    n = model.n_modes
    length = model.panel.length
    xi, wq = composite_gauss_legendre(*structure_rule(model))
    phi = mode_shapes(n, xi)
    curv = mode_curvatures(n, xi)
    structure = assemble_structure(
        length,
        model.mass_per_length,
        model.panel.EI,
        xi,
        wq,
        phi,
        curv,
        curvature_scale(n, length),
    )
    for e in model.effects:
        if isinstance(e, AbstractStructureEffect):
            structure = e.structure(structure, model)
    e1 = jnp.zeros(n + 1).at[0].set(1.0)
    m_bar = structure.mass + model.motor.output_inertia * jnp.outer(e1, e1)
    mass_inv = jnp.linalg.inv(m_bar)
    trans = model.role("transmission")
    mass_inv_free = None if trans is None else jnp.linalg.inv(structure.mass)

    x = length * xi
    w = length * wq
    basis = jnp.concatenate([x[None, :], phi], axis=0)
    atm = model.atmosphere
    linear_drag = atm.C2 * (basis * w) @ basis.T
    quad_drag = atm.C1 * (basis * w) @ (x**2)

    strain = mode_curvatures(n, model.sensors.gauge_xi).T * curvature_scale(n, length)
    return Assembled(
        model=model,
        structure=structure,
        mass_inv=mass_inv,
        mass_inv_free=mass_inv_free,
        linear_drag=linear_drag,
        quad_drag=quad_drag,
        length=length,
        strain=strain,
    )

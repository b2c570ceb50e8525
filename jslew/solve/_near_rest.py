r"""Solves near rest: the absolute tolerance follows a small slew, and a solve that
starts at rest is solved from a vanishing kick, so that derivatives stay right there
(a slew of 0, an angle gain $k_p$ of 0).

**Why.** A solve's steps are chosen by its error estimate alone (diffrax stops the
gradient through the step-size controller), and a derivative of the solve is the
derivative of the solution *on those steps*; so the steps must resolve the response
the derivative measures.

- A slew's response scales with the slew. Below $|\theta_0| \approx$ `atol / rtol`
  the absolute tolerance is more than `rtol` of the response, and once the response
  is below `atol` no step is rejected: the value is still within `atol`, but its
  derivative by the slew is resolved by nothing (at 1e-10 degrees `jax.grad` by
  `slew_deg` was 6 times off).
- A solve whose initial state is a fixed point of the (autonomous) vector field is
  at rest for all time: a slew of exactly 0, or any slew with $k_p = 0$ (no torque
  for the angle, no strain yet). Its error estimate is exactly 0, the steps grow
  tenfold until one spans the record, and every derivative is that of a Dopri8 step
  far outside its stability region (`jax.grad` by `slew_deg` at 0 was 1.1e7 against
  a finite difference of 0.0049; by `k_p` at 0, 5e16 against -0.015).

**What** (`start`).

- Where the model is at rest at slew 0 (its response is the slew's: the canonical
  model, and every effect whose initial state there is a rest), the absolute
  tolerance is at most `rtol` times the initial angle,
  $\min(\text{atol},\ \text{rtol}\,|\theta_0|)$: a small slew is solved to the same
  relative accuracy as a large one; from about 0.57 degrees up at the defaults
  (`atol` 1e-10, `rtol` 1e-8) it is `atol` itself. A model that moves at slew 0 (a
  preload) keeps `atol`: there the motion is not the slew's, and a tolerance scaled
  to the slew would be finer than float64 resolves it.
- A start at rest is solved from the same state with every velocity raised by
  `KICK` (1e-150, in each velocity's unit: its response and that response's square
  stay far from float64's underflow), at the absolute tolerance `rtol * KICK`, so
  that the steps resolve the linearised dynamics that every derivative at rest
  follows. The value is the exact one, the rest state for all time, with the kicked
  solve's derivative (`held`), which differs from the exact derivative by a relative
  1e-150.

A given initial state (`simulate(..., y0=...)`) is solved as given.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, PyTree

from ..model._model import Assembled, SlewModel
from ..model._vector_field import initial_state, vector_field

#: The velocity kick, each velocity's own unit, from which a start at rest is solved.
KICK = 1e-150


def _resting(sys: Assembled, y: PyTree) -> Bool[Array, ""]:
    """Whether `y` is a fixed point of the vector field (exactly: every rate 0)."""
    rates = jax.tree_util.tree_leaves(vector_field(0.0, y, sys))
    return jnp.all(jnp.stack([jnp.all(r == 0) for r in rates]))


def start(
    model: SlewModel,
    sys: Assembled,
    slew_deg: Float[Array, ""],
    rtol: Float[Array, ""],
    atol: Float[Array, ""],
) -> tuple[PyTree, PyTree, Bool[Array, ""], Float[Array, ""]]:
    """`(y0, solve_y0, still, solve_atol)` of a slew `slew_deg` (one model, traced):
    its initial state; the state the solve starts from (`y0`, kicked where `still`);
    whether `y0` is at rest; and the absolute tolerance the solve runs at (module
    docstring). A non-finite slew (an invalid member, held still) keeps `atol`."""
    y0 = initial_state(model, slew_deg)
    still = _resting(sys, y0)
    quiet = _resting(sys, initial_state(model, jnp.zeros_like(slew_deg)))
    theta = jax.lax.stop_gradient(jnp.abs(slew_deg)) * (jnp.pi / 180)
    scaled = jnp.where(quiet & (theta > 0) & jnp.isfinite(theta), rtol * theta, atol)
    solve_atol = jnp.minimum(atol, jnp.where(still, rtol * KICK, scaled))
    kicked = dict(y0, w_dot=y0["w_dot"] + jnp.where(still, KICK, 0.0))
    return y0, kicked, still, jax.lax.stop_gradient(solve_atol)


def held(still: Bool[Array, ""], rest: Array, ys: Array) -> Array:
    """`ys` (saved states, leading time axis) where the start is not `still`; else
    the value `rest` at every time, with the derivative of `ys` (the kicked solve)."""
    rest = jax.lax.stop_gradient(jnp.broadcast_to(rest, ys.shape))
    return jnp.where(still, rest + (ys - jax.lax.stop_gradient(ys)), ys)

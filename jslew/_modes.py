r"""Clamped-free beam eigenfunctions (MODEL-SPEC section 1, paper eq. 13).

$\phi_i(x) = \cosh b x - \cos b x - s_i(\sinh b x - \sin b x)$, $b = \beta_i/l$,
$s_i = (\sinh\beta_i - \sin\beta_i)/(\cosh\beta_i + \cos\beta_i)$, with $\beta_i$
the roots of $1 + \cos\beta\cosh\beta = 0$. With this normalisation
$\int_0^l \phi_i^2\,dx = l$ and $|\phi_i(l)| = 2$.

The plain form subtracts numbers of size $e^{\beta}$ to get a result of size 1 and
loses all accuracy once $\beta_i \gtrsim 15$. Here $\cosh - s\sinh$ is written as
$\tfrac12(1-s)e^{bx} + \tfrac12(1+s)e^{-bx}$ with
$(1-s)e^{bx} = 2 e^{bx-\beta}(e^{-\beta} + \cos\beta + \sin\beta) /
(1 + e^{-2\beta} + 2e^{-\beta}\cos\beta)$, in which nothing cancels.

Every function takes the normalised position $\xi = x/l \in [0, 1]$, so the shapes
are constants of $\xi$ and the panel length enters only through $b = \beta/l$.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


@functools.cache
def _beta_roots(n: int) -> tuple[float, ...]:
    roots = []
    for i in range(1, n + 1):
        # Roots of g(b) = cos b + 1/cosh b (same roots as 1 + cos b cosh b, but O(1)).
        b = (2 * i - 1) * np.pi / 2
        for _ in range(100):
            g = np.cos(b) + 1.0 / np.cosh(b)
            dg = -np.sin(b) - np.tanh(b) / np.cosh(b)
            step = g / dg
            b -= step
            if abs(step) < 1e-16 * b:
                break
        roots.append(float(b))
    return tuple(roots)


def beta_roots(n: int) -> np.ndarray:
    """The first `n` roots $\\beta_i$ of $1 + \\cos\\beta\\cosh\\beta = 0$."""
    if int(n) != n or n < 1:
        raise ValueError(f"n = {n!r}: the number of modes must be an integer >= 1")
    return np.array(_beta_roots(int(n)))


def _parts(beta: np.ndarray, xi: np.ndarray):
    beta = beta[:, None]
    bx = beta * xi[None, :]
    em = jnp.exp(-beta)
    s = (jnp.sinh(beta) - jnp.sin(beta)) / (jnp.cosh(beta) + jnp.cos(beta))
    s = jnp.where(beta > 20, 1.0 - 2 * (em + jnp.cos(beta) + jnp.sin(beta)) * em, s)
    # (1 - s) e^{bx}, computed without cancellation.
    grow = 2 * jnp.exp(bx - beta) * (em + jnp.cos(beta) + jnp.sin(beta))
    grow = grow / (1 + em**2 + 2 * em * jnp.cos(beta))
    decay = (1 + s) * jnp.exp(-bx)
    return bx, s, grow, decay


def mode_shapes(n: int, xi) -> Float[Array, "n x"]:
    r"""$\phi_i(\xi l)$, $i = 1..n$, at positions `xi`: shape `(n, len(xi))`."""
    bx, s, grow, decay = _parts(beta_roots(n), jnp.atleast_1d(jnp.asarray(xi, float)))
    return 0.5 * grow + 0.5 * decay - jnp.cos(bx) + s * jnp.sin(bx)


def mode_slopes(n: int, xi) -> Float[Array, "n x"]:
    r"""$l\,\phi_i'(\xi l) / \beta_i$: the slope in units of $b = \beta_i/l$."""
    bx, s, grow, decay = _parts(beta_roots(n), jnp.atleast_1d(jnp.asarray(xi, float)))
    return 0.5 * grow - 0.5 * decay + jnp.sin(bx) + s * jnp.cos(bx)


def mode_curvatures(n: int, xi) -> Float[Array, "n x"]:
    r"""$\phi_i''(\xi l)\,l^2/\beta_i^2$: the curvature in units of $b^2$.

    Multiply row $i$ by $(\beta_i/l)^2$ for the curvature in 1/m^2 per metre of
    modal amplitude.
    """
    bx, s, grow, decay = _parts(beta_roots(n), jnp.atleast_1d(jnp.asarray(xi, float)))
    return 0.5 * grow + 0.5 * decay + jnp.cos(bx) - s * jnp.sin(bx)


def curvature_scale(n: int, length: Float[Array, ""]) -> Float[Array, " n"]:
    """$(\\beta_i/l)^2$, the factor that turns `mode_curvatures` into 1/m^2."""
    return (beta_roots(n) / length) ** 2

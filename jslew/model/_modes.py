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

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._exceptions import InvalidInput


@functools.cache
def _beta_roots(n: int) -> tuple[float, ...]:
    roots = []
    for i in range(1, n + 1):
        # Roots of g(b) = cos b + 1/cosh b (same roots as 1 + cos b cosh b, but O(1)),
        # 1/cosh b as 2 e^-b / (1 + e^-2b): cosh overflows from b = 710 (mode 226).
        b = (2 * i - 1) * np.pi / 2
        for _ in range(100):
            sech = 2 * np.exp(-b) / (1 + np.exp(-2 * b))
            g = np.cos(b) + sech
            dg = -np.sin(b) - np.tanh(b) * sech
            step = g / dg
            b -= step
            if abs(step) < 1e-16 * b:
                break
        roots.append(float(b))
    return tuple(roots)


def beta_roots(n: int) -> np.ndarray:
    """The first `n` roots $\\beta_i$ of $1 + \\cos\\beta\\cosh\\beta = 0$."""
    if int(n) != n or n < 1:
        raise InvalidInput(f"n = {n!r}: the number of modes must be an integer >= 1")
    return np.array(_beta_roots(int(n)))


def _parts(n: int, xi):
    """Shared pieces of the stable form. numpy in, numpy out (tables of constants
    that stay constants under jit and vmap); JAX in, JAX out (differentiable)."""
    xp = jnp if isinstance(xi, jax.Array) else np
    xi = xp.atleast_1d(xp.asarray(xi, dtype=float))
    beta = beta_roots(n)[:, None]
    bx = beta * xi[None, :]
    em = np.exp(-beta)
    s = np.where(
        beta > 20,
        1.0 - 2 * (em + np.cos(beta) + np.sin(beta)) * em,
        (np.sinh(np.minimum(beta, 20)) - np.sin(beta))
        / (np.cosh(np.minimum(beta, 20)) + np.cos(beta)),
    )
    # (1 - s) e^{bx}, computed without cancellation.
    grow = 2 * xp.exp(bx - beta) * (em + np.cos(beta) + np.sin(beta))
    grow = grow / (1 + em**2 + 2 * em * np.cos(beta))
    decay = (1 + s) * xp.exp(-bx)
    return xp, bx, s, grow, decay


def mode_shapes(n: int, xi) -> Float[Array, "n x"]:
    r"""$\phi_i(\xi l)$, $i = 1..n$, at positions `xi`: shape `(n, len(xi))`."""
    xp, bx, s, grow, decay = _parts(n, xi)
    return 0.5 * grow + 0.5 * decay - xp.cos(bx) + s * xp.sin(bx)


def mode_slopes(n: int, xi) -> Float[Array, "n x"]:
    r"""$l\,\phi_i'(\xi l) / \beta_i$: the slope in units of $b = \beta_i/l$."""
    xp, bx, s, grow, decay = _parts(n, xi)
    return 0.5 * grow - 0.5 * decay + xp.sin(bx) + s * xp.cos(bx)


def mode_curvatures(n: int, xi) -> Float[Array, "n x"]:
    r"""$\phi_i''(\xi l)\,l^2/\beta_i^2$: the curvature in units of $b^2$.

    Multiply row $i$ by $(\beta_i/l)^2$ for the curvature in 1/m^2 per metre of
    modal amplitude.
    """
    xp, bx, s, grow, decay = _parts(n, xi)
    return 0.5 * grow + 0.5 * decay + xp.cos(bx) - s * xp.sin(bx)


def curvature_scale(n: int, length: Float[Array, ""]) -> Float[Array, " n"]:
    """$(\\beta_i/l)^2$, the factor that turns `mode_curvatures` into 1/m^2."""
    return (beta_roots(n) / length) ** 2

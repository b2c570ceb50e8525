r"""Smoothed versions of the non-smooth laws of the effects (MODEL-SPEC section 7).

Each law is smoothed over a **width** $\varepsilon$, a setting of the effect, never a
fitted parameter, so that trajectories and their gradients exist; each converges to
the exact law as $\varepsilon \to 0$. The formulas are arranged so that at an effect's
null value (a zero gap, a zero deadband, a zero friction torque) the canonical
arithmetic comes out to the last bit, whatever $\varepsilon$, while the derivative
with respect to the null parameter is the smoothed one (finite, and what a score
test at the null needs).

- `smooth_sign(x, eps)` $= \tanh(x/\varepsilon)$: error $\le 2e^{-2|x|/\varepsilon}$.
- `smooth_clip(x, b, eps)` $= \tfrac12(|x+b|_\varepsilon - |x-b|_\varepsilon)$ with
  $|z|_\varepsilon = \sqrt{z^2+\varepsilon^2}$: $\mathrm{clip}(x,-b,b)$ to within
  $\varepsilon/2$ at the corners $x = \pm b$ and $O(\varepsilon^2/|x \mp b|)$ away
  from them; exactly 0 when $b = 0$.
- `dead_zone(x, b, eps)` $= x - $ `smooth_clip(x, b, eps)`: nothing inside
  $|x| < b$, $x \mp b$ outside; exactly $x$ when $b = 0$.
- `dead_zone_slope(x, b, eps)` $= \partial$ `dead_zone` $/\partial x$ in $[0, 1]$:
  the smoothed indicator of "outside the gap"; exactly 1 when $b = 0$.
"""

from __future__ import annotations

import jax.numpy as jnp


def smooth_sign(x, eps):
    """$\\mathrm{sgn}(x)$ smoothed: $\\tanh(x/\\varepsilon)$."""
    return jnp.tanh(x / eps)


def smooth_clip(x, b, eps):
    """$\\mathrm{clip}(x, -b, b)$ smoothed over `eps`; exactly 0 at `b = 0`."""
    return 0.5 * (jnp.sqrt((x + b) ** 2 + eps**2) - jnp.sqrt((x - b) ** 2 + eps**2))


def dead_zone(x, b, eps):
    """$x - \\mathrm{clip}(x, -b, b)$ smoothed over `eps`; exactly `x` at `b = 0`."""
    return x - smooth_clip(x, b, eps)


def dead_zone_slope(x, b, eps):
    """$d$ `dead_zone` $/dx$: smoothed 0 inside the gap, 1 outside; exactly 1 at
    `b = 0`."""
    inner = (x + b) / jnp.sqrt((x + b) ** 2 + eps**2)
    outer = (x - b) / jnp.sqrt((x - b) ** 2 + eps**2)
    return 1.0 - 0.5 * (inner - outer)

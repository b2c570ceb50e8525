r"""Potentiometer and strain gauges (paper eq. 16, MODEL-SPEC section 4).

$e_p = c_p\theta$, $e_{oj} = -c_s\sum_i \phi_i''(x_j) q_i$.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._exceptions import InvalidInput
from . import _validation as v


class Sensors(eqx.Module):
    r"""Conversion factors and gauge stations (Table 1, "Conversion factors").

    **Fields:**

    - `c_p`: potentiometer gain, V/rad: $e_p = c_p\theta$.
    - `c_s`: strain-gauge gain, V per unit curvature (1/m): $e_{oj} = -c_s y''(x_j)$.
      The minus sign and the use of the curvature (not $h y''/2$) are MODEL-SPEC
      section 4's decisions.
    - `gauge_xi`: gauge stations as fractions $x_j/l$ of the span, each in [0, 1];
      canonically (0, 0.22, 0.5), recorded as `e_o1, e_o2, e_o3`.
    """

    c_p: Float[Array, ""]
    c_s: Float[Array, ""]
    gauge_xi: Float[Array, " g"]

    rules: ClassVar[tuple[v.Rule, ...]] = v.finite("c_p", "c_s") + (
        v.Bound("gauge_xi", 0.0, 1.0, text="gauges must lie on the panel: every x_j/l in [0, 1]"),
    )

    def __check_init__(self):
        v.enforce(self)
        if jnp.ndim(self.gauge_xi) != 1 or jnp.shape(self.gauge_xi)[0] < 1:
            raise InvalidInput(
                f"Sensors.gauge_xi has shape {jnp.shape(self.gauge_xi)}: must be a "
                "1-d array of at least one gauge station"
            )

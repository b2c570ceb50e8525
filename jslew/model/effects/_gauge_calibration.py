r"""`gauge_calibration`: each strain gauge's own constant (MODEL-SPEC section 7a).

Gauge $j$ reads $s_j c_s$ instead of Table 1's $c_s$:
$e_{oj} = -s_j c_s \sum_i \phi_i''(x_j) q_i$. The scale is the sensor's (its gauge
factor, its bridge's excitation, its amplifier's gain), so where the controller
reads that gauge it sees the same scaled signal; the record too. The pot's constant
needs no effect: it is the core parameter `c_p` (the pot reads $c_p\theta$,
controller included).

One parameter per gauge, named `c_s_<channel>`: `c_s_e_o1`, `c_s_e_o2`, `c_s_e_o3`
(fields `e_o1`, `e_o2`, `e_o3`), each the gauge's constant in units of Table 1's
$c_s$ (dimensionless: the gauge's constant is `c_s_e_oj` x `c_s` V per unit
curvature). A gauge the model does not have ignores its scale.

**Null.** Every scale 1: $1 \cdot e_{oj}$, exactly the canonical signals.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractSensorEffect

if TYPE_CHECKING:
    from .._model import SlewModel

GAUGES = ("e_o1", "e_o2", "e_o3")


class GaugeCalibration(AbstractSensorEffect):
    """Per-gauge calibration scales.

    **Fields:**

    - `e_o1`, `e_o2`, `e_o3`: gauge $j$'s constant over Table 1's $c_s$,
      dimensionless (null 1; parameters `c_s_e_o1`, `c_s_e_o2`, `c_s_e_o3`).
    """

    e_o1: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)
    e_o2: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)
    e_o3: Float[Array, ""] = eqx.field(default=1.0, converter=as_float)

    name: ClassVar[str] = "gauge_calibration"
    parameters: ClassVar[dict[str, str]] = {f"c_s_{g}": g for g in GAUGES}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.positive(*GAUGES)

    def sensed(self, e_p, e_o, model: SlewModel):
        scale = jnp.stack([getattr(self, g) for g in GAUGES])[: e_o.shape[0]]
        return e_p, e_o * scale

r"""`motor_deadband`: the amplifier passes nothing for small commands (MODEL-SPEC
section 7).

$e_{a,\mathrm{eff}} = e_a - \mathrm{clip}(e_a, -e_0, e_0)$: zero for
$|e_a| < e_0$, $e_a \mp e_0$ beyond. The armature receives $e_{a,\mathrm{eff}}$; the
recorded `e_a` is the command before the deadband.

**Smoothing.** $\mathrm{clip}(e, -e_0, e_0) \approx
\tfrac12(|e+e_0|_\varepsilon - |e-e_0|_\varepsilon)$, $|z|_\varepsilon =
\sqrt{z^2+\varepsilon^2}$, with `width` $\varepsilon$ (V, a setting; default
$10^{-3}$ V, against commands of a few V): within $\varepsilon/2$ of the exact law at
$|e| = e_0$, $O(\varepsilon^2/||e| - e_0|)$ elsewhere, and $|e_{a,\mathrm{eff}}| \le
|e_a|$ with the sign of $e_a$ for every $\varepsilon$.

**Null.** At $e_0 = 0$ the clip is exactly 0 and the command passes unchanged (to
the last bit); the derivative with respect to $e_0$ there is the smoothed
$-\mathrm{sgn}(e_a)$.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from .. import _validation as v
from .._validation import as_float
from ._base import AbstractCommandEffect
from ._smooth import dead_zone


class MotorDeadband(AbstractCommandEffect):
    """Amplifier deadband.

    **Fields:**

    - `e_0`: half-width of the deadband, V (null 0).
    - `width`: smoothing width $\\varepsilon$ of its edges, V (a setting, not
      fitted; > 0).
    """

    e_0: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    width: Float[Array, ""] = eqx.field(default=1e-3, converter=as_float)

    name: ClassVar[str] = "motor_deadband"
    parameters: ClassVar[dict[str, str]] = {"e_0": "e_0"}
    settings: ClassVar[tuple[str, ...]] = ("width",)

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("e_0") + v.positive("width")

    def command(self, e_a, model) -> Array:
        return dead_zone(e_a, self.e_0, self.width)

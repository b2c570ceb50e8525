r"""Bijections from the unconstrained fit coordinate $u \in \mathbb{R}$ to a
parameter's value $v$ (STYLE.md: fit in an unconstrained space).

- `log`: $v = e^u$, for positive quantities; a step in $u$ is a relative change.
- `bounded`: $v = a + (b - a)\,\sigma(u)$ with the logistic $\sigma$, for a value
  known to lie in $(a, b)$.
- `identity`: $v = u$, for signed quantities (gains, offsets).
"""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jslew import InvalidInput

TransformKind = Literal["log", "bounded", "identity"]
TRANSFORMS: tuple[str, ...] = ("log", "bounded", "identity")


class Transform(eqx.Module):
    """One parameter's map $u \\mapsto v$.

    **Fields:**

    - `kind`: `"log"`, `"bounded"` or `"identity"` (static).
    - `lower`, `upper`: the open interval $(a, b)$ of `bounded`; unused otherwise.
    """

    kind: TransformKind = eqx.field(static=True)
    lower: Float[Array, ""]
    upper: Float[Array, ""]

    def __check_init__(self):
        if self.kind not in TRANSFORMS:
            raise InvalidInput(f"transform = {self.kind!r}: must be one of {', '.join(TRANSFORMS)}")

    def value(self, u):
        """$v(u)$."""
        if self.kind == "log":
            return jnp.exp(u)
        if self.kind == "bounded":
            return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(u)
        return u

    def slope(self, u):
        """$dv/du$, for the delta method."""
        if self.kind == "log":
            return jnp.exp(u)
        if self.kind == "bounded":
            s = jax.nn.sigmoid(u)
            return (self.upper - self.lower) * s * (1 - s)
        return jnp.ones_like(u)

    def coordinate(self, v) -> float:
        """$u(v)$ (eager, numpy): the inverse of `value`."""
        v = float(v)
        if self.kind == "log":
            return float(np.log(v))
        if self.kind == "bounded":
            lo, hi = float(self.lower), float(self.upper)
            x = (v - lo) / (hi - lo)
            return float(np.log(x) - np.log1p(-x))
        return v

    def admits(self, v) -> bool:
        """Whether `v` lies in the transform's range (open for `log`, `bounded`)."""
        v = float(v)
        if not np.isfinite(v):
            return False
        if self.kind == "log":
            return v > 0
        if self.kind == "bounded":
            return float(self.lower) < v < float(self.upper)
        return True

    def rule(self) -> str:
        """The range in words, for error messages."""
        if self.kind == "log":
            return "must be > 0 (log transform)"
        if self.kind == "bounded":
            return f"must lie in ({float(self.lower):g}, {float(self.upper):g}) (bounded)"
        return "must be finite"

    def label(self, name: str) -> str:
        """The fit coordinate written in terms of the parameter, e.g. `log C1`."""
        if self.kind == "log":
            return f"log {name}"
        if self.kind == "bounded":
            return f"logit(({name} - {float(self.lower):g})/{float(self.upper - self.lower):g})"
        return name


def make_transform(
    kind: TransformKind, lower: float | None = None, upper: float | None = None
) -> Transform:
    """A `Transform`; `bounded` needs finite `lower < upper`."""
    if kind == "bounded":
        if lower is None or upper is None:
            raise InvalidInput("transform 'bounded' needs both lower and upper bounds")
        if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
            raise InvalidInput(f"bounds ({lower!r}, {upper!r}): need finite lower < upper")
    elif lower is not None or upper is not None:
        raise InvalidInput(
            f"bounds are given but transform = {kind!r}; bounds need transform 'bounded'"
        )
    lo = 0.0 if lower is None else float(lower)
    hi = 1.0 if upper is None else float(upper)
    return Transform(kind=kind, lower=jnp.asarray(lo, float), upper=jnp.asarray(hi, float))

r"""Bijections from the unconstrained fit coordinate $u \in \mathbb{R}$ to a
parameter's value $v$ (STYLE.md: fit in an unconstrained space).

`AbstractTransform` declares a transform; the final classes fill it:

- `Log()`: $v = e^u$, for positive quantities; a step in $u$ is a relative change.
- `Bounded(lower, upper)`: $v = a + (b - a)\,\sigma(u)$ with the logistic $\sigma$,
  for a value known to lie in $(a, b)$.
- `Identity()`: $v = u$, for signed quantities (gains, offsets).

A transform's class is part of a compiled fit program (it is the pytree's
structure); `Bounded`'s bounds are arrays, traced, so new bounds compile nothing.
`make_transform(kind, lower, upper)` makes one from its name (`kind`: one of
`TRANSFORMS`), the shortcut `FreeParameter(transform="identity")` uses.
"""

# No `from __future__ import annotations` here: equinox reads `AbstractClassVar` from
# evaluated annotations only.

import abc
import math
from typing import ClassVar, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jslew import InvalidInput

TransformKind = Literal["log", "bounded", "identity"]


class AbstractTransform(eqx.Module):
    """One parameter's map $u \\mapsto v$.

    **Class variable:** `kind`, the transform's name (`"log"`, `"bounded"`,
    `"identity"`), as reports and `make_transform` write it.
    """

    kind: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def value(self, u):
        """$v(u)$ (traceable)."""

    @abc.abstractmethod
    def slope(self, u):
        """$dv/du$, for the delta method (traceable)."""

    @abc.abstractmethod
    def coordinate(self, v) -> float:
        """$u(v)$ (eager, numpy): the inverse of `value`."""

    @abc.abstractmethod
    def interval(self) -> tuple[float, float]:
        """The range of $v$, `(lo, hi)` (open; infinite ends where unbounded)."""

    @abc.abstractmethod
    def rule(self) -> str:
        """The range in words, for error messages."""

    @abc.abstractmethod
    def label(self, name: str) -> str:
        """The fit coordinate written in terms of the parameter, e.g. `log C1`."""

    @abc.abstractmethod
    def start(self, u0: float, z: float, spread: float) -> float:
        """A start's coordinate about `u0` at the design point `z` in $[-1, 1]$, for
        a design `spread` wide (`fitting.optimisation._optimise.spread_starts`)."""

    def admits(self, v) -> bool:
        """Whether `v` lies in the transform's range."""
        v = float(v)
        lo, hi = self.interval()
        return bool(np.isfinite(v)) and lo < v < hi

    def inside(self, v) -> float:
        """`v`, or, where it is at or past a finite end of a finite range, the value
        1e-6 of the range inside that end: an estimate whose coordinate ran off to
        infinity (a saturated logistic returns its bound itself in floating point) as
        a start. Unbounded ranges are left as they are (`admits` decides)."""
        v = float(v)
        lo, hi = self.interval()
        if self.admits(v) or not (math.isfinite(lo) and math.isfinite(hi)) or np.isnan(v):
            return v
        margin = 1e-6 * (hi - lo)
        return lo + margin if v <= lo else hi - margin


#: The name fitting's modules annotate transforms with.
Transform = AbstractTransform


class Log(AbstractTransform):
    """$v = e^u$: positive values."""

    kind: ClassVar[str] = "log"

    def value(self, u):
        return jnp.exp(u)

    def slope(self, u):
        return jnp.exp(u)

    def coordinate(self, v) -> float:
        return float(np.log(float(v)))

    def interval(self) -> tuple[float, float]:
        return 0.0, math.inf

    def rule(self) -> str:
        return "must be > 0 (log transform)"

    def label(self, name: str) -> str:
        return f"log {name}"

    def start(self, u0: float, z: float, spread: float) -> float:
        """Within `spread` decades of `u0`'s value."""
        return u0 + spread * math.log(10) * z


class Bounded(AbstractTransform):
    """$v = a + (b - a)\\,\\sigma(u)$: values in $(a, b)$.

    **Fields:**

    - `lower`, `upper`: $a < b$, finite.
    """

    lower: Float[Array, ""] = eqx.field(converter=lambda x: jnp.asarray(x, float))
    upper: Float[Array, ""] = eqx.field(converter=lambda x: jnp.asarray(x, float))

    kind: ClassVar[str] = "bounded"

    def __check_init__(self):
        if isinstance(self.lower, jax.core.Tracer) or isinstance(self.upper, jax.core.Tracer):
            return
        lo, hi = float(self.lower), float(self.upper)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise InvalidInput(f"bounds ({lo!r}, {hi!r}): need finite lower < upper")

    def value(self, u):
        return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(u)

    def slope(self, u):
        s = jax.nn.sigmoid(u)
        return (self.upper - self.lower) * s * (1 - s)

    def coordinate(self, v) -> float:
        lo, hi = float(self.lower), float(self.upper)
        x = (float(v) - lo) / (hi - lo)
        return float(np.log(x) - np.log1p(-x))

    def interval(self) -> tuple[float, float]:
        return float(self.lower), float(self.upper)

    def rule(self) -> str:
        return f"must lie in ({float(self.lower):g}, {float(self.upper):g}) (bounded)"

    def label(self, name: str) -> str:
        return f"logit(({name} - {float(self.lower):g})/{float(self.upper - self.lower):g})"

    def start(self, u0: float, z: float, spread: float) -> float:
        """Anywhere in the central range, $|u| \\le 3$ `spread`."""
        return 3 * spread * z


class Identity(AbstractTransform):
    """$v = u$: signed values."""

    kind: ClassVar[str] = "identity"

    def value(self, u):
        return u

    def slope(self, u):
        return jnp.ones_like(u)

    def coordinate(self, v) -> float:
        return float(v)

    def interval(self) -> tuple[float, float]:
        return -math.inf, math.inf

    def rule(self) -> str:
        return "must be finite"

    def label(self, name: str) -> str:
        return name

    def start(self, u0: float, z: float, spread: float) -> float:
        """Within `spread` times 50 % of `u0` (of 1 where `u0` is 0)."""
        return u0 + spread * 0.5 * (abs(u0) or 1.0) * z


#: The transforms by name (`kind`), for `make_transform`.
TRANSFORM_CLASSES: dict[str, type[AbstractTransform]] = {
    cls.kind: cls for cls in (Log, Bounded, Identity)
}
TRANSFORMS: tuple[str, ...] = tuple(TRANSFORM_CLASSES)


def make_transform(
    kind: TransformKind, lower: float | None = None, upper: float | None = None
) -> AbstractTransform:
    """The transform named `kind` (one of `TRANSFORMS`); `bounded` needs finite
    `lower < upper`, the others take no bounds."""
    if kind not in TRANSFORM_CLASSES:
        raise InvalidInput(f"transform = {kind!r}: must be one of {', '.join(TRANSFORMS)}")
    if kind == Bounded.kind:
        if lower is None or upper is None:
            raise InvalidInput("transform 'bounded' needs both lower and upper bounds")
        if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
            raise InvalidInput(f"bounds ({lower!r}, {upper!r}): need finite lower < upper")
        return Bounded(lower=float(lower), upper=float(upper))
    if lower is not None or upper is not None:
        raise InvalidInput(
            f"bounds are given but transform = {kind!r}; bounds need transform 'bounded'"
        )
    return TRANSFORM_CLASSES[kind]()

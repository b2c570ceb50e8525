"""The physical rules of the parameters, one table for every tier of checking.

Each part of a model (`Panel`, `Motor`, an effect, ...) lists its rules in the class
variable `rules`, a tuple of `Bound`s and `Relation`s. The same table is read twice:

- at construction (`enforce`, from the part's `__check_init__`): a concrete value
  that breaks a rule is a `ValueError` naming the field, its value and the rule (the
  first of the three error tiers of STYLE.md);
- on traced values (`broken`, under `jit`, `vmap` or `grad`): a boolean per rule, so
  that `jslew.simulate`, `jslew.simulate_batch`, the fits' lockstep and the sweeps
  give a member that breaks one the status `invalid_parameter` (NaN outputs) instead
  of a silent number.

Every rule also requires its fields to be finite.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Collection

import jax
import jax.numpy as jnp
import numpy as np

from .._exceptions import InvalidInput


def concrete(value) -> np.ndarray | None:
    """`value` as a numpy array, or `None` when it is a tracer (not checkable now)."""
    leaves = jax.tree_util.tree_leaves(value)
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _shown(v: np.ndarray):
    return v.item() if v.ndim == 0 else v.tolist()


@dataclasses.dataclass(frozen=True)
class Bound:
    """Field `name` is finite and lies in the interval from `low` (excluded when
    `low_open`) to `high` (included); `text` is the rule in words."""

    name: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    text: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return (self.name,)

    @property
    def rule(self) -> str:
        if self.text:
            return self.text
        if math.isinf(self.low) and math.isinf(self.high):
            return "must be finite"
        if math.isinf(self.high):
            return f"must be {'>' if self.low_open else '>='} {self.low:g}"
        left = "(" if self.low_open else "["
        return f"must lie in {left}{self.low:g}, {self.high:g}]"

    def holds(self, x):
        """Elementwise, on numpy or JAX values (finite included)."""
        inside = (x > self.low) if self.low_open else (x >= self.low)
        return (abs(x) < math.inf) & inside & (x <= self.high)

    def admits(self, low: float, high: float) -> bool:
        """Whether every value from `low` to `high` (infinite ends allowed: the support
        of a distribution) keeps this rule."""
        above = low > self.low if self.low_open else low >= self.low
        return above and high <= self.high


@dataclasses.dataclass(frozen=True)
class Relation:
    """A rule between fields `names`: `holds(*values)` elementwise (numpy or JAX);
    `text` is the rule in words."""

    names: tuple[str, ...]
    text: str
    holds_fn: Callable

    @property
    def rule(self) -> str:
        return self.text

    def holds(self, *values):
        return self.holds_fn(*values)


Rule = Bound | Relation


def positive(*names: str) -> tuple[Bound, ...]:
    return tuple(Bound(n, 0.0, low_open=True) for n in names)


def non_negative(*names: str) -> tuple[Bound, ...]:
    return tuple(Bound(n, 0.0) for n in names)


def finite(*names: str) -> tuple[Bound, ...]:
    return tuple(Bound(n) for n in names)


def enforce(part) -> None:
    """Raise `ValueError` for the first rule of `type(part).rules` that a concrete
    field breaks; traced fields are not checked here (see `broken`)."""
    owner = type(part).__name__
    for rule in type(part).rules:
        values = [concrete(getattr(part, n)) for n in rule.names]
        if any(v is None for v in values):
            continue
        if isinstance(rule, Bound):
            (v,) = values
            if not np.all(np.isfinite(v)):
                raise InvalidInput(f"{owner}.{rule.name} = {_shown(v)!r}: must be finite")
            if not np.all(rule.holds(v)):
                raise InvalidInput(f"{owner}.{rule.name} = {_shown(v)!r}: {rule.rule}")
        elif not np.all(rule.holds(*values)):
            first = f"{owner}.{rule.names[0]} = {_shown(values[0])!r}"
            pairs = zip(rule.names[1:], values[1:], strict=True)
            rest = ", ".join(f"{n} = {_shown(v)!r}" for n, v in pairs)
            raise InvalidInput(f"{first} with {rest}: {rule.rule}")


def _and_finite(rule: str) -> str:
    if rule == "must be finite":
        return rule
    for lead in ("must be ", "must "):
        if rule.startswith(lead):
            return f"must be finite and {rule.removeprefix(lead)}"
    return f"must be finite; {rule}"


def broken(part, signed: Collection[str] = ()) -> list[tuple[str, jax.Array]]:
    """`(description, broken)` per rule of `part`: `broken` a traced scalar bool, true
    where any element breaks the rule. Fields named in `signed` keep only the
    finiteness of their rules (a fit's signed coordinate may cross its bound)."""
    owner = type(part).__name__
    out = []
    for rule in type(part).rules:
        values = [jnp.asarray(getattr(part, n)) for n in rule.names]
        finite_ = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in values]))
        if any(n in signed for n in rule.names):
            ok, text = finite_, "must be finite"
        else:
            ok, text = finite_ & jnp.all(rule.holds(*values)), _and_finite(rule.rule)
        out.append((f"{owner}.{', '.join(rule.names)}: {text}", ~ok))
    return out


def check(owner: str, name: str, value, rule: str, ok: Callable[[np.ndarray], np.ndarray]) -> None:
    """Raise `ValueError` unless `ok(value)` holds everywhere (and `value` is finite):
    for arguments that are no model parameter (tolerances, ...).

    **Arguments:**

    - `owner`: the function or class the argument belongs to, e.g. `"simulate"`.
    - `name`: the argument, e.g. `"rtol"`.
    - `value`: its value.
    - `rule`: the rule in words, e.g. `"must be > 0"`.
    - `ok`: elementwise predicate on the numpy value.
    """
    v = concrete(value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise InvalidInput(f"{owner}.{name} = {_shown(v)!r}: must be finite")
    if not np.all(ok(v)):
        raise InvalidInput(f"{owner}.{name} = {_shown(v)!r}: {rule}")


def as_float(x):
    """A float64 array, not weakly typed: parameters built from Python floats then
    share one compilation with those `set_parameters` makes (and are dynamic, not
    static, under `eqx.filter_jit`)."""
    return jnp.asarray(x, dtype=float)

"""Construction-time checks of physical parameters (the first of the three error
tiers: a `ValueError` naming the argument, its value and the rule).

Values that are JAX tracers (inside `jit`, `vmap` or `grad`) are not checked here:
they are checked once, where the concrete parameters are made.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np


def concrete(value) -> np.ndarray | None:
    """`value` as a numpy array, or `None` when it is a tracer (not checkable now)."""
    leaves = jax.tree_util.tree_leaves(value)
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def check(owner: str, name: str, value, rule: str, ok: Callable[[np.ndarray], np.ndarray]) -> None:
    """Raise `ValueError` unless `ok(value)` holds everywhere (and `value` is finite).

    **Arguments:**

    - `owner`: the class the field belongs to, e.g. `"Panel"`.
    - `name`: the field, e.g. `"EI"`.
    - `value`: its value.
    - `rule`: the rule in words, e.g. `"must be > 0"`.
    - `ok`: elementwise predicate on the numpy value.
    """
    v = concrete(value)
    if v is None:
        return
    shown = v.item() if v.ndim == 0 else v.tolist()
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{owner}.{name} = {shown!r}: must be finite")
    if not np.all(ok(v)):
        raise ValueError(f"{owner}.{name} = {shown!r}: {rule}")


def positive(owner: str, name: str, value) -> None:
    check(owner, name, value, "must be > 0", lambda v: v > 0)


def non_negative(owner: str, name: str, value) -> None:
    check(owner, name, value, "must be >= 0", lambda v: v >= 0)


def finite(owner: str, name: str, value) -> None:
    check(owner, name, value, "must be finite", lambda v: np.ones_like(v, bool))


def as_float(x):
    """A float64 array, not weakly typed: parameters built from Python floats then
    share one compilation with those `set_parameters` makes (and are dynamic, not
    static, under `eqx.filter_jit`)."""
    import jax.numpy as jnp

    return jnp.asarray(x, dtype=float)

"""Physical parameters by name: read and replace them in a `SlewModel`.

The names are the paper's symbols (Table 1, Table 2, eq. 15) and, for effects,
their MODEL-SPEC section 7 names. Fitting and sweeps address parameters this way.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool

from .._exceptions import InvalidInput
from . import _validation
from ._atmosphere import Atmosphere
from ._controllers import OutputFeedback, TorqueShaping
from ._model import SlewModel
from ._motor import Motor
from ._panel import Panel
from ._sensors import Sensors
from ._validation import as_float
from .effects._registry import EFFECTS

#: Core parameter name -> (part of the model, field, index into the field or None).
_CORE: dict[str, tuple[str, str, int | None]] = {
    "l": ("panel", "length", None),
    "W": ("panel", "width", None),
    "EI": ("panel", "EI", None),
    "rho": ("panel", "rho", None),
    "h": ("panel", "thickness", None),
    "k_t": ("motor", "k_t", None),
    "k_b": ("motor", "k_b", None),
    "R_a": ("motor", "R_a", None),
    "I_m": ("motor", "I_m", None),
    "N_g": ("motor", "N_g", None),
    "C_v": ("motor", "C_v", None),
    "c_p": ("sensors", "c_p", None),
    "c_s": ("sensors", "c_s", None),
    "rho_a": ("atmosphere", "rho_a", None),
    "C1": ("atmosphere", "C1", None),
    "C2": ("atmosphere", "C2", None),
    "k_p": ("controller", "k_p", None),
    "k_1": ("controller", "k_o", 0),
    "k_2": ("controller", "k_o", 1),
    "k_3": ("controller", "k_o", 2),
}


def _where(model: SlewModel, name: str) -> tuple[Callable, int | None]:
    if name in _CORE:
        part, field, index = _CORE[name]

        def where(m):
            return getattr(getattr(m, part), field)

        if index is not None and index >= jnp.shape(model.controller.k_o)[-1]:
            raise InvalidInput(f"parameter {name!r}: the model has no such gauge gain")
        return where, index
    if name == "a" and hasattr(model.controller, "a"):
        return (lambda m: m.controller.a), None
    for i, e in enumerate(model.effects):
        if name in e.parameters:
            field = e.parameters[name]
            return (lambda m, i=i, field=field: getattr(m.effects[i], field)), None
    raise InvalidInput(
        f"parameter {name!r} does not exist in this model; known: "
        + ", ".join(parameter_names(model))
    )


def parameter_names(model: SlewModel) -> list[str]:
    """Every parameter name `model` answers to."""
    names = [
        k for k, (_, _, i) in _CORE.items() if i is None or i < jnp.shape(model.controller.k_o)[-1]
    ]
    if hasattr(model.controller, "a"):
        names.append("a")
    for e in model.effects:
        names.extend(e.parameters)
    return names


def get_parameter(model: SlewModel, name: str):
    """The value of parameter `name` (see `parameter_names`)."""
    where, index = _where(model, name)
    value = where(model)
    return value if index is None else value[..., index]


def set_parameters(
    model: SlewModel, values: Mapping[str, object], *, check: bool = True
) -> SlewModel:
    """A copy of `model` with the named parameters replaced (differentiable: the
    values may be traced). With `check=False` the construction rules are not re-run:
    for fit coordinates that may stray outside the physical range (a signed estimate
    of `C_v` that says "less damping than the motor's own")."""
    for name, value in values.items():
        where, index = _where(model, name)
        value = as_float(value)
        if index is not None:
            value = where(model).at[..., index].set(value)
        model = eqx.tree_at(where, model, value)
    if check:
        validate(model)
    return model


_PARTS = ("panel", "motor", "sensors", "controller", "atmosphere")


def _parts(model: SlewModel) -> list:
    """The parts holding parameters: `_PARTS`, then the effects."""
    return [getattr(model, p) for p in _PARTS] + list(model.effects)


def validate(model: SlewModel) -> None:
    """Re-run every construction check of `model` and its parts (`eqx.tree_at`
    bypasses `__init__`). Traced values are skipped (`parameter_checks` covers them)."""
    for part in [*_parts(model), model]:
        check = getattr(part, "__check_init__", None)
        if check is not None:
            check()


def _checks(model: SlewModel, signed: Collection[str]) -> list[tuple[str, Array]]:
    waived: dict[int, set[str]] = {}
    for name in signed:
        if name in _CORE:
            part, field, _ = _CORE[name]
            waived.setdefault(_PARTS.index(part), set()).add(field)
        for i, e in enumerate(model.effects):
            if name in e.parameters:
                waived.setdefault(len(_PARTS) + i, set()).add(e.parameters[name])
    return [
        found
        for i, part in enumerate(_parts(model))
        for found in _validation.broken(part, waived.get(i, ()))
    ]


def parameter_checks(model: SlewModel, *, signed: Collection[str] = ()) -> Bool[Array, " R"]:
    """The physical rules of every part of `model` (the same table as the construction
    checks, `jslew.model._validation`) evaluated on its values, traced or not: a few
    comparisons, once per solve. True where the model breaks rule `r` of
    `parameter_rules(model)`.

    **Arguments:**

    - `model`: one (unbatched) `SlewModel`; `jax.vmap` this over a batch.
    - `signed`: parameter names (`parameter_names`) whose sign rule is waived, only
      their finiteness checked: a fit's signed coordinates (`C2`, `C_v` whose truth may
      be 0) may cross their bound.
    """
    return jnp.stack([bad for _, bad in _checks(model, signed)])


def parameter_rules(model: SlewModel, *, signed: Collection[str] = ()) -> tuple[str, ...]:
    """The rules `parameter_checks` evaluates, in words, e.g.
    `"Panel.EI: must be finite and > 0"` (static: they depend on the model's structure
    only)."""
    return tuple(rule for rule, _ in _checks(model, signed))


_PART_CLASSES = {
    "panel": (Panel,),
    "motor": (Motor,),
    "sensors": (Sensors,),
    "atmosphere": (Atmosphere,),
    "controller": (OutputFeedback, TorqueShaping),
}


def parameter_bounds(
    name: str, effects: Collection[str] = ()
) -> tuple[str, tuple[_validation.Bound, ...]]:
    """The interval rules every value of parameter `name` must keep (from the parts'
    rule tables, no model needed: for checks of a distribution's support), with the
    field they belong to, e.g. `("Atmosphere.C1", (Bound("C1", 0.0),))`. Effect
    parameters are looked up among the effects named in `effects`; an unknown name
    gives `("", ())`."""
    found: list[tuple[type, str]] = []
    if name in _CORE:
        part, field, _ = _CORE[name]
        found = [(cls, field) for cls in _PART_CLASSES[part]]
    elif name == "a":
        found = [(TorqueShaping, "a")]
    for effect in effects:
        cls = EFFECTS.get(effect)
        if cls is not None and name in cls.parameters:
            found.append((cls, cls.parameters[name]))
    for cls, field in found:
        bounds = tuple(r for r in cls.rules if isinstance(r, _validation.Bound) and r.name == field)
        if bounds:
            return f"{cls.__name__}.{field}", bounds
    return "", ()

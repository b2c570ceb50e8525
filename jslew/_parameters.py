"""Physical parameters by name: read and replace them in a `SlewModel`.

The names are the paper's symbols (Table 1, Table 2, eq. 15) and, for effects,
their MODEL-SPEC section 7 names. Fitting and sweeps address parameters this way.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import equinox as eqx
import jax.numpy as jnp

from ._model import SlewModel
from ._validation import as_float

_CORE: dict[str, tuple[Callable, int | None]] = {
    "l": (lambda m: m.panel.length, None),
    "W": (lambda m: m.panel.width, None),
    "EI": (lambda m: m.panel.EI, None),
    "rho": (lambda m: m.panel.rho, None),
    "h": (lambda m: m.panel.thickness, None),
    "k_t": (lambda m: m.motor.k_t, None),
    "k_b": (lambda m: m.motor.k_b, None),
    "R_a": (lambda m: m.motor.R_a, None),
    "I_m": (lambda m: m.motor.I_m, None),
    "N_g": (lambda m: m.motor.N_g, None),
    "C_v": (lambda m: m.motor.C_v, None),
    "c_p": (lambda m: m.sensors.c_p, None),
    "c_s": (lambda m: m.sensors.c_s, None),
    "rho_a": (lambda m: m.atmosphere.rho_a, None),
    "C1": (lambda m: m.atmosphere.C1, None),
    "C2": (lambda m: m.atmosphere.C2, None),
    "k_p": (lambda m: m.controller.k_p, None),
    "k_1": (lambda m: m.controller.k_o, 0),
    "k_2": (lambda m: m.controller.k_o, 1),
    "k_3": (lambda m: m.controller.k_o, 2),
}


def _where(model: SlewModel, name: str) -> tuple[Callable, int | None]:
    if name in _CORE:
        where, index = _CORE[name]
        if index is not None and index >= jnp.shape(model.controller.k_o)[-1]:
            raise ValueError(f"parameter {name!r}: the model has no such gauge gain")
        return where, index
    if name == "a" and hasattr(model.controller, "a"):
        return (lambda m: m.controller.a), None
    for i, e in enumerate(model.effects):
        if name in e.parameters:
            field = e.parameters[name]
            return (lambda m, i=i, field=field: getattr(m.effects[i], field)), None
    raise ValueError(
        f"parameter {name!r} does not exist in this model; known: "
        + ", ".join(parameter_names(model))
    )


def parameter_names(model: SlewModel) -> list[str]:
    """Every parameter name `model` answers to."""
    names = [
        k for k, (_, i) in _CORE.items() if i is None or i < jnp.shape(model.controller.k_o)[-1]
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


def validate(model: SlewModel) -> None:
    """Re-run every construction check of `model` and its parts (`eqx.tree_at`
    bypasses `__init__`). Traced values are skipped."""
    parts = [model.panel, model.motor, model.sensors, model.controller]
    parts += [model.atmosphere, *model.effects, model]
    for part in parts:
        check = getattr(part, "__check_init__", None)
        if check is not None:
            check()

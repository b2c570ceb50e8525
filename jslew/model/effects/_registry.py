"""Effects by their MODEL-SPEC section 7 name, so that fitting and the virtual lab can
build them from names and numbers (and write them back).

- `EFFECTS`: section 7 name -> effect class.
- `make_effect(name, **params)`: an effect from its name and values keyed by
  section 7 parameter names (`"1/k_g"`, `"T_c"`, `"offset_e_p"`, ...), field
  names, or settings (`width`).
- `describe_effect(effect)`: the inverse, as JSON-ready numbers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..._exceptions import InvalidInput
from ._added_mass import AddedMass
from ._backlash import Backlash
from ._base import AbstractEffect
from ._bending_drag import BendingDrag
from ._coulomb_friction import CoulombFriction
from ._gauge_calibration import GaugeCalibration
from ._gear_compliance import GearCompliance
from ._motor_deadband import MotorDeadband
from ._motor_inductance import MotorInductance
from ._point_mass import PointMass
from ._point_spring import PointSpring
from ._sensor_offset import SensorOffset

EFFECTS: dict[str, type[AbstractEffect]] = {
    cls.name: cls
    for cls in (
        GearCompliance,
        Backlash,
        CoulombFriction,
        MotorDeadband,
        AddedMass,
        SensorOffset,
        MotorInductance,
        BendingDrag,
        GaugeCalibration,
        PointMass,
        PointSpring,
    )
}


def make_effect(name: str, **params) -> AbstractEffect:
    """The section 7 effect `name` with the given values; the rest at their
    defaults (parameters at the null).

    **Arguments:**

    - `name`: a key of `EFFECTS`, e.g. `"backlash"`.
    - `params`: values by section 7 parameter name (`make_effect("gear_compliance",
      **{"1/k_g": 2e-4})`), by field name (`compliance=2e-4`) or by setting
      (`width=1e-5`).

    **Raises:** `ValueError` for an unknown effect or parameter, or a value the
    effect refuses.
    """
    if name not in EFFECTS:
        raise InvalidInput(f"effect {name!r} is unknown; known: {', '.join(EFFECTS)}")
    cls = EFFECTS[name]
    fields = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in params.items():
        field = cls.parameters.get(key, key if key in fields else None)
        if field is None:
            known = [*cls.parameters, *cls.settings]
            raise InvalidInput(
                f"effect {name!r} has no parameter {key!r}; known: {', '.join(known)}"
            )
        if field in kwargs:
            raise InvalidInput(f"effect {name!r}: parameter {key!r} given twice")
        kwargs[field] = value
    return cls(**kwargs)


def describe_effect(effect: AbstractEffect) -> dict:
    """`{"name", "parameters", "settings"}` of `effect` as plain floats (section 7
    parameter names); `make_effect(d["name"], **d["parameters"], **d["settings"])`
    rebuilds it."""

    def number(x):
        a = np.asarray(x, dtype=float)
        return a.item() if a.ndim == 0 else a.tolist()

    cls = type(effect)
    return {
        "name": cls.name,
        "parameters": {k: number(getattr(effect, f)) for k, f in cls.parameters.items()},
        "settings": {k: number(getattr(effect, k)) for k in cls.settings},
    }

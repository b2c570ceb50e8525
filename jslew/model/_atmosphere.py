"""The surrounding air: density and the drag coefficients of eqs. 4-6."""

from __future__ import annotations

from typing import ClassVar, Literal

import equinox as eqx
from jaxtyping import Array, Float

from .._exceptions import InvalidInput
from . import _validation as v

AtmosphereName = Literal["air", "vacuum"]


class Atmosphere(eqx.Module):
    r"""Air around the panel (Table 1, "Atmosphere").

    **Fields:**

    - `name`: `"air"` or `"vacuum"` (static: effects such as `added_mass` act in air
      only).
    - `rho_a`: air density, kg/m^3.
    - `C1`: quadratic drag coefficient, N s^2/m^3 per metre of span: force per length
      $F_{D1} = C_1 v|v|$ (eq. 4).
    - `C2`: linear drag coefficient, N s/m^2: force per length $F_{D2} = C_2 v$
      (eq. 5).
    """

    name: AtmosphereName = eqx.field(static=True)
    rho_a: Float[Array, ""]
    C1: Float[Array, ""]
    C2: Float[Array, ""]

    rules: ClassVar[tuple[v.Rule, ...]] = v.non_negative("rho_a", "C1", "C2")

    def __check_init__(self):
        if self.name not in ("air", "vacuum"):
            raise InvalidInput(f"Atmosphere.name = {self.name!r}: must be 'air' or 'vacuum'")
        v.enforce(self)

"""Presets: the paper's Tables 1 and 2 as MODEL-SPEC section 6 reads them."""

from __future__ import annotations

from .._exceptions import InvalidInput
from ._atmosphere import Atmosphere, AtmosphereName
from ._controllers import AbstractController, OutputFeedback, TorqueShaping
from ._model import DragModel, SlewModel
from ._motor import Motor
from ._names import CONTROLLER_NAMES
from ._panel import Panel
from ._sensors import Sensors
from ._validation import as_float
from .effects._base import AbstractEffect

# Table 2, in its own sign convention (MODEL-SPEC section 5).
PAPER_GAINS = {"k_p": -43.48, "k_o": (6.5, 11.8, 0.06), "a": 6.5}
# Table 1's atmosphere; vacuum (4 mm Hg) has no drag.
PAPER_AIR = {"rho_a": 1.1595, "C1": 2.78, "C2": 0.0}


def paper_controller(name: str) -> AbstractController:
    """Table 2's gains as `output_feedback` (eq. 17) or `torque_shaping` (eq. 22)."""
    k_p = as_float(PAPER_GAINS["k_p"])
    k_o = as_float(PAPER_GAINS["k_o"])
    if name == "output_feedback":
        return OutputFeedback(k_p=k_p, k_o=k_o)
    if name == "torque_shaping":
        return TorqueShaping(k_p=k_p, k_o=k_o, a=as_float(PAPER_GAINS["a"]))
    raise InvalidInput(f"controller = {name!r}: must be one of {', '.join(CONTROLLER_NAMES)}")


def paper_atmosphere(name: AtmosphereName) -> Atmosphere:
    """Table 1's air, or vacuum (4 mm Hg: `C1 = C2 = 0`, `rho_a = 0`)."""
    if name == "air":
        return Atmosphere(name="air", **{k: as_float(v) for k, v in PAPER_AIR.items()})
    if name == "vacuum":
        z = as_float(0.0)
        return Atmosphere(name="vacuum", rho_a=z, C1=z, C2=z)
    raise InvalidInput(f"atmosphere = {name!r}: must be 'air' or 'vacuum'")


def paper(
    atmosphere: AtmosphereName = "air",
    controller: str = "output_feedback",
    *,
    n_modes: int = 3,
    drag: DragModel = "full",
    effects: tuple[AbstractEffect, ...] = (),
) -> SlewModel:
    """The preset `paper` (MODEL-SPEC section 6; the paper's Tables 1 and 2).

    **Arguments:**

    - `atmosphere`: `"air"` (Table 1: $C_1 = 2.78$, $C_2 = 0$) or `"vacuum"`.
    - `controller`: `"output_feedback"` (eq. 17) or `"torque_shaping"` (eqs. 19-22).
    - `n_modes`: number of clamped-free modes (the paper: 3).
    - `drag`: `"full"` (default, as fits use) or `"reduced"` (the paper's eqs. 11-12).
    - `effects`: section 7 effects to add.
    """
    f = as_float
    panel = Panel(length=f(3.9), width=f(0.64), EI=f(328.3), rho=f(3.08), thickness=f(0.0065))
    motor = Motor(
        k_t=f(0.0297),
        k_b=f(0.0296),
        R_a=f(4.1),
        I_m=f(4.02e-6),
        N_g=f(941.0),
        C_v=f(0.0),
    )
    sensors = Sensors(c_p=f(0.17), c_s=f(2.64), gauge_xi=f([0.0, 0.22, 0.5]))
    return SlewModel(
        panel=panel,
        motor=motor,
        sensors=sensors,
        controller=paper_controller(controller),
        atmosphere=paper_atmosphere(atmosphere),
        effects=tuple(effects),
        n_modes=n_modes,
        drag=drag,
    )

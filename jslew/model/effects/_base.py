r"""The seam through which effects plug into the model (MODEL-SPEC section 7).

An effect never edits the core equations. The vector field (`jslew.model._vector_field`)
asks the effects, in a fixed order, for their contributions; which ones it asks is
the effect's class. Each stage is an abstract class that declares one hook, and an
effect is a final class that derives from the stages it acts at and fills their
hooks:

1. `AbstractMassEffect.mass_per_length(rho, model)`: the mass per length entering
   every mass integral (e.g. air's virtual mass); then
   `AbstractStructureEffect.structure(structure, model)`, once the integrals are
   assembled: concentrated terms added to the mass and stiffness matrices (e.g. a
   point mass, a point spring).
2. `AbstractCommandEffect.command(e_a, model)`: what the amplifier passes on of the
   controller's command (e.g. a deadband). The recorded `e_a` is the command before
   this.
3. The **electrical** role, `AbstractElectricalEffect.motor_torque(...)`: the motor's
   electromagnetic torque from the armature circuit (e.g. inductance: the current
   becomes a state). At most one effect plays it; without one, the static law of
   eq. 15.
4. The **transmission** role, `AbstractTransmissionEffect.motor_speed(...)`,
   `hub_torque(...)` and `rigid()`: how the motor-side shaft moves and what torque the
   gear mesh passes to the beam root (e.g. compliance, backlash). At most one effect
   plays it; without one, the mesh is rigid and the rotor inertia $I_m N_g^2$ sits on
   $\theta$.
5. `AbstractForceEffect.hub_forces(...)`: generalised forces on $w = (\theta, q)$
   (e.g. friction).
6. `AbstractStatefulEffect.state_derivative(...)`: the time derivative of the
   effect's own states (`n_states` of them, starting at `initial_state`), once the
   beam accelerations are known. Both roles have states.
7. `AbstractSensorEffect.sensed(e_p, e_o, model)`: what the sensors put out (e.g. a
   gauge's own calibration): the controller and the recorder both see it.
8. `AbstractRecorderEffect.recorded(outputs, model)`: what the recorder adds to the
   sensor channels (e.g. a constant offset), after the controller has seen the
   sensors' signals.

A stage an effect does not derive from leaves the model as it is there. Each effect
must reduce exactly to the canonical model at its null parameters.

Every hook is handed `model`, the `jslew.model.SlewModel` the effect is part of. This
module names it in words only: the model is made of its effects and imports this module
(a final effect, which the model does not import, may annotate it).
"""

# No `from __future__ import annotations` here: equinox reads `AbstractVar` and
# `AbstractClassVar` from evaluated annotations only.

import abc
from typing import TYPE_CHECKING

import equinox as eqx
from jaxtyping import Array, Float

from .. import _validation

if TYPE_CHECKING:
    from .._panel import Structure


class Signals(eqx.Module):
    """What the vector field knows at one instant, handed to the effects' hooks.

    **Fields:**

    - `t`: time, s.
    - `w`, `w_dot`: $w = (\\theta, q_1..q_n)$ (rad, m) and its rate.
    - `e_command`: the controller's command $e_a$, V (recorded).
    - `e_input`: the voltage the armature receives (after `command` hooks), V.
    - `omega_m`: motor-side shaft speed, output-referred, rad/s.
    - `tau_motor`: net motor-side torque before the mesh, output-referred, N m
      (electromagnetic torque less the $C_v$ drag).
    - `w_ddot`: $\\ddot w$; `None` until the beam accelerations are solved.
    """

    t: Float[Array, ""]
    w: Float[Array, " n+1"]
    w_dot: Float[Array, " n+1"]
    e_command: Float[Array, ""]
    e_input: Float[Array, ""]
    omega_m: Float[Array, ""]
    tau_motor: Float[Array, ""] | None = None
    w_ddot: Float[Array, " n+1"] | None = None


class AbstractEffect(eqx.Module):
    """Base class of effects (module docstring). A final effect derives from the
    stages it acts at and fills these class variables:

    - `name`: the section 7 name, e.g. `"backlash"`.
    - `parameters`: section 7 parameter name -> field name, e.g. `{"1/k_g":
      "compliance"}`.
    - `settings`: the fields that are settings (a smoothing width): not fitted, not
      addressed by `jslew.set_parameters`.
    - `rules`: the fields' physical rules (`jslew.model._validation`), checked at
      construction and, traced, in every solve.
    """

    name: eqx.AbstractClassVar[str]
    parameters: eqx.AbstractClassVar[dict[str, str]]
    settings: eqx.AbstractClassVar[tuple[str, ...]]
    rules: eqx.AbstractClassVar[tuple[_validation.Rule, ...]]

    def __check_init__(self):
        _validation.enforce(self)


class AbstractMassEffect(AbstractEffect):
    """An effect on the mass per length (stage 1)."""

    @abc.abstractmethod
    def mass_per_length(self, rho, model):
        """$\\rho$ as every mass integral sees it, from the `rho` before this effect,
        kg/m."""


class AbstractCommandEffect(AbstractEffect):
    """An effect on the command the armature receives (stage 2)."""

    @abc.abstractmethod
    def command(self, e_a, model):
        """The voltage passed on from the command `e_a` (before this effect), V."""


class AbstractForceEffect(AbstractEffect):
    """An effect that adds generalised forces on $w$ (stage 5)."""

    @abc.abstractmethod
    def hub_forces(self, state, s: Signals, model):
        """Generalised forces on $w$, shape `(n+1,)`. `state`: the effect's states
        (zero-size for a stateless effect)."""


class AbstractStructureEffect(AbstractEffect):
    """Concentrated terms in the structure matrices (stage 1, after the integrals)."""

    @abc.abstractmethod
    def structure(self, structure: "Structure", model) -> "Structure":
        """The structure matrices $m$, $k$ of eq. 14 with this effect's concentrated
        terms added."""


class AbstractSensorEffect(AbstractEffect):
    """An effect on what the sensors put out (stage 7), seen by the controller and the
    recorder alike."""

    @abc.abstractmethod
    def sensed(self, e_p, e_o, model):
        """The sensor signals `(e_p, e_o)` as the sensors put them out, from eq. 16's."""


class AbstractRecorderEffect(AbstractEffect):
    """An effect on the recorded channels (stage 8)."""

    @abc.abstractmethod
    def recorded(self, outputs: dict[str, Array], model) -> dict[str, Array]:
        """The record from the channels `outputs` (channel name -> value) before this
        effect."""


class AbstractStatefulEffect(AbstractEffect):
    """An effect with states of its own (stage 6), `n_states` of them."""

    n_states: eqx.AbstractClassVar[int]

    @abc.abstractmethod
    def initial_state(self, w0: Float[Array, " n+1"], model) -> Array:
        """The effect's states at $t = 0$, shape `(n_states,)`, given $w(0)$."""

    @abc.abstractmethod
    def state_derivative(self, state, s: Signals, model) -> Array:
        """The time derivative of the effect's states, shape `(n_states,)` (`s` with
        `w_ddot` set)."""


class AbstractElectricalEffect(AbstractStatefulEffect):
    """The electrical role (stage 3): the armature circuit."""

    @abc.abstractmethod
    def motor_torque(self, state, s: Signals, model):
        """The electromagnetic torque at the output, N m (`s` without `tau_motor`)."""


class AbstractTransmissionEffect(AbstractStatefulEffect):
    """The transmission role (stage 4): the gear mesh between rotor and beam root."""

    @abc.abstractmethod
    def rigid(self):
        """Whether the mesh is rigid now (a traced bool): the rotor inertia then sits
        on $\\theta$ and `hub_torque` must return `tau_motor`."""

    @abc.abstractmethod
    def motor_speed(self, state, w_dot, model):
        """The motor-side shaft speed, output-referred, rad/s."""

    @abc.abstractmethod
    def hub_torque(self, state, s: Signals, model):
        """The torque the mesh passes to the beam root, N m."""


#: The roles, by the name `SlewModel.role` and its refusals use.
ROLES: dict[str, type[AbstractStatefulEffect]] = {
    "electrical": AbstractElectricalEffect,
    "transmission": AbstractTransmissionEffect,
}

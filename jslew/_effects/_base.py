r"""The seam through which effects plug into the model (MODEL-SPEC section 7).

An effect never edits the core equations. The vector field (`jslew._vector_field`)
asks every effect, in a fixed order, for its contribution:

1. `mass_per_length(rho, atmosphere)`: the mass per length entering every mass
   integral (e.g. air's virtual mass); `structure(structure, model)`, once the
   integrals are assembled: concentrated terms added to the mass and stiffness
   matrices (e.g. a point mass, a point spring).
2. `command(e_a)`: what the amplifier passes on of the controller's command
   (e.g. a deadband). The recorded `e_a` is the command before this.
3. One effect at most plays the **electrical** role, `motor_torque(...)`: the
   motor's electromagnetic torque from the armature circuit (e.g. inductance:
   the current becomes a state). Without one, the static law of eq. 15.
4. One effect at most plays the **transmission** role, `motor_speed(...)` and
   `hub_torque(...)`: how the motor-side shaft moves and what torque the gear mesh
   passes to the beam root (e.g. compliance, backlash). Without one, the mesh is
   rigid and the rotor inertia $I_m N_g^2$ sits on $\theta$.
5. `hub_forces(...)`: generalised forces on $w = (\theta, q)$ (e.g. friction).
6. `state_derivative(...)`: the time derivative of the effect's own states, once
   the beam accelerations are known.
7. `sensed(e_p, e_o)`: what the sensors put out (e.g. a gauge's own calibration):
   the controller and the recorder both see it.
8. `recorded(outputs)`: what the recorder adds to the sensor channels (e.g. a
   constant offset), after the controller has seen the true signals.

Every hook defaults to "no change", so an effect overrides only what it touches.
Each effect must reduce exactly to the canonical model at its null parameters.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _validation

if TYPE_CHECKING:
    from .._model import SlewModel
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
    """Base class of effects. See the module docstring for the hooks.

    Subclasses set the class variables `name` (the section 7 name), `parameters`
    (section 7 parameter name -> field name), and where they play one,
    `role = "electrical"` or `role = "transmission"`.
    """

    name: ClassVar[str]
    parameters: ClassVar[dict[str, str]]
    role: ClassVar[str | None] = None
    n_states: ClassVar[int] = 0
    #: The fields' physical rules (`jslew._validation`), checked at construction and,
    #: traced, in every solve.
    rules: ClassVar[tuple[_validation.Rule, ...]] = ()

    def __check_init__(self):
        _validation.enforce(self)

    def initial_state(self, w0: Float[Array, " n+1"], model: SlewModel) -> Array:
        """The effect's states at $t = 0$, shape `(n_states,)`."""
        return jnp.zeros((self.n_states,))

    def mass_per_length(self, rho, model: SlewModel):
        return rho

    def structure(self, structure: Structure, model: SlewModel) -> Structure:
        """The structure matrices $m$, $k$ of eq. 14 with this effect's concentrated
        terms added (default: unchanged)."""
        return structure

    def sensed(self, e_p, e_o, model: SlewModel):
        """The sensor signals `(e_p, e_o)` as the sensors put them out, seen by the
        controller and the recorder alike (default: eq. 16's)."""
        return e_p, e_o

    def command(self, e_a, model: SlewModel):
        return e_a

    def hub_forces(self, state, s: Signals, model: SlewModel):
        """Generalised forces on $w$, shape `(n+1,)`, or 0."""
        return 0.0

    def state_derivative(self, state, s: Signals, model: SlewModel) -> Array:
        return jnp.zeros((self.n_states,))

    def recorded(self, outputs: dict[str, Array], model: SlewModel):
        return outputs

    # Electrical role.
    def motor_torque(self, state, s: Signals, model: SlewModel):
        raise NotImplementedError

    # Transmission role.
    def rigid(self):
        """Whether the mesh is rigid now (a traced bool): the rotor inertia then sits
        on $\\theta$ and `hub_torque` must return `tau_motor`."""
        raise NotImplementedError

    def motor_speed(self, state, w_dot, model: SlewModel):
        raise NotImplementedError

    def hub_torque(self, state, s: Signals, model: SlewModel):
        raise NotImplementedError

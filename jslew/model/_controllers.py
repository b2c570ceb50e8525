r"""The two controllers (paper eq. 17 and eqs. 19-22; Table 2; MODEL-SPEC section 5).

Both use the output feedback $u(w) = k_p e_p + k_1 e_{o1} + k_2 e_{o2} + k_3 e_{o3}$
in Table 2's sign convention.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._exceptions import InvalidInput
from . import _validation as v


class AbstractController(eqx.Module):
    r"""A controller producing the armature command $e_a$ from the sensor signals.

    **Fields:**

    - `k_p`: angle gain, V/V (Table 2).
    - `k_o`: strain gains $(k_1, k_2, k_3)$, V/V, one per gauge (Table 2).
    """

    k_p: eqx.AbstractVar[Float[Array, ""]]
    k_o: eqx.AbstractVar[Float[Array, " g"]]
    rules: ClassVar[tuple[v.Rule, ...]] = ()

    def __check_init__(self):
        v.enforce(self)

    @property
    @abc.abstractmethod
    def n_states(self) -> int:
        """Number of controller states (static)."""

    def feedback(self, e_p, e_o) -> Float[Array, ""]:
        """$u = k_p e_p + \\sum_j k_j e_{oj}$ (eq. 17, Table 2's signs)."""
        return self.k_p * e_p + jnp.sum(self.k_o * e_o)  # fuses, batched or not

    @abc.abstractmethod
    def command(self, state, u) -> Float[Array, ""]:
        """The command $e_a$ given the controller state and the feedback $u$."""

    @abc.abstractmethod
    def state_derivative(self, state, u) -> Float[Array, " s"]:
        """Time derivative of the controller state."""


class OutputFeedback(AbstractController):
    """Output feedback, $e_a = u(w)$ (eq. 17). No states."""

    k_p: Float[Array, ""]
    k_o: Float[Array, " g"]

    rules: ClassVar[tuple[v.Rule, ...]] = v.finite("k_p", "k_o")

    @property
    def n_states(self) -> int:
        return 0

    def command(self, state, u):
        return u

    def state_derivative(self, state, u):
        return jnp.zeros((0,))


class TorqueShaping(AbstractController):
    r"""Torque shaping, a first-order filter on the command (eqs. 19-22):
    $\dot e_a = -a e_a + u(w)$, $a = k_e - C_\tau$, $e_a(0) = 0$.

    **Fields:** `k_p`, `k_o` as `OutputFeedback`, and

    - `a`: filter rate $k_e - C_\tau$, 1/s (Table 2: $C_\tau - k_e = -6.5$, so 6.5).
    """

    k_p: Float[Array, ""]
    k_o: Float[Array, " g"]
    a: Float[Array, ""]

    rules: ClassVar[tuple[v.Rule, ...]] = v.finite("k_p", "k_o", "a")

    @property
    def n_states(self) -> int:
        return 1

    def command(self, state, u):
        return state[0]

    def state_derivative(self, state, u):
        return jnp.stack([-self.a * state[0] + u])


def controller_name(controller: AbstractController) -> str:
    """The trace-file name of a controller (MODEL-SPEC section 8)."""
    if isinstance(controller, TorqueShaping):
        return "torque_shaping"
    if isinstance(controller, OutputFeedback):
        return "output_feedback"
    raise InvalidInput(f"controller {type(controller).__name__} has no trace-file name")

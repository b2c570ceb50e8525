"""The outcome of a simulation, as diffrax's `RESULTS` (`diffrax/_solution.py`): an
`equinox.Enumeration` with one message per member.

A member's integer code (its position below, `status_code`) is what a `Simulation`,
the fits' and the sweeps' records carry as `status`, and what their JSON, CSV and
Parquet files hold: a contract, so the order is fixed.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Int, PyTree

from .._exceptions import JslewError


class SolveError(JslewError, eqx.EquinoxRuntimeError):
    """A simulation that failed, raised on the host by `jslew.simulate(...,
    throw=True)` with its status's message (`Status`). An
    `equinox.EquinoxRuntimeError`, as the same failure raised inside a caller's `jit`
    is."""


class Status(eqx.Enumeration):
    """The status of a simulation (or of one member of a batch), code in brackets:

    - `ok` (0): solved to the last sample time.
    - `max_steps_reached` (1): the solver took `max_steps` steps first.
    - `diverged` (2): a state's magnitude exceeded `divergence_bound`.
    - `step_size_collapsed` (3): the step size fell to diffrax's minimum.
    - `nonfinite` (4): the solution (or the vector field where it stopped) is NaN/inf.
    - `invalid_parameter` (5): a parameter breaks its physical rule; not solved.

    `Status[item]` is the member's message (`""` for `ok`); `Simulation.result` is a
    simulation's status as a member.
    """

    ok = ""
    max_steps_reached = (
        "jslew.simulate: the solver reached max_steps before t_end; raise max_steps or "
        "loosen rtol/atol"
    )
    diverged = (
        "jslew.simulate: the solution diverged (a state exceeded divergence_bound); the "
        "closed loop is unstable or the parameters are unphysical"
    )
    step_size_collapsed = (
        "jslew.simulate: the step size collapsed (the problem is too stiff or singular "
        "for the solver)"
    )
    nonfinite = "jslew.simulate: the solution became non-finite (NaN or inf)"
    invalid_parameter = (
        "jslew.simulate: a parameter breaks its physical rule (non-finite, or a positive "
        "quantity <= 0, a non-negative one < 0): not simulated"
    )


def status_code(item: Status) -> int:
    """The integer code of a (concrete, unbatched) member of `Status`."""
    return int(item._value)


#: The members' names by code (`STATUS[code]`), read from `Status`.
STATUS: tuple[str, ...] = tuple(
    sorted(Status._name_to_item, key=lambda n: status_code(Status._name_to_item[n]))
)
#: The members' messages by code, read from `Status`.
STATUS_MESSAGES: tuple[str, ...] = tuple(Status[Status._name_to_item[n]] for n in STATUS)

OK = status_code(Status.ok)
MAX_STEPS_REACHED = status_code(Status.max_steps_reached)
DIVERGED = status_code(Status.diverged)
STEP_SIZE_COLLAPSED = status_code(Status.step_size_collapsed)
NONFINITE = status_code(Status.nonfinite)
INVALID = status_code(Status.invalid_parameter)


def as_status(codes: Int[Array, "..."]) -> Status:
    """Integer codes (any shape: a batch's too) as a `Status` member."""
    return eqx.tree_at(lambda s: s._value, Status.ok, jnp.asarray(codes, jnp.int32))


def _all_finite(tree: PyTree) -> Bool[Array, ""]:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def solve_status(result: diffrax.RESULTS, ys: PyTree = 0.0) -> Int[Array, ""]:
    """The code of a diffrax solve's outcome `result`, given the states `ys` it saved:
    a successful solve whose states are not all finite is `nonfinite`; an event (the
    divergence event of `jslew.simulate`) is `diverged`; an outcome with no member of
    its own is `nonfinite`."""
    status = jnp.where(result == diffrax.RESULTS.successful, OK, NONFINITE)
    status = jnp.where(result == diffrax.RESULTS.max_steps_reached, MAX_STEPS_REACHED, status)
    status = jnp.where(result == diffrax.RESULTS.event_occurred, DIVERGED, status)
    status = jnp.where(result == diffrax.RESULTS.dt_min_reached, STEP_SIZE_COLLAPSED, status)
    return jnp.where((status == OK) & ~_all_finite(ys), NONFINITE, status)

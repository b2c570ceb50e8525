"""Simulation with diffrax: jit-compiled, differentiable, vmappable, with an honest
status (MODEL-SPEC; the second and third error tiers of STYLE.md)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float, Int, PyTree

from .._exceptions import InvalidInput
from ..model._model import SlewModel, assemble
from ..model._parameters import parameter_checks, parameter_rules
from ..model._vector_field import initial_state, recorded_outputs, vector_field
from ._lockstep import lockstep
from ._near_rest import held, start
from ._options import SolveOptions, SolveShortcuts, solve_options
from ._status import (
    INVALID,
    MAX_STEPS_REACHED,
    OK,
    STATUS_MESSAGES,
    SolveError,
    Status,
    as_status,
    solve_status,
)
from ._steps import fewest_steps

if TYPE_CHECKING:
    from typing_extensions import Unpack

#: `simulate`'s and `simulate_batch`'s solver settings where the caller gives none.
DEFAULT_OPTIONS = SolveOptions(max_steps=200_000)


class Simulation(eqx.Module):
    """The result of `simulate` (`jslew.Trace.from_simulation` makes it a section 8
    trace: the trace type is the io layer's, above this one).

    **Fields:**

    - `ts`: sample times, s.
    - `outputs`: recorded channels (`e_p`, `e_o1`.., `e_a`), V, each `(T,)`.
    - `states`: the state pytree at `ts` (see `jslew.vector_field`).
    - `status`: the integer code of its `jslew.Status` (`STATUS[status]` its name,
      `result` the member); 0 (`ok`) is success. A failed sample's `outputs` and
      `states` are NaN, never a partial answer.
    - `num_steps`: accepted solver steps.
    """

    ts: Float[Array, " T"]
    outputs: dict[str, Float[Array, " T"]]
    states: PyTree
    status: Int[Array, ""]
    num_steps: Int[Array, ""]

    @property
    def ok(self):
        return self.status == OK

    @property
    def result(self) -> Status:
        """`status` as a member of `jslew.Status` (batched where `status` is)."""
        return as_status(self.status)


def _check_times(ts):
    ts = jnp.asarray(ts, float)
    if ts.ndim != 1 or ts.shape[0] < 1:
        raise InvalidInput(f"ts has shape {ts.shape}: must be a 1-d array of times")
    if not isinstance(ts, jax.core.Tracer):
        tsn = np.asarray(ts)
        if not np.all(np.isfinite(tsn)) or tsn[0] < 0 or np.any(np.diff(tsn) < 0):
            raise InvalidInput("ts: sample times must be finite, >= 0 and non-decreasing")
        if tsn[-1] <= 0:
            raise InvalidInput("ts: the last sample time must be > 0")
    return ts  # the options were checked as they were made (`SolveOptions`)


def simulate(
    model: SlewModel,
    ts: Float[Array, " T"],
    *,
    slew_deg: float | Float[Array, ""] = 30.0,
    options: SolveOptions | None = None,
    throw: bool = True,
    adjoint: diffrax.AbstractAdjoint | None = None,
    y0: PyTree | None = None,
    **shortcuts: Unpack[SolveShortcuts],
) -> Simulation:
    """Simulate a slew: $\\theta(0) = -S\\pi/180$, all else zero, to `ts[-1]`.

    **Arguments:**

    - `model`: the `SlewModel`.
    - `ts`: sample times, s, increasing, starting at or after 0.
    - `slew_deg`: slew $S$, degrees (may be traced: vmap over it).
    - `options`: the solver settings, a `jslew.SolveOptions` (default: its defaults,
      `max_steps` 200 000).
    - `rtol`, `atol`, `solver`, `max_steps`, `divergence_bound`, `dt0`: shortcuts for
      the fields of `options` (`SolveShortcuts`; `SolveOptions` says what each is); one
      given both ways with two values is refused. The solve stops as `diverged` when any state's
      magnitude exceeds `divergence_bound`.
    - `throw`: raise on failure (eager or jit; the message names the broken rule of an
      invalid parameter): eagerly a `jslew.SolveError`, inside the caller's `jit` an
      `equinox.EquinoxRuntimeError`. Under `jax.vmap` pass `False` and read `status`
      per sample.
    - `adjoint`: diffrax adjoint; default `RecursiveCheckpointAdjoint` (reverse
      mode). For `jax.jacfwd` / `jax.jvp` pass `diffrax.ForwardMode()`.
    - `y0`: initial state pytree instead of the slew's (see `initial_state`).

    **Returns:** a `Simulation`. A model whose parameters break a physical rule (the
    construction rules of its parts, here evaluated on traced values too: under `jit`,
    `vmap`, `grad`), or a non-finite `slew_deg` or `y0`, is not solved: its status is
    `invalid_parameter` and its outputs NaN. A solve that cannot finish in `max_steps`
    (Dopri8's stability bound on its highest mode, `jslew.solve._steps`: 1000 modes for
    30 s) is not started: `max_steps_reached` at once. Near rest the derivatives stay
    right (`jslew.solve._near_rest`): a slew below `atol / rtol` radians runs at the
    absolute tolerance `rtol` times its angle, and a start at rest (a slew of 0, an
    angle gain of 0) is solved from a vanishing kick and recorded as the rest.
    """
    options = solve_options("simulate", options, DEFAULT_OPTIONS, **shortcuts)
    ts = _check_times(ts)
    fewest = None if isinstance(ts, jax.core.Tracer) else fewest_steps(model, ts[-1], options)
    if fewest is not None and fewest.steps > options.max_steps:
        if throw:  # a solve that cannot finish is not started (`_steps`)
            message = STATUS_MESSAGES[MAX_STEPS_REACHED]
            raise SolveError(fewest.message(message, model.n_modes, options.max_steps))
        return _unsolved(model, ts, MAX_STEPS_REACHED)
    f = jnp.asarray
    sim, broken, rules = _simulate(
        model,
        ts,
        f(slew_deg, float),
        f(options.rtol, float),
        f(options.atol, float),
        options.solver,
        int(options.max_steps),
        adjoint,
        f(options.divergence_bound, float),
        y0,
        None if options.dt0 is None else f(options.dt0, float),
    )
    return _raise_failed(sim, broken, rules) if throw else sim


def _unsolved(model: SlewModel, ts, status: int) -> Simulation:
    """A `Simulation` of `model` at `ts` that was not solved: NaN, with `status`."""
    y = jax.eval_shape(initial_state, model, 0.0)
    out = jax.eval_shape(lambda m: recorded_outputs(assemble(m), initial_state(m, 0.0)), model)
    nan = lambda x: jnp.full(ts.shape + x.shape, jnp.nan)  # noqa: E731
    return Simulation(
        ts=ts,
        outputs=jax.tree_util.tree_map(nan, out),
        states=jax.tree_util.tree_map(nan, y),
        status=jnp.asarray(status),
        num_steps=jnp.asarray(0),
    )


def _raise_failed(sim, broken, rules):
    """`sim`, raising its status's message (`jslew.Status`; an invalid model's names
    its first broken rule) when it failed: on the host where the status is a value, as a
    `SolveError`, so that the compiled solve carries no host callback (and the
    persistent compilation cache can hold it, `jslew.solve._compile`); by
    `eqx.branched_error_if` where `simulate` is traced inside the caller's `jit`."""
    messages = STATUS_MESSAGES + tuple(f"jslew.simulate: invalid parameter: {r}" for r in rules)
    if isinstance(sim.status, jax.core.Tracer):
        invalid = sim.status == INVALID
        which = jnp.where(invalid, len(STATUS_MESSAGES) + jnp.argmax(broken), sim.status)
        outputs = eqx.branched_error_if(sim.outputs, sim.status != OK, which, messages)
        return eqx.tree_at(lambda s: s.outputs, sim, outputs)
    status = int(sim.status)
    if status == OK:
        return sim
    which = len(STATUS_MESSAGES) + int(np.argmax(broken)) if status == INVALID else status
    raise SolveError(messages[which])


class _Diverged(eqx.Module):
    """Event: some state's magnitude exceeds `bound` (a traced field, so a new bound
    does not recompile)."""

    bound: Float[Array, ""]

    def __call__(self, t, y, args, **kwargs):
        return optx.max_norm(y) > self.bound


def _invalid(model, slew_deg, y0):
    """`(broken, rules)`: per rule of `model` (and the finiteness of the slew and of a
    given initial state), whether it is broken, and the rules in words."""
    flags = [parameter_checks(model), ~jnp.isfinite(slew_deg)[None]]
    rules = [*parameter_rules(model), "slew_deg: must be finite"]
    if y0 is not None:
        finite = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(y0)]
        flags.append(~jnp.all(jnp.stack(finite))[None])
        rules.append("y0: must be finite")
    return jnp.concatenate(flags), tuple(rules)


def _frozen(invalid, dy):
    return jax.tree_util.tree_map(lambda d: jnp.where(invalid, 0.0, d), dy)


@eqx.filter_jit
def _simulate(
    model, ts, slew_deg, rtol, atol, solver, max_steps, adjoint, divergence_bound, y0, dt0
):
    """`(simulation, broken, rules)`: the solve, and its model's rules (`_invalid`)."""
    sys = assemble(model)
    broken, rules = _invalid(model, slew_deg, y0)
    invalid = jnp.any(broken)
    still = None
    if y0 is None:  # a small slew's tolerance, a start at rest kicked (`_near_rest`)
        rest, y0, still, atol = start(model, sys, slew_deg, rtol, atol)
    # An invalid model starts at zero: a NaN state makes the error norm NaN.
    y0 = jax.tree_util.tree_map(lambda x: jnp.where(invalid, 0.0, x), y0)
    solver = diffrax.Dopri8() if solver is None else solver
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint

    def field(t, y, args):  # an invalid model is held still: it finishes in a few steps
        return _frozen(invalid, vector_field(t, y, args))

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        t0=0.0,
        t1=ts[-1],
        dt0=dt0,
        y0=y0,
        args=sys,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, norm=optx.max_norm),
        max_steps=max_steps,
        adjoint=adjoint,
        event=diffrax.Event(_Diverged(divergence_bound)),
        throw=False,
    )
    status = jnp.where(invalid, INVALID, solve_status(sol.result, sol.ys))
    ok = status == OK
    ys = sol.ys
    if still is not None:
        ys = jax.tree_util.tree_map(lambda r, y: held(still, r, y), rest, ys)
    states = jax.tree_util.tree_map(lambda x: jnp.where(ok, x, jnp.nan), ys)
    outputs = jax.vmap(lambda y: recorded_outputs(sys, y))(states)
    sim = Simulation(
        ts=ts,
        outputs=outputs,
        states=states,
        status=status,
        num_steps=sol.stats["num_accepted_steps"],
    )
    return sim, broken, rules


def simulation_bytes(model: SlewModel, n_samples: int) -> int:
    """A generous estimate of the memory `simulate` of `model` and the trace of its
    outputs need for `n_samples` saved samples: 8 bytes x (8 per state + 12 per
    channel and the time), covering the solver's save buffer, the masked states and
    the outputs on the device, their numpy copies and the text of a CSV (measured
    with `jslew simulate`, 3 modes, output feedback: 870 bytes a sample; this gives
    1088)."""
    states = jax.eval_shape(initial_state, model, 0.0)
    channels = jax.eval_shape(lambda m: recorded_outputs(assemble(m), initial_state(m, 0.0)), model)
    n_states = sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(states))
    return int(n_samples) * 8 * (8 * n_states + 12 * (len(channels) + 1))


def simulate_batch(
    models: SlewModel,
    ts: Float[Array, " T"],
    *,
    slew_deg: float | Float[Array, " B"] = 30.0,
    options: SolveOptions | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
    **shortcuts: Unpack[SolveShortcuts],
) -> Simulation:
    """Simulate a batch of parameter sets as one system stepped in lockstep
    (`jslew.solve._lockstep`, the engine the fits run too).

    `jax.vmap(simulate)` gives every member its own adaptive steps, but a vmapped
    `while` loop masks its whole carry, so saving at `ts` costs O(len(ts)) per
    saved sample. Here the batch is one ODE whose step size is controlled by the
    max norm over all members (each meets its tolerance; the batch takes the steps
    its hardest member needs, which is what a vmapped solve costs anyway) and the
    save loop is unbatched. A member that diverges (a state beyond
    `divergence_bound`) or turns non-finite is frozen, so it cannot stall the
    others, and gets its own status. A member whose parameters break a physical rule
    (as `simulate`), or whose slew is not finite, is frozen from the start (at a zero
    state, so that it adds nothing to the shared error norm) with status
    `invalid_parameter`; one whose vector field is non-finite where it stopped (frozen
    without its states turning non-finite) is `nonfinite`. When the shared steps
    reach `max_steps`, the members that did are solved again each alone (`jax.vmap`
    of `simulate`): only those that need more steps themselves keep
    `max_steps_reached`. That second solve is decided on the host, so it is not made
    where `simulate_batch` is traced (inside the caller's `jit` or `vmap`): there a
    batch that reaches `max_steps` reports it for every member still running.

    **Arguments:**

    - `models`: a `SlewModel` whose array leaves carry a leading batch axis `B`
      (e.g. `jax.vmap(lambda c: set_parameters(base, {"C1": c}))(c1s)`).
    - `ts`, `options` and its shortcuts (`rtol`, `atol`, `solver`, `max_steps`,
      `divergence_bound`, `dt0`), `adjoint`: as `simulate` (`diffrax.ForwardMode()` for
      forward-mode derivatives).
    - `slew_deg`: one slew, or one per member.

    **Returns:** a `Simulation` whose every field has a leading axis `B`.
    """
    options = solve_options("simulate_batch", options, DEFAULT_OPTIONS, **shortcuts)
    ts = _check_times(ts)
    leaves = jax.tree_util.tree_leaves(eqx.filter(models, eqx.is_array))
    if not leaves or jnp.ndim(leaves[0]) < 1:
        raise InvalidInput("simulate_batch: models must carry a leading batch axis")
    batch = jnp.shape(leaves[0])[0]
    # A batch's small products are batched dots (`jslew.model._small`: 2x faster at 1024).
    members = jax.vmap(lambda m: dataclasses.replace(m, small_products="dot"))(models)
    slew = jnp.broadcast_to(jnp.asarray(slew_deg, float), (batch,))
    out = lockstep(lambda u: members, jnp.zeros((0,)), ts, slew, options, adjoint=adjoint)
    sim = Simulation(
        ts=jnp.broadcast_to(ts, (batch,) + ts.shape),
        outputs=out.outputs,
        states=out.states,
        status=out.status,
        num_steps=jnp.broadcast_to(out.num_steps, (batch,)),
    )
    if isinstance(sim.status, jax.core.Tracer):
        return sim
    return _alone_where_out_of_steps(sim, models, ts, slew, options, adjoint)


def _alone_where_out_of_steps(sim, models, ts, slew, options, adjoint) -> Simulation:
    """`sim` (an eager lockstep batch), its members that reached `max_steps` solved
    again each on its own steps (`jax.vmap(simulate)`): the lockstep's steps are its
    hardest member's, so one member that needs more than `max_steps` stops them all;
    alone, only the members that need them do (as the sweeps' fallback,
    `jslew.sweeps._run.ChunkRunner`)."""
    again = np.flatnonzero(np.asarray(sim.status) == MAX_STEPS_REACHED)
    if again.size == 0:
        return sim
    idx = jnp.asarray(again)
    sub = jax.tree.map(lambda x: x[idx] if eqx.is_array(x) else x, models)

    def one(m, s):
        return simulate(m, ts, slew_deg=s, options=options, throw=False, adjoint=adjoint)

    alone = jax.vmap(one)(sub, slew[idx])
    return jax.tree.map(lambda whole, part: whole.at[idx].set(part), sim, alone)

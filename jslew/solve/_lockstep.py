r"""The lockstep engine: a batch of simulations solved as one ODE, optionally with their
forward sensitivities. `jslew.simulate_batch` and the fits (through
`jslew.internal.lockstep`) both run it.

**Lockstep.** `jax.vmap(jslew.simulate)` gives every member its own steps, but a
vmapped `while` loop masks its whole carry (the saved states and, under `jax.jacfwd`,
their tangents) at every step and every save. Here the members' states are stacked
into one system, the step size is controlled by the max norm over all of them (each
meets its tolerance; the batch takes the steps its hardest member needs, which is
what a vmapped solve costs anyway), and the loop is unbatched.

**Forward sensitivities.** With `sensitivities=True` the tangent equations of the
vector field $f(t, y, \text{args}(u))$,

$$\dot S_k = \partial_y f\,S_k + \partial_{u_k} f, \qquad S_k(0) = \partial y_0/\partial u_k,$$

are integrated with the states as one system, each right-hand side one `jax.jvp` of
$f$ per coordinate $u_k$. The step-size controller sees the states only, so the steps
are those of the plain solve; and an explicit Runge-Kutta step commutes with
linearisation, so $S_k$ at the save times is the derivative of the discrete solution:
what `jax.jacfwd` through `diffrax.diffeqsolve(..., adjoint=diffrax.ForwardMode())`
returns, to rounding (`tests/test_sensitivities.py`).

It costs about 1.5 plain solves where that `jax.jacfwd` costs about 5
(`benchmarks/README.md`), because

- each member's state is one flat array, and the tangents are rows of the same array
  `(1 + p, E, N)`: diffrax's stage sums and stage buffers are one operation each, not
  one per state leaf and per tangent;
- only the leaves of the assembled models that depend on $u$ carry tangents (found once
  at trace time, `linearise_leaves`); the others enter the `jax.jvp` as constants, so no
  zero tangent is propagated through the loop.

**Known limit: switching laws.** The tangents ride the states' steps, so where a law
switches (a gap's edges, a Coulomb torque's sign, a dead zone's) their forcing switches
with it between steps the error control chose for the states alone, and the derivative
of the discrete solution need not converge to the solution's: at the backlash null with
a compliant mesh (gap 0, its dead zone smoothed over 1e-5 rad) the gap's column is far
from finite differences in size and direction. Controlling the tangents' error too
would resolve it, at the cost of steps everywhere and of the stiff mesh probe's
Jacobian. So the fits use these sensitivities only to steer their solver (the estimate
is where the residuals stop falling), and the close-the-loop score tests take a
one-sided secant of the residuals at each non-smooth null instead.

**Statuses** (`jslew.Status`). A member whose state leaves `divergence_bound`, or whose
states, tangents or vector field turn non-finite, is frozen (states and tangents held
still, so it cannot stall the others) and gets `diverged` / `nonfinite`;
`max_steps_reached` (and any other failure of the solve) fails the whole batch
(`jslew.simulate_batch` then solves those members again, each alone). A member whose
parameters break a physical rule (`parameter_checks`: a few comparisons once per
solve; `signed` parameters keep only their finiteness) or whose slew is not finite is
frozen from the start as `invalid_parameter`, at a zero state: its own initial state
may be NaN, and one NaN in the stacked state made the shared error norm NaN, so that
every step was rejected and its healthy neighbours ended at `max_steps`. A failed
member's outputs, states and tangents are NaN.

**Near rest** (`jslew.solve._near_rest`). Each member's absolute tolerance follows its
own small slew, and a member that starts at rest (a slew of 0) is solved from a
vanishing kick and recorded as the rest, so that its tangents are those of the
response they measure: the step-size controller's `atol` is one per member.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jax.custom_derivatives import SymbolicZero
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float, Int, PyTree

from ..model._model import SlewModel, assemble
from ..model._parameters import parameter_checks
from ..model._vector_field import recorded_outputs, vector_field
from ._near_rest import held, start
from ._options import SolveOptions
from ._status import DIVERGED, INVALID, NONFINITE, OK, solve_status


class Lockstep(eqx.Module):
    """The result of `lockstep`, every field with a leading member axis `E`.

    **Fields:**

    - `outputs`: recorded channel -> `(E, T)`, V.
    - `states`: the state pytree at the save times, each leaf `(E, T, ...)`.
    - `status`: `(E,)` integer codes of `jslew.Status` (0: ok).
    - `num_steps`: the batch's accepted steps, `()` (one solve for all members).
    - `tangents`: with sensitivities, channel -> `(E, T, p)`:
      $\\partial\\,\\text{output}/\\partial u$; else `None`.
    """

    outputs: dict[str, Float[Array, "E T"]]
    states: PyTree
    status: Int[Array, " E"]
    num_steps: Int[Array, ""]
    tangents: dict[str, Float[Array, "E T p"]] | None


def linearise_leaves(fn: Callable, u: Float[Array, " p"]):
    """`(leaves, tangents, mask)`: the leaves of `fn(u)`, their derivatives along each
    coordinate of `u` (leading axis `p`), and which of them depend on `u` at all (static:
    read at trace time from which tangents `jax.jvp` keeps symbolically zero). One trace
    of `fn`."""
    found: dict[str, list[bool]] = {}

    @jax.custom_jvp
    def probe(x):
        return x

    def rule(primals, tangents):
        leaves = jax.tree.leaves(tangents[0], is_leaf=lambda z: isinstance(z, SymbolicZero))
        found["mask"] = [not isinstance(z, SymbolicZero) for z in leaves]
        return primals[0], tangents[0]

    probe.defjvp(rule, symbolic_zeros=True)
    eye = jnp.eye(jnp.shape(u)[0], dtype=jnp.result_type(u))
    out, tangents = jax.vmap(
        lambda e: jax.jvp(lambda w: jax.tree.leaves(probe(fn(w))), (u,), (e,)),
        out_axes=(None, 0),
    )(eye)
    return out, tangents, found["mask"]


def lockstep(
    setup: Callable[[Float[Array, " p"]], SlewModel],
    u: Float[Array, " p"],
    ts: Float[Array, " T"],
    slew: Float[Array, " E"] | Callable[[Float[Array, " p"]], Float[Array, " E"]],
    options: SolveOptions,
    *,
    delay: Callable[[Float[Array, " p"]], Float[Array, " E"]] | None = None,
    sensitivities: bool = False,
    signed: Collection[str] = (),
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> Lockstep:
    """Simulate the members `setup(u)` (a `SlewModel` whose array leaves carry a leading
    member axis `E`) from the slews `slew` `(E,)`, degrees, saving at `ts` `(T,)`, s
    (each member shifted by its trigger delay, where given).

    **Arguments:**

    - `setup`: the members' models from the coordinates `u` (traced).
    - `u`: the coordinates, `(p,)`; `(0,)` when nothing is differentiated.
    - `ts`: the save times, increasing, the first >= 0 (the host checks them).
    - `slew`: one slew per member, or a function of `u` giving them (a record's slew
      fitted: its tangent enters through the initial state).
    - `delay`: a function of `u` giving each member's trigger delay `(E,)`, s: the
      member records $y(\\max(t_i - d, 0))$ (the rest values before its start). The
      solve saves at the union of the shifted times, each member takes its own, and
      since the closed loop is autonomous $\\partial y(t - d)/\\partial d = -f(y(t - d))$
      exactly (0 on the rest samples), added to the tangents through
      $\\partial d/\\partial u$; the steps are those of the plain solve to the last
      shifted time.
    - `options`: the solver settings, every field but `solver` and `dt0` set.
    - `sensitivities`: also integrate $\\partial y/\\partial u$ (`Lockstep.tangents`).
    - `signed`: parameter names whose sign rule is waived, only their finiteness
      checked (a fit's identity coordinates).
    - `adjoint`: diffrax's adjoint; default `RecursiveCheckpointAdjoint` (reverse mode
      through the solve); `diffrax.ForwardMode()` for forward mode (the fits: their
      Jacobian is `sensitivities`).

    **Returns:** a `Lockstep`.
    """
    slew_of = slew if callable(slew) else (lambda _: slew)
    batch = jnp.shape(slew_of(u))[0]
    bound = options.divergence_bound
    structure: dict = {}
    signed = tuple(signed)
    invalid = jax.vmap(lambda m: jnp.any(parameter_checks(m, signed=signed)))(setup(u))
    invalid = invalid | ~jnp.isfinite(slew_of(u))
    if delay is not None:
        d_of_u = delay(u)
        invalid = invalid | ~jnp.isfinite(d_of_u)
        d_of_u = jnp.where(jnp.isfinite(d_of_u), d_of_u, 0.0)
        shifted = jnp.maximum(ts[None, :] - d_of_u[:, None], 0.0)  # (E, T)
        order = jnp.argsort(shifted.ravel())
        save_ts = shifted.ravel()[order]
        where_saved = jnp.argsort(order).reshape(shifted.shape)  # (E, T) rows of the save
        t_end = jnp.maximum(save_ts[-1], ts[-1])
    else:
        save_ts, t_end = ts, ts[-1]

    def starts(v):  # each member's `_near_rest.start`: (rest, solve's y0, still, atol)
        models = setup(v)
        sys = jax.vmap(assemble)(models)
        at = jax.vmap(start, in_axes=(0, 0, 0, None, None))
        return models, sys, at(models, sys, slew_of(v), options.rtol, options.atol)

    def prepared(v):  # the members' assembled-model leaves and flat initial states (E, N)
        models, sys, (_, y0, _, _) = starts(v)
        arrays, static = eqx.partition(sys, eqx.is_inexact_array)
        if sensitivities and jax.tree.leaves(static):
            raise TypeError("lockstep: the assembled model has non-float array leaves")
        leaves, structure["treedef"] = jax.tree.flatten(arrays)
        structure["static"] = static
        structure["unravel"] = ravel_pytree(jax.tree.map(lambda x: x[0], y0))[1]
        return leaves, jax.vmap(lambda y: ravel_pytree(y)[0])(y0)

    if sensitivities:
        out, out_t, mask = linearise_leaves(prepared, u)
        *leaves, y_flat = out
        mask, y_t = mask[:-1], out_t[-1]
        dyn_t = [x for x, m in zip(out_t[:-1], mask, strict=True) if m]
        Y0 = jnp.concatenate([y_flat[None], y_t])
    else:
        leaves, y_flat = prepared(u)
        mask = [False] * len(leaves)
        dyn_t = None
        Y0 = y_flat[None]
    # An invalid member starts at zero, not at its (maybe non-finite) initial state: a
    # NaN in the stacked state makes the shared error norm NaN, every step is rejected
    # and the whole batch ends at max_steps (a NaN slew failed its healthy neighbours).
    Y0 = jnp.where(invalid[None, :, None], 0.0, Y0)
    rest, _, still, member_atol = starts(u)[2]
    rest = jax.vmap(lambda y: ravel_pytree(y)[0])(rest)  # (E, N)
    const = [x for x, m in zip(leaves, mask, strict=True) if not m]
    dyn = [x for x, m in zip(leaves, mask, strict=True) if m]
    treedef, static, unravel = structure["treedef"], structure["static"], structure["unravel"]

    def assembled(c, d):
        ci, di = iter(c), iter(d)
        full = [next(di) if m else next(ci) for m in mask]
        return eqx.combine(jax.tree.unflatten(treedef, full), static)

    one = jax.vmap(vector_field, in_axes=(None, 0, 0))

    def rhs(t, y, c, d):
        dy = one(t, jax.vmap(unravel)(y), assembled(c, d))
        return jax.vmap(lambda z: ravel_pytree(z)[0])(dy)

    def member_max(x):  # (E, N) -> (E,)
        return jnp.max(jnp.abs(x), axis=-1)

    def derivative(t, Y, args):
        c, d, d_t = args
        y = Y[0]
        if sensitivities:
            dy, dS = jax.vmap(
                lambda s, ds: jax.jvp(lambda yy, dd: rhs(t, yy, c, dd), (y, d), (s, ds)),
                out_axes=(None, 0),
            )(Y[1:], d_t)
            dY = jnp.concatenate([dy[None], dS])
        else:
            dY = rhs(t, y, c, d)[None]
        rates = jnp.max(jnp.abs(dY), axis=(0, 2))  # states' and tangents' per member
        bad = ~(member_max(y) <= bound) | ~jnp.isfinite(rates)
        return dY, bad

    def field(t, Y, args):
        dY, bad = derivative(t, Y, args)
        return jnp.where((bad | invalid)[None, :, None], 0.0, dY)

    args = (const, dyn, dyn_t)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Dopri8() if options.solver is None else options.solver,
        t0=0.0,
        t1=t_end,
        dt0=options.dt0,
        y0=Y0,
        args=args,
        saveat=diffrax.SaveAt(ts=save_ts),
        stepsize_controller=diffrax.PIDController(  # each member its own atol
            rtol=options.rtol, atol=member_atol[:, None], norm=lambda e: optx.max_norm(e[0])
        ),
        max_steps=options.max_steps,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        throw=False,
    )
    sol_ys = sol.ys
    if delay is not None:  # each member's own (shifted) samples: (T, 1 + p, E, N)
        sol_ys = jnp.stack([sol.ys[where_saved[k], :, k] for k in range(batch)], axis=2)
    ys = held(still[None, :, None], rest[None], sol_ys[:, 0])  # (T, E, N)
    peak = jnp.max(jnp.abs(sol.ys[:, 0]), axis=(0, 2))
    finite = jnp.all(jnp.isfinite(sol.ys), axis=(0, 1, 3))
    # A member frozen where its field is non-finite keeps finite states: ask the field.
    stuck = derivative(t_end, sol.ys[-1], args)[1]
    status = jnp.broadcast_to(solve_status(sol.result), (batch,))  # the solve's, then each's
    status = jnp.where((status == OK) & ~(peak <= bound), DIVERGED, status)
    status = jnp.where((status == OK) & (~finite | stuck), NONFINITE, status)
    status = jnp.where(invalid, INVALID, status)
    ok = status == OK

    def recorded(d, y):  # (T, E, N) -> channel -> (E, T)
        s = assembled(const, d)
        out = jax.vmap(lambda yt: jax.vmap(recorded_outputs)(s, jax.vmap(unravel)(yt)))(y)
        return {k: jnp.swapaxes(x, 0, 1) for k, x in out.items()}

    def failed_nan(x):  # leading axis E
        return jnp.where(ok.reshape((batch,) + (1,) * (x.ndim - 1)), x, jnp.nan)

    flat = jnp.swapaxes(ys, 0, 1)  # (E, T, N)
    states = jax.tree.map(failed_nan, jax.vmap(jax.vmap(unravel))(flat))
    steps = sol.stats["num_accepted_steps"]
    if not sensitivities:
        outputs = {k: failed_nan(x) for k, x in recorded(dyn, ys).items()}
        return Lockstep(
            outputs=outputs, states=states, status=status, num_steps=steps, tangents=None
        )
    S = jnp.moveaxis(sol_ys[:, 1:], 1, 0)  # (p, T, E, N)
    if delay is not None:
        # d y(t - d) / d d = -f(y(t - d)) past the member's start, 0 on its rest samples.
        d_u = jax.jacfwd(delay)(u)  # (E, p)
        rate = jax.vmap(lambda y: rhs(0.0, y, const, dyn))(ys)  # (T, E, N)
        moving = (ts[None, :] - d_of_u[:, None] > 0).T[:, :, None]  # (T, E, 1)
        S = S - jnp.moveaxis(d_u, 1, 0)[:, None, :, None] * jnp.where(moving, rate, 0.0)[None]
    outputs, tangents = jax.vmap(
        lambda ds, s: jax.jvp(lambda d, y: recorded(d, y), (dyn, ys), (ds, s)),
        out_axes=(None, 0),
    )(dyn_t, S)
    outputs = {k: failed_nan(x) for k, x in outputs.items()}
    tangents = {k: failed_nan(jnp.moveaxis(x, 0, -1)) for k, x in tangents.items()}
    return Lockstep(
        outputs=outputs, states=states, status=status, num_steps=steps, tangents=tangents
    )

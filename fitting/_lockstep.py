r"""Simulate a group of experiments as one ODE stepped in lockstep, with their forward
sensitivities.

**Lockstep.** `jax.vmap(jslew.simulate)` gives every member its own steps, but a
vmapped `while` loop masks its whole carry (the saved states and, under `jax.jacfwd`,
their tangents) at every step and every save. Here the members' states are stacked
into one system, the step size is controlled by the max norm over all of them (each
meets its tolerance; the group takes the steps its hardest member needs), and the loop
is unbatched. This is `jslew.simulate_batch`'s scheme; the fits need the members on one
time grid `ts` (the layout groups experiments by it) and their sensitivities.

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
Jacobian. So the fits use these sensitivities (their Jacobian only steers the solver;
the estimate is where the residuals stop falling), and the close-the-loop score tests
take a one-sided secant of the residuals at each non-smooth null instead
(`fitting._loop._score_all`).

**Records' slews and trigger delays** (MODEL-SPEC section 7a) may depend on $u$
too. A slew enters the initial state, so its tangent is the initial tangent's. A
member with trigger delay $d$ records the slew shifted by $d$,
$y_\mathrm{rec}(t_i) = y(\max(t_i - d, 0))$ (the rest values before its start): the
solve saves at the union of every member's shifted times and each member takes its
own, and since the closed loop is autonomous, $\partial y(t - d)/\partial d =
-f(y(t - d))$ exactly (0 on the rest samples), added to each tangent through
$\partial d/\partial u_k$ from the member's saved state. No derivative of the
saving is taken; the steps are those of the plain solve to the last shifted time.

A member whose state leaves `divergence_bound` or turns non-finite is frozen (states
and tangents) and gets status `diverged` / `nonfinite`; `max_steps_reached` fails the
whole group, as in `jslew.simulate_batch`. A member whose parameters break a physical
rule (`jslew._parameters.parameter_checks`: a few comparisons once per solve; a fit's
signed coordinates keep only their finiteness) is frozen from the start with status
`invalid_parameter`, so the fit sees a failed trial point. Status codes are
`jslew.STATUS`'s.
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
from jaxtyping import Array, Float, Int

import jslew
from jslew._parameters import parameter_checks
from jslew._solve import INVALID, _status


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


def simulate_lockstep(
    setup: Callable[[Float[Array, " p"]], jslew.SlewModel],
    u: Float[Array, " p"],
    ts: Float[Array, " T"],
    slew: Float[Array, " E"] | Callable[[Float[Array, " p"]], Float[Array, " E"]],
    *,
    delay: Callable[[Float[Array, " p"]], Float[Array, " E"]] | None = None,
    rtol: float,
    atol: float,
    solver: diffrax.AbstractSolver | None = None,
    max_steps: int = 16_384,
    divergence_bound: float = 1e6,
    sensitivities: bool = False,
    signed: Collection[str] = (),
) -> tuple[dict[str, Array], Int[Array, " E"], dict[str, Array] | None]:
    """Simulate the members `setup(u)` (a `SlewModel` whose array leaves carry a leading
    member axis `E`) from the slews `slew` `(E,)` (or `slew(u)`), saving at `ts` `(T,)`
    (each member shifted by its trigger delay `delay(u)` `(E,)`, s, where given).
    `signed`: parameters whose sign rule is waived (the fit's identity coordinates),
    only their finiteness checked.

    **Returns:** `(outputs, status, tangents)`: a dict channel -> `(E, T)`, the `(E,)`
    status codes (0 ok), and with `sensitivities` a dict channel -> `(E, T, p)` of
    $\\partial\\,\\text{output}/\\partial u$ (else `None`). A failed member's outputs
    and tangents are NaN.
    """
    slew_of = slew if callable(slew) else (lambda _: slew)
    batch = jnp.shape(slew_of(u))[0]
    structure: dict = {}
    signed = tuple(signed)
    invalid = jax.vmap(lambda m: jnp.any(parameter_checks(m, signed=signed)))(setup(u))
    invalid = invalid | ~jnp.isfinite(slew_of(u))
    if delay is not None:
        d = delay(u)
        invalid = invalid | ~jnp.isfinite(d)
        d = jnp.where(jnp.isfinite(d), d, 0.0)
        shifted = jnp.maximum(ts[None, :] - d[:, None], 0.0)  # (E, T)
        order = jnp.argsort(shifted.ravel())
        save_ts = shifted.ravel()[order]
        where_saved = jnp.argsort(order).reshape(shifted.shape)  # (E, T) rows of the save
        t_end = jnp.maximum(save_ts[-1], ts[-1])
    else:
        save_ts, t_end = ts, ts[-1]

    def prepared(v):  # the members' assembled-model leaves and flat initial states (E, N)
        models = setup(v)
        sys = jax.vmap(jslew.assemble)(models)
        y0 = jax.vmap(jslew.initial_state)(models, slew_of(v))
        arrays, static = eqx.partition(sys, eqx.is_inexact_array)
        if jax.tree.leaves(static):
            raise TypeError("simulate_lockstep: the assembled model has non-float array leaves")
        leaves, structure["treedef"] = jax.tree.flatten(arrays)
        structure["static"] = static
        structure["unravel"] = ravel_pytree(jax.tree.map(lambda x: x[0], y0))[1]
        return leaves, jax.vmap(lambda y: ravel_pytree(y)[0])(y0)

    if sensitivities:
        out, out_t, mask = linearise_leaves(prepared, u)
        *leaves, y_flat = out
        mask, y_t = mask[:-1], out_t[-1]
        dyn = [x for x, m in zip(leaves, mask, strict=True) if m]
        dyn_t = [x for x, m in zip(out_t[:-1], mask, strict=True) if m]
        Y0 = jnp.concatenate([y_flat[None], y_t])
    else:
        leaves, y_flat = prepared(u)
        mask = [False] * len(leaves)
        dyn, dyn_t = [], None
        Y0 = y_flat[None]
    treedef, static, unravel = structure["treedef"], structure["static"], structure["unravel"]

    def assembled(d):
        it = iter(d)
        full = [next(it) if m else x for x, m in zip(leaves, mask, strict=True)]
        return eqx.combine(jax.tree.unflatten(treedef, full), static)

    one = jax.vmap(jslew.vector_field, in_axes=(None, 0, 0))

    def rhs(t, y, d):
        dy = one(t, jax.vmap(unravel)(y), assembled(d))
        return jax.vmap(lambda z: ravel_pytree(z)[0])(dy)

    def member_max(x):  # (E, N) -> (E,)
        return jnp.max(jnp.abs(x), axis=-1)

    def derivative(t, Y, args):
        y = Y[0]
        if sensitivities:
            d, d_t = args
            dy, dS = jax.vmap(
                lambda s, ds: jax.jvp(lambda yy, dd: rhs(t, yy, dd), (y, d), (s, ds)),
                out_axes=(None, 0),
            )(Y[1:], d_t)
            dY = jnp.concatenate([dy[None], dS])
        else:
            dy = rhs(t, y, args)
            dY = dy[None]
        rates = jnp.max(jnp.abs(dY), axis=(0, 2))  # states' and tangents' per member
        bad = ~(member_max(y) <= divergence_bound) | ~jnp.isfinite(rates)
        return dY, bad

    def field(t, Y, args):
        dY, bad = derivative(t, Y, args)
        return jnp.where((bad | invalid)[None, :, None], 0.0, dY)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Dopri8() if solver is None else solver,
        t0=0.0,
        t1=t_end,
        dt0=None,
        y0=Y0,
        args=(dyn, dyn_t) if sensitivities else dyn,
        saveat=diffrax.SaveAt(ts=save_ts),
        stepsize_controller=diffrax.PIDController(
            rtol=rtol, atol=atol, norm=lambda e: optx.max_norm(e[0])
        ),
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    sol_ys = sol.ys
    if delay is not None:  # each member's own (shifted) samples: (T, 1 + p, E, N)
        sol_ys = jnp.stack([sol.ys[where_saved[k], :, k] for k in range(batch)], axis=2)
    ys = sol_ys[:, 0]  # (T, E, N)
    group = _status(sol.result, 0.0)  # the solve's code; the members' come below
    peak = jnp.max(jnp.abs(sol.ys[:, 0]), axis=(0, 2))
    finite = jnp.all(jnp.isfinite(sol.ys), axis=(0, 1, 3))
    # A member frozen where its field is non-finite keeps finite states: ask the field.
    stuck = derivative(t_end, sol.ys[-1], (dyn, dyn_t) if sensitivities else dyn)[1]
    status = jnp.broadcast_to(group, (batch,))
    status = jnp.where((status == 0) & ~(peak <= divergence_bound), 2, status)
    status = jnp.where((status == 0) & (~finite | stuck), 4, status)
    status = jnp.where(invalid, INVALID, status)
    ok = status == 0

    def recorded(d, y):  # (T, E, N) -> channel -> (E, T)
        s = assembled(d)
        out = jax.vmap(lambda yt: jax.vmap(jslew.recorded_outputs)(s, jax.vmap(unravel)(yt)))(y)
        return {c: jnp.swapaxes(x, 0, 1) for c, x in out.items()}

    def failed_nan(x):  # leading axis E
        return jnp.where(ok.reshape((batch,) + (1,) * (x.ndim - 1)), x, jnp.nan)

    if not sensitivities:
        return {c: failed_nan(x) for c, x in recorded(dyn, ys).items()}, status, None
    S = jnp.moveaxis(sol_ys[:, 1:], 1, 0)  # (p, T, E, N)
    if delay is not None:
        # d y(t - d) / d d = -f(y(t - d)) past the member's start, 0 on its rest samples.
        d_u = jax.jacfwd(delay)(u)  # (E, p)
        rate = jax.vmap(lambda y: rhs(0.0, y, dyn))(ys)  # (T, E, N)
        moving = (ts[None, :] - d[:, None] > 0).T[:, :, None]  # (T, E, 1)
        S = S - jnp.moveaxis(d_u, 1, 0)[:, None, :, None] * jnp.where(moving, rate, 0.0)[None]
    outputs, tangents = jax.vmap(
        lambda ds, s: jax.jvp(lambda d, y: recorded(d, y), (dyn, ys), (ds, s)),
        out_axes=(None, 0),
    )(dyn_t, S)
    outputs = {c: failed_nan(x) for c, x in outputs.items()}
    tangents = {c: failed_nan(jnp.moveaxis(x, 0, -1)) for c, x in tangents.items()}
    return outputs, status, tangents

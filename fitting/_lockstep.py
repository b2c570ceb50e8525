r"""Simulate a group of experiments as one ODE stepped in lockstep, differentiable in
forward mode.

`jax.vmap(jslew.simulate)` gives every member its own steps, but a vmapped `while`
loop masks its whole carry (the saved states and, under `jax.jacfwd`, their
tangents) at every step and every save. Here the members' states are stacked into
one system, the step size is controlled by the max norm over all of them (each meets
its tolerance; the group takes the steps its hardest member needs), and the loop is
unbatched. This is `jslew.simulate_batch`'s scheme; that function has no `adjoint`
argument (so no `diffrax.ForwardMode` and no `jax.jacfwd` through it) and needs
one time grid, which is why the fits use this local version. The members share
the time grid `ts` (the layout groups experiments by it).

A member whose state leaves `divergence_bound` or turns non-finite is frozen and gets
status `diverged` / `nonfinite`; `max_steps_reached` fails the whole group, as in
`jslew.simulate_batch`. Status codes are `jslew.STATUS`'s.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import optimistix as optx

import jslew


def simulate_lockstep(
    models: jslew.SlewModel,
    ts,
    slew,
    *,
    rtol: float,
    atol: float,
    solver=None,
    max_steps: int = 16_384,
    divergence_bound: float = 1e6,
):
    """Simulate `models` (array leaves with a leading member axis `E`) from the slews
    `slew` `(E,)`, saving at `ts` `(T,)`.

    **Returns:** `(outputs, status)`: a dict channel -> `(E, T)` and `(E,)` codes (0 ok).
    """
    batch = jnp.shape(slew)[0]
    sys = jax.vmap(jslew.assemble)(models)
    y0 = jax.vmap(jslew.initial_state)(models, slew)
    one = jax.vmap(jslew.vector_field, in_axes=(None, 0, 0))

    def member_max(y):
        leaves = [jnp.max(jnp.abs(x.reshape(batch, -1)), axis=1) for x in jax.tree.leaves(y)]
        return jnp.max(jnp.stack(leaves), axis=0)

    def field(t, y, args):
        dy = one(t, y, args)
        bad = ~(member_max(y) <= divergence_bound) | ~jnp.isfinite(member_max(dy))
        return jax.tree.map(
            lambda d: jnp.where(bad.reshape((batch,) + (1,) * (d.ndim - 1)), 0.0, d), dy
        )

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Dopri8() if solver is None else solver,
        t0=0.0,
        t1=ts[-1],
        dt0=None,
        y0=y0,
        args=sys,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, norm=optx.max_norm),
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    ys = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), sol.ys)  # (E, T, ...)
    res = sol.result
    group = jnp.where(res == diffrax.RESULTS.successful, 0, 4)
    group = jnp.where(res == diffrax.RESULTS.max_steps_reached, 1, group)
    group = jnp.where(res == diffrax.RESULTS.dt_min_reached, 3, group)
    peak = jax.vmap(member_max)(sol.ys).max(axis=0)
    finite = jax.vmap(
        lambda y: jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(y)]))
    )(ys)
    status = jnp.broadcast_to(group, (batch,))
    status = jnp.where((status == 0) & ~(peak <= divergence_bound), 2, status)
    status = jnp.where((status == 0) & ~finite, 4, status)
    ok = status == 0
    ys = jax.tree.map(
        lambda x: jnp.where(ok.reshape((batch,) + (1,) * (x.ndim - 1)), x, jnp.nan), ys
    )
    outputs = jax.vmap(lambda s, y: jax.vmap(lambda yy: jslew.recorded_outputs(s, yy))(y))(sys, ys)
    return outputs, status

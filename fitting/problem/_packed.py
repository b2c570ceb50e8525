r"""A `Problem` packed for the compiled solver: `Layout`, made by `build_layout` (and
kept by `Problem.layout`); its residuals are the solver's (`fitting.optimisation._layout`).

Experiments whose models have the same structure and that are sampled at the same
times are a **group**: their models are stacked along a leading axis and simulated
as one ODE in lockstep (`jslew.internal.lockstep`), so a residual evaluation simulates
each experiment once, in one unbatched solve per group. Air and vacuum models differ
only in the static atmosphere name and the values of `C1`, `C2`, `rho_a`; without
effects the core never reads the name (only effects such as `added_mass` do), so then
the vacuum model is stacked with the air one under the air's name, with its own zero
drag.

Everything numeric is a traced field and the structure is static, so problems of
the same shape (the same configuration, free parameters and time grids) share one
compilation whatever their data.

Below both the problem, which keeps its packed form, and the solver, which reads it.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

import jslew

from ._transform import Transform


class Group(eqx.Module):
    """Experiments simulated together.

    **Fields:**

    - `models`: their `SlewModel`s stacked along axis 0 (`E` members).
    - `slew`: slews, degrees, `(E,)`.
    - `ts`: the shared sample times, `(T,)`.
    - `y`: measured channels, `(E, C, T)`.
    - `score_w`: $1/(s_{kc}\\sqrt{T})$, `(E, C, T)`: the squared residuals of a channel
      sum to its nrmse$^2$.
    - `fit_scale`: $1/\\sqrt{N}$ for fitted experiments, 0 for held-out ones, `(E,)`.
    - `applies`: which free parameters act in each member, `(E, p)`.
    - `index`: the members' positions in the problem (static).
    """

    models: jslew.SlewModel
    slew: Float[Array, " E"]
    ts: Float[Array, " T"]
    y: Float[Array, "E C T"]
    score_w: Float[Array, "E C T"]
    fit_scale: Float[Array, " E"]
    applies: Bool[Array, "E p"]
    index: tuple[int, ...] = eqx.field(static=True)


class Selection(eqx.Module):
    """Which of a layout's parameters the solver's coordinates drive (a fit inside a
    larger model, `fitting.optimisation._composite`): parameter $j$ takes coordinate `slot[j]`
    where `free[j]`, and the value `pinned[j]` elsewhere. All traced, so every
    selection of the same slot count shares one compilation.

    **Fields:**

    - `slot`: coordinate index feeding each parameter, `(p,)` (any where not free).
    - `free`: whether each parameter is driven by a coordinate, `(p,)`.
    - `pinned`: each parameter's value where not free, `(p,)`.
    """

    slot: Int[Array, " p"]
    free: Bool[Array, " p"]
    pinned: Float[Array, " p"]


class Layout(eqx.Module):
    """A problem for the compiled residuals: groups plus the static structure (the
    simulations' `options`, every field set); `selection` (optional) maps fewer
    coordinates onto the parameters; `records`: per parameter, its record parameter's
    kind (`"delay"`, `"slew_deg"`, `fitting.problem._problem.RECORD_PARAMETERS`) or
    `None` for a model parameter."""

    groups: tuple[Group, ...]
    transforms: tuple[Transform, ...]
    names: tuple[str, ...] = eqx.field(static=True)
    channels: tuple[str, ...] = eqx.field(static=True)
    options: jslew.SolveOptions = eqx.field(static=True)
    n_experiments: int = eqx.field(static=True)
    selection: Selection | None = None
    records: tuple[str | None, ...] = eqx.field(static=True, default=())


def _stackable(model: jslew.SlewModel) -> jslew.SlewModel:
    r"""A vacuum model under the air's name, behaving exactly as in vacuum, so that it
    stacks with the air models: its drag coefficients are its own (0), and the one
    effect that reads the name, `added_mass`, gets $\mu_a = 0$ (its vacuum law)."""
    if model.atmosphere.name == "air":
        return model
    atm = model.atmosphere
    air = jslew.Atmosphere(name="air", rho_a=atm.rho_a, C1=atm.C1, C2=atm.C2)
    effects = tuple(
        eqx.tree_at(lambda e: e.mu_a, e, jnp.zeros_like(e.mu_a)) if e.name == "added_mass" else e
        for e in model.effects
    )
    model = eqx.tree_at(lambda m: m.atmosphere, model, air)
    return eqx.tree_at(lambda m: m.effects, model, effects) if effects else model


def _device(x):
    return jax.device_put(np.asarray(x))


def build_layout(problem) -> Layout:
    """Pack `problem` (a `fitting.Problem`)."""
    fitted = [not e.held_out for e in problem.experiments]
    n_fit_channels = sum(fitted) * len(problem.channels)
    # A group is a few members with p tangents: its small products run fused
    # (`jslew.model._small`; 3.5x faster fits than `jnp.dot`).
    models = [dataclasses.replace(_stackable(m), small_products="fused") for m in problem.models]
    times = [np.asarray(e.trace.t, float)[e.window] for e in problem.experiments]
    keys: dict = {}
    for k, m in enumerate(models):
        key = (jax.tree_util.tree_structure(m), times[k].size, times[k].tobytes())
        keys.setdefault(key, []).append(k)
    groups = []
    for members in keys.values():
        ys, ws = [], []
        for k in members:
            e = problem.experiments[k]
            y = np.stack(
                [np.asarray(e.trace.channels[c], float)[e.window] for c in problem.channels]
            )
            scale = np.sqrt(np.mean((y - y.mean(axis=1, keepdims=True)) ** 2, axis=1))
            ys.append(y)
            ws.append(np.broadcast_to(1.0 / (scale[:, None] * np.sqrt(y.shape[1])), y.shape))
        # Packed with numpy and moved by `jax.device_put`: `jnp.asarray` and the jnp
        # operations would each compile a small program on a first fit.
        stacked = jax.tree_util.tree_map(
            lambda *xs: _device(np.stack([np.asarray(x) for x in xs])),
            *[models[k] for k in members],
        )
        fit_scale = [1.0 / np.sqrt(n_fit_channels) if fitted[k] else 0.0 for k in members]
        groups.append(
            Group(
                models=stacked,
                slew=_device(np.array([problem.experiments[k].slew_deg for k in members], float)),
                ts=_device(times[members[0]]),
                y=_device(np.stack(ys)),
                score_w=_device(np.stack(ws)),
                fit_scale=_device(np.array(fit_scale, float)),
                applies=_device(np.stack([problem.applies(k) for k in members])),
                index=tuple(members),
            )
        )
    return Layout(
        groups=tuple(groups),
        transforms=tuple(problem.transforms),
        names=tuple(problem.names),
        channels=tuple(problem.channels),
        options=problem.options,
        n_experiments=len(problem.experiments),
        records=problem.record_kinds,
    )

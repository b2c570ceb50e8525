r"""The residuals of a `Problem` packed for the compiled solver (`Layout`,
`fitting.problem._packed`): each group of experiments simulated as one ODE in lockstep
(`jslew.internal.lockstep`), so a residual evaluation simulates each experiment once,
in one unbatched solve per group.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

import jslew
from jslew.internal import lockstep

from ..problem._packed import (
    Group,
    Layout,
    Selection as Selection,  # named here too: the solver's modules take it with Layout
)
from ..problem._transform import Bounded, Identity

#: nrmse given to every channel of an experiment whose simulation failed: large
#: against any fit (E ~ 0.01-1), finite so that the trust region can reject the step.
FAILED_NRMSE = 10.0


def values(layout: Layout, u: Float[Array, " k"]) -> Float[Array, " p"]:
    """Parameter values $v(u)$ (through the layout's `selection`, if any)."""
    s = layout.selection
    if s is None:
        return jnp.stack([t.value(u[j]) for j, t in enumerate(layout.transforms)])
    # Parameters not driven by a coordinate see u = 0 (finite under every transform),
    # so that no tangent or overflow leaks through the pinned branch.
    uu = jnp.where(s.free, u[s.slot], 0.0)
    v = jnp.stack([t.value(uu[j]) for j, t in enumerate(layout.transforms)])
    return jnp.where(s.free, v, s.pinned)


#: A bounded coordinate beyond this |u| holds its value within e^-9 = 1.2e-4 of its
#: range from a bound (the logistic's tail): a fit there stands at that bound.
BOUND_EDGE = 9.0


def bounded_drives(layout: Layout, k: int, xp=jnp):
    """`(p, k)` bool: whether parameter `j` of `layout` is bounded, free, and driven by
    coordinate `i` of a `(k,)` coordinate vector (through its `selection`, if any).
    `xp`: `jax.numpy` (traced, in the solver) or `numpy` (on the host)."""
    bounded = np.array([isinstance(t, Bounded) for t in layout.transforms])
    s = layout.selection
    if s is None:
        return np.eye(len(bounded), k, dtype=bool) & bounded[:, None]
    slot, free = xp.asarray(s.slot), xp.asarray(s.free)
    return (slot[:, None] == xp.arange(k)[None, :]) & (free & bounded)[:, None]


def at_bound(layout: Layout, u, xp=jnp):
    """Per coordinate of `u` (`(k,)`): whether it drives a bounded parameter of
    `layout` (`bounded_drives`) and lies beyond `BOUND_EDGE`."""
    return bounded_drives(layout, u.shape[0], xp).any(axis=0) & (xp.abs(u) > BOUND_EDGE)


def signed_names(layout) -> tuple[str, ...]:
    """The parameters fitted in a signed (identity) coordinate of `layout` (a `Layout`,
    or the `fitting.Problem` it is built from): the caller's word that they may cross
    their physical bound (`C2`, `C_v` whose truth may be 0), so the solves check only
    their finiteness."""
    pairs = zip(layout.names, layout.transforms, strict=True)
    return tuple(n for n, t in pairs if isinstance(t, Identity))


def _simulate_group(
    layout: Layout, group: Group, u: Float[Array, " k"], sensitivities: bool, embed=None
):
    """One group's outputs, statuses and (with `sensitivities`) tangents with respect to
    `u`; `embed` maps `u` to the layout's coordinates where `u` is not them
    (`score_columns`)."""
    records = layout.records or (None,) * len(layout.names)
    coords = (lambda uu: uu) if embed is None else embed
    model_params = [
        (j, n) for j, (n, r) in enumerate(zip(layout.names, records, strict=True)) if r is None
    ]

    def setup(uu):
        v = values(layout, coords(uu))

        def own(model, applies):
            vals = {
                n: jnp.where(applies[j], v[j], jslew.get_parameter(model, n))
                for j, n in model_params
            }
            return jslew.set_parameters(model, vals)

        return jax.vmap(own)(group.models, group.applies)

    def record(kind, default):
        """The members' record parameter `kind` at coordinates `uu`, `(E,)`: a free
        one where it applies (its own record), else `default`."""

        def of(uu):
            v = values(layout, coords(uu))
            out = default
            for j, r in enumerate(records):
                if r == kind:
                    out = jnp.where(group.applies[:, j], v[j], out)
            return out

        return of

    slew = record("slew_deg", group.slew) if "slew_deg" in records else group.slew
    delay = record("delay", jnp.zeros_like(group.slew)) if "delay" in records else None
    solved = lockstep(
        setup,
        u,
        group.ts,
        slew,
        layout.options,
        delay=delay,
        sensitivities=sensitivities,
        signed=signed_names(layout),
        adjoint=diffrax.ForwardMode(),  # the Jacobian is the sensitivities, not AD
    )
    outputs, status, tangents = solved.outputs, solved.status, solved.tangents
    out = jnp.stack([outputs[c] for c in layout.channels], axis=1)
    if tangents is None:
        return out, status, None
    return out, status, jnp.stack([tangents[c] for c in layout.channels], axis=1)


def _score(u, layout: Layout, sensitivities: bool, embed=None):
    rs, jacs, statuses, nrmse2, outputs = [], [], [], [], []
    for g in layout.groups:
        out, status, d_out = _simulate_group(layout, g, u, sensitivities, embed)
        ok = (status == 0)[:, None, None]
        fail = FAILED_NRMSE / jnp.sqrt(g.y.shape[-1])
        r = jnp.where(ok, (out - g.y) * g.score_w, fail)
        if sensitivities:
            jac = jnp.where(ok[..., None], d_out * g.score_w[..., None], 0.0)
            jacs.append(jac.reshape(-1, u.shape[0]))
        nrmse2.append(jnp.sum(r**2, axis=-1))
        rs.append(r.ravel())
        statuses.append(status)
        outputs.append(out)
    order = np.argsort(np.concatenate([np.asarray(g.index) for g in layout.groups]))
    aux = {
        "status": jnp.concatenate(statuses)[order],
        "nrmse2": jnp.concatenate(nrmse2)[order],
        "outputs": tuple(outputs),
    }
    return jnp.concatenate(rs), jnp.concatenate(jacs) if sensitivities else None, aux


def score_residuals(u, layout: Layout):
    """Residuals of every experiment, each channel's squares summing to its nrmse$^2$
    (held-out experiments included). Returns `(r, aux)`, `aux` the per-experiment
    `status` `(n_exp,)`, `nrmse2` `(n_exp, C)` and the groups' `outputs` `(E, C, T)`.

    Its Jacobian is `score_residuals.jacobian` (`score_jacobian`), which
    `fitting.optimisation._optimise` uses in place of `jax.jacfwd`."""
    r, _, aux = _score(u, layout, False)
    return r, aux


def score_jacobian(u, layout: Layout):
    """`(r, jac, aux)`: `score_residuals` and its Jacobian $\\partial r/\\partial u$ from
    the forward sensitivities of the simulations (`jslew.internal.lockstep`), one solve
    per group with `p` tangents. Equal to `jax.jacfwd(score_residuals)` to rounding (and
    so inaccurate where that is: the lockstep's known limit, `jslew.solve._lockstep`);
    failed experiments' rows are 0, as there."""
    return _score(u, layout, True)


score_residuals.jacobian = score_jacobian


def score_columns(u, basis, layout: Layout):
    """`(r, jac, aux)`: `score_residuals` at `u` and the columns `jac @ basis.T` of its
    Jacobian, `(N, m)` for a `(m, k)` `basis` (one-hot rows pick columns; a zero row
    gives a zero column, which pads `m` so that one program serves any choice of up to
    `m` columns). One solve with `m` tangents in place of `k`: the score tests need only
    a candidate's own columns at its probe (`fitting.loop._loop._score_all`). The
    steps are the states' alone (`jslew.internal.lockstep`), so each column is
    `score_jacobian`'s to rounding."""
    v = jnp.zeros(basis.shape[0], dtype=u.dtype)
    return _score(v, layout, True, embed=lambda w: u + w @ basis)


def row_scale(layout: Layout):
    """Factor from score rows to fit rows: $1/\\sqrt{N}$ fitted, 0 held out, so that
    the fit residuals' $\\sum r^2 = E^2$ over the fitted channels."""
    return jnp.concatenate(
        [jnp.repeat(g.fit_scale, g.y.shape[1] * g.y.shape[2]) for g in layout.groups]
    )


def fit_residuals(u, layout: Layout):
    """The weighted residuals of the fitted experiments (held-out ones are 0):
    $\\sum r^2 = E^2$. Returns `(r, aux)` as `score_residuals`."""
    r, aux = score_residuals(u, layout)
    return r * row_scale(layout), aux


def rows(layout: Layout) -> list[tuple[int, int, slice]]:
    """`(experiment, channel, rows)` of the flat residual vector; padding rows are
    included (their weight is 0)."""
    out, offset = [], 0
    for g in layout.groups:
        E, C, T = g.y.shape
        for i, k in enumerate(g.index):
            for c in range(C):
                start = offset + (i * C + c) * T
                out.append((k, c, slice(start, start + T)))
        offset += E * C * T
    return out


def experiment_outputs(layout: Layout, outputs) -> list[np.ndarray]:
    """Per-experiment `(C, T)` model outputs from the groups' outputs, in problem
    order."""
    result: list = [None] * layout.n_experiments
    for g, out in zip(layout.groups, outputs, strict=True):
        out = np.asarray(out)
        for i, k in enumerate(g.index):
            result[k] = out[i]
    return result

r"""The per-sample work of a sweep: a pure function, swept parameters -> summaries.

For one sample $p$ the model is `set_parameters(model, p)`, simulated on the
summary grid $t_k = k/\text{rate}$, $k = 0..K$ (`t_K = t_end`), and reduced to:

- `peak_root_strain` (V): $\max_k |e_{o1}(t_k)|$, the root gauge.
- `settling_time` (s): the 5 % settling time of the root strain, the last time
  $|e_{o1}|$ exceeds 5 % of its peak, with the crossing located by linear
  interpolation between grid points (accurate to a fraction of $1/\text{rate}$).
  A sample still above the threshold at `t_end` is censored: `settling_time =
  t_end` and `settled = False`.
- `residual_angle` (rad): $\theta(t_{end})$, the angle still to go (spec
  section 1: $\theta$ is measured from the target).
- `first_mode_damping_pct` (%), `first_mode_hz` (Hz): of the complex pair with the
  lowest undamped frequency of the closed loop linearised at rest
  (`jslew.state_matrix`; the definitions of `jslew.modal_table`). They come from
  the linear model, so a sample whose solve failed still has them (a negative
  damping says why it diverged), unless its parameters break a physical rule
  (status `invalid_parameter`: no summary at all). NaN when the loop has no complex
  pair.
- `drag_energy` (J): $\int_0^{t_{end}} -Q_{drag}\cdot\dot w\,dt$, the work done
  by the air (`jslew.drag_force` of the model's own drag law), by the trapezoid
  rule on the summary grid. The integrand $\int C_1|v|^3 + C_2 v^2\,dx$ is
  $C^2$ in time, so the error falls as $1/\text{rate}^2$ (see `docs/sweeps.md`
  for measured figures).
- `settled` (bool), `status` (int, `jslew.STATUS`), `num_steps` (int).

A failed solve (status != 0) gives NaN for every trajectory summary, never a
partial answer.

**Sensitivities** (`[output] sensitivities = true`) are the Jacobian of the six
float summaries with respect to the swept parameters, by `jax.jacfwd` through the
solve with `diffrax.ForwardMode()`. `peak_root_strain` is differentiable where the
peak is attained at a single grid point; `settling_time` is piecewise smooth: its
derivative is that of the located crossing, and it jumps (by about half a period)
where a ringing peak drops through the 5 % threshold, so a gradient says nothing
about those jumps.

**Eigenvalues inside jit.** `jnp.linalg.eig` is implemented on CPU only. With
`eig = "auto"` a CPU backend uses it in the compiled program; any other backend
calls `numpy.linalg.eig` on the host (`jax.pure_callback`, one call per chunk)
with a custom JVP, $d\lambda = \mathrm{diag}(V^{-1}\,dA\,V)$, so that
sensitivities still hold (simple eigenvalues). A sweep sharded over several
devices computes the first mode in a separate one-device program (`part =
"linear"`): on several host devices at once, jaxlib's LAPACK `geev` call inside a
sharded program deadlocks (see `docs/sweeps.md`).
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._exceptions import InvalidInput
from ..analysis._linear import state_matrix
from ..model._drag import drag_force
from ..model._model import SlewModel, assemble
from ..model._parameters import (
    get_parameter,
    parameter_checks,
    parameter_names,
    set_parameters,
)
from ..model._presets import paper, paper_atmosphere
from ..model._vector_field import initial_state, recorded_outputs, vector_field
from ..model.effects._registry import make_effect
from ..solve._solve import simulate, simulate_batch
from ._config import SweepConfig

#: Float summaries (differentiable, in the sensitivities) and their units.
SUMMARY_UNITS = {
    "peak_root_strain": "V",
    "settling_time": "s",
    "residual_angle": "rad",
    "first_mode_damping_pct": "%",
    "first_mode_hz": "Hz",
    "drag_energy": "J",
}
SUMMARIES = tuple(SUMMARY_UNITS)
#: Non-float per-sample results.
FLAGS = ("settled", "status", "num_steps")

#: Pseudo-parameter: the slew itself may be swept.
SLEW = "slew_deg"


def _fail(config: SweepConfig, key: str, msg: str):
    raise InvalidInput(f"{config.source}: key '{key}': {msg}")


def _wrap(config, key, fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except ValueError as e:
        _fail(config, key, str(e))


def build_model(config: SweepConfig) -> SlewModel:
    """The sweep's base model: the preset, its effects and `[fixed]` values, with
    every swept parameter checked to exist and its distribution's bounds to be
    valid values. Errors name the config key."""
    effects = []
    for name, params in config.effects.items():
        key = f"model.effects.{name}"
        effects.append(_wrap(config, key, make_effect, name, **params))
    model = _wrap(
        config,
        "model",
        lambda: paper(
            config.atmosphere,
            config.controller,
            n_modes=config.n_modes,
            drag=config.drag,
            effects=tuple(effects),
        ),
    )
    # A sweep's chunks are large batches: batched dots (`jslew.model._small`).
    model = dataclasses.replace(model, small_products="dot")
    known = [*parameter_names(model), SLEW]
    for name, value in config.fixed.items():
        key = f"fixed.{name}"
        if name not in known:
            _fail(config, key, f"no such parameter; known: {', '.join(known)}")
        if name != SLEW:
            model = _wrap(config, key, set_parameters, model, {name: value})
    if not config.parameters:
        _fail(config, "parameters", "empty: sweep at least one parameter")
    for name, dist in config.parameters.items():
        key = f"parameters.{name}"
        if name not in known:
            _fail(config, key, f"no such parameter; known: {', '.join(known)}")
        if name == SLEW:
            continue
        for bound, value in zip(("low", "high"), dist.bounds(), strict=True):
            if np.isfinite(value):
                _wrap(config, f"{key}.{bound}", set_parameters, model, {name: value})
    # Channel names only: trace, do not run (eager op-by-op dispatch is slow).
    channels = jax.eval_shape(lambda m: recorded_outputs(assemble(m), initial_state(m, 0.0)), model)
    for c in config.trace_channels:
        if c not in channels:
            _fail(
                config,
                "output.trace_channels",
                f"{c!r} is not a channel; known: {', '.join(channels)}",
            )
    if "e_o1" not in channels:
        _fail(config, "model", "has no root gauge e_o1")
    return model


def grid_size(config: SweepConfig) -> int:
    """The number of times in `summary_grid`, from the config's numbers alone (nothing
    allocated: a memory estimate of `rate = 1e9` must not itself need 160 GB)."""
    steps = config.t_end * config.rate
    # An overflowing product is only an estimate's input: any huge count refuses alike.
    return max(2, int(round(steps if math.isfinite(steps) else 1e300)) + 1)


def trace_size(config: SweepConfig) -> int:
    """The number of times in `trace_times` (every `trace_every`-th of the grid)."""
    return -(-grid_size(config) // config.trace_every)


# -- parameters that cannot act --------------------------------------------------

#: Where `check_parameters_act` looks for a swept parameter's effect: each
#: distribution's quantiles, crossed with random states of these scales (wide, so
#: that a dead zone or a gap a parameter sets is both entered and left).
_ACT_QUANTILES = (0.2, 0.5, 0.8)
_ACT_SCALES = (1e-3, 1e-1, 1e1)
_ACT_CHECKED: set[str] = set()  # fingerprints that passed, in this process


def _atmosphere_parameters(model: SlewModel) -> dict[str, float]:
    """The parameters held by `model.atmosphere` (whatever its fields), by name,
    with their values: each found by moving it and seeing the atmosphere move."""
    found = {}
    here = jax.tree_util.tree_leaves(model.atmosphere)
    for name in parameter_names(model):
        value = get_parameter(model, name)
        moved = set_parameters(model, {name: value + 1.0}, check=False)
        there = jax.tree_util.tree_leaves(moved.atmosphere)
        if any(not np.array_equal(a, b) for a, b in zip(here, there, strict=True)):
            found[name] = float(value)
    return found


def _inert_parameters(config: SweepConfig, model: SlewModel) -> list[str]:
    """The swept parameters (but `slew_deg`) on which nothing the sweep computes
    depends: the derivative of the vector field, the recorded channels and the initial
    state by each is exactly zero at every checked point (`_ACT_QUANTILES` x
    `_ACT_SCALES`). NaN counts as an effect (it cannot say there is none)."""
    names = [n for n in config.parameter_names if n != SLEW]
    if not names:
        return []
    slew = config.fixed.get(SLEW, config.slew_deg)
    u = np.asarray(_ACT_QUANTILES)
    theta = np.stack([np.asarray(config.parameters[n].ppf(u), float) for n in names], -1)
    y0 = initial_state(model, slew)
    leaves, tree = jax.tree_util.tree_flatten(y0)
    rng = np.random.default_rng(0)
    k = len(_ACT_QUANTILES) * len(_ACT_SCALES)
    scales = np.tile(np.asarray(_ACT_SCALES), len(_ACT_QUANTILES))
    states = jax.tree_util.tree_unflatten(
        tree,
        [
            scales.reshape((k,) + (1,) * np.ndim(leaf)) * rng.standard_normal((k, *np.shape(leaf)))
            for leaf in leaves
        ],
    )
    thetas = np.repeat(theta, len(_ACT_SCALES), axis=0)

    def response(th, y):
        m = set_parameters(model, dict(zip(names, th, strict=True)), check=False)
        sys = assemble(m)
        return vector_field(0.0, y, sys), recorded_outputs(sys, y), initial_state(m, slew)

    jac = jax.jit(jax.vmap(jax.jacfwd(response)))(jnp.asarray(thetas), states)
    acts = np.zeros(len(names), bool)
    for leaf in jax.tree_util.tree_leaves(jac):  # (k, *output, P)
        acts |= np.any(np.asarray(leaf).reshape(-1, len(names)) != 0, axis=0)
    return [n for n, a in zip(names, acts, strict=True) if not a]


def check_parameters_act(config: SweepConfig) -> None:
    """Refuse a sweep whose parameters cannot act as the config says, one line naming
    the file, the key and the rule (issue 33 item 9: a vacuum sweep of `C1` gave
    results bit-identical to the air sweep, labelled vacuum). Two rules, read off
    the model rather than a list:

    - **vacuum is no air.** With `atmosphere = "vacuum"` the model's atmosphere is
      the absence of air, every parameter it holds zero (`paper_atmosphere`:
      `rho_a = C1 = C2 = 0`, MODEL-SPEC section 6). The drag law reads `C1` and `C2`
      whatever the atmosphere's name, so sweeping one (or fixing it elsewhere than
      the vacuum's value) puts air back into a sweep labelled vacuum; and `rho_a`
      acts on nothing there. So none of the atmosphere's parameters may be swept,
      or fixed off the vacuum's value.
    - **nothing depends on it.** A swept parameter by which the vector field, the
      recorded channels and the initial state have zero derivative at every checked
      point (`_inert_parameters`) would give every sample the same results: e.g.
      `rho_a` in air (only the theory of `added_mass`'s `mu_a` reads it), `added_mass`'s
      `mu_a` in vacuum, `bending_drag`'s `kappa` where `C1 = 0`, or the panel's
      `W` and `h` (documentation only in this model).

    Costs one small compilation (the vector field's Jacobian by the swept
    parameters), once per config and process."""
    fingerprint = config.fingerprint()
    if fingerprint in _ACT_CHECKED:
        return
    model = build_model(config)
    if model.atmosphere.name == "vacuum":
        vacuum = eqx.tree_at(lambda m: m.atmosphere, model, paper_atmosphere("vacuum"))
        air = _atmosphere_parameters(vacuum)
        rule = (
            "atmosphere = 'vacuum' is no air (its "
            + ", ".join(f"{n} = {v:g}" for n, v in air.items())
            + ": MODEL-SPEC section 6)"
        )
        for name in config.parameter_names:
            if name in air:
                _fail(
                    config,
                    f"parameters.{name}",
                    f"cannot be swept in vacuum: {rule}, so a swept {name} would act on "
                    "nothing or put air into a sweep labelled vacuum; set [model] atmosphere "
                    f'= "air" to sweep it',
                )
        for name, value in config.fixed.items():
            if name in air and value != air[name]:
                _fail(
                    config,
                    f"fixed.{name}",
                    f'= {value:g} in vacuum: {rule}; set [model] atmosphere = "air", or '
                    "leave it out",
                )
    inert = _inert_parameters(config, model)
    if inert:
        effects = ", ".join(config.effects) or "none"
        _fail(
            config,
            f"parameters.{inert[0]}",
            f"has no effect in this model (atmosphere = {config.atmosphere!r}, effects: "
            f"{effects}): the equations of motion, the recorded channels and the initial "
            "state do not depend on it, so every sample would give the same results; "
            "leave it out of [parameters]",
        )
    _ACT_CHECKED.add(fingerprint)


def summary_grid(config: SweepConfig) -> np.ndarray:
    """The times the summaries are computed on: `0..t_end` at `rate` (`grid_size`
    of them)."""
    return np.linspace(0.0, config.t_end, grid_size(config))


def trace_times(config: SweepConfig) -> np.ndarray:
    """The times of the decimated traces."""
    return summary_grid(config)[:: config.trace_every]


# -- eigenvalues ------------------------------------------------------------------


def _host_eig(a):
    shapes = (
        jax.ShapeDtypeStruct(a.shape[:-1], jnp.complex128),
        jax.ShapeDtypeStruct(a.shape, jnp.complex128),
    )

    def eig(x):
        lam, vec = np.linalg.eig(np.asarray(x))
        return lam.astype(np.complex128), vec.astype(np.complex128)

    return jax.pure_callback(eig, shapes, a, vmap_method="broadcast_all")


@jax.custom_jvp
def host_eigvals(a):
    """Eigenvalues of a real matrix by `numpy.linalg.eig` on the host (any
    backend), differentiable (simple eigenvalues)."""
    return _host_eig(a)[0]


@host_eigvals.defjvp
def _host_eigvals_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    lam, vec = _host_eig(a)
    dlam = jnp.linalg.solve(vec, da.astype(vec.dtype) @ vec)
    return lam, jnp.diagonal(dlam, axis1=-2, axis2=-1)


def resolve_eig(eig: str) -> str:
    """`"native"` or `"host"` for `eig = "auto"` on the default backend."""
    if eig == "auto":
        return "native" if jax.default_backend() == "cpu" else "host"
    return eig


def first_mode(model: SlewModel, eig: str = "native"):
    """Damping (%) and undamped frequency (Hz) of the lowest complex pair of the
    closed loop linearised at rest; traceable."""
    a, _ = state_matrix(model)
    lam = host_eigvals(a) if eig == "host" else jnp.linalg.eigvals(a)
    mag = jnp.abs(lam)
    pair = lam.imag > 1e-9 * jnp.maximum(1.0, mag)
    k = jnp.argmin(jnp.where(pair, mag, jnp.inf))
    has = jnp.any(pair)
    z, r = lam[k], jnp.where(has, mag[k], 1.0)
    damping = jnp.where(has, -100.0 * z.real / r, jnp.nan)
    freq = jnp.where(has, r / (2 * jnp.pi), jnp.nan)
    return damping, freq


# -- summaries --------------------------------------------------------------------


def settling(ts, e, fraction: float = 0.05):
    """Peak of $|e|$, its `fraction` settling time (last crossing, linearly
    interpolated; `t_end` when not settled) and whether it settled."""
    a = jnp.abs(e)
    peak = jnp.max(a)
    thr = fraction * peak
    over = a > thr
    last = a.shape[0] - 1 - jnp.argmax(over[::-1])
    settled = (last < a.shape[0] - 1) & jnp.any(over)
    nxt = jnp.minimum(last + 1, a.shape[0] - 1)
    a0, a1 = a[last], a[nxt]
    gap = jnp.where(settled & (a0 > a1), a0 - a1, 1.0)
    frac = jnp.clip((a0 - thr) / gap, 0.0, 1.0)
    t = jnp.where(settled, ts[last] + frac * (ts[nxt] - ts[last]), ts[-1])
    return peak, t, settled


def drag_energy(sys, ts, w_dot):
    """$\\int -Q_{drag}\\cdot\\dot w\\,dt$ by the trapezoid rule on `ts`.

    The drag rule's small products are taken `"fused"` here, whatever the model's
    `small_products`: over a chunk's samples and grid points as batch axes, the
    batched dots run at half the speed (`jslew.model._small`); both agree to
    rounding."""
    fused = dataclasses.replace(sys.model, small_products="fused")
    sys = dataclasses.replace(sys, model=fused)
    power = jax.vmap(lambda wd: -drag_force(sys, wd) @ wd)(w_dot)
    return jnp.sum(0.5 * (power[1:] + power[:-1]) * jnp.diff(ts))


def sensitivity_key(summary: str) -> str:
    """The result key of $\\partial\\,\text{summary}/\\partial p$, shape `(P,)`."""
    return f"d:{summary}"


def sweep_function(
    config: SweepConfig, *, eig: str | None = None, part: str = "all", batch: bool = False
):
    """The per-sample function of `config`: swept parameter values, shape `(P,)`
    in the order of `config.parameters`, -> dict of summaries (see the module
    docstring), `"traces"` `(channels, T')` when traces are kept and, when
    sensitivities are asked for, `"d:<summary>"` `(P,)` per float summary. Pure and
    traceable: `jax.vmap` it over samples.

    `part` splits the work: `"trajectory"` (the solve and what comes of it),
    `"linear"` (the first mode, from the linearised model) or `"all"` (both).

    `batch=True` returns instead a function of a whole chunk `(B, P)` that solves
    it with `jslew.simulate_batch` (`SweepConfig.resolved_batching` `"lockstep"`:
    one system whose members share steps under a max-norm error control, each
    meeting its tolerance; no sensitivities)."""
    if part not in ("all", "trajectory", "linear"):
        raise InvalidInput(f"part = {part!r}: must be 'all', 'trajectory' or 'linear'")
    model = build_model(config)
    names = config.parameter_names
    ts = jnp.asarray(summary_grid(config))
    options = config.solve_options
    # Forward mode also for plain sweeps: a `lax.while_loop` without the
    # checkpointing buffers of the default adjoint, the faster (docs/sweeps.md).
    adjoint = diffrax.ForwardMode()
    eig = resolve_eig(config.eig if eig is None else eig)
    channels = config.trace_channels
    every = config.trace_every

    def parameters(theta):
        values = {n: theta[i] for i, n in enumerate(names)}
        slew = values.pop(SLEW, config.fixed.get(SLEW, config.slew_deg))
        return set_parameters(model, values), slew

    def linear(theta):
        m = parameters(theta)[0]
        damping, freq = first_mode(m, eig)
        invalid = jnp.any(parameter_checks(m))  # as the solve's invalid_parameter
        nan = jnp.nan
        return {
            "first_mode_damping_pct": jnp.where(invalid, nan, damping),
            "first_mode_hz": jnp.where(invalid, nan, freq),
        }

    def reduce(m, sim):
        ok = sim.status == 0
        nan = jnp.nan
        peak, t_settle, settled = settling(ts, sim.outputs["e_o1"])
        out = {
            "peak_root_strain": jnp.where(ok, peak, nan),
            "settling_time": jnp.where(ok, t_settle, nan),
            "residual_angle": jnp.where(ok, sim.states["w"][-1, 0], nan),
            "drag_energy": jnp.where(ok, drag_energy(assemble(m), ts, sim.states["w_dot"]), nan),
            "settled": settled & ok,
            "status": sim.status.astype(jnp.int32),
            "num_steps": sim.num_steps.astype(jnp.int64),
        }
        if channels:
            out["traces"] = jnp.stack([sim.outputs[c][::every] for c in channels])
        return out

    def trajectory(theta):
        m, slew = parameters(theta)
        sim = simulate(
            m,
            ts,
            slew_deg=slew,
            options=options,
            throw=False,
            adjoint=adjoint,
        )
        return reduce(m, sim)

    if batch:
        if config.sensitivities:
            raise InvalidInput("batch=True (lockstep) has no sensitivities")

        def lockstep(thetas):
            ms, slews = jax.vmap(parameters)(thetas)
            out = {}
            if part != "linear":
                sims = simulate_batch(
                    ms,
                    ts,
                    slew_deg=slews,
                    options=options,
                )
                out.update(jax.vmap(reduce)(ms, sims))
            if part != "trajectory":
                out.update(jax.vmap(linear)(thetas))
            return out

        return lockstep

    def summaries(theta):
        out = {}
        if part != "linear":
            out.update(trajectory(theta))
        if part != "trajectory":
            out.update(linear(theta))
        return out

    if not config.sensitivities:
        return summaries

    def with_sensitivities(theta):
        def split(th):
            s = summaries(th)
            return {k: s[k] for k in SUMMARIES if k in s}, s

        jac, s = jax.jacfwd(split, has_aux=True)(theta)
        return {**s, **{sensitivity_key(k): v for k, v in jac.items()}}

    return with_sensitivities

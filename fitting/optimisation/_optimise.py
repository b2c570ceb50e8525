r"""The compiled least-squares solver: optimistix from many starts at once.

- **Solvers.** `levenberg_marquardt` (default), `gauss_newton`, `dogleg`, or `bfgs`
  (a minimiser of the sum of squares), or any optimistix least-squares solver or
  minimiser.
- **Jacobian by forward mode.** The residuals carry a `jax.custom_jvp` whose rule is one
  forward-mode Jacobian: for trace residuals the forward sensitivities integrated by
  diffrax with the states (`jslew.internal.lockstep`; equal to `jax.jacfwd` through
  `diffrax.ForwardMode` to rounding, at a fraction of its cost: `benchmarks/README.md`,
  fit), for others `jax.jacfwd`.
  A Jacobian costs one solve with `p` tangents, and `jax.linearize` (which optimistix
  uses with `jac="fwd"`) keeps it instead of re-running the ODE for each column. The
  rule covers the fit coordinates only: the residuals are not differentiable with
  respect to the data.
- **Multi-start.** The starts are `jax.vmap`-ed through one compiled solve; the best
  *converged* start is kept (lowest cost). A start converged only if optimistix says
  so, every simulation at its end succeeded, and its cost is finite: a failed fit is
  reported as failed, never as a result.
- **One compilation** per problem shape serves the fit, every start and the profile
  likelihood: a profile point is the same solve with one coordinate pinned by an
  extra residual whose weight is 0 in a plain fit.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, Float

import jslew
from jslew import InvalidInput
from jslew.internal import filter_jit

from ._layout import Layout, at_bound, bounded_drives, score_columns
from ._options import check_fit_options


class AbstractWrapper(optx.AbstractLeastSquaresSolver):
    """A least-squares solver that wraps another, `solver`, and states its tolerances
    and norm as that solver's (as `optimistix.BestSoFarLeastSquares` does): the
    wrappers here (`StepStopped`, `_KeepStart`) change how it stops or what its state
    keeps, never what it converges to."""

    solver: eqx.AbstractVar[optx.AbstractLeastSquaresSolver]

    @property
    def rtol(self):
        return self.solver.rtol

    @property
    def atol(self):
        return self.solver.atol

    @property
    def norm(self):
        return self.solver.norm


class StepStopped(AbstractWrapper):
    """An optimistix Gauss-Newton-type solver (Levenberg-Marquardt, Gauss-Newton,
    dogleg), with one more way to stop: when the point it would try next is within the
    tolerance on the coordinates of the iterate before the last step,
    $|\\Delta u| < $ `atol + rtol` $|u|$ in `norm` (scipy's `xtol`, over the last step
    and the next one together: optimistix's `terminate` sees the iterate from before
    the step it just took).

    optimistix stops on an accepted step only, once the change is small in $u$ and in
    every residual. The residuals of an adaptive ODE solve move in their last digits with
    the step sequence, so at the minimum that residual test can keep failing while a
    trust region rejects step after step with the estimate unchanged
    (`benchmarks/README.md` has the Jacobians this saves).

    With `lr_tol`, it also stops at an accepted point whose Gauss-Newton decrement is
    below `lr_tol` in likelihood-ratio units: `m |P_J r|^2 / |r|^2 < lr_tol`, with `r`
    the `m` residuals there, `J` their Jacobian and `P_J` the projection onto its
    columns. `|P_J r|^2` is the decrease of `sum r^2` the linearised model still offers
    (the Newton decrement of a least-squares problem), so the cost is within about that
    of its minimum and, scaled by the residual variance `|r|^2 / m`, the likelihood-ratio
    statistic of any comparison made with it is within `lr_tol` of the minimum's, the
    estimate within about `sqrt(lr_tol)` standard errors of it. Unlike the tests on the
    last step, it measures the distance to the minimum, not the last step's progress: a
    fit creeping along a flat valley of a poorly determined parameter (a gear mesh's
    damping, say) stops once the data cannot tell the points apart
    (`benchmarks/README.md`, closeloop). Zero columns (unused slots) are left out of
    the projection.

    A fit running to a bound of a bounded parameter's range saturates that
    parameter's logistic: the linearised model goes on promising a decrease the bound
    withholds, and the decrement stays large while the fit creeps on to `max_steps`
    (a mesh damping to 150, an inductance to 0.1 H). So with `lr_tol`, where the
    residuals are a `Layout`'s, it also stops where some coordinates stand at a bound
    (`fitting.optimisation._layout.at_bound`), the Gauss-Newton step would take each
    of them further out, and the decrement of the others (those held where they are)
    is below `lr_tol`: the minimum on the bound's face. `run_starts` reports such an
    end as not converged, at the bound: it is no interior estimate.

    It wraps the solver (as `optimistix.BestSoFarLeastSquares` does): `init`, `step`
    and `postprocess` are the solver's, `terminate` is the solver's or the tests above.

    **Fields:**

    - `solver`: the Gauss-Newton-type solver wrapped; its state is this one's.
    - `lr_tol`: the decrement's tolerance, likelihood-ratio units (dimensionless);
      `None`: no such test (static).
    """

    solver: optx.AbstractGaussNewton
    lr_tol: float | None = eqx.field(default=None, static=True)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        return self.solver.init(fn, y, args, options, f_struct, aux_struct, tags)

    def step(self, fn, y, args, options, state, tags):
        return self.solver.step(fn, y, args, options, state, tags)

    def terminate(self, fn, y, args, options, state, tags):
        done, result = self.solver.terminate(fn, y, args, options, state, tags)
        scale = self.atol + self.rtol * jnp.abs(y)
        small = self.norm((state.y_eval - y) / scale) < 1
        if self.lr_tol is not None:
            r, jac = state.f_info.residual, state.f_info.jac.as_matrix()
            small = small | (decrement(r, jac)[0] < self.lr_tol)
            if isinstance(args, Layout):
                sat = at_bound(args, y)
                face, step = decrement(r, jac, keep=~sat)
                outward = jnp.all(~sat | (step * y >= 0))
                small = small | (jnp.any(sat) & outward & (face < self.lr_tol))
        return done | (small & ~state.first_step), result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return self.solver.postprocess(fn, y, aux, args, options, state, tags, result)


SOLVERS: dict[str, type] = {
    "levenberg_marquardt": optx.LevenbergMarquardt,
    "gauss_newton": optx.GaussNewton,
    "dogleg": optx.Dogleg,
    "bfgs": optx.BFGS,
}

_RESULT_NAMES = {int(item._value): name for name, item in optx.RESULTS._name_to_item.items()}


class FitError(jslew.JslewError, ValueError):
    """A fit that did not converge (raised by `fit(..., throw=True)`)."""


def decrement(r, jac, keep=None):
    """`(decrement, step)` of residuals `r` with Jacobian `jac` (J, materialised once
    per step by `StepStopped`): the Gauss-Newton decrement in likelihood-ratio units,
    `m |P_J r|^2 / |r|^2` (`StepStopped`), and the Gauss-Newton step `-J^+ r`, from
    the thin SVD of J without its zero directions; with `keep` (bool per coordinate),
    of J's columns `keep` only (the fit with the others held where they are). The
    decrement is NaN where r = 0 (nothing to compare: a test on it fails)."""
    if keep is not None:
        jac = jnp.where(keep[None, :], jac, 0.0)
    u, s, vt = jnp.linalg.svd(jac, full_matrices=False)
    kept = s > s[0] * jnp.finfo(s.dtype).eps * max(r.size, s.size)
    proj = jnp.where(kept, u.T @ r, 0.0)
    step = -vt.T @ (proj / jnp.where(kept, s, 1.0))
    return r.size * jnp.sum(proj**2) / jnp.sum(r**2), step


def make_solver(solver, rtol: float = 1e-8, atol: float = 1e-10, lr_tol: float | None = None):
    """An optimistix solver from its name in `SOLVERS`, the Gauss-Newton-type ones
    `StepStopped` (with `lr_tol`, its decrement test); an optimistix instance is
    returned as it is."""
    check_fit_options("make_solver", rtol=rtol, atol=atol, lr_tol=lr_tol)
    if isinstance(solver, str):
        if solver not in SOLVERS:
            raise InvalidInput(f"solver {solver!r}: must be one of {', '.join(SOLVERS)}")
        made = SOLVERS[solver](rtol=rtol, atol=atol)
        if isinstance(made, optx.AbstractGaussNewton):
            return StepStopped(made, None if lr_tol is None else float(lr_tol))
        return made
    if isinstance(solver, (optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)):
        return solver
    raise InvalidInput(f"solver {solver!r}: a name ({', '.join(SOLVERS)}) or an optimistix solver")


def solver_name(solver) -> str:
    kind = type(solver.solver if isinstance(solver, StepStopped) else solver).__name__
    for name, cls in SOLVERS.items():
        if kind == cls.__name__:
            return name
    return kind


def result_name(code: int) -> str:
    return _RESULT_NAMES.get(int(code), f"result {int(code)}")


class Pin(eqx.Module):
    """An extra residual $w\\,(u \\cdot e - \\text{target})$ that pins one coordinate
    (weight 0: no pin)."""

    onehot: Float[Array, " p"]
    weight: Float[Array, ""]


def no_pin(p: int) -> Pin:
    return Pin(onehot=np.zeros(p), weight=np.zeros(()))


def _zero_tangent(x):
    x = jnp.asarray(x)
    if jnp.issubdtype(x.dtype, jnp.inexact):
        return jnp.zeros_like(x)
    return np.zeros(x.shape, dtype=jax.dtypes.float0)


def value_and_jacobian(fn, u, args):
    """`(r, jac, aux)` of `fn(u, args) -> (r, aux)` at `u`: by `fn.jacobian(u, args)`
    where `fn` has one (the trace residuals' forward sensitivities,
    `fitting.optimisation._layout.score_jacobian`), else by `jax.jacfwd`."""
    own = getattr(fn, "jacobian", None)
    if own is not None:
        return own(u, args)
    jac, (r, aux) = jax.jacfwd(lambda v: (lambda o: (o[0], o))(fn(v, args)), has_aux=True)(u)
    return r, jac, aux


@functools.cache
def linearised(fn, scale_fn):
    """`u, args -> (r_fit, aux)` with a forward-mode JVP rule built on one Jacobian of
    the score residuals `fn(u, args) -> (r, aux)` (`value_and_jacobian`): the Jacobian
    is computed once per point, kept by `jax.linearize`, and returned in `aux`
    (`"score"`: $r$, `"jac"`: $\\partial r/\\partial u$) with $r_{fit} = r \\cdot$
    `scale_fn(args)`."""

    @jax.jit  # traced once for optimistix's shape evaluations and its steps
    def full(u, args):
        r, jac, aux = value_and_jacobian(fn, u, args)
        scale = scale_fn(args)
        return r * scale, jac * scale[:, None], {**aux, "score": r, "jac": jac}

    @jax.custom_jvp
    def residual(u, args):
        r, _, aux = full(u, args)
        return r, aux

    def jvp(primals, tangents):
        u, args = primals
        du, dargs = tangents
        if not all(
            isinstance(t, SymbolicZero)
            for t in jax.tree_util.tree_leaves(dargs, is_leaf=lambda x: isinstance(x, SymbolicZero))
        ):
            raise NotImplementedError(
                "fitting residuals are differentiable with respect to the fit coordinates "
                "only, not the data"
            )
        r, jac, aux = full(u, args)
        dr = jnp.zeros_like(r) if isinstance(du, SymbolicZero) else jac @ du
        return (r, aux), (dr, jax.tree_util.tree_map(_zero_tangent, aux))

    residual.defjvp(jvp, symbolic_zeros=True)
    return residual


class _KeepStart(AbstractWrapper):
    """`solver`, keeping in its state the aux of its first step. A Gauss-Newton-type
    first step evaluates the residuals at the start and accepts it, so that aux is the
    start's (the starting cost and statuses), and the start costs no solve of its own
    (nor its compilation)."""

    solver: optx.AbstractLeastSquaresSolver

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        inner = self.solver.init(fn, y, args, options, f_struct, aux_struct, tags)
        start = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), aux_struct)
        return inner, start, jnp.array(True)

    def step(self, fn, y, args, options, state, tags):
        inner, start, first = state
        y, inner, aux = self.solver.step(fn, y, args, options, inner, tags)
        start = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b), aux, start)
        return y, (inner, start, jnp.array(False)), aux

    def terminate(self, fn, y, args, options, state, tags):
        return self.solver.terminate(fn, y, args, options, state[0], tags)

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return self.solver.postprocess(fn, y, aux, args, options, state[0], tags, result)


def _lsq_scale(r_size: int) -> float:
    # optimistix's damped Newton starts at damping 1: with the residuals in units where
    # sum r^2 = E^2 that would be steepest descent for many steps. Scaling them by
    # sqrt(n) (a constant: the estimate does not change) puts J^T J at O(n).
    return float(np.sqrt(max(r_size, 1)))


@filter_jit
def multistart(fn, scale_fn, solver, u0s, targets, pin: Pin, args, max_steps: int):
    """Solve from every row of `u0s` at once (vmapped; one start runs unbatched).
    `fn(u, args) -> (r, aux)` gives the score residuals, `scale_fn(args)` the factor
    from score to fit residuals.

    Returns a dict of per-start arrays: `u`, `result` (optimistix code), `steps`,
    `cost` and `cost0` ($\\sum r_{fit}^2$ at the end and the start, pin excluded),
    `aux` (the residual function's aux at the end, with the score residuals `score`
    and their Jacobian `jac`) and `status0` (the statuses at the start)."""
    lin = linearised(fn, scale_fn)
    scale = scale_fn(args)
    c = _lsq_scale(scale.shape[0])

    def lane(u0, target):
        def residual(u, a):
            r, aux = lin(u, a)
            pinned = pin.weight * (jnp.dot(u, pin.onehot) - target)
            return c * jnp.concatenate([r, pinned[None]]), aux

        if isinstance(solver, optx.AbstractLeastSquaresSolver):
            sol = optx.least_squares(
                residual,
                _KeepStart(solver),
                u0,
                args,
                has_aux=True,
                max_steps=max_steps,
                throw=False,
            )
            inner, aux0, _ = sol.state
            r0 = aux0["score"]
        else:  # a minimiser: the start is evaluated on its own
            r0, aux0 = fn(u0, args)
            sol = optx.least_squares(
                residual, solver, u0, args, has_aux=True, max_steps=max_steps, throw=False
            )
            inner = sol.state
        aux = getattr(inner, "aux", None)
        if aux is None:  # a solver that keeps no aux of its accepted point
            aux = lin(sol.value, args)[1]
        return {
            "u": sol.value,
            "result": sol.result._value,
            "steps": sol.stats["num_steps"],
            "cost": jnp.sum((aux["score"] * scale) ** 2),
            "cost0": jnp.sum((r0 * scale) ** 2),
            "aux": aux,
            "status0": aux0["status"],
        }

    # The residuals are traced twice over unless JAX's tracing context names the mesh:
    # optimistix traces them into a jaxpr (context: no mesh), and the Jacobian's rule
    # traces them again within that jaxpr's equations (context: the empty mesh), which
    # misses JAX's tracing cache. Naming the mesh they both see saves a trace of the
    # ODE solve (tracing, which the compilation cache cannot save: benchmarks/README.md).
    with jax.sharding.use_abstract_mesh(jax.sharding.get_abstract_mesh()):
        if u0s.shape[0] == 1:  # unbatched: a vmapped while loop masks its whole carry
            return jax.tree_util.tree_map(lambda x: x[None], lane(u0s[0], targets[0]))
        return jax.vmap(lane)(u0s, targets)


@filter_jit
def evaluate(fn, u, args):
    """`(r, jac, aux)` of `fn` at `u` (`value_and_jacobian`)."""
    return value_and_jacobian(fn, u, args)


@filter_jit
def evaluate_columns(u, basis, layout):
    """`(r, jac, aux)` of `score_residuals` at `u`, with only the Jacobian's columns that
    `basis` picks (`fitting.optimisation._layout.score_columns`)."""
    return score_columns(u, basis, layout)


@dataclasses.dataclass(frozen=True, eq=False)
class Solved:
    """What the compiled solver found, as numpy.

    - `u0s`, `u`: starts and ends, `(S, p)`; `result`, `steps`: optimistix's code and
      step count per start; `cost`, `cost0`: $\\sum r^2$ at end and start.
    - `status`, `status0`: the simulations' statuses per start, `(S, n_exp)`.
    - `aux`: the residual function's aux at each end (numpy), with `score` (the score
      residuals) and `jac` (their Jacobian).
    - `converged`: per start; `best`: the index kept (the lowest converged cost, else
      the lowest cost); `ok`: whether `best` converged.
    - `at_bound`: per start, the parameters that ended at a bound of their range (a
      solver with `lr_tol` only: such an end is not converged).
    """

    u0s: np.ndarray
    u: np.ndarray
    result: np.ndarray
    steps: np.ndarray
    cost: np.ndarray
    cost0: np.ndarray
    status: np.ndarray
    status0: np.ndarray
    aux: dict
    converged: np.ndarray
    best: int
    ok: bool
    at_bound: tuple[tuple[str, ...], ...] = ()

    def reason(self, i: int) -> str:
        """Why start `i` did (not) converge, in words."""
        if self.converged[i]:
            return "converged"
        parts = []
        if self.at_bound and self.at_bound[i]:
            parts.append("ended at a bound: " + ", ".join(self.at_bound[i]))
        if self.result[i] != 0:
            parts.append(f"optimistix: {result_name(self.result[i])}")
        bad = np.flatnonzero(self.status[i] != 0)
        if bad.size:
            parts.append(
                "simulation failed at the end point ("
                + ", ".join(f"experiment {k}: {jslew.STATUS[int(self.status[i][k])]}" for k in bad)
                + ")"
            )
        if not math.isfinite(self.cost[i]):
            parts.append("non-finite cost")
        return "; ".join(parts) or "not converged"

    def at(self, i: int) -> dict:
        """The aux of start `i`."""
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[i], self.aux)


def run_starts(fn, scale_fn, solver, u0s, args, max_steps, *, targets=None, pin=None) -> Solved:
    """`multistart` on the host: numpy out, the best start chosen."""
    u0s = np.atleast_2d(np.asarray(u0s, float))
    S, p = u0s.shape
    targets = np.zeros(S) if targets is None else np.asarray(targets, float)
    pin = no_pin(p) if pin is None else pin
    out = jax.device_get(multistart(fn, scale_fn, solver, u0s, targets, pin, args, int(max_steps)))
    result = np.asarray(out["result"])
    status = np.asarray(out["aux"]["status"]).reshape(S, -1)
    cost = np.asarray(out["cost"], float)
    converged = (result == 0) & np.all(status == 0, axis=1) & np.isfinite(cost)
    bounds = [()] * S
    if getattr(solver, "lr_tol", None) is not None and isinstance(args, Layout):
        bounds = [_bound_names(args, np.asarray(out["u"])[i]) for i in range(S)]
        converged &= np.array([not b for b in bounds])
    if converged.any():
        best = int(np.flatnonzero(converged)[np.argmin(cost[converged])])
    else:
        finite = np.where(np.isfinite(cost), cost, np.inf)
        best = int(np.argmin(finite))
    return Solved(
        u0s=np.asarray(u0s),
        u=np.asarray(out["u"]),
        result=result,
        steps=np.asarray(out["steps"]),
        cost=cost,
        cost0=np.asarray(out["cost0"], float),
        status=status,
        status0=np.asarray(out["status0"]).reshape(S, -1),
        aux=out["aux"],
        converged=converged,
        best=best,
        ok=bool(converged[best]),
        at_bound=tuple(bounds),
    )


def _bound_names(layout: Layout, u: np.ndarray) -> tuple[str, ...]:
    """The parameters of `layout` whose coordinates in `u` stand at a bound
    (`at_bound`), each as `name (at lower|upper bound value)`."""
    sat = at_bound(layout, u, xp=np)
    if not sat.any():
        return ()
    out = []
    for n, t, drives in zip(
        layout.names, layout.transforms, bounded_drives(layout, u.size, np), strict=True
    ):
        if (drives & sat).any():
            lo, hi = t.interval()
            side, at = ("upper", hi) if u[np.argmax(drives)] > 0 else ("lower", lo)
            out.append(f"{n} (at its {side} bound {at:g})")
    return tuple(out)


def _halton(n: int, dim: int) -> np.ndarray:
    """`n` points of the Halton sequence in `[0, 1)^dim` (the first, 0, skipped)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71]
    out = np.empty((n, dim))
    for d in range(dim):
        base = primes[d % len(primes)] if d < len(primes) else primes[-1] + 2 * d
        for i in range(n):
            k, f, x = i + 1, 1.0, 0.0
            while k > 0:
                f /= base
                x += f * (k % base)
                k //= base
            out[i, d] = x
    return out


def spread_starts(u0: np.ndarray, transforms, n: int, spread: float = 1.0) -> np.ndarray:
    """`n` starts: `u0` first, then a Halton design around it: log coordinates within
    `spread` decades, identity ones within `spread * 50 %` of their value, bounded
    ones anywhere in their central range (`|u| <= 3 spread`)."""
    u0 = np.asarray(u0, float)
    if n < 1:
        raise InvalidInput(f"starts = {n}: need at least 1")
    rows = [u0]
    if n > 1:
        z = 2 * _halton(n - 1, u0.size) - 1
        for zi in z:
            u = u0.copy()
            for j, t in enumerate(transforms):
                u[j] = t.start(u0[j], zi[j], spread)
            rows.append(u)
    return np.stack(rows)

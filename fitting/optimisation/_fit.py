"""`fit(problem)`: fit the free parameters of a trace `Problem`."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

import jslew
from jslew import InvalidInput

from ..problem._problem import Problem
from ._layout import (
    Layout,
    experiment_outputs,
    row_scale as layout_row_scale,
    rows,
    score_residuals,
)
from ._optimise import FitError, Solved, make_solver, run_starts, solver_name, spread_starts
from ._options import FitOptions, FitShortcuts, fit_options
from ._result import METHOD, ExperimentFit, FitResult, StartSummary, analyse

if TYPE_CHECKING:
    from typing_extensions import Unpack


@dataclasses.dataclass(frozen=True, eq=False)
class FitContext:
    """What a `FitResult` keeps to profile and predict: the compiled residuals, their
    arguments, the solver, and the score residuals and Jacobian at the estimate."""

    fn: object
    scale_fn: object
    args: object
    solver: object
    max_steps: int
    batch: int
    problem: object
    score_residuals: np.ndarray
    score_jacobian: np.ndarray
    row_scale: np.ndarray
    slots: int | None = None

    @property
    def width(self) -> int:
        """The solver's coordinate count: the free parameters, or a composite fit's
        slot count (`fitting.optimisation._composite`; the extra coordinates drive nothing)."""
        return self.score_jacobian.shape[1] if self.slots is None else self.slots


def starts_for(problem: Problem, starts, spread: float = 1.0) -> np.ndarray:
    """Start coordinates `(S, p)`: an int (the initial values, then a design around
    them, see `spread_starts`), or explicit starts as rows of values (in `names` order)
    or mappings name -> value."""
    u0 = problem.coordinates(problem.initial)
    if isinstance(starts, (int, np.integer)) and not isinstance(starts, bool):
        return spread_starts(u0, problem.transforms, int(starts), spread)
    rows_ = list(starts)
    if not rows_:
        raise InvalidInput("starts: need at least one start")
    return np.stack([problem.coordinates(r) for r in rows_])


#: `fit`'s options where the caller gives none (`FitOptions`' defaults).
DEFAULT_OPTIONS = FitOptions()


def fit(
    problem: Problem,
    *,
    options: FitOptions | None = None,
    throw: bool = True,
    **shortcuts: Unpack[FitShortcuts],
) -> FitResult:
    """Fit `problem`'s free parameters to its (fitted) experiments.

    **Arguments:**

    - `problem`: a `fitting.Problem`.
    - `options`: the search settings, a `fitting.FitOptions` (default: its defaults:
      Levenberg-Marquardt from 4 starts, 100 steps, rtol 1e-8, atol 1e-10, no `lr_tol`).
    - `solver`, `starts`, `spread`, `max_steps`, `rtol`, `atol`, `lr_tol`: shortcuts
      for the fields of `options` (`FitOptions` says what each is); one given both ways
      with two values is refused, and every option is checked before any work
      (`fitting.optimisation._options`).
    - `throw`: raise `FitError` when no start converged; with `False` the result is
      returned with `converged = False` (and must not be used as an estimate).

    **Returns:** a `FitResult`.
    """
    if not isinstance(problem, Problem):
        raise InvalidInput(f"fit: problem must be a fitting.Problem, got {type(problem).__name__}")
    options = fit_options("fit", options, DEFAULT_OPTIONS, **shortcuts)
    layout = problem.layout()
    optimiser, solved = run_fit(problem, options, score_residuals, layout_row_scale, layout)
    return build_result(problem, layout, optimiser, solved, options.max_steps, throw=throw)


def run_fit(problem, options: FitOptions, fn, scale_fn, args, slots: int | None = None):
    """`(optimiser, solved)`: `problem`'s residuals `fn(u, args)` (fit rows
    `scale_fn(args)`) solved from `options`' starts with its solver, each start padded
    with zeros to `slots` coordinates where given (`fitting.optimisation._composite`)."""
    optimiser = make_solver(options.solver, options.rtol, options.atol, options.lr_tol)
    u0s = starts_for(problem, options.starts, options.spread)
    if slots is not None:
        u0s = np.concatenate([u0s, np.zeros((u0s.shape[0], slots - u0s.shape[1]))], axis=1)
    return optimiser, run_starts(fn, scale_fn, optimiser, u0s, args, options.max_steps)


def not_converged(solved: Solved) -> str:
    """Why no start of `solved` converged, start by start (for `FitError`)."""
    return "; ".join(f"start {i}: {solved.reason(i)}" for i in range(len(solved.cost)))


def row_scale(layout: Layout) -> np.ndarray:
    """Factor from score rows to fit rows: $1/\\sqrt{N}$ fitted, 0 held out."""
    return np.asarray(layout_row_scale(layout))


def build_result(
    problem: Problem,
    layout: Layout,
    optimiser,
    solved: Solved,
    max_steps: int,
    *,
    throw: bool,
    slots: int | None = None,
) -> FitResult:
    """The `FitResult` of a trace fit (`fit`, `Composite.fit`: `slots` its coordinate
    count) from what the solver found; `FitError` where no start converged and
    `throw`."""
    best = solved.best
    names = problem.names
    if not solved.ok and throw:
        reasons = not_converged(solved)
        raise FitError(f"fit did not converge from any of {len(solved.cost)} starts ({reasons})")
    u = solved.u[best]
    aux = solved.at(best)
    r, jac = np.asarray(aux["score"]), np.asarray(aux["jac"])
    scale = row_scale(layout)
    n_obs = sum(
        int(np.count_nonzero(e.window)) * len(problem.channels)
        for e in problem.experiments
        if not e.held_out
    )
    stats = analyse(names, problem.transforms, u, jac * scale[:, None], r * scale, n_obs)
    warnings = list(stats.pop("warnings"))

    converged_costs = solved.cost[solved.converged]
    if solved.ok and converged_costs.size > 1:
        worse = np.flatnonzero(
            solved.converged & (solved.cost > solved.cost[best] * (1 + 1e-6) + 1e-14)
        )
        if worse.size:
            warnings.append(
                f"{worse.size} of {int(solved.converged.sum())} converged starts stopped at a "
                f"higher cost (local minima or plateaus: starts {', '.join(map(str, worse))}, "
                f"worst cost {solved.cost[worse].max():.3g} vs {solved.cost[best]:.3g})"
            )
    failed = np.flatnonzero(~solved.converged)
    for i in failed:
        if i != best:
            warnings.append(f"start {i} did not converge: {solved.reason(i)}")

    outputs = experiment_outputs(layout, aux["outputs"])
    status = np.asarray(aux["status"])
    experiments = []
    for k, e in enumerate(problem.experiments):
        window = e.window
        t = np.asarray(e.trace.t, float)[window]
        measured = jslew.Trace(
            t=t,
            channels={c: np.asarray(e.trace.channels[c])[window] for c in problem.channels},
            atmosphere=e.atmosphere,
            controller=e.controller,
            slew_deg=e.slew_deg,
            source=e.trace.source,
        )
        if status[k] != 0 or not np.all(np.isfinite(outputs[k])):
            model, errors, error = None, {c: math.nan for c in problem.channels}, math.nan
        else:
            model = jslew.Trace(
                t=t,
                channels={c: outputs[k][j] for j, c in enumerate(problem.channels)},
                atmosphere=e.atmosphere,
                controller=e.controller,
                slew_deg=e.slew_deg,
                meta={"model": "jslew fit"},
            )
            errors = jslew.channel_errors(measured, model)
            error = jslew.error_figure(measured, model)
        experiments.append(ExperimentFit(e, measured, model, errors, error, e.held_out))

    return fit_result(
        problem,
        solved,
        optimiser,
        max_steps,
        stats,
        warnings,
        n_obs=n_obs,
        method=dict(METHOD),
        residuals=(score_residuals, layout_row_scale, layout),
        score=(r, jac, scale),
        experiments=tuple(experiments),
        slots=slots,
    )


def fit_result(
    problem,
    solved: Solved,
    optimiser,
    max_steps: int,
    stats: dict,
    warnings,
    *,
    n_obs: int,
    method: dict,
    residuals: tuple,
    score: tuple,
    experiments: tuple = (),
    slots: int | None = None,
) -> FitResult:
    """The `FitResult` of `problem` (a trace or a modal problem: `names`, `transforms`)
    from what the solver found, `solved` (its best start the estimate), and `stats`
    (`analyse`'s, less its warnings: `warnings`). `residuals` is `(fn, scale_fn,
    args)`, the residual function, its row scale and its arguments; `score` the score
    residuals, their Jacobian and the row scale at the estimate; `slots` a composite
    fit's coordinate count: with them the result profiles and predicts (`FitContext`)."""
    best = solved.best
    names = problem.names
    fn, scale_fn, args = residuals
    r, jac, scale = score
    cost = float(solved.cost[best])
    starts = tuple(
        StartSummary(
            index=i,
            initial=_values(problem, solved.u0s[i]),
            values=_values(problem, solved.u[i]),
            cost_before=float(solved.cost0[i]),
            cost=float(solved.cost[i]),
            iterations=int(solved.steps[i]),
            converged=bool(solved.converged[i]),
            status=solved.reason(i),
        )
        for i in range(len(solved.cost))
    )
    return FitResult(
        names=names,
        coordinates=np.asarray(solved.u[best]),
        coordinate_labels=tuple(t.label(n) for n, t in zip(names, problem.transforms, strict=True)),
        cost=cost,
        error=math.sqrt(cost) if math.isfinite(cost) else math.nan,
        error_before=math.sqrt(float(solved.cost0[0])),
        n_obs=n_obs,
        converged=solved.ok,
        status=solved.reason(best),
        solver=solver_name(optimiser),
        iterations=int(solved.steps[best]),
        starts=starts,
        warnings=tuple(warnings),
        experiments=experiments,
        method=method,
        context=FitContext(
            fn=fn,
            scale_fn=scale_fn,
            args=args,
            solver=optimiser,
            max_steps=int(max_steps),
            batch=len(solved.cost),
            problem=problem,
            score_residuals=r,
            score_jacobian=jac,
            row_scale=scale,
            slots=slots,
        ),
        **stats,
    )


def _values(problem: Problem, u) -> dict[str, float]:
    return {
        n: float(t.value(u[j]))
        for j, (n, t) in enumerate(zip(problem.names, problem.transforms, strict=True))
    }


def experiment_rows(layout: Layout, k: int) -> np.ndarray:
    """Indices of experiment `k`'s rows in the flat residual vector."""
    return np.concatenate([np.arange(s.start, s.stop) for e, _, s in rows(layout) if e == k])

"""`fit(problem)`: fit the free parameters of a trace `Problem`."""

from __future__ import annotations

import dataclasses
import math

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
from ._options import check_fit_options
from ._result import METHOD, ExperimentFit, FitResult, StartSummary, analyse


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


def fit(
    problem: Problem,
    *,
    solver="levenberg_marquardt",
    starts=4,
    spread: float = 1.0,
    max_steps: int = 100,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    lr_tol: float | None = None,
    throw: bool = True,
) -> FitResult:
    """Fit `problem`'s free parameters to its (fitted) experiments.

    **Arguments:**

    - `problem`: a `fitting.Problem`.
    - `solver`: `"levenberg_marquardt"` (default), `"gauss_newton"`, `"dogleg"`,
      `"bfgs"`, or an optimistix solver.
    - `starts`: the number of starts (the initial values, then a Halton design within
      `spread` decades for log parameters), or explicit starts (rows of values or
      mappings). All run at once, vmapped; the best converged one is kept.
    - `max_steps`: optimistix's step limit per start, an integer >= 1.
    - `rtol`, `atol`: optimistix's convergence tolerances on the fit coordinates and
      the cost, finite and > 0 (every option is checked before any work:
      `fitting.optimisation._options`).
    - `lr_tol`: also stop where the cost is within this of its linearised minimum in
      likelihood-ratio units (the Gauss-Newton decrement:
      `fitting.optimisation._optimise.StepStopped`); default `None`, off.
    - `throw`: raise `FitError` when no start converged; with `False` the result is
      returned with `converged = False` (and must not be used as an estimate).

    **Returns:** a `FitResult`.
    """
    if not isinstance(problem, Problem):
        raise InvalidInput(f"fit: problem must be a fitting.Problem, got {type(problem).__name__}")
    check_fit_options(
        "fit",
        rtol=rtol,
        atol=atol,
        lr_tol=lr_tol,
        max_steps=max_steps,
        starts=starts,
        spread=spread,
    )
    layout = problem.layout()
    optimiser = make_solver(solver, rtol, atol, lr_tol)
    u0s = starts_for(problem, starts, spread)
    solved = run_starts(score_residuals, layout_row_scale, optimiser, u0s, layout, max_steps)
    return build_result(problem, layout, optimiser, solved, max_steps, throw=throw)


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
    best = solved.best
    names = problem.names
    if not solved.ok and throw:
        reasons = "; ".join(f"start {i}: {solved.reason(i)}" for i in range(len(solved.cost)))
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

    start_rows = []
    for i in range(len(solved.cost)):
        start_rows.append(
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
        )
    cost = float(solved.cost[best])
    return FitResult(
        names=names,
        coordinates=np.asarray(u),
        coordinate_labels=tuple(t.label(n) for n, t in zip(names, problem.transforms, strict=True)),
        cost=cost,
        error=math.sqrt(cost) if math.isfinite(cost) else math.nan,
        error_before=math.sqrt(float(solved.cost0[0])),
        n_obs=n_obs,
        converged=solved.ok,
        status=solved.reason(best),
        solver=solver_name(optimiser),
        iterations=int(solved.steps[best]),
        starts=tuple(start_rows),
        warnings=tuple(warnings),
        experiments=tuple(experiments),
        method=dict(METHOD),
        context=FitContext(
            fn=score_residuals,
            scale_fn=layout_row_scale,
            args=layout,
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

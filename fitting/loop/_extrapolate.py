r"""Air to vacuum: fit on the air traces only, predict the vacuum ones, score the
prediction (the paper's purpose: "results in vacuum can be extrapolated from results
in air").

The vacuum experiments stay in the problem, held out: they are simulated at every
point of the fit but weigh nothing, so the prediction is the held-out experiments'
simulation at the air-only estimate, and the fit reuses the compiled solver of the
joint problem. Parameters that belong to the air (`C1`, `C2`) are 0 in vacuum; the
shared ones (`C_v`, structure, effects) carry over.

The prediction's error figure $E_v$ comes with a delta-method standard error from the
air fit's covariance: $\mathrm{se}(E_v)^2 = g^T \mathrm{Cov}(\hat u)\, g$,
$g = \partial E_v/\partial u = \sum r\,\partial r/\partial u / (N_v E_v)$ over the
vacuum residuals.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

import jslew
from jslew import InvalidInput
from jslew.internal import filter_jit

from ..optimisation._fit import experiment_rows, fit
from ..optimisation._result import FitResult, _clean
from ..problem._problem import Problem


@dataclasses.dataclass(frozen=True, eq=False)
class Extrapolation:
    """Vacuum predicted from air.

    - `fit`: the air-only `FitResult` (its `experiments` include the held-out vacuum
      predictions).
    - `error`: the section 9 error of the predicted vacuum traces; `error_stderr`: its
      delta-method standard error.
    - `channel_errors`: per vacuum experiment, nrmse per channel.
    - `preset_error`: the same error for the literal preset (Table 1, `C_v = 0`), or
      `None` if not computed.
    """

    fit: FitResult
    error: float
    error_stderr: float
    channel_errors: dict[str, dict[str, float]]
    preset_error: float | None

    @property
    def converged(self) -> bool:
        return self.fit.converged

    @property
    def predictions(self):
        return tuple(e for e in self.fit.experiments if e.held_out)

    def to_dict(self) -> dict:
        d = self.fit.to_dict()
        return _clean(
            {
                "params": d["params"],
                "stderr": d["stderr"],
                "intervals_95": d["intervals_95"],
                "converged": d["converged"],
                "status": d["status"],
                "air_error": d["error"],
                "error": self.error,
                "error_stderr": self.error_stderr,
                "channel_errors": self.channel_errors,
                "preset_error": self.preset_error,
                "warnings": d["warnings"],
                "method": {
                    "params": "fit on the air trace(s) only (vacuum held out), as `params`",
                    "error": "MODEL-SPEC section 9 error of the vacuum trace(s) simulated with "
                    "the air-fitted shared parameters (C1 = C2 = 0 in vacuum)",
                    "error_stderr": "delta method from the air fit's covariance",
                    "preset_error": "the same error for the literal preset (Table 1, C_v = 0)",
                },
            }
        )


def air_to_vacuum(problem: Problem, *, preset: bool = True, **fit_kwargs) -> Extrapolation:
    """Fit `problem`'s air experiments only and predict its vacuum ones.

    **Arguments:**

    - `problem`: a `Problem` with air and vacuum experiments.
    - `preset`: also score the literal preset on the vacuum traces (one more
      simulation per vacuum trace).
    - `fit_kwargs`: passed to `fitting.fit` (`solver`, `starts`, `throw`, ...).

    **Returns:** an `Extrapolation`.
    """
    atms = {e.atmosphere for e in problem.experiments}
    if atms != {"air", "vacuum"}:
        raise InvalidInput(
            "air_to_vacuum: the problem needs both air and vacuum experiments, has "
            + ", ".join(sorted(atms))
        )
    held = problem.holding_out("vacuum")
    return extrapolation(fit(held, **fit_kwargs), preset=preset)


def extrapolation(result: FitResult, *, preset: bool = True) -> Extrapolation:
    """The `Extrapolation` of an air-only fit whose problem holds the vacuum
    experiments out (`air_to_vacuum`'s second half, for fits made another way, e.g.
    inside a composite model)."""
    ctx = result.context
    held = ctx.problem
    vacuum = [k for k, e in enumerate(held.experiments) if e.held_out]
    preds = [result.experiments[k] for k in vacuum]
    labels = [p.experiment.label for p in preds]
    if len(preds) == 1:
        labels = ["vacuum"]
    channel_errors = {k: dict(p.channel_errors) for k, p in zip(labels, preds, strict=True)}
    if any(p.model is None for p in preds):
        error, se = math.nan, math.nan
    else:
        error = jslew.error_figure([p.measured for p in preds], [p.model for p in preds])
        rows = np.concatenate([experiment_rows(ctx.args, k) for k in vacuum])
        r = ctx.score_residuals[rows]
        jac = ctx.score_jacobian[rows]
        n = len(vacuum) * len(held.channels)
        g = (r @ jac) / (n * error) if error > 0 else np.zeros(jac.shape[1])
        cov = result.coordinate_covariance
        se = float(math.sqrt(max(g @ cov @ g, 0.0))) if np.all(np.isfinite(cov)) else math.inf
    preset_error = _preset_error(held, vacuum) if preset else None
    return Extrapolation(
        fit=result,
        error=float(error),
        error_stderr=float(se),
        channel_errors=channel_errors,
        preset_error=preset_error,
    )


def _preset_error(problem: Problem, ks) -> float:
    measured, models = [], []
    for k in ks:
        e = problem.experiments[k]
        model = problem.models[k]
        t = np.asarray(e.trace.t, float)[e.window]
        outputs, status = _preset_outputs(
            model, t, jnp.asarray(e.slew_deg, float), problem.rtol, problem.atol, problem.solver
        )
        if int(status) != 0:
            return math.nan
        chans = problem.channels
        measured.append(
            jslew.Trace(t=t, channels={c: np.asarray(e.trace.channels[c])[e.window] for c in chans})
        )
        models.append(jslew.Trace(t=t, channels={c: np.asarray(outputs[c]) for c in chans}))
    return float(jslew.error_figure(measured, models))


@filter_jit
def _preset_outputs(model, ts, slew_deg, rtol, atol, solver):
    """The preset's outputs at `ts` and the solve's status: one host-called program,
    which the CLI's program cache holds (`jslew.internal.filter_jit`), so that a warm
    `jslew fit` loads it instead of tracing the solve again (about 3 s of its process,
    `benchmarks/README.md` "startup")."""
    sim = jslew.simulate(
        model, ts, slew_deg=slew_deg, rtol=rtol, atol=atol, solver=solver, throw=False
    )
    return sim.outputs, sim.status

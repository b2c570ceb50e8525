r"""Profile likelihood: the best cost with one parameter held at each of a grid of
values, every other parameter refitted, all grid points at once (vmapped).

A profile point is the fit's own compiled solve with one extra residual
$w\,(u_k - \text{target})$, $w = 10^3\sqrt{(J^TJ)_{kk}}$. At its solution the other
coordinates are stationary, so it is an exact profile point at the $u_k$ it reached
(reported as reached, within $10^{-6}$ standard errors of the target). The curve is
$\Delta\chi^2 = (\text{cost} - \text{cost}_{\min})/s^2$; where it crosses
$\chi^2_{1, 0.95} = 3.84$ on both sides of the minimum, that is the profile 95 %
interval (for a model linear in the parameter, the Wald interval of the fit).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from jslew import InvalidInput

from ..optimisation._optimise import Pin, run_starts
from ..problem._transform import Identity

CHI2_95 = 3.841458820694124


@dataclasses.dataclass(frozen=True, eq=False)
class Profile:
    """A profile likelihood.

    - `name`; `values`: the parameter's values reached, ascending; `cost`: the best
      $\\sum r^2$ there; `delta_chi2`: $(\\text{cost} - \\text{cost}_{\\min})/s^2$;
      `converged`: per point.
    - `estimate`: the fit's value; `interval`: where `delta_chi2` crosses 3.84 on each
      side (`None` on a side the grid does not reach).
    - `lower_cost_found`: a point beat the fit's cost (the fit missed the minimum).
    """

    name: str
    values: np.ndarray
    cost: np.ndarray
    delta_chi2: np.ndarray
    converged: np.ndarray
    estimate: float
    interval: tuple[float | None, float | None]
    lower_cost_found: bool

    def to_dict(self) -> dict:
        def f(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "name": self.name,
            "values": [f(v) for v in self.values],
            "cost": [f(v) for v in self.cost],
            "delta_chi2": [f(v) for v in self.delta_chi2],
            "converged": [bool(c) for c in self.converged],
            "estimate": f(self.estimate),
            "interval_95": [f(self.interval[0]), f(self.interval[1])],
            "lower_cost_found": self.lower_cost_found,
            "method": "profile likelihood: the fit's solver with the parameter pinned at each "
            "grid value, the rest refitted (vmapped); delta chi2 = (cost - cost_min) / s^2, "
            "interval where it crosses 3.84",
        }


def profile(result, name: str, *, points: int | None = None, width: float = 3.0, values=None):
    """The profile likelihood of parameter `name` of a `FitResult`.

    **Arguments:**

    - `result`: a converged `FitResult` of `fitting.fit` or `fit_modal`.
    - `name`: one of `result.names`.
    - `points`: grid size (default twice the fit's number of starts, so the grid runs
      through the fit's compiled solver in two vmapped passes).
    - `width`: the grid spans $\\pm$`width` standard errors in the fit coordinate.
    - `values`: explicit grid values instead.

    **Returns:** a `Profile`.
    """
    ctx = result.context
    if ctx is None:
        raise InvalidInput("profile: this FitResult keeps no solver context")
    if name not in result.names:
        raise InvalidInput(f"profile: {name!r} is not a free parameter ({', '.join(result.names)})")
    if not result.converged:
        raise InvalidInput("profile: the fit did not converge; there is no minimum to profile")
    k = result.names.index(name)
    problem = ctx.problem
    transform = problem.transforms[k]
    u_hat = np.asarray(result.coordinates, float)
    se = (
        math.sqrt(result.coordinate_covariance[k, k])
        if np.isfinite(result.coordinate_covariance[k, k])
        else math.nan
    )
    if values is not None:
        targets = np.array([transform.coordinate(v) for v in np.atleast_1d(values)], float)
    else:
        n = 2 * ctx.batch if points is None else int(points)
        if n < 2:
            raise InvalidInput(f"profile: points = {n}: need at least 2")
        half = width * se if math.isfinite(se) else math.log(10)
        if not half > 1e-6 * max(1.0, abs(u_hat[k])):  # noise-free data: s^2 ~ 0
            signed = isinstance(transform, Identity)
            half = 0.05 * max(1.0, abs(u_hat[k])) if signed else 0.05
        targets = u_hat[k] + np.linspace(-half, half, n)
    jac = ctx.score_jacobian * ctx.row_scale[:, None]
    weight = 1e3 * math.sqrt(max(float(jac[:, k] @ jac[:, k]), 1e-30))
    width = ctx.width  # a composite fit's solver has more coordinates than parameters
    onehot = np.zeros(width)
    onehot[k] = 1.0
    pin = Pin(onehot=jnp.asarray(onehot, float), weight=jnp.asarray(weight, float))
    reached, cost, ok = [], [], []
    batch = ctx.batch
    for start in range(0, targets.size, batch):
        chunk = targets[start : start + batch]
        padded = np.concatenate([chunk, np.full(batch - chunk.size, chunk[-1])])
        u0s = np.zeros((batch, width))
        u0s[:, : u_hat.size] = u_hat
        u0s[:, k] = padded
        solved = run_starts(
            ctx.fn, ctx.scale_fn, ctx.solver, u0s, ctx.args, ctx.max_steps, targets=padded, pin=pin
        )
        m = chunk.size
        reached.extend(solved.u[:m, k])
        cost.extend(solved.cost[:m])
        ok.extend(solved.converged[:m])
    reached, cost, ok = np.array(reached), np.array(cost), np.array(ok)
    order = np.argsort(reached)
    reached, cost, ok = reached[order], cost[order], ok[order]
    v = np.array([float(transform.value(x)) for x in reached])
    s2 = result.residual_variance
    best = min(result.cost, float(np.min(np.where(ok, cost, np.inf))))
    delta = (cost - result.cost) / s2 if s2 > 0 else np.full_like(cost, np.nan)
    interval = _crossings(v, delta, ok, result.values[name])
    return Profile(
        name=name,
        values=v,
        cost=cost,
        delta_chi2=delta,
        converged=ok,
        estimate=result.values[name],
        interval=interval,
        lower_cost_found=bool(best < result.cost * (1 - 1e-9) - 1e-15),
    )


def _crossings(v, delta, ok, estimate):
    """Where `delta` first reaches 3.84 walking out from the estimate (delta 0 there)."""

    def side(idx):
        prev_v, prev_d = estimate, 0.0
        for i in idx:
            if not ok[i] or not np.isfinite(delta[i]):
                continue
            if delta[i] >= CHI2_95 > prev_d:
                f = (CHI2_95 - prev_d) / (delta[i] - prev_d)
                return float(prev_v + f * (v[i] - prev_v))
            prev_v, prev_d = v[i], delta[i]
        return None

    below = [i for i in range(v.size) if v[i] < estimate][::-1]
    above = [i for i in range(v.size) if v[i] > estimate]
    return side(below), side(above)

r"""What a fit found and how sure it is.

At the estimate $\hat u$ (fit coordinates), with $J$ the Jacobian of the weighted
residuals $r$ (forward mode through diffrax), $n$ data and $p$ parameters:

- residual variance $s^2 = \sum r^2 / (n - p)$;
- covariance $\mathrm{Cov}(\hat u) = s^2 (J^T J)^{-1}$ (Gauss-Newton), by the SVD in
  the scaled coordinates $w = D^{-1} u$, $D = \mathrm{diag}(d)$ with $d_j = |\hat v_j|$
  for an identity coordinate and 1 otherwise (so that the columns compare like with
  like: $C_v \sim 10^{-5}$ beside $C_1 \sim 3$): $J D = U \Sigma V^T$,
  $\mathrm{Cov}(\hat u) = D \bigl(s^2 \sum_k v_k v_k^T / \sigma_k^2\bigr) D$; a
  direction with $\sigma_k < 10^{-8}\sigma_1$ is undetermined (infinite variance). An
  identity coordinate's standard error in physical units is then the log
  coordinate's to first order, $\mathrm{se}(v) = |v|\,\mathrm{se}(\log v)$;
- values and standard errors by the delta method, $\mathrm{se}(v_j) = |dv_j/du_j|\,
  \mathrm{se}(u_j)$; correlations are the same in either coordinate;
- 95 % intervals $\hat u_j \pm t_{0.975, n-p}\,\mathrm{se}(u_j)$ mapped through the
  transform (so positive quantities keep positive bounds; to first order the same as
  $v \pm t\,\mathrm{se}(v)$).

**Identifiability.** In the scaled coordinates (log ones as they are, identity ones
relative to their value) each right singular vector $v_k$ is a combination the data
determine to $\pm s/\sigma_k$. A warning names every combination that is undetermined
(numerically singular) or looser than $\pm$`COMBINATION_LIMIT` (a factor
$e^{0.5} \approx 1.6$ for logs), every pair correlated beyond `CORRELATION_LIMIT`,
and every parameter whose 95 % interval spans more than a factor 10 either way.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..problem._transform import Identity, Log

RCOND = 1e-8
COMBINATION_LIMIT = 0.5
CORRELATION_LIMIT = 0.99
RELATIVE_LIMIT = 1.0


_T_SMALL = (12.7062047, 4.3026527, 3.1824463, 2.7764451)


def t_quantile(dof: int) -> float:
    """Student's t 0.975 quantile: exact for 1-4 degrees of freedom, the Cornish-Fisher
    expansion beyond (error < 0.2 % at 5, far less above)."""
    if dof <= 0:
        return math.inf
    if dof <= len(_T_SMALL):
        return _T_SMALL[dof - 1]
    z, v = 1.959963984540054, float(dof)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
        + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * v**4)
    )


@dataclasses.dataclass(frozen=True)
class StartSummary:
    """One start of a multi-start fit."""

    index: int
    initial: dict[str, float]
    values: dict[str, float]
    cost_before: float
    cost: float
    iterations: int
    converged: bool
    status: str


@dataclasses.dataclass(frozen=True, eq=False)
class ExperimentFit:
    """One experiment at the estimate.

    - `experiment`: the `Experiment`; `measured`: its trace cut to the fitted window;
      `model`: the model's trace at the estimate, same times.
    - `channel_errors`: nrmse per channel; `error`: the section 9 figure of this trace.
    - `held_out`: scored, not fitted.
    """

    experiment: object
    measured: object
    model: object
    channel_errors: dict[str, float]
    error: float
    held_out: bool


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """The outcome of `fitting.fit` (or `fit_modal`).

    **Fields:**

    - `names`: the free parameters; `values`, `stderr`: by name; `intervals`: 95 %
      `(low, high)`; `correlation`, `covariance`: `(p, p)` in `names` order, physical
      units (NaN / inf where the data do not determine a parameter).
    - `coordinates`, `coordinate_covariance`: $\\hat u$ and its covariance;
      `coordinate_labels`: what each coordinate is (`log C1`, ...).
    - `cost`: $\\sum r^2$; `error`: $\\sqrt{\\text{cost}}$, for trace fits the section 9
      error of the fitted traces; `error_before`: the same at the first start.
    - `residual_variance` $s^2$, `dof` $= n - p$, `n_obs` $= n$.
    - `converged`: whether the kept start converged (see
      `fitting.optimisation._optimise`); `status`:
      why (not); `solver`; `iterations` of the kept start; `starts`: every start.
    - `warnings`: identifiability and other cautions, in words.
    - `singular_values`, `singular_vectors`: of the scaled Jacobian (rows of
      `singular_vectors` are the combinations, over `names`).
    - `experiments`: per experiment, for trace fits (`ExperimentFit`).
    - `method`: how each number was obtained, in words.
    """

    names: tuple[str, ...]
    values: dict[str, float]
    stderr: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    correlation: np.ndarray
    covariance: np.ndarray
    coordinates: np.ndarray
    coordinate_covariance: np.ndarray
    coordinate_labels: tuple[str, ...]
    cost: float
    error: float
    error_before: float
    residual_variance: float
    dof: int
    n_obs: int
    converged: bool
    status: str
    solver: str
    iterations: int
    starts: tuple[StartSummary, ...]
    warnings: tuple[str, ...]
    singular_values: np.ndarray
    singular_vectors: np.ndarray
    experiments: tuple[ExperimentFit, ...] = ()
    method: dict[str, str] = dataclasses.field(default_factory=dict)
    context: object = dataclasses.field(default=None, repr=False)

    def summary(self) -> str:
        """A few lines of text."""
        lines = [
            f"{'converged' if self.converged else 'NOT CONVERGED'} ({self.status}); "
            f"solver {self.solver}, {self.iterations} iterations, "
            f"{sum(s.converged for s in self.starts)}/{len(self.starts)} starts converged",
            f"error {self.error:.5g} (before {self.error_before:.5g}); "
            f"s^2 = {self.residual_variance:.3g}, dof {self.dof}",
        ]
        for n in self.names:
            lo, hi = self.intervals[n]
            lines.append(
                f"  {n:>8} = {self.values[n]:.6g} +- {self.stderr[n]:.3g}"
                f"  (95 %: {lo:.4g} .. {hi:.4g})"
            )
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready (NaN and inf become `None`)."""
        return _clean(
            {
                "params": dict(self.values),
                "stderr": dict(self.stderr),
                "intervals_95": {n: list(v) for n, v in self.intervals.items()},
                "correlations": {
                    "names": list(self.names),
                    "matrix": self.correlation.tolist(),
                },
                "coordinates": {
                    "labels": list(self.coordinate_labels),
                    "values": self.coordinates.tolist(),
                    "covariance": self.coordinate_covariance.tolist(),
                },
                "error": self.error,
                "error_before": self.error_before,
                "cost": self.cost,
                "residual_variance": self.residual_variance,
                "dof": self.dof,
                "n_obs": self.n_obs,
                "converged": self.converged,
                "status": self.status,
                "solver": self.solver,
                "iterations": self.iterations,
                "starts": [dataclasses.asdict(s) for s in self.starts],
                "warnings": list(self.warnings),
                "identifiability": {
                    "singular_values": self.singular_values.tolist(),
                    "combinations": self.singular_vectors.tolist(),
                },
                "experiments": [
                    {
                        "name": e.experiment.label,
                        "atmosphere": e.experiment.atmosphere,
                        "held_out": e.held_out,
                        "error": e.error,
                        "channel_errors": dict(e.channel_errors),
                    }
                    for e in self.experiments
                ],
                "method": dict(self.method),
            }
        )


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


METHOD = {
    "params": "weighted least squares (residuals of each channel divided by its scale "
    "rms(y - mean y) and sqrt(samples x channels), so the sum of squares is the section 9 "
    "error squared), solved by optimistix in the fit coordinates from several starts; the "
    "converged start with the lowest cost is kept",
    "stderr": "delta method on the Gauss-Newton covariance s^2 (J^T J)^-1 of the fit "
    "coordinates, J the Jacobian of the weighted residuals by forward-mode AD through "
    "diffrax, s^2 = sum r^2 / (n - p)",
    "intervals_95": "u +- t(0.975, n - p) se(u) in the fit coordinate, mapped through the "
    "transform",
    "correlations": "from the same covariance",
    "error": "MODEL-SPEC section 9: sqrt(mean over fitted channels of nrmse^2) at the estimate",
    "warnings": "singular value decomposition of the scaled Jacobian (combinations the data "
    "determine to worse than +-0.5 in the fit coordinates or not at all), correlations "
    "beyond 0.99, 95 % intervals wider than a factor 10",
}


def _combination(names, logs, vec) -> str:
    big = np.abs(vec) >= 0.1 * np.max(np.abs(vec))
    idx = [int(i) for i in np.flatnonzero(big)]
    idx.sort(key=lambda i: (-round(abs(float(vec[i])), 2), i))  # ties: in `names` order
    lead = vec[idx[0]]
    coef = {i: vec[i] / lead for i in idx}
    terms = []
    for n, i in enumerate(idx):
        c = coef[i]
        coord = f"log {names[i]}" if logs[i] else f"u({names[i]})"
        if n == 0:
            terms.append(coord)
        else:
            terms.append(f"{'-' if c < 0 else '+'} {abs(c):.2f} {coord}")
    text = " ".join(terms)
    if len(idx) > 1 and all(logs[i] for i in idx):
        factors = []
        for n, i in enumerate(idx):
            c = coef[i]
            if n == 0:
                factors.append(names[i])
            elif abs(abs(c) - 1) < 0.05:
                factors.append(f"{names[i]}{'^-1' if c < 0 else ''}")
            else:
                factors.append(f"{names[i]}^{c:.2f}")
        text += f" (the product {' * '.join(factors)})"
    return text


def analyse(names, transforms, u, jac, residuals, n_obs):
    """Covariance, standard errors, intervals, correlations and identifiability
    warnings at `u` from the fit Jacobian `jac` `(n, p)` and residuals `(n,)`."""
    names = tuple(names)
    p = len(names)
    logs = [isinstance(t, Log) for t in transforms]
    signed = [isinstance(t, Identity) for t in transforms]
    jac = np.asarray(jac, float)
    r = np.asarray(residuals, float)
    u = np.asarray(u, float)
    value = np.array([float(t.value(u[j])) for j, t in enumerate(transforms)])
    slope = np.array([float(t.slope(u[j])) for j, t in enumerate(transforms)])
    dof = int(n_obs) - p
    ssr = float(r @ r)
    s2 = ssr / dof if dof > 0 else math.inf
    # Scaled coordinates w = u / scale: an identity coordinate relative to its value
    # (dr/dw = scale dr/du), so that the SVD compares columns of like size (C_v ~ 1e-5
    # beside C1 ~ 3) and a combination's spread reads as a relative one.
    scale = np.array([(abs(value[j]) or 1.0) if signed[j] else 1.0 for j in range(p)])
    js = jac * scale
    if not np.all(np.isfinite(js)):
        sv = np.full(p, np.nan)
        vt = np.full((p, p), np.nan)
        det = np.zeros(p, bool)
    else:
        _, sv, vt = np.linalg.svd(js, full_matrices=False)
        det = sv > RCOND * (sv[0] if sv.size and sv[0] > 0 else 1.0)
        det &= sv > 0
    # Covariance in scaled coordinates; undetermined directions carry infinite variance.
    cov_s = np.zeros((p, p))
    for k in range(p):
        if det[k]:
            cov_s += s2 * np.outer(vt[k], vt[k]) / sv[k] ** 2
    undetermined = np.zeros(p, bool)
    for k in range(p):
        if not det[k]:
            undetermined |= (np.abs(vt[k]) > 1e-6) if np.all(np.isfinite(vt[k])) else True
    # u = scale w: Cov(u) = diag(scale) Cov(w) diag(scale).
    cov_u = cov_s * np.outer(scale, scale)
    se_u = np.sqrt(np.maximum(np.diag(cov_u), 0.0))
    se_u[undetermined] = math.inf
    cov_u[undetermined, :] = np.nan
    cov_u[:, undetermined] = np.nan
    for j in np.flatnonzero(undetermined):
        cov_u[j, j] = math.inf
    # An undetermined parameter whose coordinate saturated (a bounded one at its bound:
    # slope 0) is undetermined in value too, not 0 * inf.
    with np.errstate(invalid="ignore"):
        se_v = np.abs(slope) * se_u
        cov_v = cov_u * np.outer(slope, slope)
    se_v[undetermined] = math.inf
    cov_v[undetermined, :] = np.nan
    cov_v[:, undetermined] = np.nan
    for j in np.flatnonzero(undetermined):
        cov_v[j, j] = math.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_u / np.outer(se_u, se_u)
    corr[undetermined, :] = np.nan
    corr[:, undetermined] = np.nan
    np.fill_diagonal(corr, 1.0)
    q = t_quantile(dof)
    intervals = {}
    for j, (n, t) in enumerate(zip(names, transforms, strict=True)):
        if not math.isfinite(se_u[j]):
            lo, hi = t.interval()
        else:
            lo = float(t.value(u[j] - q * se_u[j]))
            hi = float(t.value(u[j] + q * se_u[j]))
        intervals[n] = (lo, hi)

    warnings = []
    for k in range(p):
        if not np.all(np.isfinite(vt[k])):
            warnings.append("the Jacobian is not finite: no identifiability analysis")
            break
        what = _combination(names, logs, vt[k])
        if not det[k]:
            warnings.append(
                f"the data do not determine {what}: the Jacobian is singular in this "
                f"direction (singular value {sv[k]:.2g} of {sv[0]:.2g}); fix one of its "
                "parameters or add data that separate them"
            )
        elif math.sqrt(s2) / sv[k] > COMBINATION_LIMIT:
            big = np.abs(vt[k]) >= 0.1 * np.max(np.abs(vt[k]))
            relative = any(signed[i] for i in np.flatnonzero(big))
            warnings.append(
                f"the data hardly determine {what}: standard error {math.sqrt(s2) / sv[k]:.2g} "
                + (
                    "in the scaled fit coordinates (identity ones relative to their value)"
                    if relative
                    else "in the fit coordinates"
                )
            )
    for i in range(p):
        for j in range(i + 1, p):
            if np.isfinite(corr[i, j]) and abs(corr[i, j]) > CORRELATION_LIMIT:
                warnings.append(
                    f"{names[i]} and {names[j]} are correlated (r = {corr[i, j]:+.3f}): the "
                    "data determine mainly a combination of them"
                )
    for j, n in enumerate(names):
        lo, hi = intervals[n]
        if logs[j] and math.isfinite(se_u[j]) and q * se_u[j] > math.log(10):
            warnings.append(
                f"{n} is not established by the data: {value[j]:.3g}, 95 % interval "
                f"{lo:.3g} .. {hi:.3g} (more than a factor 10 either way)"
            )
        elif signed[j] and math.isfinite(se_v[j]) and se_v[j] > abs(value[j]):
            warnings.append(f"{n} is not established by the data: {value[j]:.3g} +- {se_v[j]:.3g}")
    return {
        "values": dict(zip(names, map(float, value), strict=True)),
        "stderr": dict(zip(names, map(float, se_v), strict=True)),
        "intervals": intervals,
        "correlation": corr,
        "covariance": cov_v,
        "coordinate_covariance": cov_u,
        "residual_variance": float(s2),
        "dof": dof,
        "singular_values": np.asarray(sv),
        "singular_vectors": np.asarray(vt),
        "warnings": warnings,
    }

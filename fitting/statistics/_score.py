r"""The statistics of "close the loop": is a candidate effect (MODEL-SPEC section 7)
worth adding to a baseline fit?

Everything here works on arrays the fitting engine supplies, after a baseline fit of
the nuisance parameters $b$ (`C1`, `C2`, `C_v`, ...) with the candidate effect at its
null value $e = 0$:

- $r \in \mathbb{R}^n$: the weighted residual vector at the baseline optimum
  (model minus data, `fitting.problem._problem`'s weighting);
- $J_b = \partial r / \partial b \in \mathbb{R}^{n \times p}$: the Jacobian with respect
  to the fitted (nuisance) parameters;
- $J_e = \partial r / \partial e \in \mathbb{R}^{n \times k}$: the Jacobian with respect
  to the candidate's parameters, evaluated at the null;
- $\sigma^2 = r^\top r / (n - p)$: the noise variance from the baseline fit.

The score (Lagrange-multiplier) test needs nothing but these: no fit with the effect
switched on. Only the effects that pass it are then fitted, and kept by the
likelihood-ratio and BIC rule of `keep_effect`.

**Caveat: autocorrelated residuals.** All $p$-values here assume independent errors.
A residual of a time trace that is not white (see `fitting.statistics._diagnostics`) carries
fewer independent samples than $n$: for an AR(1) residual with lag-1
autocorrelation $\rho$ the statistics are inflated by roughly $(1+\rho)/(1-\rho)$.
To correct, pass $\sigma^2$ multiplied by that factor (the long-run variance) to
`score_test` and `likelihood_ratio`, or $n_\mathrm{eff}$ for $n$ where $n$ is asked.

**References.** Rao (1948), "Large sample tests of statistical hypotheses";
Silvey (1959), "The Lagrangian multiplier test"; Breusch & Pagan (1980), "The
Lagrange multiplier test and its applications to model specification in
econometrics"; Frisch & Waugh (1933) / Lovell (1963) for the projection; Self & Liang
(1987) and Silvapulle & Sen (2005), *Constrained Statistical Inference*, ch. 3, for the
chi-bar-square; Schwarz (1978) for the BIC.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence

import numpy as np
import scipy.special

from jslew import InvalidInput

__all__ = [
    "KeepDecision",
    "LikelihoodRatio",
    "ScoreResult",
    "bic",
    "chi2_sf",
    "chi_bar_square_sf",
    "format_p",
    "keep_effect",
    "likelihood_ratio",
    "score_test",
]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------------------
# The chi-square survival function.
# --------------------------------------------------------------------------------------


def chi2_sf(x, k):
    r"""Survival function of the chi-square distribution,
    $P(\chi^2_k \ge x) = Q(k/2, x/2)$, $Q$ the regularised upper incomplete gamma
    function.

    `scipy.special.chdtrc` for $k > 0$ and $x > 0$: it keeps full relative accuracy in
    a far tail (`chi2_sf(100, 1)` is $1.54 \times 10^{-23}$) until it underflows to 0.
    This wrapper adds the conventions `chdtrc` lacks: $x \le 0$ gives 1 (scipy: NaN for
    $x < 0$); $k = 0$ is the point mass at zero, 1 for $x \le 0$ and 0 above, the
    zero-dimensional component of a chi-bar-square mixture (scipy requires $k > 0$);
    a negative $k$ is refused rather than answered with NaN. NaN in `x` or `k` gives
    NaN.

    **Arguments:**

    - `x`: the statistic (scalar or array); $x \le 0$ gives 1.
    - `k`: the degrees of freedom, $\ge 0$ (scalar or array, broadcast with `x`).

    **Returns:** a float for scalar arguments, else a float array.
    """
    xa, ka = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(k, dtype=float))
    if np.any(ka < 0):
        raise InvalidInput(f"chi2_sf: dof k = {float(ka[ka < 0].flat[0])!r} must be >= 0")
    tail = scipy.special.chdtrc(np.where(ka > 0, ka, 1.0), np.where(xa > 0, xa, 1.0))
    out = np.where(xa <= 0, 1.0, np.where(ka == 0, 0.0, tail))
    out = np.where(np.isnan(xa) | np.isnan(ka), np.nan, out)
    if out.ndim == 0:
        return float(out)
    return out


# --------------------------------------------------------------------------------------
# Chi-bar-square: one-sided parameters on the boundary of their space.
# --------------------------------------------------------------------------------------


def _project_onto_cone(theta: np.ndarray, hessian: np.ndarray, one_sided: np.ndarray) -> np.ndarray:
    r"""$\arg\min_{t \in C} (\theta - t)^\top H (\theta - t)$ for the cone
    $C = \{t : t_j \ge 0 \text{ for the one-sided } j\}$, by enumerating the active sets
    (exact; $2^m$ small solves for $m$ one-sided parameters).

    `theta` is `(k,)` or `(batch, k)`; returns the same shape.
    """
    theta = np.asarray(theta, float)
    single = theta.ndim == 1
    th = theta[None, :] if single else theta
    k = th.shape[1]
    sided = np.flatnonzero(one_sided)
    best = np.full(th.shape[0], np.inf)
    out = np.array(th, copy=True)
    for size in range(len(sided) + 1):
        for active in itertools.combinations(sided, size):
            act = np.array(active, dtype=int)
            free = np.array([j for j in range(k) if j not in active], dtype=int)
            cand = np.array(th, copy=True)
            if act.size:
                cand[:, act] = 0.0
                if free.size:
                    # minimise over the free coordinates with the active ones held at 0:
                    # H_ff (t_f - theta_f) = H_fa theta_a
                    rhs = th[:, act] @ hessian[np.ix_(act, free)]
                    step = np.linalg.solve(hessian[np.ix_(free, free)], rhs.T).T
                    cand[:, free] = th[:, free] + step
            feasible = np.all(cand[:, sided] >= -1e-12 * (1 + np.abs(th[:, sided])), axis=1)
            d = th - cand
            obj = np.einsum("bi,ij,bj->b", d, hessian, d)
            better = feasible & (obj < best)
            best = np.where(better, obj, best)
            out[better] = cand[better]
    out[:, sided] = np.maximum(out[:, sided], 0.0)
    return out[0] if single else out


def _chi_bar_weights(cov: np.ndarray, n_draws: int = 40_000, seed: int = 0) -> np.ndarray:
    r"""Weights $w_0..w_m$ of $\bar\chi^2(V, \mathbb{R}^m_+)$: $w_j$ is the probability
    that the $V^{-1}$-projection of $Z \sim N(0, V)$ onto the orthant has exactly $j$
    positive coordinates.

    Closed forms for $m \le 2$ (Kudo 1963): $m = 1$: $(1/2, 1/2)$; $m = 2$:
    $w_0 = \arccos(\rho)/2\pi$, $w_1 = 1/2$, $w_2 = 1/2 - \arccos(\rho)/2\pi$, $\rho$ the
    correlation in $V$. For $m \ge 3$, Monte Carlo with a fixed seed (`n_draws` draws:
    weights to about $\pm 0.003$).
    """
    m = cov.shape[0]
    if m == 0:
        return np.array([1.0])
    if m == 1:
        return np.array([0.5, 0.5])
    if m == 2:
        rho = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
        w0 = math.acos(float(np.clip(rho, -1.0, 1.0))) / (2 * math.pi)
        return np.array([w0, 0.5, 0.5 - w0])
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(np.zeros(m), cov, size=n_draws, method="cholesky")
    proj = _project_onto_cone(z, np.linalg.inv(cov), np.ones(m, bool))
    counts = np.bincount(np.sum(proj > 0, axis=1), minlength=m + 1)
    return counts / n_draws


def chi_bar_square_sf(x: float, weights: Sequence[float], offset: int = 0) -> float:
    r"""Survival function of a chi-bar-square mixture,
    $P(\bar\chi^2 \ge x) = \sum_j w_j\, P(\chi^2_{\mathrm{offset} + j} \ge x)$.

    **Arguments:**

    - `x`: the statistic.
    - `weights`: $w_0, w_1, \dots$ (summing to 1).
    - `offset`: the number of unconstrained (two-sided) parameters, added to each
      component's degrees of freedom.

    **Returns:** the $p$-value.
    """
    w = np.asarray(weights, dtype=float)
    return float(w @ chi2_sf(np.full(w.shape, float(x)), offset + np.arange(w.size)))


# --------------------------------------------------------------------------------------
# The score test.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ScoreResult:
    r"""The outcome of `score_test` for one candidate effect.

    - `statistic`: the score (Lagrange-multiplier) statistic $S$ (one-sided form
      $\bar S$ where any parameter is one-sided); 0 when not identifiable.
    - `dof`: degrees of freedom: the rank of the candidate's Jacobian after the nuisance
      parameters are projected out ($= k$ when identifiable).
    - `p_value`: $P(\chi^2_\mathrm{dof} \ge S)$, or the chi-bar-square tail for
      one-sided parameters; 1 when not identifiable.
    - `direction`: `(k,)` the one-step Gauss-Newton estimate $\hat e$ of the effect's
      parameters (unconstrained; 0 for columns not identifiable).
    - `constrained_direction`: `(k,)` that step projected onto the feasible cone (the
      one-sided parameters $\ge 0$) in the metric of $J_e^\top M J_e$; equals
      `direction` when it is feasible.
    - `standard_error`: `(k,)` $\sqrt{\operatorname{diag}\,\sigma^2 (J_e^\top M
      J_e)^{+}}$, the standard error of `direction` (inf where not identifiable).
    - `expected_drop`: the predicted decrease of the (weighted) sum of squares from
      taking `constrained_direction` together with re-fitted nuisance parameters:
      $\sigma^2 \bar S$ (to first order; exact for a linear model).
    - `nuisance_step`: `(p,)` the accompanying Gauss-Newton change of the nuisance
      parameters.
    - `identifiable`: False when some direction of the candidate lies in the span of
      $J_b$ (or has no first-order effect at the null).
    - `rank`: the rank of $M J_e$ (its columns scaled to unit norm) at tolerance `rtol`.
    - `not_identifiable`: indices of candidate parameters with no first-order effect
      that $J_b$ cannot already produce (their projected column norm is below `rtol`
      of their own norm).
    - `sin_angle`: the smallest singular value of $M J_e$ with unit-norm columns: for
      one column the sine of its angle to the span of $J_b$ (1: orthogonal, 0: inside
      it); for several, small also when they are nearly collinear with each other.
    - `one_sided`: which parameters were tested one-sided.
    - `weights`: the chi-bar-square weights used ((0, 1) shape when all two-sided).
    """

    statistic: float
    dof: int
    p_value: float
    direction: np.ndarray
    constrained_direction: np.ndarray
    standard_error: np.ndarray
    expected_drop: float
    nuisance_step: np.ndarray
    identifiable: bool
    rank: int
    not_identifiable: tuple[int, ...]
    sin_angle: float
    one_sided: tuple[bool, ...]
    weights: tuple[float, ...]


def _as_matrix(name: str, a, n: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != n:
        raise InvalidInput(f"score_test: {name} must have shape ({n}, k), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInput(f"score_test: {name} has NaN or inf entries")
    return a


def score_test(
    r,
    J_b,
    J_e,
    sigma2: float,
    one_sided: Sequence[bool] | bool | None = None,
    rtol: float = 1e-6,
) -> ScoreResult:
    r"""Score (Lagrange-multiplier) test of a candidate effect at its null, with the
    fitted nuisance parameters projected out.

    With $M = I - J_b (J_b^\top J_b)^{+} J_b^\top$ the projection onto the orthogonal
    complement of the nuisance Jacobian's columns and $Z = M J_e$, the efficient score
    statistic is

    $$S = \frac{r^\top M J_e (J_e^\top M J_e)^{-1} J_e^\top M r}{\sigma^2}
        = \frac{\lVert P_Z\, r \rVert^2}{\sigma^2}
        \;\sim\; \chi^2_k \text{ under the null}$$

    (Rao 1948; Breusch & Pagan 1980). By Frisch-Waugh-Lovell it is exactly the
    likelihood-ratio and the Wald statistic when $r$ is linear in the parameters and
    $\sigma^2$ known. The one-step Gauss-Newton estimate from the null, re-fitting the
    nuisance parameters too, is $\hat e = -Z^{+} r$ (the least-squares estimate of $e$
    in the linear case), with covariance $\sigma^2 (Z^\top Z)^{-1}$, and the predicted
    drop of the sum of squares is $\lVert P_Z r\rVert^2 = \sigma^2 S$.

    **Stable linear algebra.** No inverse is formed: $M$ is applied through an
    orthonormal basis of $\operatorname{span}(J_b)$ from its SVD (rank-revealing, so a
    rank-deficient $J_b$ is fine), and $P_Z$ and $Z^{+}$ through the SVD of $Z$ with
    its columns scaled to unit norm (so the parameters' units do not matter).

    **Identifiability.** A candidate direction inside $\operatorname{span}(J_b)$ (a
    projected singular value below `rtol`) is not identifiable: the nuisance parameters
    absorb it. It is reported (`identifiable=False`), contributes nothing, and the
    test runs on the rest, with `dof` the remaining rank; fully inside, the statistic
    is 0 and $p = 1$.

    **One-sided parameters (chi-bar-square).** For an effect whose parameter cannot be
    negative (a compliance, a Coulomb torque, a deadband) the null $e = 0$ lies on the
    boundary of the parameter space and $S$ is not $\chi^2_k$ (Self & Liang 1987). The
    one-sided statistic is

    $$\bar S = S - \min_{t \in C} (\hat e - t)^\top \tfrac{Z^\top Z}{\sigma^2}
        (\hat e - t), \quad C = \{t : t_j \ge 0 \text{ for one-sided } j\},$$

    with null distribution $\bar\chi^2 = \sum_j w_j \chi^2_{f + j}$, $f$ the number of
    two-sided parameters (Silvapulle & Sen 2005, ch. 3). For $k = 1$ this is the
    familiar rule: $p = P(\chi^2_1 \ge S)/2$ when the one-step direction is positive,
    and $p = 1$ when it is negative (the data pull the parameter where it cannot go:
    the test has no power). The weights are closed-form for up to two one-sided
    parameters (Kudo 1963) and by a fixed-seed Monte Carlo beyond. When the candidate
    is not identifiable, the one-sided adjustment is not applied (the test is two-sided
    on the identifiable part).

    **Arguments:**

    - `r`: `(n,)` weighted residuals at the baseline optimum (model minus data).
    - `J_b`: `(n, p)` Jacobian of `r` with respect to the fitted nuisance parameters
      (`p` may be 0).
    - `J_e`: `(n, k)` (or `(n,)`) Jacobian of `r` with respect to the candidate's
      parameters at their null.
    - `sigma2`: the noise variance, e.g. $r^\top r / (n - p)$ from the baseline fit
      (times the long-run variance factor for autocorrelated residuals; see the module
      docstring).
    - `one_sided`: per candidate parameter, whether it is constrained $\ge 0$ (a single
      bool applies to all); default all two-sided.
    - `rtol`: relative tolerance of the identifiability decision: a projected
      (unit-norm) column or singular value below it counts as inside the span of
      $J_b$. Keep it above the relative accuracy of the Jacobians (those of an
      adaptive ODE solve are good to about its tolerance), or numerical noise will be
      tested as if it were an effect.

    **Returns:** a `ScoreResult`.
    """
    r = np.asarray(r, dtype=float).reshape(-1)
    n = r.shape[0]
    if not np.all(np.isfinite(r)):
        raise InvalidInput("score_test: r has NaN or inf entries")
    J_b = np.asarray(J_b, dtype=float)
    J_b = np.zeros((n, 0)) if J_b.size == 0 else _as_matrix("J_b", J_b, n)
    J_e = _as_matrix("J_e", J_e, n)
    k = J_e.shape[1]
    if not (math.isfinite(sigma2) and sigma2 > 0):
        raise InvalidInput(f"score_test: sigma2 = {sigma2!r} must be finite and > 0")
    if one_sided is None:
        sided = np.zeros(k, bool)
    elif isinstance(one_sided, (bool, np.bool_)):
        sided = np.full(k, bool(one_sided))
    else:
        sided = np.asarray(list(one_sided), dtype=bool)
        if sided.shape != (k,):
            raise InvalidInput(
                f"score_test: one_sided has {sided.size} entries but J_e has {k} columns"
            )
    if not 0 < rtol < 1:
        raise InvalidInput(f"score_test: rtol = {rtol!r} must be in (0, 1)")

    # Orthonormal basis of span(J_b), rank-revealing.
    if J_b.shape[1]:
        u_b, s_b, _ = np.linalg.svd(J_b, full_matrices=False)
        keep_b = s_b > max(n, J_b.shape[1]) * _EPS * (s_b[0] if s_b.size else 0.0)
        u_b = u_b[:, keep_b]
    else:
        u_b = np.zeros((n, 0))

    def project(a: np.ndarray) -> np.ndarray:
        return a - u_b @ (u_b.T @ a)

    norms = np.linalg.norm(J_e, axis=0)
    Z = project(J_e)
    znorms = np.linalg.norm(Z, axis=0)
    ratio = np.divide(znorms, norms, out=np.zeros(k), where=norms > 0)
    col_ok = ratio > rtol
    cols = np.flatnonzero(col_ok)
    not_ident = tuple(int(j) for j in np.flatnonzero(~col_ok))

    direction = np.zeros(k)
    se = np.full(k, np.inf)
    rank = 0
    sin_angle = 0.0
    if cols.size:
        # Unit-norm columns of the original Jacobian; the scaled parameters are
        # e_s = e * norm, so that the step is undone by dividing by the norm.
        Zs = Z[:, cols] / norms[cols]
        u, s, vt = np.linalg.svd(Zs, full_matrices=False)
        good = s > rtol
        rank = int(np.count_nonzero(good))
        sin_angle = float(s[-1]) if s.size else 0.0
        u, s, vt = u[:, good], s[good], vt[good]
        # e_s = -Zs^+ r = -V S^-1 U' r
        step_s = -(vt.T @ ((u.T @ r) / s))
        cov_s = (vt.T / s**2) @ vt
        direction[cols] = step_s / norms[cols]
        se_s = np.sqrt(sigma2 * np.clip(np.diag(cov_s), 0.0, None))
        se[cols] = se_s / norms[cols]
        ur = u.T @ r
        statistic = float(ur @ ur) / sigma2
    else:
        statistic = 0.0
        step_s = np.zeros(0)
    if not_ident:
        sin_angle = min(sin_angle, float(np.min(ratio[~col_ok]))) if cols.size else 0.0
    identifiable = rank == k
    constrained = direction.copy()
    weights: tuple[float, ...] = (1.0,)
    offset = rank
    tested_sided = tuple(bool(b) for b in sided) if identifiable else (False,) * k
    if identifiable and np.any(sided):
        hess = Zs.T @ Zs  # information of the scaled parameters, times sigma2
        proj = _project_onto_cone(step_s, hess, sided)
        d = step_s - proj
        statistic = max(0.0, statistic - float(d @ hess @ d) / sigma2)
        if np.all(np.abs(proj[sided]) <= 0.0) and not np.any(~sided):
            statistic = 0.0  # every parameter pushed to its bound: exactly zero
        constrained = proj / norms
        # Marginal covariance of the one-sided estimates (free ones profiled out).
        cov = np.linalg.inv(hess)[np.ix_(sided, sided)]
        weights = tuple(float(w) for w in _chi_bar_weights(cov))
        offset = int(np.count_nonzero(~sided))
    if rank == 0:
        statistic, p_value = 0.0, 1.0
    else:
        p_value = min(1.0, chi_bar_square_sf(statistic, weights, offset))
    expected_drop = sigma2 * statistic
    # The nuisance parameters' accompanying step: min |r + J_b db + J_e de|.
    if J_b.shape[1]:
        nuisance_step = -np.linalg.lstsq(J_b, r + J_e @ constrained, rcond=None)[0]
    else:
        nuisance_step = np.zeros(0)
    return ScoreResult(
        statistic=float(statistic),
        dof=rank,
        p_value=float(p_value),
        direction=direction,
        constrained_direction=constrained,
        standard_error=se,
        expected_drop=float(expected_drop),
        nuisance_step=nuisance_step,
        identifiable=bool(identifiable),
        rank=rank,
        not_identifiable=not_ident,
        sin_angle=sin_angle,
        one_sided=tested_sided,
        weights=weights,
    )


# --------------------------------------------------------------------------------------
# Likelihood ratio, BIC and the keep rule.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class LikelihoodRatio:
    r"""The outcome of `likelihood_ratio`.

    - `statistic`: $n \log(\mathrm{RSS}_0/\mathrm{RSS}_1)$ or
      $(\mathrm{RSS}_0 - \mathrm{RSS}_1)/\sigma^2$.
    - `dof`: the number of extra parameters $k$.
    - `p_value`: its chi-square (or chi-bar-square) tail probability.
    """

    statistic: float
    dof: int
    p_value: float

    def __iter__(self):
        # `statistic, p_value = likelihood_ratio(...)`
        return iter((self.statistic, self.p_value))


def likelihood_ratio(
    rss_null: float,
    rss_alt: float,
    n: int,
    k_extra: int,
    sigma2: float | None = None,
    n_one_sided: int = 0,
) -> LikelihoodRatio:
    r"""Likelihood-ratio test of a nested pair of least-squares fits with Gaussian
    errors.

    With the noise variance unknown (profiled out in each fit),
    $\Lambda = n \log(\mathrm{RSS}_0 / \mathrm{RSS}_1)$; with it known (e.g. $\sigma^2$
    of the baseline fit), $\Lambda = (\mathrm{RSS}_0 - \mathrm{RSS}_1)/\sigma^2$. Both
    are $\chi^2_{k}$ under the null for $k$ extra parameters (Wilks 1938); they agree to
    first order since $n \log(1 + \delta/\mathrm{RSS}_1) \approx
    \delta/(\mathrm{RSS}_1/n)$. A negative $\Lambda$ (the larger model fitted worse: a
    local minimum) is clipped to 0.

    One parameter on its boundary (`n_one_sided=1`, e.g. a compliance fitted $\ge 0$)
    makes the null distribution $\tfrac12\chi^2_{k-1} + \tfrac12\chi^2_k$ whatever the
    covariance (Self & Liang 1987); more than one needs the covariance (use
    `score_test`).

    **Arguments:**

    - `rss_null`, `rss_alt`: the residual sums of squares without and with the effect.
    - `n`: the number of residuals (or an effective number for autocorrelated ones).
    - `k_extra`: the number of parameters the effect adds.
    - `sigma2`: the known noise variance, or None for the profiled form.
    - `n_one_sided`: 0 or 1: how many of the extra parameters are on a boundary.

    **Returns:** a `LikelihoodRatio` (unpacks as `statistic, p_value`).
    """
    if not (rss_null > 0 and rss_alt > 0):
        raise InvalidInput(
            f"likelihood_ratio: rss_null = {rss_null!r} and rss_alt = {rss_alt!r} must be > 0"
        )
    if n < 1 or k_extra < 1:
        raise InvalidInput(f"likelihood_ratio: n = {n!r} and k_extra = {k_extra!r} must be >= 1")
    if n_one_sided not in (0, 1) or n_one_sided > k_extra:
        raise InvalidInput(
            f"likelihood_ratio: n_one_sided = {n_one_sided!r} must be 0 or 1 (and <= "
            "k_extra); for more one-sided parameters the chi-bar-square weights need the "
            "covariance: use score_test"
        )
    if sigma2 is None:
        stat = n * math.log(rss_null / rss_alt)
    else:
        if not (math.isfinite(sigma2) and sigma2 > 0):
            raise InvalidInput(f"likelihood_ratio: sigma2 = {sigma2!r} must be finite and > 0")
        stat = (rss_null - rss_alt) / sigma2
    stat = max(0.0, stat)
    if n_one_sided:
        p = chi_bar_square_sf(stat, (0.5, 0.5), k_extra - 1)
    else:
        p = chi2_sf(stat, k_extra)
    return LikelihoodRatio(statistic=float(stat), dof=int(k_extra), p_value=float(p))


def bic(rss: float, n: int, n_params: int) -> float:
    r"""Bayesian information criterion of a least-squares fit with Gaussian errors,
    up to a constant: $\mathrm{BIC} = n \log(\mathrm{RSS}/n) + k \log n$ (Schwarz 1978),
    $k$ = `n_params`. Lower is better; only differences between fits of the same data
    mean anything.
    """
    if not rss > 0:
        raise InvalidInput(f"bic: rss = {rss!r} must be > 0")
    if n < 1 or n_params < 0:
        raise InvalidInput(f"bic: n = {n!r} must be >= 1 and n_params = {n_params!r} >= 0")
    return n * math.log(rss / n) + n_params * math.log(n)


@dataclasses.dataclass(frozen=True)
class KeepDecision:
    """The outcome of `keep_effect`.

    - `keep`: whether to keep the effect.
    - `name`: the effect's name.
    - `lr`: the `LikelihoodRatio`.
    - `alpha`, `alpha_corrected`: the level and its Bonferroni correction.
    - `bic_null`, `bic_alt`: the BIC without and with the effect.
    - `reason`: one sentence saying why.
    """

    keep: bool
    name: str
    lr: LikelihoodRatio
    alpha: float
    alpha_corrected: float
    bic_null: float
    bic_alt: float
    reason: str

    @property
    def delta_bic(self) -> float:
        """`bic_alt - bic_null` (negative: the effect pays for itself)."""
        return self.bic_alt - self.bic_null


def _fmt(x: float) -> str:
    """A statistic for a sentence: 3 significant figures, no exponent above 100."""
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def format_p(p: float) -> str:
    """A p-value for a sentence: `p = 0.034`, `p = 2e-5`, `p < 1e-6`."""
    if not math.isfinite(p):
        return "p = nan"
    if p < 1e-6:
        return "p < 1e-6"
    if p >= 0.001:
        return f"p = {p:.2g}"
    mantissa, exponent = f"{p:.0e}".split("e")
    return f"p = {mantissa}e{int(exponent)}"


def keep_effect(
    rss_null: float,
    rss_alt: float,
    n: int,
    k_extra: int,
    n_params_null: int,
    n_candidates: int = 1,
    alpha: float = 0.01,
    sigma2: float | None = None,
    n_one_sided: int = 0,
    name: str = "the effect",
) -> KeepDecision:
    r"""The rule that closes the loop: keep an effect only if it is both significant
    and worth its parameters.

    Keep when (1) the likelihood-ratio $p$-value (`likelihood_ratio`) is below
    $\alpha / m$, the level Bonferroni-corrected over the $m$ = `n_candidates`
    candidates tested in that round, **and** (2) the BIC (`bic`) decreases:
    $n \log(\mathrm{RSS}_1/n) + (p + k)\log n < n \log(\mathrm{RSS}_0/n) + p \log n$.

    **Arguments:**

    - `rss_null`, `rss_alt`: the sums of squares of the baseline fit and of the fit with
      the effect.
    - `n`: the number of residuals.
    - `k_extra`: the number of parameters the effect adds.
    - `n_params_null`: the number of parameters of the baseline fit.
    - `n_candidates`: how many candidates were tested in the round (Bonferroni).
    - `alpha`: the family-wise level (default 0.01).
    - `sigma2`, `n_one_sided`: passed to `likelihood_ratio`.
    - `name`: the effect's name, for the sentence.

    **Returns:** a `KeepDecision`, whose `reason` reads e.g. "keep coulomb_friction: LR =
    45.2 on 1 dof, p < 1e-6 < 0.00125 (alpha = 0.01 Bonferroni-corrected over 8
    candidates), and BIC falls by 37.1".
    """
    if n_candidates < 1:
        raise InvalidInput(f"keep_effect: n_candidates = {n_candidates!r} must be >= 1")
    if not 0 < alpha < 1:
        raise InvalidInput(f"keep_effect: alpha = {alpha!r} must be in (0, 1)")
    lr = likelihood_ratio(rss_null, rss_alt, n, k_extra, sigma2, n_one_sided)
    a_corr = alpha / n_candidates
    b0 = bic(rss_null, n, n_params_null)
    b1 = bic(rss_alt, n, n_params_null + k_extra)
    significant = lr.p_value < a_corr
    better = b1 < b0
    keep = bool(significant and better)
    level = (
        f"alpha = {alpha:g} Bonferroni-corrected over {n_candidates} candidates"
        if n_candidates > 1
        else f"alpha = {alpha:g}"
    )
    test = f"LR = {_fmt(lr.statistic)} on {k_extra} dof, {format_p(lr.p_value)}"
    cmp = "<" if significant else "is not below"
    sig_text = f"{test} {cmp} {a_corr:.3g} ({level})"
    delta = b1 - b0
    bic_text = f"BIC falls by {_fmt(-delta)}" if better else f"BIC rises by {_fmt(delta)}"
    if keep:
        reason = f"keep {name}: {sig_text}, and {bic_text}"
    elif significant:
        reason = f"drop {name}: significant ({sig_text}), but {bic_text}"
    elif better:
        reason = f"drop {name}: not significant: {sig_text}, although {bic_text}"
    else:
        reason = f"drop {name}: not significant: {sig_text}, and {bic_text}"
    return KeepDecision(
        keep=keep,
        name=name,
        lr=lr,
        alpha=float(alpha),
        alpha_corrected=float(a_corr),
        bic_null=float(b0),
        bic_alt=float(b1),
        reason=reason,
    )

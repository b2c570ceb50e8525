r"""What does a residual correlate with? Its correlation with candidate signals (each
the signature of an effect of MODEL-SPEC section 7), with $p$-values corrected for
autocorrelation by an effective sample size.

**References.** Bartlett (1935), "Some aspects of the time-correlation problem in
regard to tests of significance"; Bretherton et al. (1999), "The effective number of
spatial degrees of freedom of a time-varying field".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import scipy.special

from jslew import InvalidInput

from ._signal import _as_signal


def correlation_p_value(corr: float, dof: float) -> float:
    r"""Two-sided $p$-value of a sample correlation under independence, Gaussian case.

    $t = \rho \sqrt{\nu / (1 - \rho^2)}$ has Student's $t$ distribution with $\nu$
    degrees of freedom ($\nu = N - 2$ for a Pearson correlation), so
    $p = P(|t_\nu| \ge |t|) = I_{\nu/(\nu + t^2)}(\nu/2, 1/2) = I_{1-\rho^2}(\nu/2, 1/2)$,
    $I$ the regularised incomplete beta function (`scipy.special.betainc`; exact, not
    the Fisher-$z$ approximation, and a small $p$ keeps its relative accuracy).

    Conventions scipy does not have: $\nu \le 0$ (no degrees of freedom left, no
    evidence) gives 1, where `betainc` requires $\nu > 0$; $|\rho| \ge 1$ gives 0.
    NaN in `corr` or `dof` gives NaN.
    """
    corr, dof = float(corr), float(dof)
    if math.isnan(corr) or math.isnan(dof):
        return math.nan
    if dof <= 0:
        return 1.0
    rho2 = corr**2
    if rho2 >= 1.0:
        return 0.0
    return float(scipy.special.betainc(0.5 * dof, 0.5, 1.0 - rho2))


def _lag1(x: np.ndarray) -> float:
    """Lag-1 autocorrelation of the demeaned `x` (1 for a constant: no new sample)."""
    x = x - x.mean()
    c0 = float(x @ x)
    if c0 <= 0.0:
        return 1.0
    return float(x[:-1] @ x[1:]) / c0


def effective_sample_size(x, y=None) -> float:
    r"""Bartlett's effective number of independent samples for the correlation of two
    autocorrelated series (Bartlett 1935; Bretherton et al. 1999):

    $$N_\mathrm{eff} = N\,\frac{1 - a_x a_y}{1 + a_x a_y},$$

    $a_x, a_y$ their lag-1 autocorrelations (AR(1) approximation), clipped to
    $[2, N]$. With `y` omitted $a_y = 1$ (a smooth regressor, or the mean), giving
    $N (1 - a_x)/(1 + a_x)$, the residual's own correction.
    """
    xa = _as_signal("x", x)
    ax = _lag1(xa)
    ay = 1.0 if y is None else _lag1(_as_signal("y", y))
    prod = ax * ay
    n = xa.size
    if prod >= 1.0:
        return 2.0
    return float(np.clip(n * (1.0 - prod) / (1.0 + prod), 2.0, n))


@dataclasses.dataclass(frozen=True)
class RegressorCorrelation:
    """One entry of `regressor_correlations` (unpacks as `corr, p_value`).

    - `corr`: the correlation of the residual with the signal.
    - `p_value`: its two-sided $p$-value with the effective sample size.
    - `n`, `n_effective`: the number of samples and Bartlett's effective number.
    - `p_value_white`: the $p$-value as if all $N$ samples were independent.
    - `centered`: False for a constant signal (the uncentred correlation: a test of
      the residual's mean).
    """

    corr: float
    p_value: float
    n: int
    n_effective: float
    p_value_white: float
    centered: bool

    def __iter__(self):
        return iter((self.corr, self.p_value))


def regressor_correlations(
    r, regressors: Mapping[str, np.ndarray], effective_n: bool = True
) -> dict[str, RegressorCorrelation]:
    r"""Correlation of the residual with candidate signals, each with a $p$-value.

    Each signal hints at an effect of MODEL-SPEC section 7: $\dot\theta$ (viscous
    drag), $\operatorname{sgn}\dot\theta$ (`coulomb_friction`), $e_a$ (motor gain),
    the indicator $|e_a| < e_0$ (`motor_deadband`), a constant (`sensor_offset`); see
    `candidate_regressors`. For a non-constant signal $x$ the Pearson correlation
    $\rho = \tilde r^\top \tilde x / (\lVert\tilde r\rVert\,\lVert\tilde x\rVert)$ with
    $t_{N-2}$ (`correlation_p_value`); for a constant the uncentred
    $\rho = \bar r / \mathrm{rms}(r)$ with $t_{N-1}$, which is the one-sample $t$-test
    of the mean.

    **Autocorrelation inflates significance.** The $t$ distribution assumes $N$
    independent samples. A residual of a time trace is smooth (its lag-1
    autocorrelation $a_r$ is often above 0.9) and so are the candidate signals, and
    then the sample correlation of two *independent* series has variance about
    $\frac1N \frac{1 + a_r a_x}{1 - a_r a_x}$ rather than $\frac1N$ (Bartlett 1935): with
    $a_r = a_x = 0.95$, 2000 samples are worth about 100 independent ones, and a
    spurious $|\rho| = 0.1$ that the naive test reads as $p = 7 \times 10^{-6}$ has in
    truth $p \approx 0.3$. With
    `effective_n=True` (the default) $N$ is replaced by `effective_sample_size(r, x)`,
    $N_\mathrm{eff} = N (1 - a_r a_x)/(1 + a_r a_x)$, in the degrees of freedom; the
    uncorrected value is kept as `p_value_white`.

    **Arguments:**

    - `r`: `(N,)` the residual of one channel.
    - `regressors`: name to `(N,)` signal at the same samples.
    - `effective_n`: whether to correct the sample size for autocorrelation.

    **Returns:** name to `RegressorCorrelation`, in the order given.
    """
    x = _as_signal("r", r)
    n = x.size
    xc = x - x.mean()
    out: dict[str, RegressorCorrelation] = {}
    for name, sig in regressors.items():
        s = _as_signal(f"regressor {name!r}", sig)
        if s.size != n:
            raise InvalidInput(f"regressor {name!r} has {s.size} samples, the residual {n}")
        sc = s - s.mean()
        scale = max(float(np.max(np.abs(s))), 1e-300)
        centered = bool(np.max(np.abs(sc)) > 1e-12 * scale)
        if centered:
            den = float(np.linalg.norm(xc) * np.linalg.norm(sc))
            corr = float(xc @ sc) / den if den > 0 else 0.0
            lost = 2
            n_eff = effective_sample_size(x, s) if effective_n else float(n)
        else:
            den = float(np.linalg.norm(x) * np.linalg.norm(s))
            corr = float(x @ s) / den if den > 0 else 0.0
            lost = 1
            n_eff = effective_sample_size(x) if effective_n else float(n)
        corr = float(np.clip(corr, -1.0, 1.0))
        out[name] = RegressorCorrelation(
            corr=corr,
            p_value=correlation_p_value(corr, n_eff - lost),
            n=n,
            n_effective=n_eff,
            p_value_white=correlation_p_value(corr, n - lost),
            centered=centered,
        )
    return out


def candidate_regressors(
    theta_dot, e_a, e_0: float | None = None, include_constant: bool = True
) -> dict[str, np.ndarray]:
    r"""The standard candidate signals for `regressor_correlations`, from the hub rate
    $\dot\theta$ (rad/s) and the command $e_a$ (V) at the residual's samples:
    `theta_dot`, `sgn(theta_dot)`, `e_a`, `|e_a|<e_0` (1 inside the deadband, 0
    outside; default $e_0 = 0.02 \max|e_a|$) and `constant`.
    """
    td = _as_signal("theta_dot", theta_dot)
    ea = _as_signal("e_a", e_a)
    if td.size != ea.size:
        raise InvalidInput(f"theta_dot and e_a must have the same length: {td.size}, {ea.size}")
    if e_0 is None:
        e_0 = 0.02 * float(np.max(np.abs(ea)))
    out = {
        "theta_dot": td,
        "sgn(theta_dot)": np.sign(td),
        "e_a": ea,
        "|e_a|<e_0": (np.abs(ea) < e_0).astype(float),
    }
    if include_constant:
        out["constant"] = np.ones_like(td)
    return out

r"""Is a residual white, and independent of the input? The two checks that MATLAB's
`resid` plots: the residual's autocorrelation with its band under whiteness and the
Ljung-Box portmanteau test, and its cross-correlation with the input.

**References.** Ljung & Box (1978), "On a measure of lack of fit in time series
models"; Box, Jenkins & Reinsel, *Time Series Analysis*, section 8.2 (the residual
autocorrelation check and its $\pm z/\sqrt N$ band); Ljung, *System Identification:
Theory for the User*, 2nd ed., section 16.6 (the residual tests of `resid`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import scipy.special

from jslew import InvalidInput

from ._score import chi2_sf
from ._signal import _as_signal


def _check_lag(max_lag: int, n: int) -> int:
    if int(max_lag) != max_lag or not 1 <= max_lag < n:
        raise InvalidInput(f"max_lag = {max_lag!r} must be an integer in [1, {n - 1}] (N = {n})")
    return int(max_lag)


def _normal_quantile(confidence: float) -> float:
    r"""$z$ with $P(|N(0, 1)| \le z) = $ `confidence`: 2.5758 for 0.99.

    $z = -\Phi^{-1}((1 - \text{confidence})/2)$ by `scipy.special.ndtri`, from the
    lower tail so that a level near 1 keeps its accuracy: the level is two-sided, where
    scipy's quantile takes one tail. A level outside $(0, 1)$ is refused (scipy would
    answer NaN or inf).
    """
    if not 0 < confidence < 1:
        raise InvalidInput(f"confidence = {confidence!r} must be in (0, 1)")
    return float(-scipy.special.ndtri(0.5 * (1.0 - confidence)))


def _acov(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Biased autocovariances $\\frac1N\\sum_t x_t x_{t+k}$, $k = 0..$max_lag (by FFT)."""
    n = x.size
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, nfft)
    return np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1] / n


# --------------------------------------------------------------------------------------
# Whiteness.
# --------------------------------------------------------------------------------------


class Autocorrelation(NamedTuple):
    """`autocorrelation`'s result: `lags` `(max_lag+1,)` (0..max_lag), `acf` (with
    `acf[0] = 1`) and the half-width `band` of the confidence band."""

    lags: np.ndarray
    acf: np.ndarray
    band: float


def autocorrelation(r, max_lag: int = 20, confidence: float = 0.99) -> Autocorrelation:
    r"""Normalised autocorrelation of a residual, with the confidence band under
    whiteness (the upper plot of MATLAB's `resid`).

    $$\hat\rho_k = \frac{\hat R(k)}{\hat R(0)}, \qquad
      \hat R(k) = \frac1N \sum_{t=1}^{N-k} \tilde r_t \tilde r_{t+k},$$

    $\tilde r = r - \bar r$, the biased (divide-by-$N$) estimator that keeps the
    sequence positive definite. For white noise $\hat\rho_k$, $k \ge 1$, is
    asymptotically $N(0, 1/N)$ (Box, Jenkins & Reinsel, section 8.2.1), so the band is
    $\pm z/\sqrt N$: $\pm 2.58/\sqrt N$ at 99 %.

    **Arguments:**

    - `r`: `(N,)` the residual of one channel.
    - `max_lag`: the largest lag (samples).
    - `confidence`: the band's level (default 0.99).

    **Returns:** `Autocorrelation(lags, acf, band)`.
    """
    x = _as_signal("r", r)
    n = x.size
    max_lag = _check_lag(max_lag, n)
    x = x - x.mean()
    c = _acov(x, max_lag)
    acf = c / c[0] if c[0] > 0 else np.zeros_like(c)
    acf[0] = 1.0
    band = _normal_quantile(confidence) / math.sqrt(n)
    return Autocorrelation(np.arange(max_lag + 1), acf, band)


@dataclasses.dataclass(frozen=True)
class WhitenessTest:
    """`whiteness_test`'s result.

    - `statistic`: the Ljung-Box $Q$.
    - `dof`: its degrees of freedom ($h$ - `n_params`).
    - `p_value`: $P(\\chi^2_\\mathrm{dof} \\ge Q)$.
    - `max_lag`: $h$, the number of lags summed.
    - `n`: the number of samples.
    - `n_outside`, `fraction_outside`: how many of lags 1..h fall outside the band.
    - `band`, `confidence`: the band's half-width and level.
    - `lag1`: the lag-1 autocorrelation $\\hat\\rho_1$.
    """

    statistic: float
    dof: int
    p_value: float
    max_lag: int
    n: int
    n_outside: int
    fraction_outside: float
    band: float
    confidence: float
    lag1: float


def whiteness_test(
    r, max_lag: int = 20, n_params: int = 0, confidence: float = 0.99
) -> WhitenessTest:
    r"""Ljung-Box portmanteau test of whiteness, and the count of lags outside the band.

    $$Q = N (N + 2) \sum_{k=1}^{h} \frac{\hat\rho_k^2}{N - k}
      \;\sim\; \chi^2_{h - m}$$

    under whiteness (Ljung & Box 1978), $\hat\rho_k$ from `autocorrelation`, $h$ =
    `max_lag`, $m$ = `n_params` the number of fitted noise-model (ARMA) parameters
    (0 for the residual of a physical model: its parameters do not whiten it). The
    $p$-value is `fitting.statistics._score.chi2_sf`.

    **Arguments:**

    - `r`: `(N,)` the residual of one channel.
    - `max_lag`: $h$.
    - `n_params`: $m$ (must be $< h$).
    - `confidence`: the band's level, for the count of lags outside it.

    **Returns:** a `WhitenessTest`.
    """
    lags, acf, band = autocorrelation(r, max_lag, confidence)
    n = np.asarray(r).size
    h = int(lags[-1])
    if not 0 <= n_params < h:
        raise InvalidInput(f"n_params = {n_params!r} must be in [0, max_lag) = [0, {h})")
    k = lags[1:]
    q = float(n * (n + 2) * np.sum(acf[1:] ** 2 / (n - k)))
    dof = h - n_params
    outside = int(np.count_nonzero(np.abs(acf[1:]) > band))
    return WhitenessTest(
        statistic=q,
        dof=dof,
        p_value=float(chi2_sf(q, dof)),
        max_lag=h,
        n=n,
        n_outside=outside,
        fraction_outside=outside / h,
        band=float(band),
        confidence=float(confidence),
        lag1=float(acf[1]),
    )


# --------------------------------------------------------------------------------------
# Cross-correlation with the input.
# --------------------------------------------------------------------------------------


class CrossCorrelation(NamedTuple):
    """`cross_correlation`'s result: `lags` `(2 max_lag + 1,)` (-max_lag..max_lag),
    `ccf`, and the half-width `band` of the confidence band."""

    lags: np.ndarray
    ccf: np.ndarray
    band: float


def cross_correlation(
    r, u, max_lag: int = 20, confidence: float = 0.99, band: str = "white"
) -> CrossCorrelation:
    r"""Normalised cross-correlation of the residual with an input (the command
    `e_a`), with its confidence band (the lower plot of MATLAB's `resid`).

    $$\hat\rho_{ru}(k) = \frac{\hat R_{ru}(k)}{\sqrt{\hat R_r(0) \hat R_u(0)}}, \qquad
      \hat R_{ru}(k) = \frac1N \sum_t \tilde r_{t+k}\, \tilde u_t,$$

    both demeaned. A positive lag $k$ pairs the residual with the input $k$ samples
    **earlier**: a peak there is dynamics from $u$ to the output that the model lacks.
    In closed loop the input depends on past outputs, so correlation at negative lags
    is expected and says little about the model (Ljung, section 16.6).

    The band: if $r$ is white and independent of $u$, $\hat\rho_{ru}(k)$ is
    asymptotically $N(0, 1/N)$ however coloured $u$ is (Bartlett's formula
    $\operatorname{var} = \frac1N \sum_j \rho_r(j)\rho_u(j)$ with $\rho_r(j) =
    \delta_{j0}$), so `band="white"` gives the same $\pm z/\sqrt N$ as
    `autocorrelation`. `band="bartlett"` instead uses the estimated
    $\rho_r, \rho_u$ in Bartlett's sum over $|j| \le$ `max_lag` (the form in Ljung,
    section 16.6): wider
    when both are coloured, so it tests independence from $u$ without assuming a white
    residual.

    **Arguments:**

    - `r`: `(N,)` the residual of one channel.
    - `u`: `(N,)` the input at the same samples.
    - `max_lag`: the largest lag, both ways.
    - `confidence`: the band's level (default 0.99).
    - `band`: `"white"` or `"bartlett"`.

    **Returns:** `CrossCorrelation(lags, ccf, band)`.
    """
    x = _as_signal("r", r)
    y = _as_signal("u", u)
    if x.size != y.size:
        raise InvalidInput(f"r and u must have the same length, got {x.size} and {y.size}")
    if band not in ("white", "bartlett"):
        raise InvalidInput(f"band = {band!r} must be 'white' or 'bartlett'")
    n = x.size
    max_lag = _check_lag(max_lag, n)
    x = x - x.mean()
    y = y - y.mean()
    sx, sy = math.sqrt(float(x @ x) / n), math.sqrt(float(y @ y) / n)
    lags = np.arange(-max_lag, max_lag + 1)
    if sx == 0.0 or sy == 0.0:
        ccf = np.zeros(lags.size)
    else:
        nfft = 1 << (2 * n - 1).bit_length()
        full = np.fft.irfft(np.fft.rfft(x, nfft) * np.conj(np.fft.rfft(y, nfft)), nfft)
        # full[k] = sum_t x[t+k] y[t] (k >= 0), full[-k] for negative lags.
        ccf = full[lags % nfft] / (n * sx * sy)
    z = _normal_quantile(confidence)
    if band == "white" or sx == 0.0 or sy == 0.0:
        half = z / math.sqrt(n)
    else:
        ax = _acov(x, max_lag)
        ay = _acov(y, max_lag)
        ax, ay = ax / ax[0], ay / ay[0]
        s = 1.0 + 2.0 * float(np.sum(ax[1:] * ay[1:]))
        half = z * math.sqrt(max(s, 0.0) / n)
    return CrossCorrelation(lags, ccf, float(half))

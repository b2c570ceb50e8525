r"""Residual diagnostics after a baseline fit: is the residual white, what does it
correlate with, at which frequencies is it structured, and how do the model's modes
differ from the data's? Each answer also as a short plain-English sentence
(`describe`), to say what the model misses before ranking candidate effects with
`fitting._score.score_test`.

All functions take numpy arrays (one channel of one trace: the residual $r_t$ of
`fitting._problem` restricted to that channel, sampled uniformly) and return numpy
arrays or small dataclasses. Concatenating channels or traces joins unrelated samples
and blurs the lags: diagnose each channel separately.

**References.** Ljung & Box (1978), "On a measure of lack of fit in time series
models"; Box, Jenkins & Reinsel, *Time Series Analysis*, section 8.2 (the residual
autocorrelation check and its $\pm z/\sqrt N$ band); Ljung, *System Identification:
Theory for the User*, 2nd ed., section 16.6 (the residual tests that MATLAB's `resid`
plots); Welch (1967) for the averaged periodogram; Bartlett (1935) and Bretherton et
al. (1999), "The effective number of spatial degrees of freedom of a time-varying
field", for the effective sample size; Numerical Recipes, 3rd ed., section 6.4, for the
incomplete beta function.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ._score import _fmt, chi2_sf, format_p

__all__ = [
    "Autocorrelation",
    "CrossCorrelation",
    "ModalComparison",
    "ModeShift",
    "RegressorCorrelation",
    "SpectralPeak",
    "WhitenessTest",
    "autocorrelation",
    "candidate_regressors",
    "correlation_p_value",
    "cross_correlation",
    "describe",
    "describe_correlations",
    "describe_cross_correlation",
    "describe_modal_shifts",
    "describe_peaks",
    "describe_whiteness",
    "effective_sample_size",
    "modal_shift",
    "power_spectrum",
    "regressor_correlations",
    "spectrum_peaks",
    "whiteness_test",
]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------------------
# Small helpers.
# --------------------------------------------------------------------------------------


def _as_signal(name: str, x, min_len: int = 3) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional (one channel), got shape {x.shape}")
    if x.size < min_len:
        raise ValueError(f"{name} has {x.size} samples; at least {min_len} are needed")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} has NaN or inf entries")
    return x


def _check_lag(max_lag: int, n: int) -> int:
    if int(max_lag) != max_lag or not 1 <= max_lag < n:
        raise ValueError(f"max_lag = {max_lag!r} must be an integer in [1, {n - 1}] (N = {n})")
    return int(max_lag)


def _normal_quantile(confidence: float) -> float:
    r"""$z$ with $P(|N(0, 1)| \le z) = $ `confidence` (bisection on `math.erfc`):
    2.5758 for 0.99."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence = {confidence!r} must be in (0, 1)")
    target = 1.0 - confidence
    lo, hi = 0.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.erfc(mid / math.sqrt(2.0)) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _acov(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Biased autocovariances $\\frac1N\\sum_t x_t x_{t+k}$, $k = 0..$max_lag (by FFT)."""
    n = x.size
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, nfft)
    return np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1] / n


def _lag1(x: np.ndarray) -> float:
    """Lag-1 autocorrelation of the demeaned `x` (1 for a constant: no new sample)."""
    x = x - x.mean()
    c0 = float(x @ x)
    if c0 <= 0.0:
        return 1.0
    return float(x[:-1] @ x[1:]) / c0


def _betainc(a: float, b: float, x: float) -> float:
    r"""Regularised incomplete beta function $I_x(a, b)$: the continued fraction by the
    modified Lentz method, on the side of $x = (a+1)/(a+b+2)$ where it converges fast
    (Numerical Recipes, 3rd ed., `betai` and `betacf`), so a small value keeps its
    relative accuracy."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
        + a * math.log(x) + b * math.log1p(-x)
    )  # fmt: skip
    if x > (a + 1.0) / (a + b + 2.0):
        return 1.0 - _betainc(b, a, 1.0 - x)
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = tiny if abs(d) < tiny else d
    d = 1.0 / d
    h = d
    for m in range(1, 100_000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = tiny if abs(d) < tiny else d
        c = 1.0 + aa / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = tiny if abs(d) < tiny else d
        c = 1.0 + aa / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return math.exp(log_front) * h / a


def correlation_p_value(corr: float, dof: float) -> float:
    r"""Two-sided $p$-value of a sample correlation under independence, Gaussian case.

    $t = \rho \sqrt{\nu / (1 - \rho^2)}$ has Student's $t$ distribution with $\nu$
    degrees of freedom ($\nu = N - 2$ for a Pearson correlation), so
    $p = P(|t_\nu| \ge |t|) = I_{\nu/(\nu + t^2)}(\nu/2, 1/2) = I_{1-\rho^2}(\nu/2, 1/2)$,
    $I$ the regularised incomplete beta function (exact, not the Fisher-$z$
    approximation). $\nu \le 0$ gives 1.
    """
    if not dof > 0:
        return 1.0
    rho2 = min(1.0, float(corr) ** 2)
    if rho2 >= 1.0:
        return 0.0
    return _betainc(0.5 * dof, 0.5, 1.0 - rho2)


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
    $p$-value is `fitting._score.chi2_sf`.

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
        raise ValueError(f"n_params = {n_params!r} must be in [0, max_lag) = [0, {h})")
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
        raise ValueError(f"r and u must have the same length, got {x.size} and {y.size}")
    if band not in ("white", "bartlett"):
        raise ValueError(f"band = {band!r} must be 'white' or 'bartlett'")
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


# --------------------------------------------------------------------------------------
# Spectrum.
# --------------------------------------------------------------------------------------


class SpectralPeak(NamedTuple):
    """One peak of the residual's spectrum: its frequency, Hz, and the fraction of
    the residual's power within `half_width` bins of it."""

    frequency_hz: float
    power_fraction: float


def power_spectrum(r, dt: float, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""One-sided power spectral density of a residual by Welch's method.

    Segments of $L$ = `nperseg` samples overlapping by half, each demeaned and
    multiplied by the Hann window $w$, $P(f_j) = \frac{2}{f_s \sum w^2}
    \operatorname{mean}_\mathrm{seg} |\mathrm{DFT}(w \tilde r)_j|^2$ at
    $f_j = j / (L\, dt)$ (not doubled at 0 and Nyquist), so that
    $\sum_j P(f_j)\, \Delta f$ is the variance (Welch 1967).

    **Arguments:**

    - `r`: `(N,)` the residual of one channel, sampled every `dt` s.
    - `dt`: the sample interval, s.
    - `nperseg`: $L$; default $N/2$ (three segments) for $N \ge 128$, else $N$.

    **Returns:** `(f, P)`, frequencies in Hz and the PSD in units$^2$/Hz.
    """
    x = _as_signal("r", r, min_len=4)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} must be finite and > 0")
    n = x.size
    if nperseg is None:
        nperseg = n // 2 if n >= 128 else n
    if int(nperseg) != nperseg or not 4 <= nperseg <= n:
        raise ValueError(f"nperseg = {nperseg!r} must be an integer in [4, {n}]")
    nperseg = int(nperseg)
    step = max(1, nperseg // 2)
    starts = range(0, n - nperseg + 1, step)
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)  # periodic Hann
    segs = np.stack([x[s : s + nperseg] for s in starts])
    segs = (segs - segs.mean(axis=1, keepdims=True)) * w
    spec = np.mean(np.abs(np.fft.rfft(segs, axis=1)) ** 2, axis=0)
    spec *= 2.0 * dt / float(w @ w)
    spec[0] /= 2.0
    if nperseg % 2 == 0:
        spec[-1] /= 2.0
    f = np.fft.rfftfreq(nperseg, dt)
    return f, spec


def spectrum_peaks(
    r,
    dt: float,
    n_peaks: int = 3,
    nperseg: int | None = None,
    half_width: int = 2,
    include_dc: bool = False,
) -> list[SpectralPeak]:
    r"""The dominant frequencies of a structured residual.

    From the Welch spectrum $P$ of `power_spectrum` (Hann window): the `n_peaks`
    highest local maxima, each more than `half_width` bins from a higher one, returned
    in decreasing order of power fraction. A peak's
    frequency is refined by fitting a parabola to $\log P$ at its bin and the two
    neighbours (exact for a Gaussian lobe, close for Hann; within half a bin), and its
    power fraction is $\sum_{|j - j_0| \le w} P_j / \sum_j P_j$, $w$ = `half_width` (the
    Hann main lobe is $\pm 2$ bins wide).

    **Arguments:**

    - `r`: `(N,)` the residual of one channel, sampled every `dt` s.
    - `dt`: the sample interval, s.
    - `n_peaks`: how many peaks at most.
    - `nperseg`: Welch segment length (default: see `power_spectrum`); the bin width is
      $1/(L\, dt)$.
    - `half_width`: bins each side counted in a peak's power.
    - `include_dc`: whether the zero-frequency bin may be a peak (a mean offset is
      better seen by `regressor_correlations` with a constant).

    **Returns:** a list of `SpectralPeak(frequency_hz, power_fraction)`, the most
    powerful first.
    """
    if n_peaks < 1 or half_width < 0:
        raise ValueError(f"n_peaks = {n_peaks!r} must be >= 1 and half_width >= 0")
    f, p = power_spectrum(r, dt, nperseg)
    total = float(p.sum())
    if total <= 0.0:
        return []
    m = p.size
    pad = np.concatenate([[-np.inf], p, [-np.inf]])
    is_max = (pad[1:-1] >= pad[:-2]) & (pad[1:-1] >= pad[2:]) & (p > 0)
    if not include_dc:
        is_max[0] = False
    order = [int(i) for i in np.argsort(-p) if is_max[i]]
    df = f[1] - f[0]
    taken: list[int] = []
    peaks: list[SpectralPeak] = []
    for i in order:
        if len(peaks) >= n_peaks:
            break
        if any(abs(i - j) <= half_width for j in taken):
            continue
        taken.append(i)
        freq = float(f[i])
        if 0 < i < m - 1 and p[i - 1] > 0 and p[i + 1] > 0:
            a, b, c = np.log(p[i - 1]), np.log(p[i]), np.log(p[i + 1])
            denom = a - 2 * b + c
            if denom < 0:
                freq += float(np.clip(0.5 * (a - c) / denom, -0.5, 0.5)) * df
        lo, hi = max(0, i - half_width), min(m, i + half_width + 1)
        peaks.append(SpectralPeak(freq, float(p[lo:hi].sum()) / total))
    peaks.sort(key=lambda pk: -pk.power_fraction)
    return peaks


# --------------------------------------------------------------------------------------
# Correlation with candidate signals.
# --------------------------------------------------------------------------------------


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
            raise ValueError(f"regressor {name!r} has {s.size} samples, the residual {n}")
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
        raise ValueError(f"theta_dot and e_a must have the same length: {td.size}, {ea.size}")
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


# --------------------------------------------------------------------------------------
# Modes.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ModeShift:
    """One matched mode of `modal_shift`.

    - `mode`: its number, 1-based, in the model's frequency order.
    - `model_frequency_hz`, `data_frequency_hz`: Hz.
    - `relative_shift`: $(f_\\mathrm{data} - f_\\mathrm{model}) / f_\\mathrm{model}$
      (negative: the data's mode is below the model's).
    - `model_damping_pct`, `data_damping_pct`: damping ratios, %.
    - `damping_difference`: data minus model, percentage points.
    """

    mode: int
    model_frequency_hz: float
    data_frequency_hz: float
    relative_shift: float
    model_damping_pct: float
    data_damping_pct: float
    damping_difference: float


@dataclasses.dataclass(frozen=True)
class ModalComparison:
    """`modal_shift`'s result: the matched `pairs` (model order) and the modes of each
    side left unmatched, as `(frequency_hz, damping_pct)`."""

    pairs: list[ModeShift]
    unmatched_model: list[tuple[float, float]]
    unmatched_data: list[tuple[float, float]]


def _as_modes(name: str, modes) -> list[tuple[float, float]]:
    out = []
    for m in modes:
        f, z = (float(v) for v in m)
        if not (math.isfinite(f) and f > 0 and math.isfinite(z)):
            raise ValueError(f"{name}: mode {m!r} needs a frequency > 0 and a finite damping")
        out.append((f, z))
    return sorted(out)


def modal_shift(
    model_modes: Sequence[tuple[float, float]],
    data_modes: Sequence[tuple[float, float]],
    max_relative_gap: float = 0.3,
) -> ModalComparison:
    r"""Match the model's modes to the data's by frequency and measure the shifts.

    The modes (e.g. from ERA of the model's output and of the measured trace) are
    `(frequency_hz, damping_pct)`. Pairs are matched greedily by the smallest
    $|\log(f_\mathrm{data}/f_\mathrm{model})|$, each mode used once, none further apart
    than `max_relative_gap` (relative to the model's frequency). For each pair:
    relative frequency shift $(f_d - f_m)/f_m$ and damping difference
    $\zeta_d - \zeta_m$ (percentage points).

    **Arguments:**

    - `model_modes`, `data_modes`: sequences of `(frequency_hz, damping_pct)`.
    - `max_relative_gap`: the largest $|f_d - f_m|/f_m$ that still matches.

    **Returns:** a `ModalComparison`.
    """
    if not max_relative_gap > 0:
        raise ValueError(f"max_relative_gap = {max_relative_gap!r} must be > 0")
    mm = _as_modes("model_modes", model_modes)
    dm = _as_modes("data_modes", data_modes)
    cands = sorted(
        (abs(math.log(fd / fm)), i, j)
        for i, (fm, _) in enumerate(mm)
        for j, (fd, _) in enumerate(dm)
        if abs(fd - fm) <= max_relative_gap * fm
    )
    used_m: set[int] = set()
    used_d: set[int] = set()
    pairs = []
    for _, i, j in cands:
        if i in used_m or j in used_d:
            continue
        used_m.add(i)
        used_d.add(j)
        (fm, zm), (fd, zd) = mm[i], dm[j]
        pairs.append(ModeShift(i + 1, fm, fd, (fd - fm) / fm, zm, zd, zd - zm))
    pairs.sort(key=lambda p: p.mode)
    return ModalComparison(
        pairs=pairs,
        unmatched_model=[m for i, m in enumerate(mm) if i not in used_m],
        unmatched_data=[m for j, m in enumerate(dm) if j not in used_d],
    )


# --------------------------------------------------------------------------------------
# Plain words.
# --------------------------------------------------------------------------------------

_ORDINALS = ("first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth")


def _ordinal(i: int) -> str:
    return f"{_ORDINALS[i - 1]}-mode" if 1 <= i <= len(_ORDINALS) else f"mode-{i}"


def _pct(conf: float) -> str:
    return f"{100 * conf:g} %"


def describe_whiteness(w: WhitenessTest, alpha: float = 0.01) -> str:
    """E.g. "residual is not white: Ljung-Box Q = 312 on 20 lags, p < 1e-6; 14 of 20
    lags outside the 99 % band"."""
    verdict = "is not white" if w.p_value < alpha else "is consistent with white noise"
    return (
        f"residual {verdict}: Ljung-Box Q = {_fmt(w.statistic)} on {w.dof} lags, "
        f"{format_p(w.p_value)}; {w.n_outside} of {w.max_lag} lags outside the "
        f"{_pct(w.confidence)} band (lag-1 autocorrelation {w.lag1:.2f})"
    )


def describe_cross_correlation(
    c: CrossCorrelation, input_name: str = "e_a", dt: float | None = None
) -> str:
    """E.g. "residual correlates with past e_a: peak r = 0.31 at lag 5 (0.05 s);
    12 of 41 lags outside the band"; negative lags are flagged as expected under
    feedback."""
    c = CrossCorrelation(*c)
    out = np.abs(c.ccf) > c.band
    n_out = int(np.count_nonzero(out))
    total = c.lags.size
    if n_out == 0:
        return (
            f"residual is uncorrelated with {input_name}: all {total} lags within the "
            f"band (|r| < {c.band:.2g})"
        )
    pos = c.lags > 0
    i = int(np.argmax(np.abs(c.ccf)))
    lag = int(c.lags[i])
    when = f" ({lag * dt:.3g} s)" if dt is not None else ""
    n_pos = int(np.count_nonzero(out & pos))
    n_nonpos = n_out - n_pos
    if n_pos:
        ip = int(np.flatnonzero(pos)[np.argmax(np.abs(c.ccf[pos]))])
        lag = int(c.lags[ip])
        when = f" ({lag * dt:.3g} s)" if dt is not None else ""
        text = (
            f"residual correlates with past {input_name}: peak r = {c.ccf[ip]:.2f} at lag "
            f"{lag}{when}; {n_out} of {total} lags outside the band"
        )
        if n_nonpos:
            text += f" ({n_nonpos} at lags <= 0)"
        return text
    return (
        f"residual correlates with {input_name} only at lags <= 0 (peak r = {c.ccf[i]:.2f} "
        f"at lag {lag}{when}; {n_out} of {total} lags outside the band): expected under "
        "feedback, not a sign of missing dynamics from the input"
    )


def describe_peaks(peaks: Sequence[SpectralPeak]) -> str:
    """E.g. "residual spectrum peaks at 1.23 Hz (41 % of the power), 3.4 Hz (12 %)"."""
    if not peaks:
        return "residual spectrum has no peaks"
    peaks = [SpectralPeak(*p) for p in peaks]
    parts = [f"{p.frequency_hz:.3g} Hz ({100 * p.power_fraction:.0f} %" for p in peaks]
    parts[0] += " of the power)"
    parts[1:] = [s + ")" for s in parts[1:]]
    return "residual spectrum peaks at " + ", ".join(parts)


def describe_correlations(
    correlations: Mapping[str, RegressorCorrelation], alpha: float = 0.01
) -> list[str]:
    """One sentence per significant signal, strongest first, e.g. "residual correlates
    with sgn(theta_dot) (r = 0.41, p = 2e-5; effective N 120 of 2000)"; or one saying
    that none is."""
    sig = [(k, c) for k, c in correlations.items() if c.p_value < alpha]
    if not sig:
        names = ", ".join(correlations) or "no signal"
        return [f"residual correlates with none of {names} at the {100 * alpha:g} % level"]
    sig.sort(key=lambda kc: -abs(kc[1].corr))
    return [
        f"residual correlates with {k} (r = {c.corr:.2f}, {format_p(c.p_value)}; "
        f"effective N {c.n_effective:.0f} of {c.n})"
        for k, c in sig
    ]


def _shift_words(shift: float) -> str:
    pct = abs(100 * shift)
    if pct < 0.5:
        return "within 0.5 % of the model"
    return f"{pct:.0f} % {'below' if shift < 0 else 'above'} the model"


def _damping_words(diff: float) -> str:
    if abs(diff) < 0.05:
        return "damping equal to the model's"
    side = "above" if diff > 0 else "below"
    return f"damping {abs(diff):.2g} percentage points {side} the model's"


def describe_modal_shifts(
    comparison: ModalComparison | Mapping[str, ModalComparison], tol: float = 0.02
) -> list[str]:
    """One sentence per mode, e.g. "first-mode frequency 8 % below the model, damping
    0.3 percentage points above the model's". Given several conditions (name to
    comparison), shifts that agree within `tol` are said once: "... in air and vacuum
    alike"."""
    if isinstance(comparison, ModalComparison):
        return [
            f"{_ordinal(p.mode)} frequency {_shift_words(p.relative_shift)}, "
            f"{_damping_words(p.damping_difference)}"
            for p in comparison.pairs
        ]
    names = list(comparison)
    modes = sorted({p.mode for c in comparison.values() for p in c.pairs})
    out = []
    for m in modes:
        got = {k: p for k in names for p in comparison[k].pairs if p.mode == m}
        shifts = [p.relative_shift for p in got.values()]
        conds = list(got)
        where = " and ".join(conds) if len(conds) <= 2 else ", ".join(conds)
        if len(conds) > 1 and max(shifts) - min(shifts) <= tol:
            mean = float(np.mean(shifts))
            freq = f"{_shift_words(mean)} in {where} alike"
        else:
            freq = ", ".join(f"{_shift_words(p.relative_shift)} in {k}" for k, p in got.items())
        damp = ", ".join(f"{_damping_words(p.damping_difference)} in {k}" for k, p in got.items())
        missing = [k for k in names if k not in got]
        tail = f" (not found in {', '.join(missing)})" if missing else ""
        out.append(f"{_ordinal(m)} frequency {freq}; {damp}{tail}")
    return out


def describe(
    *,
    whiteness: WhitenessTest | None = None,
    cross: CrossCorrelation | None = None,
    peaks: Sequence[SpectralPeak] | None = None,
    correlations: Mapping[str, RegressorCorrelation] | None = None,
    modal: ModalComparison | Mapping[str, ModalComparison] | None = None,
    input_name: str = "e_a",
    dt: float | None = None,
    alpha: float = 0.01,
) -> list[str]:
    """Short plain-English sentences for whichever diagnostics are given, in the order
    whiteness, cross-correlation, spectrum, signal correlations, modes.

    **Arguments:**

    - `whiteness`: from `whiteness_test`.
    - `cross`: from `cross_correlation`, with `input_name` and the sample interval
      `dt` (to give lags in s).
    - `peaks`: from `spectrum_peaks`.
    - `correlations`: from `regressor_correlations`.
    - `modal`: from `modal_shift`, or a mapping condition name to it.
    - `alpha`: the level for "not white" and "correlates".

    **Returns:** a list of sentences.
    """
    out: list[str] = []
    if whiteness is not None:
        out.append(describe_whiteness(whiteness, alpha))
    if cross is not None:
        out.append(describe_cross_correlation(cross, input_name, dt))
    if peaks is not None:
        out.append(describe_peaks(peaks))
    if correlations is not None:
        out.extend(describe_correlations(correlations, alpha))
    if modal is not None:
        out.extend(describe_modal_shifts(modal))
    return out

r"""The noise of a fit's residual: its model, the noise floor, prewhitening and the
whiteness verdict, for the noise recorders have: white, coloured (AR), mains hum
(aliased lines and a line at Nyquist included) and quantisation.

Each **block** is one channel of one fitted trace ($N$ uniform samples, step
$\Delta t$): its residual $r$ (model - data) and, where known, its data $y$. The
block's **noise model** (`estimate_noise`) is

$$r_t = g(m_t) + \sum_\ell h_\ell(t) + x_t, \qquad
  x_t = \sum_{j=1}^{p} a_j x_{t-j} + e_t, \quad e_t \sim (0, s^2) \text{ white},$$

fitted in three steps, each stated with its reason:

1. **Quantisation** (`grid_step`): where the data's values sit on a grid of step $q$
   (every sample an integer multiple of $q$ from the lowest, at most half the samples
   distinct), the rounding error's conditional mean given the signal is a
   $q$-periodic function of the signal (Widrow's quantisation theory: the rounding
   error of $m + n$, $n$ the Gaussian noise, averages to the sawtooth smoothed by
   $n$'s density). It is fitted as $g(m) = \sum_{k \le K} c_k \cos(2\pi k m/q) +
   d_k \sin(2\pi k m/q)$ on the model's output $m = y + r$, $K \le$
   `max_grid_harmonics` chosen by BIC (white residual): what remains of the rounding
   error is uncorrelated in time. A fine grid ($q$ far below the noise) gives
   $K = 0$: its error is white and in $x$. The rounding's variance counts in the
   floor: $g$'s power plus its white part in $x$ (together $q^2/12$ on average).
2. **Mains hum**: at the alias $|((f + f_s/2) \bmod f_s) - f_s/2|$ of each mains
   frequency's harmonics (folded into $[0, f_s/2]$, Nyquist included; a harmonic that
   folds below two bins is an offset, not hum), within `hum_search_hz` times the
   harmonic (mains drifts by a fraction of its frequency), the least-squares
   sinusoid that explains most (frequencies a tenth of a bin apart; at exactly
   Nyquist it is $c\,(-1)^t$) is a line where its explained sum of squares exceeds
   the noise's level beside the window (the median of the Hann-tapered periodogram
   over 2 `smooth_bins` bins either side of the window past the line's main lobe,
   over $\ln 2$: a median at the line would count the line's own lobe) by more than
   chance over the bins searched allows (`_hum`: $\alpha$ = `hum_alarm`). A line is
   subtracted; its power (the mean square of its samples) is noise. Only mains
   frequencies are searched: a line elsewhere is a mode, and a misfit's modes must
   not pass for noise.
3. **Colour**: $x$ is AR($p$), $p \le$ `max_ar_order` by BIC. Where $y$ is given,
   colour is accepted only where the residual shows it **in the noise band**: the
   bins where the model's output (noiseless) has at most 1/`signal_ratio` of the
   data's power (Hann-tapered periodograms, running means over `band_smooth_bins`
   bins either side), i.e. where the data are mostly noise, less the residual's
   lines there (bins above the running-median level by more than chance over the
   band allows, `hum_alarm`, and their neighbours: a mode the model lacks is a line,
   not noise). A model of the panel misfits broadly only where the panel responds
   (a misfit is the difference of two responses to one slew), so a broad
   low-frequency misfit on white noise cannot pass for coloured noise. The noise
   band's own AR($p_B$) is fitted by Whittle's likelihood over its every other bin
   (nearly independent under the taper), $p_B$ by BIC. A white band ($p_B = 0$) means
   white noise at the band's level: a colour seen only where the panel responds is a
   misfit's spectrum as much as a noise's, and is not counted. So does a white whole
   residual ($p = 0$, Burg's fit below) beside a coloured band: the band's bins are
   the whole's too, and a noise's colour spans the record, so a colour the whole
   residual does not show is a local feature of the band (a misfit where the panel's
   response is weak, or chance), not the noise's. A coloured band beside a coloured
   whole residual means coloured noise, which is fitted by Burg's method to the whole
   cleaned residual, $p$ by BIC (a strongly coloured noise, AR(1) 0.95, holds 87 % of its variance
   below 2 Hz at 50 Hz sampling: it can only be measured where it lives), and kept
   where it describes the noise band: its Whittle likelihood there within the
   $\chi^2_{p_B + 1}$ `colour_fit_alpha` point of the band's own fit (level
   included). Otherwise its shape is a misfit's, and the band's own model, extended
   to the bins beneath the band that it describes (`_extend_band`), is the noise
   model. Without $y$, or with a noise band under `min_band_bins` bins, the whole
   residual's model is kept.

The block's noise variance (`BlockNoise.variance`) is the AR part's $s^2 / \prod_j (1
- \kappa_j^2)$ ($\kappa_j$ its reflection coefficients) plus the hum's and the grid
bias's power. **Noise floor** (`noise_floor`): $\sqrt{\mathrm{mean}_c\,
\hat\sigma_c^2 / \mathrm{var}(y_c)}$, the section 9 error a perfect model would have.

**Whiteness** (`whiteness`): the residual less $g$ and the lines, filtered by the AR
polynomial (`whitened_series`: the innovations $e_t$, white under the model), by the
Ljung-Box test at `whiteness_lags` lags with $h - p$ degrees of freedom (the AR
parameters the model used; Ljung & Box 1978), Bonferroni-corrected over the blocks:
the noise model's own noise passes, a misfit's lines, trends and transients do not.

**Prewhitening for the score tests** (`whiten`, `noise_for_tests`): the block's
orthonormal real DFT coefficients, each divided by $\sqrt{S(\omega_k)/\bar S}$ (the AR
spectrum over its mean, so that the block keeps its weight), the hum's bins
(`hum_half_width` either side of each line) dropped: generalised least squares in
Whittle's approximation. Where the noise is white the transform is orthogonal and the
test is exactly the plain one.

**Limits.** Where the noise band shows colour, the AR part is fitted to the whole
residual and a low-frequency misfit there is counted as noise (strong colour and a
slow misfit have the same spectrum; only the noise band tells them apart, and it
cannot measure a colour that lives below the panel's response).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Sequence

import numpy as np
import scipy.ndimage
import scipy.optimize
import scipy.signal
import scipy.special
import scipy.stats

from jslew import InvalidInput

from ._whiteness import whiteness_test


@dataclasses.dataclass(frozen=True)
class NoisePolicy:
    """The noise model's settings (module docstring), one line of provenance each.

    - `max_ar_order`: AR($p$) orders tried, $p \\le 4$: AR(1) of any coefficient
      needs 1; an anti-alias filter's roll-off on top, two or three more.
    - `mains_hz`, `harmonics`: mains frequencies (Hz) and the harmonics searched
      (50 and 60 Hz grids; a rectifier's or transformer's 2nd and 3rd harmonics).
    - `hum_search_hz`: the search's half-width per harmonic, Hz (0.3 at the
      fundamental: mains frequency holds within +-0.5 % of 60 Hz; at least two bins).
    - `hum_alarm`: a hum line's false-alarm level over the bins searched.
    - `hum_half_width`: bins either side of a line that the score tests drop (a line
      between bins leaks: 95 % of its power lies within 3 bins).
    - `max_grid_harmonics`: harmonics of the rounding bias tried (a step 8 noise
      standard deviations wide needs 4; the sawtooth of a noiseless grid, more).
    - `signal_ratio`: the noise band: the model's output has at most 1/this of the
      data's power there (the panel's response at most as strong as the noise).
    - `band_smooth_bins`: half-width, in bins, of the running means the noise band
      compares (the Hann taper's main lobe: a line's leakage stays out of the band;
      in the band the data and the residual share the noise, so their ratio scatters
      little).
    - `smooth_bins`: half-width, in bins, of the running medians (a local level that
      a line filling under half of it does not move).
    - `min_band_bins`: the noise band is used for the colour decision only with at
      least this many bins (16 independent ones at every other bin).
    - `whiteness_lags`: the Ljung-Box test's lags (20, as MATLAB's `resid`).
    - `colour_fit_alpha`: the level of the two consistency checks: the whole
      residual's AR model against the noise band's, and (`noise_for_tests`) the
      residual whitened by its model against the whiteness test (small: a coloured
      noise the model describes is taken as white about once in 1000).
    """

    max_ar_order: int = 4
    mains_hz: tuple[float, ...] = (50.0, 60.0)
    harmonics: tuple[int, ...] = (1, 2, 3)
    hum_search_hz: float = 0.3
    hum_alarm: float = 1e-3
    hum_half_width: int = 3
    max_grid_harmonics: int = 8
    signal_ratio: float = 2.0
    band_smooth_bins: int = 2
    smooth_bins: int = 8
    min_band_bins: int = 32
    whiteness_lags: int = 20
    colour_fit_alpha: float = 1e-3

    def __post_init__(self):
        for name in (
            "max_ar_order",
            "max_grid_harmonics",
            "band_smooth_bins",
            "smooth_bins",
            "min_band_bins",
        ):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 0:
                raise InvalidInput(f"NoisePolicy.{name} = {getattr(self, name)!r}: an integer >= 0")
        if not 0 < self.hum_alarm < 1 or not 0 < self.colour_fit_alpha < 1:
            raise InvalidInput("NoisePolicy.hum_alarm and colour_fit_alpha must lie in (0, 1)")
        if not self.signal_ratio > 0 or not self.hum_search_hz > 0:
            raise InvalidInput("NoisePolicy.signal_ratio and hum_search_hz must be > 0")
        if self.whiteness_lags <= self.max_ar_order:
            raise InvalidInput(
                f"NoisePolicy.whiteness_lags = {self.whiteness_lags!r} must exceed "
                f"max_ar_order = {self.max_ar_order!r} (the test's degrees of freedom)"
            )


#: The default policy.
NOISE_POLICY = NoisePolicy()
#: Kept names (earlier module constants; the policy's defaults).
MAINS_HZ = NOISE_POLICY.mains_hz
WHITENESS_LAGS = NOISE_POLICY.whiteness_lags


# --------------------------------------------------------------------------------------
# The AR part.
# --------------------------------------------------------------------------------------


def _reflection(a: Sequence[float]) -> list[float] | None:
    """Reflection (partial autocorrelation) coefficients $\\kappa_p, ..., \\kappa_1$ of
    the AR polynomial $x_t = \\sum a_j x_{t-j} + e_t$ (Durbin-Levinson step-down), or
    `None` where it is not stationary."""
    a = [float(v) for v in a]
    out = []
    while a:
        k = a[-1]
        if not abs(k) < 1:
            return None
        out.append(k)
        p = len(a)
        a = [(a[j] + k * a[p - 2 - j]) / (1 - k * k) for j in range(p - 1)]
    return out


def _step_up(kappa: Sequence[float]) -> np.ndarray:
    """AR coefficients from reflection coefficients $\\kappa_1, ..., \\kappa_p$."""
    a = np.zeros(0)
    for k in kappa:
        a = np.concatenate([a - k * a[::-1], [k]])
    return a


def _burg(x: np.ndarray, p_max: int) -> list[tuple[np.ndarray, float]]:
    """Burg's AR estimates of orders 0..`p_max`: `(a, innovation variance)` each
    (Burg 1975; stationary by construction)."""
    e = float(np.mean(x**2))
    a = np.zeros(0)
    out = [(a, e)]
    f, b = x[1:].copy(), x[:-1].copy()
    for _ in range(p_max):
        den = float(f @ f + b @ b)
        if f.size < 2 or den <= 0:
            break
        k = 2 * float(f @ b) / den
        a = np.concatenate([a - k * a[::-1], [k]])
        e *= 1 - k * k
        f, b = (f - k * b)[1:], (b - k * f)[:-1]
        out.append((a, e))
    return out


def _ar_by_bic(x: np.ndarray, p_max: int) -> tuple[np.ndarray, float]:
    """The AR model of `x` whose order minimises BIC, $N \\ln \\hat s_p^2 + p \\ln N$
    (Schwarz 1978), among Burg's fits of orders 0..`p_max`."""
    fits = _burg(x, p_max)
    n = x.size
    bics = [n * math.log(max(e, 1e-300)) + len(a) * math.log(n) for a, e in fits]
    return fits[int(np.argmin(bics))]


def _ar_response(a: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """$|A(e^{i\\omega})|^2$, $A(z) = 1 - \\sum_j a_j z^{-j}$."""
    if a.size == 0:
        return np.ones_like(omega)
    j = np.arange(1, a.size + 1)
    return np.abs(1 - np.exp(-1j * np.outer(omega, j)) @ a) ** 2


def _whittle_nll(p: np.ndarray, omega: np.ndarray, a: np.ndarray, s2: float) -> float:
    """Whittle's negative log-likelihood of periodogram ordinates `p` at `omega`
    (independent exponentials with means $S = s^2/|A|^2$)."""
    spec = s2 / _ar_response(a, omega)
    return float(np.sum(np.log(spec) + p / spec))


def _extend_band(
    pr: np.ndarray, band: np.ndarray, n: int, a: np.ndarray, s2: float, policy: NoisePolicy
) -> tuple[np.ndarray, float]:
    """A coloured noise band's AR model (`pr` the tapered periodogram of `n` samples)
    extended to the bins outside it that it
    describes: each round adds the out-of-band bins whose tapered periodogram lies
    within chance of the current model ($P/S$ below $-\\ln(\\alpha/M)$, $M$ the
    out-of-band bins, $\\alpha$ = `hum_alarm`) and refits Whittle's likelihood over
    every other bin of the union (the band's order, from the current model), until
    the set stops changing (at most `max_ar_order` + 1 rounds). A noise whose colour
    lives where the panel responds (AR(1) 0.95) is measured there; a misfit's excess
    power there is left out."""
    omega_all = 2 * math.pi * np.arange(pr.size) / n
    outside = ~band
    outside[0] = False
    threshold = -math.log(policy.hum_alarm / max(1, int(outside.sum())))
    use = band.copy()
    for _ in range(policy.max_ar_order + 1):
        spec = s2 / _ar_response(a, omega_all)
        new = band | (outside & (pr < threshold * spec))
        if np.array_equal(new, use):
            break
        use = new
        every = np.flatnonzero(use)[::2]
        a, s2 = _whittle_fit(pr[every], omega_all[every], policy.max_ar_order, start=a)
    return a, s2


def _minimum_phase(a: np.ndarray) -> np.ndarray:
    """The stationary AR polynomial with the same $|A(e^{i\\omega})|$ shape: roots
    outside the unit circle mirrored inside ($z \\to 1/\\bar z$, which scales
    $|A|^2$ by a constant), and kept within 0.999 of it."""
    if a.size == 0:
        return a
    roots = np.roots(np.concatenate([[1.0], -a]))
    out = np.abs(roots) > 1
    roots[out] = 1 / np.conj(roots[out])
    roots = roots * np.minimum(1.0, 0.999 / np.maximum(np.abs(roots), 1e-300))
    return -np.real(np.poly(roots))[1:]


def _whittle_fit(
    p: np.ndarray, omega: np.ndarray, p_max: int, start: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """The AR model, order by BIC, of Whittle's likelihood over ordinates `p` at
    `omega`, the level profiled out: BFGS on the coefficients with the analytic
    gradient, from white, then made stationary (`_minimum_phase`: over a part of the
    band the likelihood cannot tell a root from its mirror image). With `start`, only
    its order is fitted, from it. Returns `(a, s2)`."""
    m = p.size

    def profiled(a):
        z = np.exp(-1j * np.outer(omega, np.arange(1, a.size + 1)))
        big_a = 1 - z @ a
        g = np.abs(big_a) ** 2
        level = max(float(np.mean(p * g)), 1e-300)
        dg = -2 * np.real(np.conj(big_a)[:, None] * z)  # d g / d a_j
        value = m * math.log(level) - float(np.sum(np.log(g)))
        grad = m * (p @ dg) / (m * level) - np.sum(dg / g[:, None], axis=0)
        return value, grad

    if start is not None:
        res = scipy.optimize.minimize(profiled, start, jac=True, method="BFGS")
        a = _minimum_phase(np.asarray(res.x, float))
        return a, float(np.mean(p * _ar_response(a, omega)))
    best = (2 * profiled(np.zeros(0))[0], np.zeros(0))
    for order in range(1, p_max + 1):
        res = scipy.optimize.minimize(profiled, np.zeros(order), jac=True, method="BFGS")
        a = _minimum_phase(np.asarray(res.x, float))
        bic = 2 * profiled(a)[0] + order * math.log(m)
        if bic < best[0]:
            best = (bic, a)
    a = best[1]
    return a, float(np.mean(p * _ar_response(a, omega)))


# --------------------------------------------------------------------------------------
# Quantisation.
# --------------------------------------------------------------------------------------


def grid_step(y) -> float:
    """The step $q$ of the grid the samples `y` sit on, or 0 where they do not: $q$ the
    smallest gap between distinct values, every sample an integer multiple of it from
    the lowest (to 1e-6 of a step), and at most half the samples distinct (a grid the
    noise does not hide: an ADC whose step is not far below the noise)."""
    v = np.unique(np.asarray(y, dtype=float))
    if v.size < 2 or v.size > 0.5 * np.size(y):
        return 0.0
    q = float(np.min(np.diff(v)))
    k = (v - v[0]) / q
    if q <= 0 or np.max(np.abs(k - np.round(k))) > 1e-6:
        return 0.0
    return q


def _grid_bias(x: np.ndarray, m: np.ndarray, q: float, k_max: int) -> tuple[np.ndarray, int]:
    """The rounding bias $g(m)$ (module docstring, step 1) fitted to `x`, and its
    number of harmonics $K$ by BIC (white residual)."""
    n = x.size
    best = (n * math.log(max(float(x @ x) / n, 1e-300)), np.zeros(n), 0)
    for k in range(1, k_max + 1):
        ph = 2 * math.pi * np.outer(m / q, np.arange(1, k + 1))
        z = np.concatenate([np.cos(ph), np.sin(ph)], axis=1)
        coef, *_ = np.linalg.lstsq(z, x, rcond=None)
        fitted = z @ coef
        rss = float(np.sum((x - fitted) ** 2))
        bic = n * math.log(max(rss / n, 1e-300)) + 2 * k * math.log(n)
        if bic < best[0]:
            best = (bic, fitted, k)
    return best[1], best[2]


# --------------------------------------------------------------------------------------
# Mains hum.
# --------------------------------------------------------------------------------------


def _alias(f: float, fs: float) -> float:
    return abs(((f + fs / 2) % fs) - fs / 2)


def _running_median(p: np.ndarray, half: int) -> np.ndarray:
    return scipy.ndimage.median_filter(p, size=2 * half + 1, mode="reflect")


def _line_fit(x: np.ndarray, nu: float) -> tuple[np.ndarray, int]:
    r"""The least-squares sinusoid of `nu` cycles per sample fitted to `x`, and its
    number of regressors (2; 1 at exactly Nyquist, where the line is $c\,(-1)^t$)."""
    t = np.arange(x.size)
    if abs(nu - 0.5) < 1e-12:
        z = np.cos(math.pi * t)[:, None]
    else:
        z = np.stack([np.cos(2 * math.pi * nu * t), np.sin(2 * math.pi * nu * t)], axis=1)
    coef, *_ = np.linalg.lstsq(z, x, rcond=None)
    return z @ coef, z.shape[1]


def _dft_at(x: np.ndarray, nu: np.ndarray) -> np.ndarray:
    r"""$\sum_t x_t e^{-2\pi i \nu_k t}$ at each frequency `nu` (cycles per sample): a
    chirp-z transform (`scipy.signal.czt`, $O((N + M) \log)$) over the equally spaced
    run that `nu` starts with (the hum search's grid), direct sums for the rest (a
    Nyquist point appended to it)."""
    run = nu.size
    if nu.size > 2:
        step = nu[1] - nu[0]
        off = np.abs(np.diff(nu) - step) > 1e-9 * abs(step)
        run = int(np.argmax(off)) + 1 if off.any() else nu.size
    out = np.empty(nu.size, dtype=complex)
    if run > 2:
        w = np.exp(-2j * math.pi * (nu[1] - nu[0]))
        out[:run] = scipy.signal.czt(x * np.exp(-2j * math.pi * nu[0] * np.arange(x.size)), run, w)
    else:
        run = 0
    t = np.arange(x.size)
    for k in range(run, nu.size):
        out[k] = np.exp(-2j * math.pi * nu[k] * t) @ x
    return out


def _explained(x: np.ndarray, nu: np.ndarray) -> np.ndarray:
    r"""The sum of squares a least-squares sinusoid explains at each frequency `nu`
    (cycles per sample): the 2 x 2 normal equations, vectorised (1 x 1 at Nyquist).
    The projections $x \cdot \cos$, $x \cdot \sin$ from `_dft_at`; the Gram sums in
    closed form (Dirichlet's kernel at twice the frequency), directly where that
    frequency is within 1e-6 of a multiple of the sampling rate (the kernel's 0/0)."""
    n = x.size
    nu = np.asarray(nu, dtype=float)
    f = _dft_at(x, nu)
    xc, xs = f.real, -f.imag
    theta = 4 * math.pi * nu  # the Gram sums' frequency: cos^2 = (1 + cos 2wt) / 2
    half = np.sin(theta / 2)
    singular = np.abs(half) < 1e-6
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.exp(0.5j * theta * (n - 1)) * np.sin(n * theta / 2) / half
    t = np.arange(n)
    for k in np.flatnonzero(singular):
        g[k] = np.exp(1j * theta[k] * t).sum()
    cc, ss, cs = n / 2 + g.real / 2, n / 2 - g.real / 2, g.imag / 2
    for k in np.flatnonzero(np.abs(nu - 0.5) <= 1e-12):  # Nyquist: the sine is rounding
        c, s_ = np.cos(2 * math.pi * nu[k] * t), np.sin(2 * math.pi * nu[k] * t)
        cc[k], ss[k], cs[k] = c @ c, s_ @ s_, c @ s_
    det = cc * ss - cs**2
    # At Nyquist the sine is rounding noise: one regressor.
    two = (np.abs(nu - 0.5) > 1e-12) & (ss > 1e-9 * cc) & (det > 1e-9 * cc * ss)
    with np.errstate(divide="ignore", invalid="ignore"):
        full = (ss * xc**2 - 2 * cs * xc * xs + cc * xs**2) / det
    return np.where(two, full, xc**2 / cc)


#: Half-width, in bins, of the Hann taper's main lobe: a line's leakage beyond it is
#: under 1 % of its power (a property of the window, not a setting).
HANN_LOBE = 2


def _hum(x: np.ndarray, dt: float, policy: NoisePolicy):
    r"""The hum lines of `x` (module docstring, step 2): their sum (samples), bins,
    apparent frequencies (Hz).

    Each window's statistic is the least-squares line's explained sum of squares over
    the local level $S$, maximised over frequencies a tenth of a bin apart (and
    exactly Nyquist where the window reaches it): $\chi^2_2$ under the null ($\chi^2_1$
    at Nyquist). It is a line where its tail probability, Bonferroni-corrected over
    twice the bins searched (the maximum over a continuous frequency behaves as about
    twice as many independent ones), is below `hum_alarm`. The bin periodogram would
    miss a line at Nyquist on an odd number of samples: it falls half a bin beyond the
    last bin."""
    n = x.size
    k_max = n // 2
    # The local level from the Hann-tapered periodogram: a line's leakage stays
    # within its main lobe (the plain periodogram's decays as 1/k^2 and lifts the
    # median near a strong line, most at the record's ends: a line at Nyquist).
    tapered = _tapered(x)
    level = None  # the running median, made only for a window without flanks
    fs, df = 1.0 / dt, 1.0 / (n * dt)
    windows = []
    for f0 in policy.mains_hz:
        for h in policy.harmonics:
            fa = _alias(h * f0, fs)
            k0 = fa / df
            if k0 < 2:
                continue
            reach = max(2.0, policy.hum_search_hz * h / df)
            lo, hi = max(1.0, k0 - reach), min(n / 2, k0 + reach)
            if lo <= hi:
                windows.append((lo, hi))
    searched = len({k for lo, hi in windows for k in range(int(lo), int(math.ceil(hi)) + 1)})
    tests = 2 * max(1, searched)
    total = np.zeros(n)
    bins: set[int] = set()
    freqs = []
    for lo, hi in windows:
        grid = np.arange(lo, hi + 1e-9, 0.1)
        if hi >= n / 2 - 1e-9:
            grid = np.append(grid[grid < n / 2], n / 2)
        resid = x - total
        # One level for the window: the frequency is the one whose line explains most,
        # not the one beside the lowest level. The level is the noise's beside the
        # window, its 2 * smooth_bins bins either side past the line's main lobe
        # (`HANN_LOBE`): a running median at the line counts its own lobe, 5 of its 17
        # bins, and comes out about twice the noise's. A window with flanks of fewer
        # than `smooth_bins` bins in all (at a record's ends) keeps that median.
        past = int(math.ceil(hi)) + HANN_LOBE
        flank = np.r_[
            tapered[max(1, int(lo) - 2 * policy.smooth_bins) : max(1, int(lo) - HANN_LOBE + 1)],
            tapered[past : past + 2 * policy.smooth_bins],
        ]
        flanked = flank.size >= policy.smooth_bins
        if not flanked and level is None:
            level = _running_median(tapered, policy.smooth_bins) / math.log(2)
        s = (
            max(float(np.median(flank)) / math.log(2), 1e-300)
            if flanked
            else max(float(level[min(k_max, int(round((lo + hi) / 2)))]), 1e-300)
        )
        ss = _explained(resid, grid / n)
        nyquist = np.abs(grid - n / 2) < 1e-9
        stat = ss / s
        # Log tail probabilities (a strong line's underflow to 0 would tie).
        log_tails = np.where(
            nyquist, math.log(2) + scipy.special.log_ndtr(-np.sqrt(stat)), -stat / 2
        )
        pick = int(np.argmin(log_tails))
        if log_tails[pick] + math.log(tests) >= math.log(policy.hum_alarm):
            continue
        k = float(grid[pick])
        fitted, _ = _line_fit(resid, k / n)
        peak = min(k_max, int(round(k)))
        if peak in bins:
            continue
        total = total + fitted
        bins |= set(
            range(
                max(1, peak - policy.hum_half_width), min(k_max, peak + policy.hum_half_width) + 1
            )
        )
        freqs.append(float(k * df))
    return total, tuple(sorted(bins)), tuple(sorted({round(f, 6) for f in freqs}))


# --------------------------------------------------------------------------------------
# The block's noise model.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class BlockNoise:
    """The noise model of one block (one channel of one trace; module docstring).

    - `n`, `dt`: samples and step, s.
    - `ar`, `innovation`: the AR coefficients $a_1..a_p$ and innovation variance $s^2$
      (the block's units squared); `()`: white.
    - `hum_bins`: DFT bins (of `numpy.fft.rfft`) of the hum lines; `hum_hz`: their
      apparent frequencies; `hum_variance`: their power.
    - `grid`: the quantisation step $q$ (0: none); `grid_harmonics`: $K$;
      `grid_variance`: the rounding bias's power.
    - `deterministic`: the hum lines and rounding bias fitted to the residual
      (samples; `None`: none), subtracted before the AR part.
    """

    n: int
    dt: float
    ar: tuple[float, ...] = ()
    innovation: float = 0.0
    hum_bins: tuple[int, ...] = ()
    hum_hz: tuple[float, ...] = ()
    hum_variance: float = 0.0
    grid: float = 0.0
    grid_harmonics: int = 0
    grid_variance: float = 0.0
    deterministic: np.ndarray | None = dataclasses.field(default=None, compare=False, repr=False)

    @property
    def order(self) -> int:
        """$p$, the AR order."""
        return len(self.ar)

    @property
    def ar_variance(self) -> float:
        """The AR part's variance $s^2 / \\prod_j (1 - \\kappa_j^2)$."""
        kappa = _reflection(self.ar)
        if kappa is None:
            return math.inf
        return self.innovation / float(np.prod([1 - k * k for k in kappa]))

    @property
    def phi(self) -> float:
        """The AR part's lag-one autocorrelation ($\\kappa_1$; 0 when white)."""
        kappa = _reflection(self.ar)
        return float(kappa[-1]) if kappa else 0.0

    @property
    def variance(self) -> float:
        """The noise variance per sample: AR part, hum and rounding bias."""
        return self.ar_variance + self.hum_variance + self.grid_variance

    def spectrum(self) -> np.ndarray:
        """The AR part's spectrum at every rfft bin $k = 0 .. N/2$ (units of the
        periodogram $|\\mathrm{DFT}|^2/N$)."""
        w = 2 * math.pi * np.arange(self.n // 2 + 1) / self.n
        return self.innovation / _ar_response(np.asarray(self.ar, float), w)


def _tapered(x: np.ndarray) -> np.ndarray:
    """Hann-tapered periodogram, in the units of $|\\mathrm{DFT}|^2/N$ (its mean is the
    spectrum; a taper keeps a strong band's leakage out of its neighbours)."""
    w = scipy.signal.get_window("hann", x.size, fftbins=True)
    return np.abs(np.fft.rfft(x * w)) ** 2 / float(w @ w)


def estimate_noise(
    r,
    dt: float,
    mains: Sequence[float] | None = None,
    *,
    y=None,
    policy: NoisePolicy = NOISE_POLICY,
) -> BlockNoise:
    """The noise model (module docstring) of one block's residual `r` sampled at step
    `dt` s; `y`, the block's data, where known (quantisation and the noise band need
    it); `mains` replaces the policy's mains frequencies."""
    if mains is not None:
        policy = dataclasses.replace(policy, mains_hz=tuple(mains))
    x = np.asarray(r, dtype=float)
    n = x.size
    x = x - x.mean()
    if n < 8 or not np.any(x != 0):
        return BlockNoise(n=n, dt=float(dt), innovation=float(np.mean(x**2)))
    # ---- Quantisation.
    q, k_grid, bias = 0.0, 0, np.zeros(n)
    if y is not None:
        yy = np.asarray(y, dtype=float)
        q = grid_step(yy)
        if q > 0:
            bias, k_grid = _grid_bias(x, yy + np.asarray(r, float), q, policy.max_grid_harmonics)
    x1 = x - bias
    # ---- Mains hum.
    hum, hum_bins, hum_hz = _hum(x1, dt, policy)
    xc = x1 - hum
    deterministic = bias + hum
    # ---- Colour.
    a, s2 = _ar_by_bic(xc, policy.max_ar_order)
    if y is not None:
        pr = _tapered(xc)
        yy = np.asarray(y, float)
        m = yy + np.asarray(r, float)  # the model's output: noiseless
        size = 2 * policy.band_smooth_bins + 1
        smooth = scipy.ndimage.uniform_filter1d
        band = policy.signal_ratio * smooth(_tapered(m - m.mean()), size, mode="reflect") <= smooth(
            _tapered(yy - yy.mean()), size, mode="reflect"
        )
        # A line in the residual (a mode the model lacks) is not noise.
        level = _running_median(pr, policy.smooth_bins) / math.log(2)
        lines = pr > level * -math.log(policy.hum_alarm / max(1, int(band.sum())))
        band &= ~(smooth(lines.astype(float), size, mode="reflect") > 0)
        band[0] = False
        band[list(hum_bins)] = False
        ks = np.flatnonzero(band)
        if ks.size >= policy.min_band_bins:
            # Every other bin: nearly independent under the taper.
            every = ks[::2]
            pb, omega = pr[every], 2 * math.pi * every / n
            a_band, s2_band = _whittle_fit(pb, omega, policy.max_ar_order)
            lr = 2 * (_whittle_nll(pb, omega, a, s2) - _whittle_nll(pb, omega, a_band, s2_band))
            consistent = lr <= scipy.stats.chi2.isf(policy.colour_fit_alpha, a_band.size + 1)
            if a_band.size == 0 or a.size == 0:
                a, s2 = np.zeros(0), float(np.mean(pb))
            elif not consistent:
                a, s2 = _extend_band(pr, band, n, a_band, s2_band, policy)
    return BlockNoise(
        n=n,
        dt=float(dt),
        ar=tuple(float(v) for v in a),
        innovation=float(s2),
        hum_bins=hum_bins,
        hum_hz=hum_hz,
        hum_variance=float(np.mean(hum**2)),
        grid=q,
        grid_harmonics=k_grid,
        grid_variance=float(np.mean(bias**2)),
        deterministic=deterministic if np.any(deterministic != 0) else None,
    )


def noise_for_tests(
    r, dt: float, mains: Sequence[float] | None = None, *, policy: NoisePolicy = NOISE_POLICY
) -> BlockNoise:
    """The noise model the score tests whiten by: `estimate_noise`'s, with its colour
    kept only where it describes `r` (the residual whitened by it passes the
    Ljung-Box test, `policy.whiteness_lags` lags, at `policy.colour_fit_alpha`);
    otherwise white at the same variance, hum lines kept.

    Why: where a misfit dominates the residual at every frequency (an effect not yet
    in the model, against noise 0.5 % of the signal), the AR fit is the misfit's
    spectrum; whitening by it weights the tests towards high frequencies, where a
    broad low-frequency misfit is smallest, and ranks a high-frequency candidate
    first. Such a residual fails the whiteness test by many orders of magnitude;
    coloured noise the model describes passes it. The plain (white) test it falls
    back to is the one the loop used before coloured noise was modelled: its variance
    is the misfit's too, so it errs towards fewer rejections."""
    nm = estimate_noise(r, dt, mains, policy=policy)
    if nm.order == 0:
        return nm
    z = whitened_series(r, nm)
    lags = min(policy.whiteness_lags, max(nm.order + 1, z.size - 2))
    if whiteness_test(z, lags, n_params=nm.order).p_value >= policy.colour_fit_alpha:
        return nm
    return dataclasses.replace(nm, ar=(), innovation=nm.ar_variance)


def whiten(x: np.ndarray, noise: BlockNoise) -> np.ndarray:
    """Block rows `x` (`(N,)` or `(N, p)`) whitened by `noise` (module docstring): the
    orthonormal real DFT coefficients over $\\sqrt{S(\\omega_k)/\\bar S}$, hum bins
    dropped. Returns `(M,)` or `(M, p)`, $M = N - $ (the hum bins' coefficients)."""
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    xx = x[:, None] if single else x
    n = xx.shape[0]
    spec = noise.spectrum() / max(noise.ar_variance, 1e-300)
    spec = np.where(spec > 0, spec, np.inf)
    X = np.fft.rfft(xx, axis=0, norm="ortho") / np.sqrt(spec)[:, None]
    keep = np.ones(X.shape[0], bool)
    keep[list(noise.hum_bins)] = False
    parts = [X[:1].real]
    last = n // 2 if n % 2 == 0 else None
    interior = np.arange(1, X.shape[0])
    if last is not None:
        interior = interior[interior != last]
    interior = interior[keep[interior]]
    parts += [math.sqrt(2) * X[interior].real, math.sqrt(2) * X[interior].imag]
    if last is not None and keep[last]:
        parts.append(X[last : last + 1].real)
    out = np.concatenate(parts, axis=0)
    return out[:, 0] if single else out


def whitened_series(r, noise: BlockNoise) -> np.ndarray:
    """The block's innovations under its noise model: the residual (demeaned) less
    the hum lines and rounding bias, filtered by the AR polynomial $A(z)$ and scaled
    by $1/s$, its first $p$ samples dropped: white with unit variance under the
    model. `r` is the residual the model was estimated from."""
    x = np.asarray(r, dtype=float)
    x = x - x.mean()
    if noise.deterministic is not None:
        x = x - noise.deterministic
    a = np.asarray(noise.ar, float)
    e = scipy.signal.lfilter(np.concatenate([[1.0], -a]), [1.0], x)[a.size :]
    return e / math.sqrt(noise.innovation) if noise.innovation > 0 else e


@dataclasses.dataclass(frozen=True)
class Block:
    """One fitted channel of one trace: `experiment` (its index in the fit),
    `atmosphere`, `channel`, times `t`, measured `y`, residual `r` (model - data), and
    its `noise` model."""

    experiment: int
    label: str
    atmosphere: str
    channel: str
    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    noise: BlockNoise


#: Each fit result's blocks, made once: a result is immutable and its noise models take
#: about 0.1 s a channel, and the loop asks for them several times of one refit (its
#: effective sample size, its practical significance, the best refit so far, the
#: verdict). Held weakly: a result's entry goes with it.
_BLOCKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def blocks(result) -> list[Block]:
    """Every fitted (not held-out) channel of a trace fit, with its noise model (made
    once per result, `_BLOCKS`)."""
    try:
        made = _BLOCKS.get(result)
    except TypeError:  # an object that cannot be held weakly: made each time
        return _blocks(result)
    if made is None:
        made = tuple(_blocks(result))
        _BLOCKS[result] = made
    return list(made)


def _blocks(result) -> list[Block]:
    out = []
    for k, ef in enumerate(result.experiments):
        if ef.held_out or ef.model is None:
            continue
        t = np.asarray(ef.measured.t, dtype=float)
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        for c, y in ef.measured.channels.items():
            y = np.asarray(y, dtype=float)
            r = np.asarray(ef.model.channels[c], dtype=float) - y
            out.append(
                Block(
                    experiment=k,
                    label=str(getattr(ef.experiment, "label", k)),
                    atmosphere=str(getattr(ef.experiment, "atmosphere", "")),
                    channel=c,
                    t=t,
                    y=y,
                    r=r,
                    noise=estimate_noise(r, dt, y=y),
                )
            )
    return out


def noise_floor(result) -> float:
    r"""The section 9 error a perfect model would have against these noisy data,
    estimated from a fit's residual: $\sqrt{\mathrm{mean}_c\,\hat\sigma_c^2 / s_c^2}$,
    $s_c = \mathrm{rms}(y_c - \bar y_c)$, $\hat\sigma_c^2$ the noise variance of the
    block's noise model (AR part, mains hum and rounding bias; module docstring). A
    misfit's spectral lines leave it alone, and so does a misfit where the panel
    responds when the noise band is white; coloured noise, hum and quantisation are
    counted in full. NaN if a fitted experiment has no model trace."""
    ratios = []
    for ef in result.experiments:
        if ef.held_out:
            continue
        if ef.model is None:
            return math.nan
    for b in blocks(result):
        ratios.append(b.noise.variance / float(np.var(b.y)))
    return float(math.sqrt(np.mean(ratios))) if ratios else math.nan


@dataclasses.dataclass(frozen=True)
class Whiteness:
    """`whiteness`'s verdict: `white` (no block's whitened residual fails the
    Ljung-Box test at `alpha` / blocks), the `level` used, and per block
    `(label, channel, Q, p)`."""

    white: bool
    level: float
    blocks: tuple[tuple[str, str, float, float], ...]

    @property
    def failing(self) -> list[tuple[str, str, float, float]]:
        return [b for b in self.blocks if b[3] < self.level]


def whiteness(
    bs: Sequence[Block], alpha: float = 0.01, *, policy: NoisePolicy = NOISE_POLICY
) -> Whiteness:
    """Ljung-Box (`policy.whiteness_lags` lags, $h - p$ degrees of freedom for the
    block's AR order $p$) of each block's innovations (`whitened_series`), at `alpha`
    Bonferroni-corrected over the blocks."""
    level = alpha / max(1, len(bs))
    rows = []
    for b in bs:
        z = whitened_series(b.r, b.noise)
        p = b.noise.order
        lags = min(policy.whiteness_lags, max(p + 1, z.size - 2))
        w = whiteness_test(z, lags, n_params=p)
        rows.append((b.label, b.channel, float(w.statistic), float(w.p_value)))
    return Whiteness(white=all(p >= level for *_, p in rows), level=level, blocks=tuple(rows))


def describe_noise(bs: Sequence[Block]) -> dict:
    """The noise models as a JSON-ready record: per block its lag-one autocorrelation
    (`ar1`), AR coefficients (`ar`, their order by BIC), noise level (rms, in the
    channel's units), hum lines and their rms, and the quantisation step found
    (`grid`, 0: none) with the rounding bias's rms."""
    return {
        f"{b.label} {b.channel}": {
            "ar1": b.noise.phi,
            "ar": list(b.noise.ar),
            "noise_rms": math.sqrt(b.noise.variance),
            "hum_hz": list(b.noise.hum_hz),
            "hum_rms": math.sqrt(b.noise.hum_variance),
            "grid": b.noise.grid,
            "grid_bias_rms": math.sqrt(b.noise.grid_variance),
        }
        for b in bs
    }


__all__ = [
    "Block",
    "BlockNoise",
    "NOISE_POLICY",
    "NoisePolicy",
    "Whiteness",
    "blocks",
    "describe_noise",
    "estimate_noise",
    "grid_step",
    "noise_for_tests",
    "noise_floor",
    "whiten",
    "whitened_series",
    "whiteness",
]

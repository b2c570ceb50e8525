r"""The noise of a fit's residual: its spectrum, the noise floor, prewhitening and the
whiteness verdict, calibrated when the noise is coloured (AR(1)) or carries mains hum.

Each **block** is one channel of one fitted trace (uniform samples, $N$ of them,
step $\Delta t$). Its noise model, estimated from the residual $r$ alone:

- **Periodogram** $P_k = |\mathrm{DFT}(r - \bar r)_k|^2 / N$, $k = 1 .. \lfloor N/2
  \rfloor$. Stationary noise of spectrum $S$ gives $P_k \approx S(\omega_k)\,
  \mathrm{Exp}(1)$, whose median is $S \ln 2$.
- **Smooth part: AR(1)**, $S(\omega) = s^2 / (1 - 2\phi\cos\omega + \phi^2)$ (white at
  $\phi = 0$), fitted to the medians $m_b / \ln 2$ of `BANDS` equal bands of bins by
  least absolute deviations in $\log$ ($\phi$ on a grid, $\log s^2$ the median of the
  band offsets), then refined by Whittle's likelihood over the bins that fit calls
  noise (none `LINE_RATIO` times above it); $\phi = 0$ unless the likelihood ratio
  against white noise exceeds `COLOUR_LR` (1 %). A misfit sits in a few spectral
  lines (the modes) and the slew's lowest frequencies: a band's median ignores lines
  that fill less than half of it, and the absolute-deviation fit ignores a few bands
  that a broad misfit raises.
- **Mains hum**: at the aliases of 50 and 60 Hz and their 2nd and 3rd harmonics (a
  line sampled at rate $f_s$ appears at $|((f + f_s/2) \bmod f_s) - f_s/2|$), the
  largest bin within `HUM_SEARCH_HZ` (at least two bins) is a hum line if it exceeds
  the smooth level by more than chance over the bins searched allows
  ($P/S > -\ln(10^{-3}/M)$, $M$ bins); the line's bins (`HUM_HALF_WIDTH` either side)
  count as noise variance, $\frac1N \sum c_k (P_k - S_k)$ ($c_k = 2$, 1 at
  Nyquist), and are left out of every test. An alias below two bins (50 Hz sampled at
  50 Hz: a constant) is an offset, not hum, and is not looked for.

The block's noise variance is $s^2 / (1 - \phi^2)$ (the AR(1) spectrum's mean) plus the
hum's. **Noise floor** (`noise_floor`): $\sqrt{\mathrm{mean}_c\, \hat\sigma_c^2 /
\mathrm{var}(y_c)}$, the section 9 error a perfect model would have.

**Prewhitening** (`whiten`): the block's orthonormal real DFT coefficients, each
divided by $\sqrt{S(\omega_k)/\bar S}$ ($\bar S = s^2/(1 - \phi^2)$, so that the
block keeps its weight), the hum's bins dropped: generalised least squares in
Whittle's approximation. The score test run on whitened residuals and Jacobians is
calibrated for this noise (its statistic is $\chi^2$ under the null); where the noise
is white ($\phi = 0$, no hum) the transform is orthogonal and the test is exactly the
plain one.

**Limits.** Colour is estimated only from blocks of at least `MIN_COLOUR_BINS` bins,
and $\phi \le 0.9$: a residual dominated by a broad low-frequency misfit (a short
record, or a baseline far from the data) looks like strongly coloured noise, which
overstates the floor (the whiteness test still sees the misfit's lines). The score
tests therefore whiten by `noise_for_tests`, which keeps the colour only where it
describes the residual.

**Whiteness** (`whiteness`): the Ljung-Box test (20 lags) of each block's whitened
residual, brought back to the time domain, Bonferroni-corrected over blocks: coloured
noise and hum pass, a misfit's lines and trends do not.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import scipy.stats

from ._whiteness import whiteness_test

#: Bands of the periodogram whose medians the AR(1) spectrum is fitted to.
BANDS = 16
#: Grid of AR(1) coefficients tried.
PHI_GRID = np.round(np.arange(-0.9, 0.9 + 1e-9, 0.01), 2)
#: Blocks with fewer periodogram bins than this are taken as white (at their median
#: level): too few to tell colour from a misfit.
MIN_COLOUR_BINS = 64
#: A bin this many times the band fit's level is a line, left out of the likelihood
#: (a white bin exceeds it with probability $e^{-8} = 3 \times 10^{-4}$).
LINE_RATIO = 8.0
#: Colour is used only where Whittle's likelihood ratio of AR(1) against white noise
#: exceeds this (the chi-square(1) 1 % point): on white noise the whitening is then a
#: constant, and the tests are the plain ones.
COLOUR_LR = float(scipy.stats.chi2.isf(0.01, 1))
#: Mains frequencies (Hz) and harmonics looked for.
MAINS_HZ = (50.0, 60.0)
HARMONICS = (1, 2, 3)
#: Half-width of the search for a hum line around its alias, Hz (at least two bins).
HUM_SEARCH_HZ = 0.3
#: Bins either side of a hum line's peak that belong to it (a line between bins
#: leaks: 95 % of its power lies within 3 bins).
HUM_HALF_WIDTH = 3
#: False-alarm level of a hum line over the bins searched.
HUM_ALARM = 1e-3
#: Lags of the whiteness test.
WHITENESS_LAGS = 20
#: `noise_for_tests` keeps the colour only where the residual whitened by it passes
#: the whiteness test at this level: below it the spectrum estimated is a misfit's.
COLOUR_FIT_ALPHA = 1e-3


@dataclasses.dataclass(frozen=True)
class BlockNoise:
    """The noise model of one block (one channel of one trace).

    - `n`, `dt`: samples and step, s.
    - `phi`, `innovation`: the AR(1) coefficient and innovation variance $s^2$ (the
      block's units squared).
    - `hum_bins`: DFT bins (of `numpy.fft.rfft`) that are mains hum; `hum_hz`: the
      apparent frequencies of the lines found; `hum_variance`: their power.
    """

    n: int
    dt: float
    phi: float
    innovation: float
    hum_bins: tuple[int, ...] = ()
    hum_hz: tuple[float, ...] = ()
    hum_variance: float = 0.0

    @property
    def variance(self) -> float:
        """The noise variance per sample: AR(1) part plus hum."""
        return self.innovation / (1 - self.phi**2) + self.hum_variance

    def spectrum(self) -> np.ndarray:
        """The smooth (AR(1)) spectrum at every rfft bin $k = 0 .. N/2$."""
        w = 2 * math.pi * np.arange(self.n // 2 + 1) / self.n
        return self.innovation / (1 - 2 * self.phi * np.cos(w) + self.phi**2)


def _alias(f: float, fs: float) -> float:
    return abs(((f + fs / 2) % fs) - fs / 2)


def estimate_noise(r, dt: float, mains: Sequence[float] = MAINS_HZ) -> BlockNoise:
    """The noise model (module docstring) of one block's residual `r` sampled at step
    `dt` s. A block too short for bands (under 16 bins) is taken as white at its
    median level."""
    x = np.asarray(r, dtype=float)
    n = x.size
    x = x - x.mean()
    p = np.abs(np.fft.rfft(x)) ** 2 / n
    k_max = n // 2
    bins = np.arange(1, k_max + 1)
    pk = p[1:]
    if pk.size == 0 or not np.any(pk > 0):
        return BlockNoise(n=n, dt=float(dt), phi=0.0, innovation=0.0)
    omega = 2 * math.pi * bins / n
    n_bands = min(BANDS, pk.size // 8)
    if pk.size < MIN_COLOUR_BINS:
        phi, s2 = 0.0, float(np.median(pk)) / math.log(2)
    else:
        edges = np.linspace(0, pk.size, n_bands + 1).round().astype(int)
        med = np.array([np.median(pk[a:b]) for a, b in zip(edges[:-1], edges[1:], strict=True)])
        wb = np.array([np.mean(omega[a:b]) for a, b in zip(edges[:-1], edges[1:], strict=True)])
        logm = np.log(np.maximum(med, 1e-300) / math.log(2))
        g = np.log(1 - 2 * PHI_GRID[:, None] * np.cos(wb)[None, :] + PHI_GRID[:, None] ** 2)
        offsets = logm[None, :] + g  # log s^2 per band, per phi
        level = np.median(offsets, axis=1)
        loss = np.sum(np.abs(offsets - level[:, None]), axis=1)
        best = int(np.argmin(loss))
        phi, s2 = float(PHI_GRID[best]), float(math.exp(level[best]))
        # Whittle's likelihood on the bins the robust fit calls noise (no line above
        # `LINE_RATIO` times it): efficient where the band fit is robust.
        base = s2 / (1 - 2 * phi * np.cos(omega) + phi**2)
        use = pk / base < LINE_RATIO
        if np.count_nonzero(use) >= 16:
            gk = 1 - 2 * PHI_GRID[:, None] * np.cos(omega[use])[None, :] + PHI_GRID[:, None] ** 2
            scale = np.mean(pk[use][None, :] * gk, axis=1)
            nll = np.count_nonzero(use) * np.log(scale) - np.sum(np.log(gk), axis=1)
            best = int(np.argmin(nll))
            white = int(np.flatnonzero(PHI_GRID == 0)[0])
            if 2 * (nll[white] - nll[best]) < COLOUR_LR:
                best = white  # no evidence of colour: white, as the plain tests assume
            phi, s2 = float(PHI_GRID[best]), float(scale[best])
    smooth = s2 / (1 - 2 * phi * np.cos(omega) + phi**2)
    fs = 1.0 / dt
    df = fs / n
    reach = max(2, int(math.ceil(HUM_SEARCH_HZ / df)))
    windows = []
    for f0 in mains:
        for h in HARMONICS:
            fa = _alias(h * f0, fs)
            k0 = int(round(fa / df))
            if k0 < 2:
                continue
            lo, hi = max(1, k0 - reach), min(k_max, k0 + reach)
            if lo <= hi:
                windows.append((lo, hi))
    searched = len({k for lo, hi in windows for k in range(lo, hi + 1)})
    threshold = -math.log(HUM_ALARM / max(1, searched))
    hum_bins: set[int] = set()
    hum_hz = []
    for lo, hi in windows:
        ks = np.arange(lo, hi + 1)
        ratio = pk[ks - 1] / smooth[ks - 1]
        peak = int(ks[np.argmax(ratio)])
        if ratio.max() > threshold and peak not in hum_bins:
            line = set(range(max(1, peak - HUM_HALF_WIDTH), min(k_max, peak + HUM_HALF_WIDTH) + 1))
            hum_bins |= line
            hum_hz.append(peak * df)
    hum_var = 0.0
    for k in sorted(hum_bins):
        c = 1.0 if (n % 2 == 0 and k == k_max) else 2.0
        hum_var += c * (pk[k - 1] - smooth[k - 1]) / n
    return BlockNoise(
        n=n,
        dt=float(dt),
        phi=phi,
        innovation=s2,
        hum_bins=tuple(sorted(hum_bins)),
        hum_hz=tuple(sorted(set(round(f, 6) for f in hum_hz))),
        hum_variance=max(0.0, hum_var),
    )


def noise_for_tests(r, dt: float, mains: Sequence[float] = MAINS_HZ) -> BlockNoise:
    """The noise model the score tests whiten by: `estimate_noise`'s, with its colour
    kept only where it describes `r` (the residual whitened by it passes the
    Ljung-Box test, `WHITENESS_LAGS` lags, at `COLOUR_FIT_ALPHA`); otherwise white at
    the same variance, hum lines kept.

    Why: where a misfit dominates the residual at every frequency (an effect not yet
    in the model, against noise 0.5 % of the signal), the AR(1) fit is the misfit's
    spectrum, at the grid's edge; whitening by it weights the tests towards high
    frequencies, where a broad low-frequency misfit is smallest, and ranks a
    high-frequency candidate first. Such a residual fails the whiteness test by many
    orders of magnitude; coloured noise the model describes passes it (the level is
    far below the tests' alpha, so a coloured-noise block is taken as white in about
    one of 1000). The plain (white) test it falls back to is the one the loop used
    before coloured noise was modelled: its variance is the misfit's too, so it errs
    towards fewer rejections."""
    nm = estimate_noise(r, dt, mains)
    if nm.phi == 0.0:
        return nm
    if whiteness_test(whitened_series(r, nm), WHITENESS_LAGS).p_value >= COLOUR_FIT_ALPHA:
        return nm
    return dataclasses.replace(nm, phi=0.0, innovation=nm.innovation / (1 - nm.phi**2))


def whiten(x: np.ndarray, noise: BlockNoise) -> np.ndarray:
    """Block rows `x` (`(N,)` or `(N, p)`) whitened by `noise` (module docstring): the
    orthonormal real DFT coefficients over $\\sqrt{S(\\omega_k)}$, hum bins dropped.
    Returns `(M,)` or `(M, p)`, $M = N - $ (the hum bins' coefficients)."""
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    xx = x[:, None] if single else x
    n = xx.shape[0]
    spec = noise.spectrum() / max(noise.innovation / (1 - noise.phi**2), 1e-300)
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
    """The block's residual whitened and brought back to the time domain (hum bins
    zeroed), for time-domain tests: white with unit variance under the noise model."""
    x = np.asarray(r, dtype=float)
    spec = noise.spectrum()
    X = np.fft.rfft(x - x.mean()) / np.sqrt(np.where(spec > 0, spec, np.inf))
    X[list(noise.hum_bins)] = 0.0
    X[0] = 0.0
    return np.fft.irfft(X, n=x.size)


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


def blocks(result) -> list[Block]:
    """Every fitted (not held-out) channel of a trace fit, with its noise model."""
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
                    noise=estimate_noise(r, dt),
                )
            )
    return out


def noise_floor(result) -> float:
    r"""The section 9 error a perfect model would have against these noisy data,
    estimated from a fit's residual: $\sqrt{\mathrm{mean}_c\,\hat\sigma_c^2 / s_c^2}$,
    $s_c = \mathrm{rms}(y_c - \bar y_c)$, $\hat\sigma_c^2$ the noise variance of the
    block's noise model (AR(1) part plus mains hum; module docstring). A misfit's
    spectral lines and low frequencies leave it alone; coloured noise and hum are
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


def whiteness(bs: Sequence[Block], alpha: float = 0.01) -> Whiteness:
    """Ljung-Box (`WHITENESS_LAGS` lags) of each block's whitened residual
    (`whitened_series`), at `alpha` Bonferroni-corrected over the blocks."""
    level = alpha / max(1, len(bs))
    rows = []
    for b in bs:
        z = whitened_series(b.r, b.noise)
        lags = min(WHITENESS_LAGS, max(1, z.size - 2))
        w = whiteness_test(z, lags)
        rows.append((b.label, b.channel, float(w.statistic), float(w.p_value)))
    return Whiteness(white=all(p >= level for *_, p in rows), level=level, blocks=tuple(rows))


def describe_noise(bs: Sequence[Block]) -> dict:
    """The noise models as a JSON-ready record: per block its AR(1) coefficient, noise
    level (rms, in the channel's units) and hum lines."""
    return {
        f"{b.label} {b.channel}": {
            "ar1": b.noise.phi,
            "noise_rms": math.sqrt(b.noise.variance),
            "hum_hz": list(b.noise.hum_hz),
            "hum_rms": math.sqrt(b.noise.hum_variance),
        }
        for b in bs
    }


__all__ = [
    "Block",
    "BlockNoise",
    "Whiteness",
    "blocks",
    "describe_noise",
    "estimate_noise",
    "noise_floor",
    "whiten",
    "whitened_series",
    "whiteness",
]

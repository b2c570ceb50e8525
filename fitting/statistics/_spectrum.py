r"""At which frequencies is a residual structured? Its Welch power spectrum and the
dominant peaks.

**References.** Welch (1967), "The use of fast Fourier transform for the estimation of
power spectra".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jslew import InvalidInput

from ._signal import _as_signal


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
        raise InvalidInput(f"dt = {dt!r} must be finite and > 0")
    n = x.size
    if nperseg is None:
        nperseg = n // 2 if n >= 128 else n
    if int(nperseg) != nperseg or not 4 <= nperseg <= n:
        raise InvalidInput(f"nperseg = {nperseg!r} must be an integer in [4, {n}]")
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
        raise InvalidInput(f"n_peaks = {n_peaks!r} must be >= 1 and half_width >= 0")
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

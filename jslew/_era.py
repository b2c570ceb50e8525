r"""Eigensystem Realization Algorithm (ERA) for multi-output free-decay data.

A self-contained numpy implementation of the Eigensystem Realization Algorithm of
Juang & Pappa (1985), "An eigensystem realization algorithm for modal parameter
identification and model reduction", *J. Guidance, Control, and Dynamics* 8(5),
620-627, with the accuracy indicators of Pappa, Elliott & Schenk (1993), "A
consistent-mode indicator for the eigensystem realization algorithm", *J.
Guidance, Control, and Dynamics* 16(5), 852-858 (NASA TM-107607).

The data are a free response $y_k = C A^k x_0$, $k = 0, \dots, T-1$, of $m$
outputs sampled at a uniform interval $\Delta t$ (for example the strain and hub
angle channels after a slew, once the command has died away). The free response
plays the role of the Markov parameters of a system with a single "input" (the
initial state $x_0$), so the block Hankel matrices have one column per time
shift:

$$H(k) = \begin{bmatrix}
y_k & y_{k+1} & \cdots & y_{k+c-1} \\
y_{k+1} & y_{k+2} & \cdots & y_{k+c} \\
\vdots & & & \vdots \\
y_{k+r-1} & y_{k+r} & \cdots & y_{k+r+c-2}
\end{bmatrix} \in \mathbb{R}^{rm \times c},$$

with $r$ block rows (`rows`) and $c$ columns (`cols`); $H_0 = H(0)$ and the
shifted $H_1 = H(1)$. With the SVD $H_0 = U \Sigma V^T$ truncated to order $n$,
the realisation is (Juang & Pappa 1985)

$$A = \Sigma_n^{-1/2} U_n^T H_1 V_n \Sigma_n^{-1/2}, \qquad
C = \text{first } m \text{ rows of } U_n \Sigma_n^{1/2}, \qquad
x_0 = \text{first column of } \Sigma_n^{1/2} V_n^T.$$

The eigenvalues $z_j$ of $A$ give the continuous eigenvalues
$\lambda_j = \log(z_j)/\Delta t$, the undamped natural frequency
$|\lambda_j|/2\pi$ and the damping ratio $-\operatorname{Re}\lambda_j/|\lambda_j|$.

Nothing here imports jax or the rest of `jslew`.
"""

from __future__ import annotations

import math
import numbers
import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ._atomic import atomic_path
from ._exceptions import InvalidInput
from ._traces import MAX_ABS_VALUE

__all__ = [
    "DEFAULT_CMI_THRESHOLD",
    "HANKEL_MAX_BYTES",
    "EraMode",
    "EraResult",
    "StabilisationOrder",
    "choose_order",
    "era",
    "free_decay_window",
    "largest_hankel",
    "plot_stabilisation",
    "stabilisation",
]

#: Default consistent-mode-indicator threshold (in %) above which a mode is flagged
#: `is_structural`. Pappa et al. (1993) accept modes whose CMI is "high", and
#: show that noise (computational) modes score low; 50 % sits between the two
#: populations with margin. On the 3-mode, 4-output, 40 dB SNR decay of
#: `tests/test_era.py` (20 noise seeds, orders 20-40) the structural modes score
#: above 98 % and no noise mode exceeds 30 %.
DEFAULT_CMI_THRESHOLD = 50.0

#: A singular value of $H_0$ counts as signal when it exceeds this multiple of
#: the noise floor (the median of the singular values beyond `max_order`). For a
#: Hankel matrix of white noise with the default sizes ($rm \ll c$) the largest
#: singular value stays within about 2x that median (about 3.5x for a square
#: Hankel matrix, where the stabilisation step of `choose_order` has to absorb
#: the extra noise states).
DEFAULT_NOISE_FACTOR = 3.0

#: The memory cap of [`largest_hankel`][]: $H_0$, of `rows * m` by `cols` float64
#: entries, at most this many bytes (512 MiB). With $H_1$ and the SVD's factors the
#: peak is about four times that.
HANKEL_MAX_BYTES = 512 * 2**20

# The phase error at which an element's EMAC contribution falls to zero
# (Pappa et al. 1993: 45 degrees).
_EMAC_PHASE_LIMIT = math.pi / 4
# The time-span term of the default `rows` stops growing at this many Hankel rows
# (rows * m), which bounds the cost of the SVD of H0 for long records.
_MAX_AUTO_ROWS = 1000
# Damping-ratio floor (as a fraction) in the relative damping-stability test, so
# that a mode with (near) zero damping can still be called stable.
_DAMP_FLOOR = 1e-3


# --------------------------------------------------------------------------- #
# Results
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class EraMode:
    r"""One identified mode (a complex-conjugate pair folded to one entry, or a real
    pole).

    **Fields:**

    - `frequency_hz`: undamped natural frequency $|\lambda|/2\pi$ in Hz.
    - `damping_pct`: damping ratio $-100\,\operatorname{Re}\lambda/|\lambda|$ in %
      (100 for a decaying real pole, negative for a growing pole; 0 when
      $\lambda = 0$).
    - `shape`: complex mode shape at the $m$ sensors, $C\psi$ (with $\psi$ the
      eigenvector of $A$), divided by its largest-magnitude element, so that
      element is exactly $1$.
    - `amplitude`: initial modal amplitude at the reference sensor (the one where
      `shape` is 1), at the first sample of the window: the mode contributes
      about `amplitude * |shape[i]| * exp(Re(eigenvalue) t) *
      cos(Im(eigenvalue) t + phase_rad + angle(shape[i]))` to output $i$ (for a
      real pole the cosine is $\pm 1$).
    - `phase_rad`: initial phase of that contribution (0 or $\pi$ for a real
      pole).
    - `eigenvalue`: continuous eigenvalue $\lambda = \log(z)/\Delta t$ in 1/s
      (the member with positive imaginary part, for a pair).
    - `emac`: extended modal amplitude coherence, $\mathrm{EMAC} =
      \mathrm{EMAC}_\text{out} \cdot \mathrm{EMAC}_\text{in}$, in $[0, 1]$.
    - `emac_out`: output EMAC (temporal consistency of the observability matrix).
    - `emac_in`: input EMAC (temporal consistency of the modal amplitude history).
    - `mac`: modal amplitude coherence of Juang & Pappa (1985), in $[0, 1]$.
    - `mpc`: modal phase collinearity, in $[0, 1]$ (1 for a single output).
    - `cmi`: consistent-mode indicator $100 \cdot \mathrm{EMAC} \cdot
      \mathrm{MPC}$ in %.
    - `is_structural`: `cmi >= cmi_threshold` (default
      [`DEFAULT_CMI_THRESHOLD`][] = 50 %).
    - `msv`: modal singular value (Juang 1994, *Applied System Identification*, eq.
      5.50) $\sqrt{\|\phi\|\,|b|\,\sum_{k=0}^{T-2}|z|^k}$, $b$ the modal initial
      state, divided by the largest over the modes and real poles of the
      realisation: each mode's share of the response, in $(0, 1]$ (as
      `pyyeti.era.ERA`'s MSV, there normalised over its pairs).
    """

    frequency_hz: float
    damping_pct: float
    shape: np.ndarray
    amplitude: float
    emac: float
    mpc: float
    cmi: float
    is_structural: bool
    phase_rad: float = 0.0
    eigenvalue: complex = 0j
    emac_out: float = 0.0
    emac_in: float = 0.0
    mac: float = 0.0
    msv: float = 0.0


@dataclass(frozen=True)
class EraResult:
    r"""The output of [`era`][].

    **Fields:**

    - `modes`: the oscillatory modes (complex pairs), sorted by frequency.
    - `real_poles`: the real poles (one state each; $z < 0$ gives a pole at the
      Nyquist frequency, reported here too), sorted by frequency.
    - `order`: the realised state dimension $n$.
    - `singular_values`: all singular values of $H_0$, largest first.
    - `dt`: the sampling interval.
    - `rows`, `cols`: block rows and columns of the Hankel matrices.
    - `order_reason`: how `order` was obtained (given, or the rule of
      [`choose_order`][] that fixed it).
    - `a`, `c`, `x0`: the realised discrete model $y_k \approx C A^k x_0$
      (state dimension `order`).
    """

    modes: list[EraMode]
    real_poles: list[EraMode]
    order: int
    singular_values: np.ndarray
    dt: float
    rows: int
    cols: int
    order_reason: str = ""
    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    c: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)
    x0: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def structural_modes(self) -> list[EraMode]:
        """The modes flagged `is_structural`, sorted by frequency."""
        return [md for md in self.modes if md.is_structural]

    def table(self) -> list[dict]:
        """A summary of the oscillatory modes, one row per mode.

        **Returns:**

        A list of dicts with keys `mode` (1-based index in order of frequency),
        `frequency_hz`, `damping_pct`, `emac`, `mpc`, `cmi`, `msv`,
        `is_structural`, sorted by frequency.
        """
        ordered = sorted(self.modes, key=lambda md: md.frequency_hz)
        return [
            {
                "mode": i + 1,
                "frequency_hz": float(md.frequency_hz),
                "damping_pct": float(md.damping_pct),
                "emac": float(md.emac),
                "mpc": float(md.mpc),
                "cmi": float(md.cmi),
                "msv": float(md.msv),
                "is_structural": bool(md.is_structural),
            }
            for i, md in enumerate(ordered)
        ]

    def predict(self, n_samples: int) -> np.ndarray:
        """The realised model's free response.

        **Arguments:**

        - `n_samples`: number of samples $K$.

        **Returns:**

        An array of shape `(n_samples, m)`: $y_k = C A^k x_0$, $k = 0..K-1$, the
        reconstruction of the window that was identified (all modes, structural
        or not).
        """
        n_samples = _check_int("n_samples", n_samples, 1, "a positive sample count")
        out = np.empty((n_samples, self.c.shape[0]))
        x = np.array(self.x0, dtype=float)
        for k in range(n_samples):
            out[k] = self.c @ x
            x = self.a @ x
        return out


@dataclass(frozen=True)
class StabilisationOrder:
    """The modes identified at one order of a stabilisation run.

    **Fields:**

    - `order`: model order $n$.
    - `modes`: the oscillatory modes, sorted by frequency.
    - `real_poles`: the real poles (not tested for stability).
    - `freq_stable`: per mode, whether the previous order in the sequence has a
      mode within `freq_tol` (relative) in frequency.
    - `damp_stable`: per mode, whether in addition that nearest-frequency mode has
      a damping ratio within `damp_tol` (relative) of this one.
    """

    order: int
    modes: list[EraMode]
    real_poles: list[EraMode]
    freq_stable: list[bool]
    damp_stable: list[bool]

    @property
    def stable(self) -> list[bool]:
        """Per mode: stable in both frequency and damping."""
        return [f and d for f, d in zip(self.freq_stable, self.damp_stable, strict=True)]


# --------------------------------------------------------------------------- #
# Input checks
# --------------------------------------------------------------------------- #


def _check_int(name: str, value, minimum: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InvalidInput(f"{name} must be an integer ({what}); got {value!r}")
    value = int(value)
    if value < minimum:
        raise InvalidInput(f"{name} must be >= {minimum} ({what}); got {value}")
    return value


def _check_dt(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
        raise InvalidInput(f"dt must be a real number (the sampling interval); got {dt!r}")
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise InvalidInput(f"dt must be finite and > 0 (the sampling interval); got {dt}")
    return dt


def uniform_dt(t: np.ndarray, what: str, *, steps: str = "the time steps") -> float:
    """The sampling interval of the times `t` (their median step), or a `ValueError`
    naming `what` (a file, a function) and `steps` when the steps are not all equal
    to it within 1e-6 relative: ERA needs uniformly sampled data."""
    diffs = np.diff(t)
    dt = float(np.median(diffs))
    if not np.all(np.abs(diffs - dt) <= 1e-6 * max(dt, 1e-300)):
        raise InvalidInput(
            f"{what}: ERA needs uniformly sampled data; {steps} range from "
            f"{diffs.min():.6g} to {diffs.max():.6g} s"
        )
    return dt


def _check_outputs(y) -> np.ndarray:
    arr = np.asarray(y)
    if np.iscomplexobj(arr):
        raise InvalidInput("y must be real-valued (measured outputs); got complex data")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"y must be a numeric array of shape (T, m); {err}") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise InvalidInput(
            f"y must have shape (T, m) (samples by outputs) or (T,); got shape {arr.shape}"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InvalidInput(f"y must have at least one sample and one output; got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        first = int(np.argwhere(bad)[0, 0])
        raise InvalidInput(
            f"y contains NaN or inf ({int(bad.sum())} entries, first at sample "
            f"{first}); ERA needs finite samples: cut the window or fill the gaps"
        )
    big = np.abs(arr) >= MAX_ABS_VALUE
    if big.any():
        first = int(np.argwhere(big)[0, 0])
        raise InvalidInput(
            f"y must be finite and below {MAX_ABS_VALUE:g} in magnitude; sample {first} "
            f"holds {arr[first][big[first]][0]!r}"
        )
    if np.all(np.ptp(arr, axis=0) == 0):
        raise InvalidInput(
            "y is constant in every output: a constant signal has no dynamics to "
            "identify (remove the offset only if something decays)"
        )
    return arr


def _hankel_sizes(
    T: int,
    m: int,
    n_req: int,
    rows: int | None,
    cols: int | None,
    *,
    clip: bool,
) -> tuple[int, int, int]:
    r"""Block rows, columns and the usable maximum order.

    Defaults: `rows = max(2, ceil(4 n / m), min(ceil(T / 50), 1000 // m))` (so
    that $rm \ge 4n$ and the block rows span 2 % of the record, up to a Hankel
    matrix of 1000 rows), capped at `T // 2` (or `T - cols`); `cols = T - rows`
    (every sample used). When `clip`
    (automatic order), the maximum order is reduced to what the window supports,
    $\min(n, rm, c)$.
    """
    if rows is not None:
        rows = _check_int("rows", rows, 1, "block rows of the Hankel matrix")
    if cols is not None:
        cols = _check_int("cols", cols, 1, "columns of the Hankel matrix")
    if rows is None:
        rows = max(2, math.ceil(4 * n_req / m), min(math.ceil(T / 50), _MAX_AUTO_ROWS // m))
        rows = min(rows, T // 2 if cols is None else T - cols)
        rows = max(rows, 1)
    if cols is None:
        cols = max(T - rows, 1)
    if rows + cols > T:
        raise InvalidInput(
            f"window too short: need rows + cols <= T (H1 uses samples up to index "
            f"rows + cols - 1); got rows={rows}, cols={cols}, T={T}"
        )
    if clip:
        n_max = min(n_req, rows * m, cols)
        if n_max < 2:
            raise InvalidInput(
                f"window too short: the largest usable order min(max_order, rows*m, "
                f"cols) = {n_max} is < 2 (T={T}, m={m}, rows={rows}, cols={cols})"
            )
        return rows, cols, n_max
    need = math.ceil(n_req / m) + n_req
    if rows * m < n_req:
        raise InvalidInput(
            f"window too short for order={n_req}: need rows*m >= order (H0 has "
            f"rows*m = {rows}*{m} = {rows * m} rows); with T={T} samples at least "
            f"ceil(order/m) + order = {need} are needed"
        )
    if cols < n_req:
        raise InvalidInput(
            f"window too short for order={n_req}: need cols >= order (H0 has "
            f"cols={cols} columns); with T={T} samples at least ceil(order/m) + "
            f"order = {need} are needed"
        )
    return rows, cols, n_req


# --------------------------------------------------------------------------- #
# Core
# --------------------------------------------------------------------------- #


def _element_emac(identified: np.ndarray, predicted: np.ndarray, weights: np.ndarray) -> float:
    r"""Weighted mean of the element EMAC (Pappa et al. 1993).

    Per element: magnitude ratio $R = \min(|a|/|b|, |b|/|a|)$ times the phase
    weight $W = \max(0, 1 - |\angle a - \angle b| / (\pi/4))$.
    """
    with np.errstate(all="ignore"):
        ai = np.abs(identified)
        ap = np.abs(predicted)
        ok = (ai > 0) & (ap > 0) & np.isfinite(ai) & np.isfinite(ap)
        ratio = np.where(ok, np.minimum(ai, ap) / np.where(ok, np.maximum(ai, ap), 1), 0.0)
        dphi = np.abs(np.angle(identified * np.conj(predicted)))
        w_phase = np.clip(1.0 - dphi / _EMAC_PHASE_LIMIT, 0.0, 1.0)
        e = np.where(ok, ratio * w_phase, 0.0)
        w = np.where(np.isfinite(weights), weights, 0.0)
        total = w.sum()
        if not (np.isfinite(total) and total > 0):
            return 0.0
        return float(np.clip((w * e).sum() / total, 0.0, 1.0))


class _Realiser:
    """Hankel matrices and their SVD, computed once, realised at any order
    `<= n_max`."""

    def __init__(self, y: np.ndarray, dt: float, rows: int, cols: int, n_max: int):
        m = y.shape[1]
        self.m, self.dt, self.rows, self.cols, self.n_max = m, dt, rows, cols, n_max
        self.T = y.shape[0]
        idx = np.arange(rows)[:, None] + np.arange(cols)[None, :]
        h0 = y[idx].transpose(0, 2, 1).reshape(rows * m, cols)
        h1 = y[idx + 1].transpose(0, 2, 1).reshape(rows * m, cols)
        u, s, vt = np.linalg.svd(h0, full_matrices=False)
        self.s = s
        self.u = u[:, :n_max]
        self.vt = vt[:n_max]
        # U_N^T H1 V_N once; the order-n realisation uses its leading n x n block.
        self.w = self.u.T @ h1 @ self.vt.T

    # -- singular-value order ------------------------------------------------ #
    def sv_order(self, noise_factor: float) -> tuple[int, str]:
        s, n_max = self.s, self.n_max
        floor = float(np.median(s[n_max:])) if s.size > n_max else float(s[-1])
        thresh = noise_factor * floor
        n_sig = int(np.sum(s[:n_max] > thresh))
        if n_sig == 0:
            return 2, (
                f"no singular value above {noise_factor:g} x noise floor {floor:.3g}; n_sv = 2"
            )
        with np.errstate(divide="ignore"):
            nxt = np.append(s[1:], 0.0)[:n_sig]
            gaps = np.log(s[:n_sig]) - np.log(np.maximum(nxt, np.finfo(float).tiny))
        n_sv = max(int(np.argmax(gaps)) + 1, 2)
        return n_sv, (
            f"{n_sig} singular values above {noise_factor:g} x noise floor "
            f"{floor:.3g} (median of s[{n_max}:]); largest log gap after s_{n_sv} "
            f"-> n_sv = {n_sv}"
        )

    # -- realisation and modal quantities ------------------------------------ #
    def realise(self, n: int, cmi_threshold: float):
        s_n = self.s[:n]
        if not s_n[-1] > 0:
            raise InvalidInput(
                f"order={n} exceeds the numerical rank of H0 ({int(np.sum(self.s > 0))}"
                f" non-zero singular values)"
            )
        sq = np.sqrt(s_n)
        a = self.w[:n, :n] / sq[:, None] / sq[None, :]
        p = self.u[:, :n] * sq  # observability, (rows*m, n)
        q = sq[:, None] * self.vt[:n]  # controllability, (n, cols)
        c = p[: self.m]
        x0 = q[:, 0].copy()
        z, psi = np.linalg.eig(a)
        p_modal = p @ psi
        q_modal = np.linalg.solve(psi, q)
        found: list[tuple[EraMode, float, bool]] = []
        for j in range(n):
            zj = z[j]
            if zj.imag < 0:
                continue  # the conjugate of a pair member kept below
            is_pair = bool(zj.imag > 0)
            md = self._mode(zj, p_modal[:, j], q_modal[j], is_pair, cmi_threshold)
            found.append((md, self._log_msv(zj, p_modal[: self.m, j], q_modal[j, 0]), is_pair))
        finite = [v for _, v, _ in found if np.isfinite(v)]
        top = max(finite) if finite else 0.0
        modes: list[EraMode] = []
        reals: list[EraMode] = []
        for md, log_msv, is_pair in found:
            msv = float(np.exp(log_msv - top)) if np.isfinite(log_msv) else 0.0
            (modes if is_pair else reals).append(replace(md, msv=msv))
        modes.sort(key=lambda md: md.frequency_hz)
        reals.sort(key=lambda md: md.frequency_hz)
        return modes, reals, a, c, x0

    def _log_msv(self, z, phi, b) -> float:
        r"""$\log$ of the modal singular value before normalisation (see
        [`EraMode`][]), with the geometric sum $\sum_{k=0}^{T-2}|z|^k$ in closed
        form."""
        r, count = float(abs(z)), self.T - 1
        c_norm, b_abs = float(np.linalg.norm(phi)), float(abs(b))
        if not (c_norm > 0 and b_abs > 0 and r > 0):
            return -math.inf
        if math.isclose(r, 1.0, rel_tol=1e-12):
            log_sum = math.log(count)
        elif r < 1:
            log_sum = math.log1p(-(r**count)) - math.log1p(-r)
        else:
            log_sum = count * math.log(r) + math.log1p(-(r**-count)) - math.log(r - 1)
        return 0.5 * (math.log(c_norm) + math.log(b_abs) + log_sum)

    def _mode(self, z, obs_col, q_hat, is_pair, cmi_threshold) -> EraMode:
        m, rows, cols, dt = self.m, self.rows, self.cols, self.dt
        if abs(z) < 1e-300:
            z = complex(1e-300)
        logz = np.log(complex(z))
        lam = logz / dt
        wn = abs(lam)
        freq = wn / (2 * math.pi)
        damp = -100.0 * lam.real / wn if wn > 0 else 0.0
        phi = obs_col[:m]
        ref = int(np.argmax(np.abs(phi)))
        if np.abs(phi[ref]) == 0:
            shape = np.zeros(m, dtype=complex)
        else:
            shape = phi / phi[ref]
        # MPC (Pappa et al. 1993): |phi^T phi|^2 / (phi^H phi)^2, which equals
        # ((l1 - l2)/(l1 + l2))^2 for the eigenvalues of [[Sxx, Sxy], [Sxy, Syy]].
        nrm2 = float(np.vdot(phi, phi).real)
        mpc = min(1.0, float(abs(np.dot(phi, phi)) ** 2 / nrm2**2)) if nrm2 > 0 else 0.0
        if not is_pair or m == 1:  # a real or a scalar shape is collinear
            mpc = 1.0 if nrm2 > 0 else 0.0
        # Modal amplitude history q_hat[k] vs the ideal b z^k. g is z^k scaled so
        # that max_k |g_k| = 1 (no overflow for growing noise modes).
        k = np.arange(cols)
        shift = max(0.0, (cols - 1) * logz.real)
        with np.errstate(all="ignore"):
            g = np.exp(k * logz - shift)
            gg = float(np.vdot(g, g).real)
            gq = np.vdot(g, q_hat)
            qq = float(np.vdot(q_hat, q_hat).real)
            b_scaled = gq / gg if gg > 0 else 0.0
            ideal = b_scaled * g
            mac = min(1.0, abs(gq) / math.sqrt(gg * qq)) if gg > 0 and qq > 0 else 0.0
            # Input EMAC: element EMAC over the whole history, weighted by the
            # ideal's energy |b z^k|^2 (the final column alone is below the noise
            # floor for a mode that has decayed within the window).
            emac_in = _element_emac(q_hat, ideal, np.abs(ideal) ** 2)
            # Output EMAC: final block row of the observability matrix vs the first
            # block row propagated rows - 1 steps, weighted by |phi|^2.
            predicted = phi * np.exp((rows - 1) * logz)
            final = obs_col[(rows - 1) * m : rows * m]
            emac_out = _element_emac(final, predicted, np.abs(phi) ** 2)
            b0 = complex(b_scaled) * math.exp(-shift) if shift < 700 else 0j
        emac = emac_out * emac_in
        cmi = 100.0 * emac * mpc
        a0 = complex(phi[ref]) * b0
        amplitude = (2.0 if is_pair else 1.0) * abs(a0)
        phase = float(np.angle(a0)) if abs(a0) > 0 else 0.0
        if not is_pair:
            shape = shape.real.astype(float) + 0j
        return EraMode(
            frequency_hz=float(freq),
            damping_pct=float(damp),
            shape=shape,
            amplitude=float(amplitude) if math.isfinite(amplitude) else 0.0,
            emac=float(emac),
            mpc=float(mpc),
            cmi=float(cmi),
            is_structural=bool(cmi >= cmi_threshold),
            phase_rad=phase,
            eigenvalue=complex(lam),
            emac_out=float(emac_out),
            emac_in=float(emac_in),
            mac=float(mac),
        )


def _stability_flags(
    prev: list[EraMode] | None, modes: list[EraMode], freq_tol: float, damp_tol: float
):
    freq_ok: list[bool] = []
    damp_ok: list[bool] = []
    for md in modes:
        if not prev:
            freq_ok.append(False)
            damp_ok.append(False)
            continue
        best = min(prev, key=lambda p: abs(p.frequency_hz - md.frequency_hz))
        f_ref = max(abs(best.frequency_hz), np.finfo(float).tiny)
        fs = abs(md.frequency_hz - best.frequency_hz) <= freq_tol * f_ref
        d_ref = max(abs(best.damping_pct) / 100.0, _DAMP_FLOOR)
        ds = fs and abs(md.damping_pct - best.damping_pct) / 100.0 <= damp_tol * d_ref
        freq_ok.append(bool(fs))
        damp_ok.append(bool(ds))
    return freq_ok, damp_ok


def _run_orders(
    real: _Realiser,
    orders: Sequence[int],
    freq_tol: float,
    damp_tol: float,
    cmi_threshold: float,
) -> list[StabilisationOrder]:
    out: list[StabilisationOrder] = []
    prev: list[EraMode] | None = None
    for n in orders:
        modes, reals, *_ = real.realise(n, cmi_threshold)
        fs, ds = _stability_flags(prev, modes, freq_tol, damp_tol)
        out.append(StabilisationOrder(n, modes, reals, fs, ds))
        prev = modes
    return out


def _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor=None) -> None:
    for name, val in (("freq_tol", freq_tol), ("damp_tol", damp_tol)):
        if not (isinstance(val, numbers.Real) and math.isfinite(val) and val > 0):
            raise InvalidInput(f"{name} must be a finite relative tolerance > 0; got {val!r}")
    if not (isinstance(cmi_threshold, numbers.Real) and 0 <= cmi_threshold <= 100):
        raise InvalidInput(f"cmi_threshold must be a percentage in [0, 100]; got {cmi_threshold!r}")
    if noise_factor is not None and not (
        isinstance(noise_factor, numbers.Real) and math.isfinite(noise_factor) and noise_factor >= 1
    ):
        raise InvalidInput(f"noise_factor must be a finite number >= 1; got {noise_factor!r}")


def _choose(
    real: _Realiser,
    freq_tol: float,
    damp_tol: float,
    cmi_threshold: float,
    noise_factor: float,
) -> tuple[int, str]:
    n_max = real.n_max
    n_sv, sv_reason = real.sv_order(noise_factor)
    n_sv = min(n_sv, n_max)
    start = n_sv - 2 if n_sv - 2 >= 2 else n_sv
    orders = list(range(start, n_max + 1, 2))
    if len(orders) < 2:
        return n_sv, f"{sv_reason}; only one order <= max_order={n_max}: order = n_sv"
    stab = _run_orders(real, orders, freq_tol, damp_tol, cmi_threshold)
    for prev_entry, entry in zip(stab[:-1], stab[1:], strict=True):
        if entry.order < n_sv:
            continue
        idx = [i for i, md in enumerate(entry.modes) if md.is_structural]
        if idx and all(entry.stable[i] for i in idx):
            return entry.order, (
                f"{sv_reason}; lowest order n >= n_sv (step 2) whose {len(idx)} "
                f"structural mode(s) (CMI >= {cmi_threshold:g} %) all match order "
                f"{prev_entry.order} within freq_tol={freq_tol:g} and "
                f"damp_tol={damp_tol:g}: order = {entry.order}"
            )
    return n_sv, (
        f"{sv_reason}; no order in {orders[1]}..{orders[-1]} had all structural "
        f"modes stable: fell back to order = n_sv = {n_sv}"
    )


# --------------------------------------------------------------------------- #
# Public API
# --------------------------------------------------------------------------- #


def largest_hankel(T: int, m: int, *, max_bytes: int = HANKEL_MAX_BYTES) -> tuple[int, int]:
    r"""The largest block Hankel matrix a window allows within a memory cap.

    `rows = T // 2` block rows and `cols = T - rows` columns use every sample (as
    `pyyeti.era.ERA` does by default); where $H_0$ (`rows * m` by `cols` float64
    entries) would exceed `max_bytes`, both shrink by the same factor. Long block rows
    let the slowest mode's decay show in each column, which its damping needs
    ([`era`][]'s `rows`).

    **Arguments:**

    - `T`: samples in the window, at least 3.
    - `m`: outputs, at least 1.
    - `max_bytes`: the cap on $H_0$'s size, bytes (default [`HANKEL_MAX_BYTES`][]).

    **Returns:** `(rows, cols)`, with `rows + cols <= T`.
    """
    T = _check_int("T", T, 3, "samples in the window")
    m = _check_int("m", m, 1, "outputs")
    max_bytes = _check_int("max_bytes", max_bytes, 8 * m * 4, "the memory cap on H0, bytes")
    rows = T // 2
    cols = T - rows
    entries = max_bytes // 8
    if rows * m * cols > entries:
        shrink = math.sqrt(entries / (rows * m * cols))
        rows = max(2, int(rows * shrink))
        cols = max(2, min(T - rows, int(cols * shrink)))
    return rows, cols


def choose_order(
    y,
    dt: float,
    *,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
    noise_factor: float = DEFAULT_NOISE_FACTOR,
) -> int:
    r"""Pick the ERA model order for a free-decay record; the rule [`era`][] uses
    when `order=None`.

    The rule, in two steps:

    1. **Singular values.** $N = \min(\text{max\_order}, rm, c)$. The noise
       floor is the median of the singular values $\sigma_{N+1}, \sigma_{N+2},
       \dots$ of $H_0$ that no admissible model uses ($\sigma_{\min}$ if there
       are none). Among the $\sigma_k$, $k \le N$, above `noise_factor` times the
       floor, $n_\text{sv}$ is the $k$ after which the log singular values drop
       most, $\arg\max_k \log(\sigma_k/\sigma_{k+1})$ (at least 2; 2 when none
       is above the floor).
    2. **Stability.** Orders $n_\text{sv} - 2, n_\text{sv}, n_\text{sv} + 2,
       \dots \le N$ are realised from the same SVD (the first is left out when
       it is below 2). The chosen order is the lowest $n \ge n_\text{sv}$ in this
       list at which there is at least one structural mode (CMI at least
       `cmi_threshold`) and every structural mode is stable in both frequency and
       damping against the previous order in the list, as in [`stabilisation`][].
       When no order qualifies, $n_\text{sv}$ is returned.

    Step 2 usually settles one or two pairs above $n_\text{sv}$: the order at
    which a new mode first appears never counts as stable, and the slight
    overspecification absorbs part of the noise into computational modes, which
    the CMI then rejects.

    **Arguments:**

    - `y`, `dt`, `rows`, `cols`, `max_order`: as for [`era`][].
    - `freq_tol`, `damp_tol`: relative stability tolerances, as for
      [`stabilisation`][].
    - `cmi_threshold`: CMI in % at or above which a mode is structural.
    - `noise_factor`: multiple of the noise floor a singular value must exceed.

    **Returns:**

    The order, an integer $\ge 2$.
    """
    return _prepare_and_choose(
        y, dt, rows, cols, max_order, freq_tol, damp_tol, cmi_threshold, noise_factor
    )[0]


def _prepare_and_choose(
    y, dt, rows, cols, max_order, freq_tol, damp_tol, cmi_threshold, noise_factor
):
    arr = _check_outputs(y)
    dt = _check_dt(dt)
    max_order = _check_int("max_order", max_order, 2, "the largest order tried")
    _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor)
    T, m = arr.shape
    rows, cols, n_max = _hankel_sizes(T, m, max_order, rows, cols, clip=True)
    real = _Realiser(arr, dt, rows, cols, n_max)
    order, reason = _choose(real, freq_tol, damp_tol, cmi_threshold, noise_factor)
    return order, reason, real


def era(
    y,
    dt: float,
    *,
    order: int | None = None,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    noise_factor: float = DEFAULT_NOISE_FACTOR,
) -> EraResult:
    r"""Identify modes from a multi-output free decay with the Eigensystem
    Realization Algorithm (Juang & Pappa 1985).

    The block Hankel matrices $H_0 = H(0)$ and $H_1 = H(1)$ are built from the
    samples themselves (see the module docstring), $H_0 = U\Sigma V^T$, and the
    order-$n$ realisation is $A = \Sigma_n^{-1/2} U_n^T H_1 V_n \Sigma_n^{-1/2}$,
    $C = [U_n \Sigma_n^{1/2}]_{1:m}$. Each eigenvalue $z$ of $A$ gives
    $\lambda = \log(z)/\Delta t$; a complex pair is reported once (the member
    with $\operatorname{Im} z > 0$), a real eigenvalue as a real pole.

    Accuracy indicators (Pappa, Elliott & Schenk 1993), per mode with
    eigenvector $\psi$ and mode shape $\phi = C\psi$:

    - **MPC**: $|\phi^T\phi|^2 / (\phi^H\phi)^2$, 1 when all sensors move in
      phase (a real normal mode), 0 for a travelling-wave-like shape.
    - **EMAC** $= \mathrm{EMAC}_\text{out} \cdot \mathrm{EMAC}_\text{in}$.
      $\mathrm{EMAC}_\text{out}$ compares the final block row of the modal
      observability matrix $U_n\Sigma_n^{1/2}\psi$ with the first block row
      propagated, $\phi z^{r-1}$; $\mathrm{EMAC}_\text{in}$ compares the
      identified modal amplitude history $\hat q_k$ (row of
      $\Psi^{-1}\Sigma_n^{1/2}V_n^T$) with its least-squares ideal $b z^k$ at
      every column $k$, weighted by $|b z^k|^2$. Each element scores
      $\min(|a|/|b|, |b|/|a|)\cdot\max(0, 1 - |\Delta\angle|/45^\circ)$, and
      the elements are averaged with the weights given ($|\phi_i|^2$ for the
      output EMAC). With a single free-decay "input" Pappa's final-column
      comparison would sit below the noise floor for any mode that has decayed
      within the window, hence the energy weighting.
    - **MAC** (modal amplitude coherence, Juang & Pappa 1985):
      $|\bar q^H \hat q| / (\|\bar q\|\,\|\hat q\|)$, $\bar q_k = b z^k$,
      reported alongside (not part of the CMI).
    - **CMI** $= 100\cdot\mathrm{EMAC}\cdot\mathrm{MPC}$ in %; `is_structural`
      is $\mathrm{CMI} \ge$ `cmi_threshold`.

    **Arguments:**

    - `y`: outputs, shape `(T, m)` (or `(T,)` for one output), sampled at `dt`,
      starting at the beginning of the free decay (see [`free_decay_window`][]).
      Remove a non-zero settled offset first, or it appears as a real pole at
      $\lambda \approx 0$.
    - `dt`: sampling interval in s, > 0.
    - `order`: model order $n \ge 2$ (twice the number of oscillatory modes,
      plus one per real pole). `None` (default): chosen by [`choose_order`][].
    - `rows`: block rows $r$. Default $\max(2, \lceil 4N/m \rceil,
      \min(\lceil T/50 \rceil, \lfloor 1000/m \rfloor))$, $N$ the order (or
      `max_order`), at most `T // 2`: at least four Hankel rows per state, and
      block rows spanning 2 % of the record. The block rows must span a fair
      fraction of the slowest period for its damping to come out accurately
      (with 20 s at 1 kHz and 40 dB SNR, 40 block rows give a 0.38 Hz mode's
      damping 28 % off, 250 under 1 %); for a heavily oversampled record,
      low-pass filter and decimate first, or pass a larger `rows`:
      [`largest_hankel`][] gives the largest the window allows within a memory
      cap (`jslew era`'s default).
    - `cols`: columns $c$. Default `T - rows` (all samples used).
    - `max_order`: the largest order [`choose_order`][] considers (reduced to
      $\min(\text{max\_order}, rm, c)$ when the window is short).
    - `cmi_threshold`: CMI in % at or above which a mode is flagged
      `is_structural` (default 50).
    - `freq_tol`, `damp_tol`, `noise_factor`: passed to [`choose_order`][] when
      `order=None`.

    **Returns:**

    An [`EraResult`][].

    **Raises:**

    `ValueError` for NaN/inf or a constant `y`, `dt <= 0`, `order < 2`, a window
    too short for the order ($r + c \le T$, $rm \ge n$ and $c \ge n$ are needed),
    or an order beyond the numerical rank of $H_0$.
    """
    arr = _check_outputs(y)
    dt = _check_dt(dt)
    _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor)
    T, m = arr.shape
    if order is None:
        order, reason, real = _prepare_and_choose(
            arr,
            dt,
            rows,
            cols,
            max_order,
            freq_tol,
            damp_tol,
            cmi_threshold,
            noise_factor,
        )
    else:
        order = _check_int(
            "order", order, 2, "the model order; an oscillatory mode needs two states"
        )
        rows, cols, n_max = _hankel_sizes(T, m, order, rows, cols, clip=False)
        real = _Realiser(arr, dt, rows, cols, n_max)
        reason = "given"
    modes, reals, a, c, x0 = real.realise(order, cmi_threshold)
    return EraResult(
        modes=modes,
        real_poles=reals,
        order=order,
        singular_values=real.s.copy(),
        dt=dt,
        rows=real.rows,
        cols=real.cols,
        order_reason=reason,
        a=a,
        c=c,
        x0=x0,
    )


def stabilisation(
    y,
    dt: float,
    orders: Sequence[int],
    *,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    rows: int | None = None,
    cols: int | None = None,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
) -> list[StabilisationOrder]:
    r"""ERA at a sequence of orders, with the flags of a stabilisation diagram.

    One SVD of $H_0$ (sized for `max(orders)`) serves every order. A mode at order
    `orders[i]` is *frequency-stable* when the mode of `orders[i-1]` nearest in
    frequency is within `freq_tol` relative, $|f - f'| \le$ `freq_tol`$\,f'$,
    and *damping-stable* when in addition $|\zeta - \zeta'| \le$
    `damp_tol`$\,\max(\zeta', 0.001)$. Modes at the first order are all new.
    Real poles are listed but not flagged.

    **Arguments:**

    - `y`, `dt`, `rows`, `cols`, `cmi_threshold`: as for [`era`][] (the default
      `rows` is sized for `max(orders)`).
    - `orders`: the orders to realise, each $\ge 2$, in the sequence to compare
      (usually increasing, e.g. `range(2, 41, 2)`).
    - `freq_tol`: relative frequency tolerance (default 1 %).
    - `damp_tol`: relative damping tolerance (default 5 %).

    **Returns:**

    A list of [`StabilisationOrder`][], one per entry of `orders`.
    """
    arr = _check_outputs(y)
    dt = _check_dt(dt)
    _check_tols(freq_tol, damp_tol, cmi_threshold)
    orders = [
        _check_int("orders", n, 2, "each order; an oscillatory mode needs two states")
        for n in orders
    ]
    if not orders:
        raise InvalidInput("orders must contain at least one order")
    T, m = arr.shape
    rows, cols, n_max = _hankel_sizes(T, m, max(orders), rows, cols, clip=False)
    real = _Realiser(arr, dt, rows, cols, n_max)
    return _run_orders(real, orders, freq_tol, damp_tol, cmi_threshold)


def free_decay_window(
    t,
    signal,
    command=None,
    *,
    threshold: float = 0.02,
    end_fraction: float | None = None,
) -> tuple[float, float, str]:
    r"""Find the free decay in a slew record.

    Rule for the start:

    - with `command` (e.g. the armature voltage $e_a$): the first sample after the
      last one at which $|e_a| >$ `threshold` $\cdot \max|e_a|$, i.e. the time
      from which the command stays below that fraction of its peak to the end of
      the record;
    - without it (or when it is identically zero): the peak of the signal
      envelope, the sample where $|s - s_\infty|$ is largest, $s_\infty$ the
      median of the last 10 % of the record (each channel scaled by its own
      maximum deviation, the largest over channels taken).

    The end is the last sample unless `end_fraction` is given: then it is the last
    sample at which the envelope still exceeds `end_fraction` times its value at
    the start.

    **Arguments:**

    - `t`: sample times, shape `(T,)`, strictly increasing.
    - `signal`: the measured response, shape `(T,)` or `(T, k)`.
    - `command`: optional command signal, shape `(T,)`.
    - `threshold`: fraction of the command peak, in $(0, 1)$ (default 2 %).
    - `end_fraction`: optional fraction in $(0, 1)$ for trimming a noise tail.

    **Returns:**

    `(t_start, t_end, reason)`: the window in the units of `t`, and a sentence
    saying which rule fixed it.
    """
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 4:
        raise InvalidInput(
            f"t must be a 1-D array of at least 4 sample times; got shape {tt.shape}"
        )
    if not np.all(np.isfinite(tt)) or not np.all(np.diff(tt) > 0):
        raise InvalidInput("t must be finite and strictly increasing")
    sig = np.asarray(signal, dtype=float)
    if sig.ndim == 1:
        sig = sig[:, None]
    if sig.ndim != 2 or sig.shape[0] != tt.size:
        raise InvalidInput(
            f"signal must have shape (T,) or (T, k) with T = len(t) = "
            f"{tt.size}; got shape {np.shape(signal)}"
        )
    if not np.all(np.isfinite(sig)):
        raise InvalidInput("signal contains NaN or inf")
    if not (isinstance(threshold, numbers.Real) and 0 < threshold < 1):
        raise InvalidInput(f"threshold must be a fraction in (0, 1); got {threshold!r}")
    if end_fraction is not None and not (
        isinstance(end_fraction, numbers.Real) and 0 < end_fraction < 1
    ):
        raise InvalidInput(
            f"end_fraction must be a fraction in (0, 1) or None; got {end_fraction!r}"
        )
    T = tt.size
    tail = sig[-max(1, T // 10) :]
    dev = np.abs(sig - np.median(tail, axis=0))
    dmax = dev.max(axis=0)
    scaled = np.where(dmax > 0, dev / np.where(dmax > 0, dmax, 1.0), 0.0)
    env = scaled.max(axis=1)

    i0: int | None = None
    reason = ""
    if command is not None:
        cmd = np.asarray(command, dtype=float)
        if cmd.shape != (T,):
            raise InvalidInput(f"command must have shape (T,) = ({T},); got shape {cmd.shape}")
        if not np.all(np.isfinite(cmd)):
            raise InvalidInput("command contains NaN or inf")
        mag = np.abs(cmd)
        peak = float(mag.max())
        if peak > 0:
            above = np.flatnonzero(mag > threshold * peak)
            last = int(above[-1])
            if last >= T - 2:
                raise InvalidInput(
                    f"no free decay: the command |e| is above {threshold:g} x its "
                    f"peak ({peak:.3g}) until the end of the record (t={tt[last]:.6g})"
                )
            i0 = last + 1
            reason = (
                f"command |e| stays below {threshold:g} x its peak {peak:.3g} from "
                f"t={tt[i0]:.6g} on (last exceedance at t={tt[last]:.6g})"
            )
        else:
            reason = "command is identically zero; "
    if i0 is None:
        if not np.any(env > 0):
            raise InvalidInput("signal is constant: there is no decay to find")
        i0 = int(np.argmax(env))
        if i0 >= T - 2:
            raise InvalidInput("no free decay: the signal envelope peaks at the end of the record")
        reason += (
            f"no command used: started at the peak of the signal envelope "
            f"(largest |signal - settled value|) at t={tt[i0]:.6g}"
        )
    i1 = T - 1
    end_reason = "ends at the end of the record"
    if end_fraction is not None:
        ref = env[i0]
        if ref > 0:
            keep = np.flatnonzero(env[i0:] > end_fraction * ref)
            i1 = max(i0 + int(keep[-1]), i0 + 1) if keep.size else i0 + 1
            end_reason = (
                f"ends at t={tt[i1]:.6g}, the last sample where the envelope exceeds "
                f"{end_fraction:g} x its value at the start"
            )
    return float(tt[i0]), float(tt[i1]), f"{reason}; {end_reason}"


def plot_stabilisation(
    result_list: Sequence[StabilisationOrder],
    path,
    *,
    max_freq_hz: float | None = None,
    title: str | None = None,
) -> str:
    """Draw a stabilisation diagram (frequency against order) to a PNG file.

    Markers: `o` a new mode (not frequency-stable), `+` stable in frequency,
    filled triangle stable in frequency and damping; modes flagged
    non-structural are drawn faint. The file is written atomically (a temporary
    file in the same folder, then `os.replace`), with the Agg backend, without
    touching pyplot's global state.

    **Arguments:**

    - `result_list`: the output of [`stabilisation`][].
    - `path`: the PNG file to write.
    - `max_freq_hz`: optional upper limit of the frequency axis.
    - `title`: optional title.

    **Returns:**

    `path`, as a string.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = os.fspath(path)
    entries = list(result_list)
    if not entries:
        raise InvalidInput("result_list is empty: run stabilisation() first")
    fig = Figure(figsize=(8, 5.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    styles = {
        "new": dict(marker="o", facecolors="none", edgecolors="tab:gray", s=22),
        "freq": dict(marker="+", c="tab:blue", s=40),
        "both": dict(marker="^", c="tab:red", s=30),
    }
    labels = {
        "new": "new",
        "freq": "stable frequency",
        "both": "stable frequency + damping",
    }
    pts: dict[tuple[str, bool], list[tuple[float, int]]] = {}
    for entry in entries:
        for md, fs, st in zip(entry.modes, entry.freq_stable, entry.stable, strict=True):
            kind = "both" if st else ("freq" if fs else "new")
            pts.setdefault((kind, md.is_structural), []).append((md.frequency_hz, entry.order))
    for kind in ("new", "freq", "both"):
        for structural in (True, False):
            xy = pts.get((kind, structural))
            if not xy:
                continue
            x, yv = zip(*xy, strict=True)
            lab = labels[kind] + ("" if structural else " (non-structural)")
            ax.scatter(x, yv, alpha=1.0 if structural else 0.25, label=lab, **styles[kind])
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    if max_freq_hz is not None:
        ax.set_xlim(0, max_freq_hz)
    else:
        ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title("\n".join(textwrap.wrap(title, 70)), fontsize=10)
    if pts:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    return path

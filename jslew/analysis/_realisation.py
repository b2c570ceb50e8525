r"""ERA's realisation of a multi-output free decay, and its accuracy indicators.

The Eigensystem Realization Algorithm of Juang & Pappa (1985), "An eigensystem
realization algorithm for modal parameter identification and model reduction", *J.
Guidance, Control, and Dynamics* 8(5), 620-627, with the accuracy indicators of Pappa,
Elliott & Schenk (1993), "A consistent-mode indicator for the eigensystem realization
algorithm", *J. Guidance, Control, and Dynamics* 16(5), 852-858 (NASA TM-107607).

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

Here: the results (`EraMode`, `EraResult`), the checks of the data and of the Hankel
sizes, and `_Realiser`, which computes $H_0$'s SVD once and realises any order up
to its maximum with each mode's indicators. The order is chosen in
`jslew.analysis._stabilisation`; `jslew.analysis._era.era` puts the two together.
numpy only: nothing here imports jax.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from .._exceptions import InvalidInput
from ..io._traces import MAX_ABS_VALUE

#: Default consistent-mode-indicator threshold (in %) above which a mode is flagged
#: `is_structural`. Pappa et al. (1993) accept modes whose CMI is "high", and
#: show that noise (computational) modes score low; 50 % sits between the two
#: populations with margin (`tests/test_era.py` checks the separation on a 3-mode,
#: 40 dB SNR decay).
DEFAULT_CMI_THRESHOLD = 50.0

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
      [`DEFAULT_CMI_THRESHOLD`][] = 50 %), the mode not growing, and for a pair
      at least two periods in the window ([`era`][]'s rule; `_Realiser.realise`
      sets the CMI part alone).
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

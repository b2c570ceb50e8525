r"""Linear models equivalent to the quadratic air drag for the motion of a simulated
slew: a linear drag $c_k(x)\,v$ per span station, one model per mode (the
`equivalent_linearisation` figures of `jslew.table3`).

On a span station the air sees the velocity $v(x, t) = U(x, t) + V_k(x,
t)\cos\varphi_k + \dots$: a slowly varying part $U$ (the hub's creep towards the
target: the closed loop's real poles) and the modal oscillations, whose velocity
amplitudes $V_k = 2|z_k(t)|\,|\psi_k(x)|$ come from projecting the simulated state
onto the linear modes ($z_k$ by the left eigenvectors, $\psi_k(x)$ the mode's
drag-velocity shape). The describing function of $F(v) = C_1 v|v|$ for mode 1 is the
fundamental of $F$ over one cycle,

$$N_1 = \frac{C_1}{\pi V_1}\int_0^{2\pi} F(U + V_1\cos\varphi)\cos\varphi\,d\varphi
= C_1 V_1\,g(U/V_1),$$

with $g(0) = 8/(3\pi)$ (the classical $\tfrac{8}{3\pi}C_1 V$ for harmonic motion)
and $g(u) = 2|u|$ for $|u| \ge 1$ (the slope $2C_1|U|$ of the drag of the mean
flow). Modes 2 and 3 are barely excited: they see the slope of the drag about the
motion mode 1 and the hub impose, $N_k = 2C_1\langle|U + V_1\cos\varphi|\rangle$.
Each $N_k(x, t)$ is averaged over the identification window with the weight
$|z_k(t)|^2$ (the mode's energy), which makes the linear damper $c_k(x)$ dissipate
from mode $k$ the energy the describing function does over the window
(energy-equivalent). $c_1$ and the mode shapes are iterated to a fixed point (the
projection uses the linearised model's own eigenvectors); mode $k$'s figures are
the eigenvalues of the model with the linear drag $c_k(x)$ added.

The slow part $U$ is kept because it matters: with `output_feedback` the hub's creep
moves the tip about as fast as mode 1's vibration when the strain peaks, and more
than half of the first mode's raise in damping from vacuum to air comes from the
mean flow (`harmonic_only`, $U = 0$, gives the rest; figures in `docs/table3.md`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._exceptions import InvalidInput
from ..model._model import SlewModel, assemble
from ..model._modes import mode_shapes
from ..model._quadrature import drag_rule
from ..solve._status import OK, STATUS
from ._linear import state_matrix


def _g_harmonic(u: np.ndarray) -> np.ndarray:
    r"""$g(u) = \frac1\pi\int_0^{2\pi}(u + \cos\varphi)|u + \cos\varphi|\cos\varphi\,d\varphi$.

    With $\varphi_0 = \arccos(-u)$ and $F(\varphi) = u^2\sin\varphi + u(\varphi +
    \sin\varphi\cos\varphi) + \sin\varphi - \sin^3\varphi/3$:
    $g = \frac2\pi(2F(\varphi_0) - u\pi)$ for $|u| < 1$, $2|u|$ otherwise.
    """
    a = np.abs(np.asarray(u, dtype=float))
    inside = a < 1
    ai = np.where(inside, a, 0.0)
    p0 = np.arccos(-ai)
    s, c = np.sin(p0), np.cos(p0)
    f = ai**2 * s + ai * (p0 + s * c) + s - s**3 / 3
    return np.where(inside, (2 / np.pi) * (2 * f - ai * np.pi), 2 * a)


def _h_slope(u: np.ndarray) -> np.ndarray:
    r"""$h(u) = \frac1\pi\int_0^{2\pi}|u + \cos\varphi|\,d\varphi$: the mean slope
    $2\langle|u + \cos\varphi|\rangle$ of $v|v|$ over a cycle ($4/\pi$ at 0)."""
    a = np.abs(np.asarray(u, dtype=float))
    inside = a < 1
    ai = np.where(inside, a, 0.0)
    p0 = np.arccos(-ai)
    return np.where(inside, (2 / np.pi) * (2 * (ai * p0 + np.sin(p0)) - ai * np.pi), 2 * a)


def _scaled(fn, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """$V\\,fn(U/V)$, with its limit $2|U|$ at $V = 0$."""
    pos = V > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = V * fn(np.where(pos, U / np.where(pos, V, 1.0), 0.0))
    return np.where(pos, out, 2 * np.abs(U))


@dataclasses.dataclass(frozen=True)
class EquivalentLinearisation:
    r"""The result of [`equivalent_linearisation`][].

    **Fields:**

    - `modes`: per mode $k$, `(frequency_hz, damping_pct)` of the linear model with
      the drag $c_k(x)$.
    - `harmonic_only`: the same with mode 1's describing function at $U = 0$
      (the oscillation alone, $\tfrac{8}{3\pi}C_1 V_1$; modes 2-3 then use the
      slope $\tfrac{4}{\pi}C_1 V_1$).
    - `x`: the span stations, m.
    - `c`: $c_k(x)$, N s/m^2 per metre of span, shape `(n, Q)`.
    - `tip_amplitude`: mode 1's velocity amplitude $V_1(l)$ at the window start, m/s.
    - `tip_bias`: the slow velocity $U(l)$ at the window start, m/s.
    - `amplitude_ratio`: per mode, $\max_x V_k / \max_x V_1$ at the window start.
    - `iterations`: fixed-point iterations of $c_1$ and the mode shapes.
    - `converged`: whether the fixed point met `tol` within `max_iter`.
    - `window`: `(t_start, t_end)`, s.
    """

    modes: list[tuple[float, float]]
    harmonic_only: list[tuple[float, float]]
    x: np.ndarray
    c: np.ndarray
    tip_amplitude: float
    tip_bias: float
    amplitude_ratio: list[float]
    iterations: int
    converged: bool
    window: tuple[float, float]


def _flat_states(states) -> np.ndarray:
    return np.asarray(jax.vmap(lambda y: ravel_pytree(y)[0])(states))


def _oscillatory(lam: np.ndarray) -> list[int]:
    idx = [k for k in range(lam.size) if lam[k].imag > 1e-9 * max(1.0, abs(lam[k]))]
    return sorted(idx, key=lambda k: abs(lam[k]))


def _freq_damp(z: complex) -> tuple[float, float]:
    return float(abs(z) / (2 * np.pi)), float(-100 * z.real / abs(z))


def equivalent_linearisation(
    model: SlewModel,
    sim,
    *,
    t_start: float,
    t_end: float | None = None,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> EquivalentLinearisation:
    """Linear models equivalent to the quadratic air drag for the motion of a
    simulated slew (module docstring): the describing function of $C_1 v|v|$ with
    the slow hub motion $U$ and mode 1's amplitude $V_1$, averaged over the window
    with each mode's energy as the weight.

    **Arguments:**

    - `model`: the (air) model simulated, without effects; `full` drag uses the
      true $v = x\\dot\\theta + \\dot y$, `reduced` the paper's $v = x\\dot\\theta$.
    - `sim`: its `Simulation` (uniformly sampled), from the slew's start.
    - `t_start`, `t_end`: the window, s (default end: the last sample).
    - `tol`, `max_iter`: the fixed point on $c_1$ (relative, max norm).

    **Returns:** an [`EquivalentLinearisation`][].
    """
    if model.effects:
        raise InvalidInput(
            "equivalent_linearisation: the model has effects "
            f"({', '.join(e.name for e in model.effects)}); it handles the canonical model"
        )
    if int(sim.status) != OK:
        raise InvalidInput(
            f"equivalent_linearisation: the simulation failed ({STATUS[int(sim.status)]})"
        )
    ts = np.asarray(sim.ts)
    t_end = float(ts[-1]) if t_end is None else float(t_end)
    sel = (ts >= t_start - 1e-9) & (ts <= t_end + 1e-9)
    if sel.sum() < 4:
        raise InvalidInput(
            f"equivalent_linearisation: window [{t_start:g}, {t_end:g}] s "
            f"holds {int(sel.sum())} samples; need at least 4"
        )
    a, unravel = state_matrix(model)
    a = np.asarray(a)
    n_state = a.shape[0]
    iwd = np.asarray(unravel(jnp.arange(n_state, dtype=float))["w_dot"]).astype(int)
    m_inv = np.asarray(assemble(model).mass_inv)
    X = _flat_states(sim.states)[sel]
    n = model.n_modes
    length = float(model.panel.length)
    c1 = float(model.atmosphere.C1)
    basis, wq = drag_rule(n, *model.drag_quadrature)
    B = np.array(basis)
    B[0] *= length  # rows: x, phi_1(x), .., phi_n(x)
    w = length * wq
    G = B.copy()  # the velocity the quadratic drag sees: v = G^T w_dot
    g_tip = np.concatenate([[length], np.asarray(mode_shapes(n, np.array([1.0])))[:, 0]])
    if model.drag == "reduced":
        G[1:] = 0.0
        g_tip[1:] = 0.0
    v_drag = X[:, iwd] @ G  # (T, Q)

    def linear(c):
        d = (B * (w * c)) @ G.T
        out = a.copy()
        out[np.ix_(iwd, iwd)] -= m_inv @ d
        return out

    def decompose(a_eq):
        lam, r = np.linalg.eig(a_eq)
        osc = _oscillatory(lam)
        if len(osc) < n:
            raise InvalidInput(
                f"equivalent_linearisation: the linearised model has {len(osc)} "
                f"oscillatory modes, fewer than n = {n}"
            )
        z = X @ np.linalg.inv(r).T  # modal coordinates, (T, N)
        psi = {k: r[iwd, k] @ G for k in osc}  # drag-velocity shapes, (Q,)
        v_osc = sum(2 * np.real(z[:, k, None] * psi[k][None, :]) for k in osc)
        return lam, r, osc, z, psi, v_drag - v_osc

    def mode1_coefficient(z, psi, k1, U, harmonic):
        V1 = 2 * np.abs(z[:, k1, None]) * np.abs(psi[k1])[None, :]
        wt = np.abs(z[:, k1]) ** 2
        N = c1 * _scaled(_g_harmonic, np.zeros_like(U) if harmonic else U, V1)
        return (wt @ N) / max(wt.sum(), np.finfo(float).tiny), V1

    results = {}
    for harmonic in (False, True):
        c = np.zeros(w.size)
        it, done = 0, False
        while it < max_iter:
            it += 1
            lam, r, osc, z, psi, U = decompose(linear(c))
            c_new, V1 = mode1_coefficient(z, psi, osc[0], U, harmonic)
            scale = max(float(np.max(np.abs(c_new))), np.finfo(float).tiny)
            done = float(np.max(np.abs(c_new - c))) <= tol * scale
            c = c_new
            if done:
                break
        converged = done
        lam, r, osc, z, psi, U = decompose(linear(c))
        V1 = mode1_coefficient(z, psi, osc[0], U, harmonic)[1]
        coeffs = [c]
        modes = [_freq_damp(lam[osc[0]])]
        for k in range(1, n):
            wt = np.abs(z[:, osc[k]]) ** 2
            U_k = np.zeros_like(U) if harmonic else U
            N = c1 * _scaled(_h_slope, U_k, V1)
            ck = (wt @ N) / max(wt.sum(), np.finfo(float).tiny)
            lam_k = np.linalg.eigvals(linear(ck))
            modes.append(_freq_damp(lam_k[_oscillatory(lam_k)[k]]))
            coeffs.append(ck)
        ratio = [
            float(np.max(np.abs(psi[osc[k]])) * abs(z[0, osc[k]]))
            / max(float(np.max(np.abs(psi[osc[0]])) * abs(z[0, osc[0]])), np.finfo(float).tiny)
            for k in range(n)
        ]
        # mode 1's velocity amplitude and the slow velocity at the tip, window start
        tip_psi = {k: r[iwd, k] @ g_tip for k in osc}
        slow = X[0, iwd] @ g_tip - sum(2 * np.real(z[0, k] * tip_psi[k]) for k in osc)
        tip = (2 * abs(z[0, osc[0]]) * abs(tip_psi[osc[0]]), float(slow))
        results[harmonic] = (modes, np.stack(coeffs), tip, it, ratio, converged)
    modes, coeffs, tip, it, ratio, converged = results[False]
    return EquivalentLinearisation(
        modes=modes,
        harmonic_only=results[True][0],
        x=B[0].copy(),
        c=coeffs,
        tip_amplitude=float(tip[0]),
        tip_bias=float(tip[1]),
        amplitude_ratio=ratio,
        iterations=it,
        converged=converged,
        window=(float(t_start), t_end),
    )

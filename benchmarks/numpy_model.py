"""Independent plain numpy + scipy implementation of the canonical jslew model.

This module re-derives the model of `shared/MODEL-SPEC.md` (sections 1-6 and 9)
from the paper's eqs. 1-22 and Tables 1-2 without importing `jslew`. It serves
two purposes:

- the `scipy.integrate.solve_ivp` baseline in the benchmarks (so `rhs` is
  written the way a competent numpy user would write it: every constant matrix
  is folded into one first-order state matrix ahead of time, and the only work
  per call is a few small mat-vecs plus the drag nonlinearity);
- an independent cross-check of the JAX implementation in the tests.

State vector, `n` flexible modes:
`y = (theta, q_1..q_n, theta_dot, q_dot_1..q_dot_n[, e_a])`, the trailing
`e_a` only with the `torque_shaping` controller.

Equations (MODEL-SPEC sections 2-6):

    m_bar w_ddot = b (N_g k_t / R_a) e_a - d_bar w_dot - k w + Q_drag
    m_bar = m + I_m N_g^2 e_1 e_1^T,
    d_bar = d_a + (k_t k_b / R_a + C_v) N_g^2 e_1 e_1^T
    reduced drag:  Q_drag = -f theta_dot |theta_dot|      (eqs. 11-12, 14)
    full drag:     Q_drag = -int C1 v|v| (x, phi_1..phi_n) dx,
                   v = x theta_dot + y_dot                (eqs. 8-9)
    (the linear C2 part is d_a w_dot in both models, exactly)
    e_p = c_p theta,  e_oj = -c_s sum_i phi_i''(x_j) q_i   (eq. 16, spec sec. 4)
    u = k_p e_p + k_1 e_o1 + k_2 e_o2 + k_3 e_o3           (Table 2)
    output_feedback: e_a = u;  torque_shaping: e_a_dot = -a e_a + u.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import scipy.integrate
import scipy.linalg
import scipy.optimize

__all__ = [
    "PAPER",
    "beta_roots",
    "build",
    "closed_loop_eigs",
    "error_figure",
    "mode_shape_coefficients",
    "modal_table",
    "nrmse",
    "phi",
    "phi_xx",
    "rhs",
    "simulate",
    "state_matrix",
]

# Preset `paper` (MODEL-SPEC section 6, Tables 1 and 2).
PAPER = dict(
    l=3.9,  # panel length, m
    W=0.64,  # panel width, m (not used by the canonical model)
    EI=328.3,  # bending rigidity, N m^2
    rho=3.08,  # mass per unit length, kg/m
    h=0.0065,  # thickness, m (not used: c_s multiplies curvature, spec sec. 4)
    k_t=0.0297,  # motor torque constant, N m/A
    k_b=0.0296,  # back-EMF constant, V s/rad
    R_a=4.1,  # armature resistance, Ohm
    L_a=0.010,  # armature inductance, H (neglected in the canonical model)
    I_m=4.02e-6,  # motor inertia, kg m^2
    N_g=941.0,  # gear ratio
    C_v=0.0,  # gear-train viscous drag, N m s/rad, motor side (eq. 15)
    c_p=0.17,  # potentiometer, V/rad
    c_s=2.64,  # strain-gauge conversion, V per unit curvature (spec sec. 4)
    gauge_frac=(0.0, 0.22, 0.5),  # gauge positions as fractions of l
    k_p=-43.48,  # Table 2 gains
    k_1=6.5,
    k_2=11.8,
    k_3=0.06,
    a=6.5,  # torque-shaping pole, 1/s (= k_e - C_tau, eq. 22)
    rho_a=1.1595,  # air density, kg/m^3 (documentation only)
    n_panels=16,  # composite Gauss-Legendre for the `full` drag integrals
    n_points=8,
    n_quad=None,  # points of the single GL rule for the smooth integrals
)

_ATMOSPHERES = {"air": (2.78, 0.0), "vacuum": (0.0, 0.0)}
_CONTROLLERS = ("output_feedback", "torque_shaping")
_DRAGS = ("full", "reduced")


# --------------------------------------------------------------------------
# Clamped-free modal basis (MODEL-SPEC section 1)
# --------------------------------------------------------------------------


def beta_roots(n: int) -> np.ndarray:
    """First `n` roots of `1 + cos(b) cosh(b) = 0`.

    Solved in the well-conditioned form `g(b) = cos(b) + 1/cosh(b) = 0`, which
    has exactly one root in each interval `[(i-1) pi, i pi]`: bracketed with
    `brentq`, then polished with Newton steps. Accurate to about 1e-15.
    """
    if n < 1:
        raise ValueError(f"beta_roots: n must be >= 1, got n={n!r}")

    def sech(b):  # without overflow
        e = math.exp(-b)
        return 2.0 * e / (1.0 + e * e)

    def g(b):
        return math.cos(b) + sech(b)

    def dg(b):
        return -math.sin(b) - math.tanh(b) * sech(b)

    out = np.empty(n)
    for i in range(1, n + 1):
        b = scipy.optimize.brentq(
            g, (i - 1) * math.pi, i * math.pi, xtol=1e-15, rtol=1e-15, maxiter=200
        )
        for _ in range(3):
            step = g(b) / dg(b)
            b -= step
            if abs(step) < 1e-16 * b:
                break
        out[i - 1] = b
    return out


def mode_shape_coefficients(beta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients of the stable form of the clamped-free mode shapes.

    With `xi = x/l` and `s = (sinh B - sin B)/(cosh B + cos B)`,

        cosh(B xi) - s sinh(B xi) = A exp(B (xi - 1)) + c exp(-B xi),
        A = (exp(-B) + cos B + sin B) / (1 + exp(-2B) + 2 cos B exp(-B)),
        c = (1 + s) / 2,

    which has no growing exponential and no cancellation. Returns `(s, A, c)`.
    """
    B = np.asarray(beta, dtype=float)
    e = np.exp(-B)
    den = 1.0 + e * e + 2.0 * np.cos(B) * e  # (cosh B + cos B) 2 exp(-B)
    s = (1.0 - e * e - 2.0 * np.sin(B) * e) / den  # no overflow for any B
    A = (e + np.cos(B) + np.sin(B)) / den
    c = 0.5 * (1.0 + s)
    return s, A, c


def _shapes(x, beta, l, deriv):
    x = np.asarray(x, dtype=float)
    B = np.asarray(beta, dtype=float)
    s, A, c = mode_shape_coefficients(B)
    xi = x[..., None] / l
    Bx = B * xi
    hyp = A * np.exp(B * (xi - 1.0)) + c * np.exp(-Bx)  # cosh - s sinh
    if deriv == 0:
        return hyp - np.cos(Bx) + s * np.sin(Bx)
    return (B / l) ** 2 * (hyp + np.cos(Bx) - s * np.sin(Bx))


def phi(x, i, l: float = PAPER["l"]):
    """Clamped-free mode shape `phi_i(x)` (1-based `i`, scalar or array).

    `phi_i = cosh(bx) - cos(bx) - s_i (sinh(bx) - sin(bx))`, `b = beta_i/l`,
    evaluated in the cancellation-free form of `mode_shape_coefficients`.
    `int_0^l phi_i^2 dx = l` and `|phi_i(l)| = 2`. With array `i` the last axis
    indexes the modes.
    """
    i = np.asarray(i)
    beta = beta_roots(int(np.max(i)))[i - 1]
    out = _shapes(x, beta, l, 0)
    return out[..., 0] if i.ndim == 0 else out


def phi_xx(x, i, l: float = PAPER["l"]):
    """Curvature `phi_i''(x)` of the clamped-free mode shape (see `phi`)."""
    i = np.asarray(i)
    beta = beta_roots(int(np.max(i)))[i - 1]
    out = _shapes(x, beta, l, 2)
    return out[..., 0] if i.ndim == 0 else out


def _gauss_legendre(a, b, n_panels, n_points):
    """Composite Gauss-Legendre rule on `[a, b]`: (nodes, weights)."""
    z, w = np.polynomial.legendre.leggauss(n_points)
    edges = np.linspace(a, b, n_panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    nodes = (mid[:, None] + half[:, None] * z[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return nodes, weights


# --------------------------------------------------------------------------
# Assembly (eq. 14, eqs. 15-22)
# --------------------------------------------------------------------------


def build(
    n: int = 3,
    atmosphere: str = "air",
    controller: str = "output_feedback",
    drag: str = "full",
    C_v: float = 0.0,
    C1: float | None = None,
    C2: float | None = None,
    **overrides,
) -> SimpleNamespace:
    """Assemble the canonical model for the `paper` preset.

    **Arguments**

    - `n`: number of flexible modes (the paper's 3).
    - `atmosphere`: `"air"` (`C1 = 2.78`, `C2 = 0`) or `"vacuum"` (`C1=C2=0`).
    - `controller`: `"output_feedback"` (eq. 17) or `"torque_shaping"`
      (eqs. 21-22).
    - `drag`: `"full"` (eqs. 8-9, true `v = x theta_dot + y_dot`) or
      `"reduced"` (eqs. 11-12, 14).
    - `C_v`: gear-train viscous drag, N m s/rad, motor side (eq. 15).
    - `C1`, `C2`: override the atmosphere's drag coefficients.
    - `overrides`: any key of `PAPER` (e.g. `l`, `EI`, `k_p`, `a`,
      `gauge_frac`, `n_panels`, `n_points`, `n_quad`).

    Returns a namespace with the parameters, `beta`, the matrices `m`, `k`,
    `d_a`, `f` (eq. 14), `m_bar`, `d_bar`, `b`, `K_e = N_g k_t / R_a`, the
    sensor matrix `S` (rows `e_p, e_o1, e_o2, e_o3` in terms of `w`), the gain
    vector `kg`, the `full`-drag quadrature `xq, wq, phiq`, and the
    precomputed first-order state matrix `A` used by `rhs`.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"build: n must be an integer >= 1, got n={n!r}")
    if atmosphere not in _ATMOSPHERES:
        raise ValueError(
            f"build: atmosphere must be one of {sorted(_ATMOSPHERES)}, "
            f"got atmosphere={atmosphere!r}"
        )
    if controller not in _CONTROLLERS:
        raise ValueError(
            f"build: controller must be one of {_CONTROLLERS}, got controller={controller!r}"
        )
    if drag not in _DRAGS:
        raise ValueError(f"build: drag must be one of {_DRAGS}, got drag={drag!r}")
    unknown = set(overrides) - set(PAPER)
    if unknown:
        raise ValueError(f"build: unknown parameter(s) {sorted(unknown)}")

    p = dict(PAPER)
    p.update(overrides)
    p["C_v"] = float(C_v)
    c1_default, c2_default = _ATMOSPHERES[atmosphere]
    p["C1"] = float(c1_default if C1 is None else C1)
    p["C2"] = float(c2_default if C2 is None else C2)
    M = SimpleNamespace(n=int(n), atmosphere=atmosphere, controller=controller, drag=drag, **p)
    l, rho, EI, C1v, C2v = M.l, M.rho, M.EI, M.C1, M.C2
    N = M.n + 1

    beta = beta_roots(M.n)
    M.beta = beta

    # Smooth integrals (polynomial x exp/trig): one high-order GL rule.
    nq = M.n_quad if M.n_quad is not None else max(64, 8 * M.n)
    xs, ws = _gauss_legendre(0.0, l, 1, nq)
    P = _shapes(xs, beta, l, 0)  # (nq, n)
    Pxx = _shapes(xs, beta, l, 2)

    def integ(fx):
        return np.tensordot(ws, fx, axes=(0, 0))

    m = np.zeros((N, N))
    m[0, 0] = rho * l**3 / 3.0  # I_b
    m[0, 1:] = m[1:, 0] = rho * integ(xs[:, None] * P)
    m[1:, 1:] = rho * integ(P[:, :, None] * P[:, None, :])

    k = np.zeros((N, N))
    k[1:, 1:] = EI * integ(Pxx[:, :, None] * Pxx[:, None, :])

    d_a = np.zeros((N, N))
    d_a[0, 0] = C2v * l**3 / 3.0  # C2_hat
    d_a[0, 1:] = d_a[1:, 0] = C2v * integ(xs[:, None] * P)
    d_a[1:, 1:] = C2v * integ(P[:, :, None] * P[:, None, :])

    f = np.zeros(N)
    f[0] = C1v * l**4 / 4.0  # C1_hat
    f[1:] = C1v * integ((xs**2)[:, None] * P)

    K_e = M.N_g * M.k_t / M.R_a
    D_m = (M.k_t * M.k_b / M.R_a + M.C_v) * M.N_g**2
    m_bar = m.copy()
    m_bar[0, 0] += M.I_m * M.N_g**2
    d_bar = d_a.copy()
    d_bar[0, 0] += D_m
    b = np.zeros(N)
    b[0] = 1.0

    # Sensors (eq. 16 with the spec's minus sign on the strain rows).
    xg = np.asarray(M.gauge_frac, dtype=float) * l
    S = np.zeros((1 + xg.size, N))
    S[0, 0] = M.c_p
    S[1:, 1:] = -M.c_s * _shapes(xg, beta, l, 2)
    kg = np.array([M.k_p, M.k_1, M.k_2, M.k_3], dtype=float)
    if kg.size != S.shape[0]:
        raise ValueError(f"build: {S.shape[0] - 1} gauges need {S.shape[0]} gains, have {kg.size}")
    kw = kg @ S  # u = kw . w

    # Composite GL for the full-drag integrals.
    xq, wq = _gauss_legendre(0.0, l, int(M.n_panels), int(M.n_points))
    phiq = _shapes(xq, beta, l, 0)

    m_bar_inv = np.linalg.inv(m_bar)

    # First-order linear part: dy = A y (+ drag nonlinearity).
    shaped = controller == "torque_shaping"
    ns = 2 * N + (1 if shaped else 0)
    A = np.zeros((ns, ns))
    A[:N, N : 2 * N] = np.eye(N)
    A[N : 2 * N, :N] = -m_bar_inv @ k
    A[N : 2 * N, N : 2 * N] = -m_bar_inv @ d_bar
    if shaped:
        A[N : 2 * N, 2 * N] = m_bar_inv @ b * K_e
        A[2 * N, :N] = kw
        A[2 * N, 2 * N] = -M.a
    else:
        A[N : 2 * N, :N] += np.outer(m_bar_inv @ b * K_e, kw)

    M.xs, M.ws = xs, ws
    M.m, M.k, M.d_a, M.f = m, k, d_a, f
    M.K_e, M.D_m = K_e, D_m
    M.m_bar, M.d_bar, M.b, M.m_bar_inv = m_bar, d_bar, b, m_bar_inv
    M.x_gauges, M.S, M.kg, M.kw = xg, S, kg, kw
    M.xq, M.wq, M.phiq = xq, wq, phiq
    M.A = A
    M.n_states = ns
    # Drag nonlinearity, pre-multiplied by m_bar^-1:
    #   reduced: dy[N:2N] += g_red * theta_dot |theta_dot|
    #   full:    dy[N:2N] += G_full @ (v |v|),  v = X @ w_dot at the nodes
    M.g_red = -m_bar_inv @ f
    X = np.column_stack([xq, phiq])  # (nodes, N)
    M.X = X
    M.G_full = -m_bar_inv @ (C1v * (X * wq[:, None]).T)
    return M


def state_matrix(model) -> np.ndarray:
    """First-order state matrix of the linear part (drag quadratic term off)."""
    return model.A.copy()


def rhs(t, y, model):
    """First-order vector field `dy/dt` (numpy, one state vector `y`)."""
    N = model.n + 1
    dy = model.A @ y
    if model.C1 != 0.0:
        wd = y[N : 2 * N]
        if model.drag == "reduced":
            th = wd[0]
            dy[N : 2 * N] += model.g_red * (th * abs(th))
        else:
            v = model.X @ wd
            dy[N : 2 * N] += model.G_full @ (v * np.abs(v))
    return dy


def _jac(t, y, model):
    """Jacobian of `rhs` (for implicit methods)."""
    N = model.n + 1
    J = model.A.copy()
    if model.C1 != 0.0:
        wd = y[N : 2 * N]
        if model.drag == "reduced":
            J[N : 2 * N, N] += model.g_red * (2.0 * abs(wd[0]))
        else:
            v = model.X @ wd
            J[N : 2 * N, N : 2 * N] += model.G_full @ (2.0 * np.abs(v)[:, None] * model.X)
    return J


def outputs(model, states) -> dict:
    """Channels `e_p, e_o1, e_o2, e_o3, e_a` (V) from states of shape (T, ns)."""
    N = model.n + 1
    states = np.atleast_2d(states)
    w = states[:, :N]
    e = w @ model.S.T  # (T, 4)
    if model.controller == "torque_shaping":
        e_a = states[:, 2 * N]
    else:
        e_a = w @ model.kw
    out = {"e_p": e[:, 0]}
    for j in range(1, e.shape[1]):
        out[f"e_o{j}"] = e[:, j]
    out["e_a"] = e_a
    return out


def initial_state(model, slew_deg: float = 30.0) -> np.ndarray:
    y0 = np.zeros(model.n_states)
    y0[0] = -slew_deg * math.pi / 180.0
    return y0


def simulate(
    model,
    slew_deg: float = 30.0,
    t_end: float = 20.0,
    rate: float = 100.0,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "DOP853",
):
    """Simulate a slew with `scipy.integrate.solve_ivp`.

    `theta(0) = -slew_deg pi/180`, all other states zero; output on
    `t = 0, 1/rate, ..., t_end`. Returns `(t, outputs, states, nfev)` with
    `states` of shape `(len(t), n_states)`.
    """
    n_samples = int(math.floor(t_end * rate * (1.0 + 1e-12))) + 1
    t_eval = np.minimum(np.arange(n_samples) / rate, t_end)
    kwargs = {}
    if method in ("Radau", "BDF", "LSODA"):
        kwargs["jac"] = _jac  # solve_ivp passes `args` to jac too
    sol = scipy.integrate.solve_ivp(
        rhs,
        (0.0, t_end),
        initial_state(model, slew_deg),
        method=method,
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
        args=(model,),
        **kwargs,
    )
    if not sol.success:
        raise RuntimeError(f"simulate: solve_ivp failed: {sol.message}")
    states = sol.y.T
    return sol.t, outputs(model, states), states, sol.nfev


# --------------------------------------------------------------------------
# Linear analysis
# --------------------------------------------------------------------------


def closed_loop_eigs(model) -> np.ndarray:
    """Eigenvalues of the closed-loop state matrix of the linear model.

    The quadratic drag `C1 v|v|` has zero Jacobian at rest, so for a model in
    air this is the linearisation about the equilibrium (identical to the
    `C1 = 0` model); only `C2` enters.
    """
    return np.linalg.eigvals(model.A)


def modal_table(model, tol: float = 1e-9):
    """Modal parameters of the linear closed loop.

    Returns `(modes, real_poles)`: `modes` a list of
    `(frequency_hz, damping_pct)` with frequency `|lambda|/2 pi` and damping
    `-100 Re(lambda)/|lambda|`, one entry per complex pair, sorted by
    frequency; `real_poles` the real eigenvalues, ascending (1/s).
    """
    lam = closed_loop_eigs(model)
    scale = max(1.0, float(np.max(np.abs(lam))))
    cplx = lam[lam.imag > tol * scale]
    real = np.sort(lam[np.abs(lam.imag) <= tol * scale].real)
    modes = sorted((abs(z) / (2.0 * math.pi), -100.0 * z.real / abs(z)) for z in cplx)
    return modes, real


# --------------------------------------------------------------------------
# Error figure (MODEL-SPEC section 9)
# --------------------------------------------------------------------------


def nrmse(yhat, y) -> float:
    """`rms(yhat - y) / rms(y - mean(y))` for one channel."""
    yhat = np.asarray(yhat, dtype=float)
    y = np.asarray(y, dtype=float)
    return float(np.sqrt(np.mean((yhat - y) ** 2) / np.mean((y - y.mean()) ** 2)))


def error_figure(model_out: dict, measured: dict, channels=None) -> float:
    """`sqrt(mean_c nrmse_c^2)` over `channels` (default: all in `measured`)."""
    channels = list(measured) if channels is None else list(channels)
    e = [nrmse(model_out[c], measured[c]) for c in channels]
    return float(np.sqrt(np.mean(np.square(e))))

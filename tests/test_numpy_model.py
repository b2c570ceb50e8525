"""Tests of the independent numpy/scipy model in `benchmarks/numpy_model.py`.

They check it against MODEL-SPEC sections 1, 2, 4-6 and 9 on its own terms
(it must not import jslew), so that it can serve as the cross-check of the JAX
implementation.
"""

import math
from decimal import Decimal, getcontext, localcontext

import numpy as np
import pytest

from benchmarks import numpy_model as nm

L = nm.PAPER["l"]


# --------------------------------------------------------------------------
# Modal basis
# --------------------------------------------------------------------------


def test_beta_roots():
    known = [
        1.875104068711961,
        4.694091132974175,
        7.854757438237613,
        10.995540734875467,
        14.137168391046470,
        17.278759532088237,
    ]
    beta = nm.beta_roots(30)
    np.testing.assert_allclose(beta[:6], known, rtol=1e-14, atol=0)
    # Residual of the well-conditioned form cos b + sech b = 0.
    res = np.cos(beta) + 1.0 / np.cosh(beta)
    assert np.max(np.abs(res)) < 1e-14
    # Asymptotics beta_i -> (2i - 1) pi / 2 (exponentially fast).
    i = np.arange(1, 31)
    np.testing.assert_allclose(beta[10:], (2 * i[10:] - 1) * np.pi / 2, rtol=1e-14)
    assert np.all(np.diff(beta) > 2.5)
    # Against 60-digit Newton iterations on cos b + sech b = 0.
    with localcontext() as ctx:
        ctx.prec = 60
        for b0 in beta[:20]:
            b = Decimal(float(b0))
            for _ in range(6):
                c, sn = _dec_cos_sin(b)
                e = b.exp()
                sech = 2 / (e + 1 / e)
                tanh = (e - 1 / e) / (e + 1 / e)
                b -= (c + sech) / (-sn - tanh * sech)
            assert abs(float(b) - b0) <= 1e-14 * float(b), (b0, b)
    with pytest.raises(ValueError, match="n must be >= 1"):
        nm.beta_roots(0)


def _gl(n_panels=40, n_points=16):
    return nm._gauss_legendre(0.0, L, n_panels, n_points)


@pytest.mark.parametrize("i", range(1, 11))
def test_phi_normalisation(i):
    x, w = _gl()
    p = nm.phi(x, i)
    assert abs(np.sum(w * p**2) - L) < 1e-11 * L
    assert abs(abs(nm.phi(L, i)) - 2.0) < 1e-12
    # Clamped-free boundary conditions, eq. 10 (and phi'''(l) = 0 implicitly
    # through the orthogonality below).
    assert abs(nm.phi(0.0, i)) < 1e-13
    b2 = (nm.beta_roots(i)[-1] / L) ** 2
    assert abs(nm.phi_xx(L, i)) < 1e-12 * b2
    # int phi_xx^2 = (beta/l)^4 l.
    np.testing.assert_allclose(np.sum(w * nm.phi_xx(x, i) ** 2), b2**2 * L, rtol=1e-11)


def test_phi_orthogonal():
    x, w = _gl()
    P = nm.phi(x, np.arange(1, 21))
    G = (P * w[:, None]).T @ P
    np.testing.assert_allclose(G, L * np.eye(20), atol=1e-10)


def _dec_cos_sin(x: Decimal):
    """cos and sin of a Decimal by Taylor series (context precision)."""
    c = s = Decimal(0)
    term = Decimal(1)  # x^k / k!
    k = 0
    eps = Decimal(10) ** (-(getcontext().prec + 5))
    while True:
        r = k % 4
        if r == 0:
            c += term
        elif r == 1:
            s += term
        elif r == 2:
            c -= term
        else:
            s -= term
        k += 1
        term = term * x / k
        if k > 10 and abs(term) < eps:
            return c, s


def _plain_phi_decimal(xi: float, beta: float):
    """The plain (cancelling) formula in 90-digit decimal arithmetic.

    Returns `(phi, phi_xx / b^2)` at `x = xi l` for the float `beta` (taken
    exactly), so that the comparison isolates the evaluation error.
    """
    with localcontext() as ctx:
        ctx.prec = 90
        B = Decimal(beta)
        eB = B.exp()
        coshB, sinhB = (eB + 1 / eB) / 2, (eB - 1 / eB) / 2
        cB, sB = _dec_cos_sin(B)
        s = (sinhB - sB) / (coshB + cB)
        z = B * Decimal(xi)
        ez = z.exp()
        ch, sh = (ez + 1 / ez) / 2, (ez - 1 / ez) / 2
        c, sn = _dec_cos_sin(z)
        return float(ch - c - s * (sh - sn)), float(ch + c - s * (sh + sn))


def test_phi_stable_high_modes():
    xi = np.linspace(0.0, 1.0, 27)
    beta = nm.beta_roots(20)
    worst = 0.0
    for i in (1, 2, 5, 10, 15, 18, 20):
        b = beta[i - 1]
        got = nm.phi(xi * L, i)
        got_xx = nm.phi_xx(xi * L, i) / (b / L) ** 2
        ref = np.array([_plain_phi_decimal(float(v), float(b)) for v in xi])
        worst = max(worst, np.max(np.abs(got - ref[:, 0])))
        worst = max(worst, np.max(np.abs(got_xx - ref[:, 1])))
    assert worst < 1e-12, worst
    # The plain float formula would be off by O(1) here (mode 20, beta ~ 61):
    b = beta[19] / L
    s = (np.sinh(beta[19]) - np.sin(beta[19])) / (np.cosh(beta[19]) + np.cos(beta[19]))
    x = xi * L
    plain = np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))
    assert np.max(np.abs(plain - nm.phi(x, 20))) > 1e-6


# --------------------------------------------------------------------------
# Assembly
# --------------------------------------------------------------------------


def test_matrices_closed_form_and_converged():
    M = nm.build(n=5, atmosphere="air", C2=0.7)
    beta = M.beta
    rho, EI, l = M.rho, M.EI, M.l
    np.testing.assert_allclose(M.m[1:, 1:], rho * l * np.eye(5), atol=1e-11)
    kdiag = EI * beta**4 / l**3
    np.testing.assert_allclose(M.k[1:, 1:], np.diag(kdiag), atol=1e-13 * kdiag.max())
    assert M.m[0, 0] == pytest.approx(rho * l**3 / 3, rel=1e-15)
    assert M.f[0] == pytest.approx(2.78 * l**4 / 4, rel=1e-15)
    assert M.d_a[0, 0] == pytest.approx(0.7 * l**3 / 3, rel=1e-15)
    # int x phi_i dx = 2 l^2 / beta_i^2 (classical, from phi'''' = b^4 phi).
    np.testing.assert_allclose(M.m[0, 1:], rho * 2 * l**2 / beta**2, rtol=1e-12)
    # Gauss-Legendre converged: a finer rule changes nothing.
    F = nm.build(n=5, atmosphere="air", C2=0.7, n_quad=200)
    for name in ("m", "k", "d_a", "f"):
        a, b = getattr(M, name), getattr(F, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(b).max())
    # Sensor matrix: root curvature phi_i''(0) = 2 b_i^2, minus sign (spec 4).
    np.testing.assert_allclose(M.S[1, 1:], -M.c_s * 2 * (beta / l) ** 2, rtol=1e-13)


def _full_drag_direct(M, wd, n_panels=None, n_points=None):
    if n_panels is None:  # the model's own nodes
        x, w = M.xq, M.wq
    else:
        x, w = nm._gauss_legendre(0.0, M.l, n_panels, n_points)
    P = nm.phi(x, np.arange(1, M.n + 1), l=M.l)
    v = x * wd[0] + P @ wd[1:]
    F = M.C1 * v * np.abs(v) + M.C2 * v
    return -np.concatenate([[np.sum(w * F * x)], (w * F) @ P])


def test_rhs_matches_second_order_form():
    """The folded fast path equals the spec's equations written out."""
    rng = np.random.default_rng(0)
    for controller in ("output_feedback", "torque_shaping"):
        for drag in ("full", "reduced"):
            M = nm.build(controller=controller, drag=drag, C2=0.3, C_v=1e-4)
            N = M.n + 1
            y = rng.normal(size=M.n_states) * 0.3
            w, wd = y[:N], y[N : 2 * N]
            e = M.S @ w
            u = M.k_p * e[0] + M.k_1 * e[1] + M.k_2 * e[2] + M.k_3 * e[3]
            e_a = y[2 * N] if controller == "torque_shaping" else u
            tau_motor = M.N_g * M.k_t / M.R_a * e_a
            tau_motor -= (M.k_t * M.k_b / M.R_a + M.C_v) * M.N_g**2 * wd[0]
            if drag == "reduced":
                Q = -M.d_a @ wd - M.f * wd[0] * abs(wd[0])
            else:
                Q = _full_drag_direct(M, wd)
            m_bar = M.m.copy()
            m_bar[0, 0] += M.I_m * M.N_g**2
            rhs2 = Q - M.k @ w
            rhs2[0] += tau_motor
            wdd = np.linalg.solve(m_bar, rhs2)
            expect = np.concatenate([wd, wdd])
            if controller == "torque_shaping":
                expect = np.append(expect, -M.a * e_a + u)
            got = nm.rhs(0.0, y, M)
            np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-9)


def test_full_drag_quadrature_converged():
    M = nm.build()  # 16 panels x 8 points
    rng = np.random.default_rng(1)
    for _ in range(5):
        wd = rng.normal(size=M.n + 1) * np.array([0.2, 0.05, 0.01, 0.003])
        ref = _full_drag_direct(M, wd, 512, 8)
        X = M.X
        v = X @ wd
        got = -M.C1 * (X * M.wq[:, None]).T @ (v * np.abs(v))
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7 * np.abs(ref).max())


def test_jacobian():
    M = nm.build(controller="torque_shaping")
    y = np.random.default_rng(2).normal(size=M.n_states) * 0.2
    J = nm._jac(0.0, y, M)
    eps = 1e-7
    Jfd = np.column_stack(
        [
            (nm.rhs(0, y + eps * e, M) - nm.rhs(0, y - eps * e, M)) / (2 * eps)
            for e in np.eye(M.n_states)
        ]
    )
    np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-6)


def test_full_equals_reduced_in_vacuum():
    y = np.random.default_rng(3).normal(size=8)
    a = nm.rhs(0.0, y, nm.build(atmosphere="vacuum", drag="full"))
    b = nm.rhs(0.0, y, nm.build(atmosphere="vacuum", drag="reduced"))
    np.testing.assert_array_equal(a, b)


def test_build_errors():
    with pytest.raises(ValueError, match="atmosphere"):
        nm.build(atmosphere="water")
    with pytest.raises(ValueError, match="controller"):
        nm.build(controller="pid")
    with pytest.raises(ValueError, match="drag"):
        nm.build(drag="none")
    with pytest.raises(ValueError, match="unknown parameter"):
        nm.build(EJ=1.0)


# --------------------------------------------------------------------------
# Reference figures (MODEL-SPEC section 6)
# --------------------------------------------------------------------------

REFERENCE = {  # as printed in the spec: "Hz / %", then real poles in 1/s
    "output_feedback": (
        [("0.378", "7.2"), ("2.404", "3.7"), ("6.732", "1.3")],
        ["-49.25", "-0.272"],
    ),
    "torque_shaping": (
        [("0.379", "33.8"), ("2.404", "5.8"), ("6.734", "1.4")],
        ["-47.18", "-6.781", "-0.0416"],
    ),
}


def _rounds_to(x, printed):
    """`x` rounds to the figure `printed` at its last printed digit."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return abs(x - float(printed)) <= 0.5 * 10.0**-decimals


@pytest.mark.parametrize("controller", sorted(REFERENCE))
def test_reference_figures(controller):
    modes_ref, real_ref = REFERENCE[controller]
    modes, real = nm.modal_table(nm.build(atmosphere="vacuum", controller=controller))
    assert len(modes) == len(modes_ref)
    for (f, d), (f_ref, d_ref) in zip(modes, modes_ref, strict=True):
        assert _rounds_to(f, f_ref), (f, f_ref)
        assert _rounds_to(d, d_ref), (d, d_ref)
    assert len(real) == len(real_ref)
    for r, r_ref in zip(real, real_ref, strict=True):
        assert _rounds_to(r, r_ref), (r, r_ref)
    # Air with C2 = 0 linearises to the same figures (C1 v|v| has no slope
    # at rest).
    modes_air, _ = nm.modal_table(nm.build(atmosphere="air", controller=controller))
    np.testing.assert_allclose(modes_air, modes, rtol=1e-12)


def test_initial_command_matches_trace_example():
    M = nm.build(controller="output_feedback")
    out = nm.outputs(M, nm.initial_state(M, 30.0))
    assert out["e_p"][0] == pytest.approx(-0.0890, abs=5e-5)
    assert out["e_a"][0] == pytest.approx(3.870, abs=5e-4)


# --------------------------------------------------------------------------
# Section 2's claims about the two drag models (section 9 error figure)
# --------------------------------------------------------------------------


def _slew(controller, drag):
    M = nm.build(atmosphere="air", controller=controller, drag=drag)
    t, out, states, nfev = nm.simulate(M, slew_deg=30.0, t_end=20.0)
    assert t.shape == (2001,) and t[-1] == pytest.approx(20.0)
    assert nfev > 0
    return M, out, states


def test_section2_drag_claims():
    M, full, states = _slew("output_feedback", "full")
    _, red, _ = _slew("output_feedback", "reduced")
    N = M.n + 1
    tip_rate = states[:, N + 1 : 2 * N] @ nm.phi(M.l, np.arange(1, M.n + 1))
    ratio = np.max(np.abs(tip_rate)) / np.max(np.abs(M.l * states[:, N]))
    assert 1.10 < ratio < 1.25, ratio  # spec: about 1.17 (we get 1.169)
    strain = ["e_o1", "e_o2"]
    err = nm.error_figure(red, full, strain)
    assert 0.65 < err < 0.85, err  # spec: about 75 % (we get 75.1 %)
    # The controller still slews home.
    assert abs(states[-1, 0]) < 0.01 * math.pi / 6

    _, full_ts, _ = _slew("torque_shaping", "full")
    _, red_ts, _ = _slew("torque_shaping", "reduced")
    err_ts = nm.error_figure(red_ts, full_ts, strain)
    assert 0.02 < err_ts < 0.07, err_ts  # spec: about 4 % (we get 4.1 %)


def test_simulate_methods_agree():
    M = nm.build(controller="output_feedback", drag="full")
    t, a, _, _ = nm.simulate(M, t_end=2.0)
    t2, b, _, nfev = nm.simulate(M, t_end=2.0, method="Radau", rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(t, t2)
    for c in ("e_p", "e_o1", "e_o2", "e_o3", "e_a"):
        np.testing.assert_allclose(b[c], a[c], atol=1e-6 * np.abs(a[c]).max())

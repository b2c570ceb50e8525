"""Clamped-free modes and the structure matrices (MODEL-SPEC sections 1-2)."""

import dataclasses

import numpy as np
import pytest

import jslew
from benchmarks import numpy_model
from jslew.model._modes import mode_curvatures, mode_shapes, mode_slopes
from jslew.model._quadrature import composite_gauss_legendre


def test_beta_roots_solve_characteristic_equation():
    b = jslew.beta_roots(12)
    assert np.allclose(b[:5], [1.87510, 4.69409, 7.85476, 10.99554, 14.13717], atol=5e-6)
    # 1 + cos b cosh b = 0, scaled by 1/cosh b to stay O(1).
    assert np.max(np.abs(np.cos(b) + 1 / np.cosh(b))) < 1e-14


def test_normalisation_and_boundary_conditions_up_to_high_modes():
    n = 25
    xi, w = composite_gauss_legendre(40, 8)
    phi = np.asarray(mode_shapes(n, xi))
    gram = (phi * w) @ phi.T  # int phi_i phi_j dx / l
    assert np.max(np.abs(gram - np.eye(n))) < 1e-12  # int phi_i^2 = l, orthogonal
    tip = np.asarray(mode_shapes(n, [1.0]))[:, 0]
    assert np.allclose(np.abs(tip), 2.0, atol=1e-12)
    assert np.max(np.abs(mode_shapes(n, [0.0]))) < 1e-13  # y(0) = 0
    assert np.max(np.abs(mode_slopes(n, [0.0]))) < 1e-13  # y'(0) = 0
    assert np.max(np.abs(mode_curvatures(n, [1.0]))) < 1e-12  # y''(l) = 0


def test_high_modes_agree_with_independent_implementation():
    x = np.linspace(0, 3.9, 41)
    for i in (1, 5, 12, 20):
        mine = np.asarray(mode_shapes(20, x / 3.9))[i - 1]
        theirs = numpy_model.phi(x, i, 3.9)
        assert np.max(np.abs(mine - theirs)) < 1e-11


def test_plain_formula_would_fail_where_stable_one_holds():
    """The reason for the exp(-b x) form: the textbook form loses all digits."""
    beta = jslew.beta_roots(20)[-1]
    s = (np.sinh(beta) - np.sin(beta)) / (np.cosh(beta) + np.cos(beta))
    bx = beta * 1.0
    plain = np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx))
    stable = float(np.asarray(mode_shapes(20, [1.0]))[-1, 0])
    assert abs(abs(stable) - 2) < 1e-12
    assert abs(abs(plain) - 2) > 1e-6


@pytest.mark.parametrize("n", [3, 8])
def test_clamped_frequencies_when_hub_is_held(n):
    """Hub held: the Ritz frequencies are the exact cantilever ones,
    omega_i = beta_i^2 sqrt(EI / (rho l^4))."""
    m = jslew.paper("vacuum", n_modes=n)
    s = jslew.assemble(m).structure
    mqq, kqq = np.asarray(s.mass)[1:, 1:], np.asarray(s.stiffness)[1:, 1:]
    omega = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(mqq, kqq)).real))
    p = m.panel
    exact = jslew.beta_roots(n) ** 2 * np.sqrt(float(p.EI) / (float(p.rho) * float(p.length) ** 4))
    assert np.allclose(omega, exact, rtol=1e-10)


def test_mass_matrix_symmetric_positive_definite():
    for n in (1, 3, 10):
        s = jslew.assemble(jslew.paper("air", n_modes=n)).structure
        mass = np.asarray(s.mass)
        assert np.allclose(mass, mass.T, rtol=0, atol=1e-13)
        assert np.min(np.linalg.eigvalsh(mass)) > 0
        k = np.asarray(s.stiffness)
        assert np.allclose(k, k.T) and np.min(np.linalg.eigvalsh(k[1:, 1:])) > 0
        # I_b = rho l^3 / 3 exactly.
        assert np.isclose(mass[0, 0], 3.08 * 3.9**3 / 3, rtol=1e-13)


def test_structure_quadrature_converged():
    m = jslew.paper("air", n_modes=6)
    a = jslew.assemble(m).structure
    b = jslew.assemble(dataclasses.replace(m, structure_quadrature=(64, 10))).structure
    assert np.allclose(a.mass, b.mass, rtol=1e-12, atol=1e-12)
    assert np.allclose(a.stiffness, b.stiffness, rtol=1e-10)

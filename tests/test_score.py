"""The statistics of "close the loop" (`fitting.statistics._score`) on linear-Gaussian problems,
where the score, likelihood-ratio and Wald statistics are known exactly."""

import math

import numpy as np
import pytest

from fitting.statistics._score import (
    bic,
    chi2_sf,
    chi_bar_square_sf,
    format_p,
    keep_effect,
    likelihood_ratio,
    score_test,
)

CRIT_05_1 = 3.841458820694124  # chi2 0.95 quantile, 1 dof
CRIT_05_2 = 5.991464547107979  # 2 dof


def linear_problem(rng, n=200, p=3, k=2, rho=0.3):
    """Nuisance regressors `Xb` (with a constant) and candidate regressors `Xe`
    correlated with them by about `rho`."""
    Xb = np.column_stack([np.ones(n), rng.standard_normal((n, p - 1))])
    Xe = rho * Xb[:, 1:2] + rng.standard_normal((n, k))
    return Xb, Xe


def baseline_residual(Xb, y):
    """Model minus data at the least-squares fit of the nuisance parameters only."""
    b = np.linalg.lstsq(Xb, y, rcond=None)[0]
    return Xb @ b - y


# --------------------------------------------------------------------------------------
# chi2_sf
# --------------------------------------------------------------------------------------


def test_chi2_sf_known_values():
    assert chi2_sf(CRIT_05_1, 1) == pytest.approx(0.05, rel=1e-12)
    assert chi2_sf(CRIT_05_2, 2) == pytest.approx(0.05, rel=1e-12)
    assert chi2_sf(6.634896601021214, 1) == pytest.approx(0.01, rel=1e-12)
    assert chi2_sf(0.0, 3) == 1.0
    assert chi2_sf(-1.0, 3) == 1.0
    assert chi2_sf(1.0, 0) == 0.0 and chi2_sf(0.0, 0) == 1.0


@pytest.mark.parametrize("x", [1e-6, 0.3, 1.0, 2.5, 7.0, 30.0, 100.0, 400.0, 1400.0])
def test_chi2_sf_closed_forms(x):
    # k = 1: erfc(sqrt(x/2)); k = 2: exp(-x/2); k = 3: erfc(.) + sqrt(2x/pi) exp(-x/2).
    s = math.sqrt(x / 2)
    assert chi2_sf(x, 1) == pytest.approx(math.erfc(s), rel=1e-12, abs=1e-300)
    assert chi2_sf(x, 2) == pytest.approx(math.exp(-x / 2), rel=1e-12, abs=1e-300)
    k3 = math.erfc(s) + math.sqrt(2 * x / math.pi) * math.exp(-x / 2)
    assert chi2_sf(x, 3) == pytest.approx(k3, rel=1e-11, abs=1e-300)


def test_chi2_sf_large_tail_and_arrays():
    # Far tail keeps relative accuracy: 1.52e-23 = erfc(sqrt(50)).
    assert chi2_sf(100.0, 1) == pytest.approx(1.5239706048320995e-23, rel=1e-12)
    assert 0 < chi2_sf(1400.0, 1) < 1e-300
    assert chi2_sf(1e5, 1) == 0.0
    x = np.array([1.0, 2.0, 3.0])
    out = chi2_sf(x, np.array([1, 2, 3]))
    assert out.shape == (3,) and out[1] == pytest.approx(math.exp(-1.0))
    # Large dof: right-skewed, so the sf at the mean k is just below 1/2 (0.4941).
    assert chi2_sf(1000.0, 1000) == pytest.approx(0.494052853829, rel=1e-9)
    with pytest.raises(ValueError, match="dof"):
        chi2_sf(1.0, -1)


def test_chi2_sf_against_scipy():
    stats = pytest.importorskip("scipy.stats")
    x = np.array([0.01, 0.5, 1.0, 3.0, 10.0, 40.0, 150.0])
    for k in (1, 2, 5, 20, 57):
        np.testing.assert_allclose(chi2_sf(x, k), stats.chi2.sf(x, k), rtol=1e-10, atol=0)
    assert stats.chi2.isf(0.05, 1) == pytest.approx(CRIT_05_1, rel=1e-10)


def test_chi2_sf_conventions_scipy_lacks():
    # The wrapper's own conventions over random arguments: x <= 0 gives 1 for every
    # k >= 0 (k = 0 included, where scipy answers NaN); k = 0 is the point mass at 0;
    # NaN in gives NaN out; a negative k in an array is refused.
    rng = np.random.default_rng(3)
    k = np.concatenate([[0.0, 0.0], rng.uniform(0.0, 60.0, 40), rng.integers(1, 30, 20)])
    x_neg = -rng.exponential(10.0, k.size)
    x_neg[:3] = 0.0
    x_neg[3] = -np.inf
    np.testing.assert_array_equal(chi2_sf(x_neg, k), 1.0)
    x_pos = np.concatenate([[1e-300, np.inf], rng.exponential(10.0, 50)])
    np.testing.assert_array_equal(chi2_sf(x_pos, 0), 0.0)
    grid = chi2_sf(x_pos[:, None], np.array([0, 1, 2]))
    assert grid.shape == (x_pos.size, 3)
    np.testing.assert_array_equal(grid[:, 0], 0.0)
    np.testing.assert_allclose(grid[:, 2], np.exp(-x_pos / 2), rtol=1e-12, atol=0)
    for x, dof in [(math.nan, 0), (math.nan, 3), (1.0, math.nan), (-1.0, math.nan)]:
        assert math.isnan(chi2_sf(x, dof))
    assert np.all(np.isnan(chi2_sf(np.array([math.nan, 1.0]), np.array([0.0, math.nan]))))
    with pytest.raises(ValueError, match=r"dof k = -0\.5 must be >= 0"):
        chi2_sf(1.0, np.array([1.0, -0.5]))


def test_chi_bar_square_point_mass_drops_out_above_zero():
    # The weight w_0 of the zero-dimensional component counts only at x <= 0.
    rng = np.random.default_rng(4)
    for _ in range(20):
        w = rng.dirichlet(np.ones(3))
        offset = int(rng.integers(0, 3))
        x = float(rng.exponential(5.0))
        mixed = w[1] * chi2_sf(x, offset + 1) + w[2] * chi2_sf(x, offset + 2)
        if offset:
            mixed += w[0] * chi2_sf(x, offset)
        assert chi_bar_square_sf(x, w, offset) == pytest.approx(mixed, rel=1e-12)
        assert chi_bar_square_sf(-x, w, offset) == pytest.approx(1.0, rel=1e-12)


# --------------------------------------------------------------------------------------
# Score test: exact identities in the linear case.
# --------------------------------------------------------------------------------------


def test_score_equals_lr_and_wald_in_linear_model():
    rng = np.random.default_rng(0)
    n, sigma = 200, 0.7
    Xb, Xe = linear_problem(rng, n=n)
    y = Xb @ [1.0, -2.0, 0.5] + Xe @ [0.05, -0.08] + sigma * rng.standard_normal(n)
    r = baseline_residual(Xb, y)
    res = score_test(r, Xb, Xe, sigma**2)

    X = np.column_stack([Xb, Xe])
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    rss0 = float(r @ r)
    rss1 = float(np.sum((X @ coef - y) ** 2))
    lr = (rss0 - rss1) / sigma**2
    e_hat = coef[3:]
    cov_e = sigma**2 * np.linalg.inv(X.T @ X)[3:, 3:]
    wald = float(e_hat @ np.linalg.solve(cov_e, e_hat))

    assert res.identifiable and res.dof == 2 and res.rank == 2
    assert res.statistic == pytest.approx(lr, rel=1e-10)
    assert res.statistic == pytest.approx(wald, rel=1e-10)
    assert res.p_value == pytest.approx(chi2_sf(lr, 2), rel=1e-10)
    assert res.expected_drop == pytest.approx(rss0 - rss1, rel=1e-10)
    # The one-step direction is the least-squares estimate; its standard error too.
    np.testing.assert_allclose(res.direction, e_hat, rtol=1e-10)
    np.testing.assert_allclose(res.standard_error, np.sqrt(np.diag(cov_e)), rtol=1e-10)
    # The nuisance step lands on the full fit's nuisance parameters.
    b0 = np.linalg.lstsq(Xb, y, rcond=None)[0]
    np.testing.assert_allclose(b0 + res.nuisance_step, coef[:3], rtol=1e-9, atol=1e-12)
    # The known-sigma2 LR agrees.
    assert likelihood_ratio(rss0, rss1, n, 2, sigma2=sigma**2).statistic == pytest.approx(
        res.statistic, rel=1e-10
    )


def test_score_is_invariant_to_parameter_units():
    rng = np.random.default_rng(1)
    Xb, Xe = linear_problem(rng, n=100)
    y = Xb @ [1.0, 1.0, 1.0] + rng.standard_normal(100)
    r = baseline_residual(Xb, y)
    a = score_test(r, Xb, Xe, 1.0)
    scale = np.array([1e-6, 1e5])  # e.g. a compliance in rad/(N m) and a torque in N m
    b = score_test(r, Xb * [1e3, 1.0, 1e-4], Xe * scale, 1.0)
    assert b.statistic == pytest.approx(a.statistic, rel=1e-9)
    np.testing.assert_allclose(b.direction * scale, a.direction, rtol=1e-8)


# --------------------------------------------------------------------------------------
# Null distribution and power.
# --------------------------------------------------------------------------------------


def test_null_distribution_is_chi_square():
    """2000 seeds, sigma2 estimated from the baseline fit as the fitting engine will."""
    rng = np.random.default_rng(2)
    n, p, k, reps = 200, 3, 2, 2000
    Xb, Xe = linear_problem(rng, n=n, p=p, k=k)
    noise = rng.standard_normal((reps, n)) * 0.3
    Y = (Xb @ [0.5, 1.0, -1.0])[None, :] + noise
    # Residuals of the baseline fit for every seed in one batch.
    Q, _ = np.linalg.qr(Xb)
    R = -(noise - (noise @ Q) @ Q.T)
    stats = np.empty(reps)
    pvals = np.empty(reps)
    for i in range(reps):
        r = R[i]
        res = score_test(r, Xb, Xe, float(r @ r) / (n - p))
        stats[i], pvals[i] = res.statistic, res.p_value
    assert np.allclose(R[0], baseline_residual(Xb, Y[0]))
    rate = float(np.mean(pvals < 0.05))
    assert abs(rate - 0.05) < 0.015, rate
    assert abs(float(np.mean(stats < CRIT_05_2)) - 0.95) < 0.015
    # Mean of a chi2_2 is 2 (sd of the mean ~0.045).
    assert abs(float(np.mean(stats)) - 2.0) < 0.15


def test_power_against_a_true_effect():
    """An effect of 5 standard errors is found at alpha = 0.01 (power ~0.99)."""
    rng = np.random.default_rng(3)
    n, sigma = 400, 1.0
    Xb, Xe = linear_problem(rng, n=n, k=1)
    Q, _ = np.linalg.qr(Xb)
    z = Xe[:, 0] - Q @ (Q.T @ Xe[:, 0])
    e_true = 5 * sigma / np.linalg.norm(z)  # 5 standard errors
    hits = []
    for seed in range(200):
        noise = np.random.default_rng(1000 + seed).standard_normal(n) * sigma
        y = Xb @ [1.0, 0.0, 2.0] + Xe[:, 0] * e_true + noise
        r = baseline_residual(Xb, y)
        res = score_test(r, Xb, Xe, float(r @ r) / (n - 3), one_sided=[True])
        hits.append(res.p_value < 0.01)
        if seed == 0:
            assert res.direction[0] == pytest.approx(e_true, rel=0.5)
    assert np.mean(hits) > 0.95


# --------------------------------------------------------------------------------------
# Identifiability.
# --------------------------------------------------------------------------------------


def test_candidate_in_span_of_nuisance_is_not_identifiable():
    rng = np.random.default_rng(4)
    Xb, _ = linear_problem(rng, n=150)
    y = Xb @ [1.0, 2.0, 3.0] + rng.standard_normal(150)
    r = baseline_residual(Xb, y)
    Je = Xb @ [[0.3], [-1.0], [2.0]]  # e.g. a sensor offset when a constant is fitted
    res = score_test(r, Xb, Je, 1.0)
    assert not res.identifiable
    assert res.statistic == 0.0 and res.p_value == 1.0 and res.dof == 0
    assert res.not_identifiable == (0,)
    assert res.sin_angle == 0.0
    np.testing.assert_array_equal(res.direction, [0.0])
    # One identifiable column and one in the span: the test runs on the first.
    Je2 = np.column_stack([rng.standard_normal(150), Xb[:, 1]])
    res2 = score_test(r, Xb, Je2, 1.0)
    assert not res2.identifiable and res2.rank == 1 and res2.dof == 1
    assert res2.not_identifiable == (1,)
    alone = score_test(r, Xb, Je2[:, :1], 1.0)
    assert res2.statistic == pytest.approx(alone.statistic, rel=1e-10)
    # A column with no first-order effect at the null (e.g. mesh damping when the
    # compliance is 0) is not identifiable either.
    res3 = score_test(r, Xb, np.column_stack([Je2[:, 0], np.zeros(150)]), 1.0)
    assert res3.not_identifiable == (1,) and res3.dof == 1


def test_rank_deficient_nuisance_jacobian():
    rng = np.random.default_rng(5)
    Xb, Xe = linear_problem(rng, n=120)
    Xb_dup = np.column_stack([Xb, Xb[:, 1] * 2.0])  # a redundant nuisance parameter
    y = Xb @ [0.1, 0.2, 0.3] + rng.standard_normal(120)
    r = baseline_residual(Xb, y)
    a = score_test(r, Xb, Xe, 1.0)
    b = score_test(r, Xb_dup, Xe, 1.0)
    assert b.identifiable and b.statistic == pytest.approx(a.statistic, rel=1e-9)
    # No nuisance parameters at all.
    c = score_test(r, np.zeros((120, 0)), Xe, 1.0)
    assert c.dof == 2 and c.nuisance_step.shape == (0,)


def test_input_validation():
    r = np.zeros(10)
    with pytest.raises(ValueError, match="J_e must have shape"):
        score_test(r, np.ones((10, 1)), np.ones((9, 1)), 1.0)
    with pytest.raises(ValueError, match="sigma2"):
        score_test(r, np.ones((10, 1)), np.ones((10, 1)), 0.0)
    with pytest.raises(ValueError, match="one_sided has 2 entries"):
        score_test(r, np.ones((10, 1)), np.ones((10, 1)), 1.0, one_sided=[True, False])


# --------------------------------------------------------------------------------------
# One-sided parameters: chi-bar-square.
# --------------------------------------------------------------------------------------


def test_one_sided_halves_p_or_gives_one():
    rng = np.random.default_rng(6)
    n = 200
    Xb, Xe = linear_problem(rng, n=n, k=1)
    for sign in (+1.0, -1.0):
        y = Xb @ [1.0, 1.0, 1.0] + sign * 0.25 * Xe[:, 0] + rng.standard_normal(n)
        r = baseline_residual(Xb, y)
        two = score_test(r, Xb, Xe, 1.0)
        one = score_test(r, Xb, Xe, 1.0, one_sided=True)
        assert np.sign(two.direction[0]) == sign
        if sign > 0:
            assert one.p_value == pytest.approx(two.p_value / 2, rel=1e-12)
            assert one.statistic == pytest.approx(two.statistic)
            np.testing.assert_allclose(one.constrained_direction, two.direction)
        else:
            assert one.p_value == 1.0 and one.statistic == 0.0 and one.expected_drop == 0.0
            np.testing.assert_array_equal(one.constrained_direction, [0.0])
        assert one.one_sided == (True,)


def test_one_sided_null_rates_are_exact():
    """Under the null the chi-bar-square p-values reject at the nominal rate: k = 1
    (weights 1/2, 1/2) and k = 2 with correlated estimates (weights from arccos)."""
    rng = np.random.default_rng(7)
    n, reps = 120, 1000
    Xb, Xe = linear_problem(rng, n=n, k=2, rho=0.0)
    Xe[:, 1] += 0.8 * Xe[:, 0]  # correlated candidate parameters
    Q, _ = np.linalg.qr(Xb)
    noise = rng.standard_normal((reps, n))
    R = noise - (noise @ Q) @ Q.T
    p1 = np.empty(reps)
    p2 = np.empty(reps)
    for i in range(reps):
        p1[i] = score_test(R[i], Xb, Xe[:, :1], 1.0, one_sided=[True]).p_value
        p2[i] = score_test(R[i], Xb, Xe, 1.0, one_sided=[True, True]).p_value
    for p in (p1, p2):  # binomial sd 0.007
        assert abs(float(np.mean(p < 0.05)) - 0.05) < 0.02
    # Half the time the direction is negative and p = 1 exactly.
    assert abs(float(np.mean(p1 == 1.0)) - 0.5) < 0.05


def test_chi_bar_weights_and_mixed_sides():
    rng = np.random.default_rng(8)
    n = 150
    Xb, Xe = linear_problem(rng, n=n, k=3, rho=0.0)
    y = Xb @ [1.0, 0.0, 0.0] + rng.standard_normal(n)
    r = baseline_residual(Xb, y)
    two = score_test(r, Xb, Xe[:, :2], 1.0)
    mixed = score_test(r, Xb, Xe[:, :2], 1.0, one_sided=[True, False])
    assert mixed.weights == (0.5, 0.5)
    assert mixed.statistic <= two.statistic + 1e-12
    both = score_test(r, Xb, Xe[:, :2], 1.0, one_sided=[True, True])
    assert sum(both.weights) == pytest.approx(1.0)
    assert both.weights[1] == pytest.approx(0.5)
    three = score_test(r, Xb, Xe, 1.0, one_sided=True)  # Monte Carlo weights
    assert sum(three.weights) == pytest.approx(1.0) and len(three.weights) == 4
    # Nearly orthogonal columns: binomial weights 1/8, 3/8, 3/8, 1/8.
    np.testing.assert_allclose(three.weights, [1 / 8, 3 / 8, 3 / 8, 1 / 8], atol=0.04)
    assert chi_bar_square_sf(0.0, (0.5, 0.5)) == 1.0
    assert chi_bar_square_sf(CRIT_05_1, (0.5, 0.5)) == pytest.approx(0.025)


# --------------------------------------------------------------------------------------
# LR, BIC and the keep rule.
# --------------------------------------------------------------------------------------


def test_likelihood_ratio_forms():
    lr = likelihood_ratio(110.0, 100.0, 1000, 1)
    assert lr.statistic == pytest.approx(1000 * math.log(1.1))
    stat, p = lr
    assert p == pytest.approx(chi2_sf(stat, 1))
    known = likelihood_ratio(110.0, 100.0, 1000, 1, sigma2=0.1)
    assert known.statistic == pytest.approx(100.0)
    half = likelihood_ratio(110.0, 100.0, 1000, 1, n_one_sided=1)
    assert half.p_value == pytest.approx(lr.p_value / 2)
    assert likelihood_ratio(100.0, 101.0, 1000, 1).statistic == 0.0  # worse fit: clipped
    with pytest.raises(ValueError, match="n_one_sided"):
        likelihood_ratio(110.0, 100.0, 1000, 2, n_one_sided=2)
    with pytest.raises(ValueError, match="must be > 0"):
        likelihood_ratio(0.0, 1.0, 10, 1)


def test_bic():
    assert bic(50.0, 100, 3) == pytest.approx(100 * math.log(0.5) + 3 * math.log(100))
    with pytest.raises(ValueError, match="rss"):
        bic(0.0, 10, 1)


def test_keep_effect_decisions():
    n = 2000
    keep = keep_effect(1.0, 0.9, n, 1, n_params_null=3, n_candidates=8, name="coulomb_friction")
    assert keep.keep and keep.alpha_corrected == pytest.approx(0.01 / 8)
    assert keep.delta_bic < 0
    assert keep.reason.startswith("keep coulomb_friction: LR = 211 on 1 dof, p < 1e-6 < 0.00125")
    assert "Bonferroni-corrected over 8 candidates" in keep.reason
    assert "BIC falls by" in keep.reason

    # Significant at 0.01 alone but not after the Bonferroni correction; BIC rises.
    rss1 = 1.0 / math.exp(7.0 / n)  # LR = 7: p = 0.0082
    weak = keep_effect(1.0, rss1, n, 1, n_params_null=3, n_candidates=8, name="backlash")
    assert not weak.keep
    assert weak.reason.startswith("drop backlash: not significant: LR = 7 on 1 dof, p = 0.0082")
    assert "is not below 0.00125" in weak.reason and "BIC rises by" in weak.reason
    alone = keep_effect(1.0, rss1, n, 1, n_params_null=3, n_candidates=1, name="backlash")
    assert alone.lr.p_value < 0.01 and not alone.keep  # LR 7 < log(2000) = 7.6
    assert alone.reason.startswith("drop backlash: significant (")
    assert "but BIC rises by" in alone.reason

    # Significant and BIC falls, but many parameters: BIC decides.
    many = keep_effect(1.0, 0.99, n, 5, n_params_null=3, name="sensor_offset")
    assert many.lr.p_value < 0.01 and many.delta_bic > 0 and not many.keep

    with pytest.raises(ValueError, match="n_candidates"):
        keep_effect(1.0, 0.9, n, 1, 3, n_candidates=0)


def test_format_p():
    assert format_p(0.034) == "p = 0.034"
    assert format_p(2.1e-5) == "p = 2e-5"
    assert format_p(3e-9) == "p < 1e-6"
    assert format_p(0.57) == "p = 0.57"

"""Residual diagnostics (`fitting.statistics._diagnostics`) on synthetic residuals whose structure
is known."""

import math

import numpy as np
import pytest

from fitting.statistics._diagnostics import (
    ModalComparison,
    _normal_quantile,
    autocorrelation,
    candidate_regressors,
    correlation_p_value,
    cross_correlation,
    describe,
    describe_modal_shifts,
    effective_sample_size,
    modal_shift,
    power_spectrum,
    regressor_correlations,
    spectrum_peaks,
    whiteness_test,
)


def ar1(rng, n, phi, sigma=1.0):
    e = rng.standard_normal(n) * sigma
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - phi**2)
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


# --------------------------------------------------------------------------------------
# Whiteness.
# --------------------------------------------------------------------------------------


def test_autocorrelation_definition_and_band():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(500) + 3.0
    lags, acf, band = autocorrelation(r, max_lag=10)
    np.testing.assert_array_equal(lags, np.arange(11))
    x = r - r.mean()
    direct = [np.sum(x[: x.size - k] * x[k:]) / np.sum(x * x) for k in range(11)]
    np.testing.assert_allclose(acf, direct, atol=1e-12)
    assert band == pytest.approx(2.5758293035489 / math.sqrt(500), rel=1e-9)
    assert _normal_quantile(0.95) == pytest.approx(1.959963984540054, rel=1e-10)
    with pytest.raises(ValueError, match="max_lag"):
        autocorrelation(r, max_lag=500)
    with pytest.raises(ValueError, match="one-dimensional"):
        autocorrelation(np.zeros((3, 3)))


def test_white_noise_passes_and_ar1_fails():
    rng = np.random.default_rng(1)
    white = whiteness_test(rng.standard_normal(1000), max_lag=20)
    assert white.p_value > 0.01 and white.dof == 20
    assert white.n_outside <= 2
    ar = whiteness_test(ar1(rng, 1000, 0.7), max_lag=20)
    assert ar.p_value < 1e-6
    assert ar.lag1 == pytest.approx(0.7, abs=0.06)
    assert ar.n_outside >= 3 and ar.fraction_outside == ar.n_outside / 20
    # Ljung-Box by hand.
    r = rng.standard_normal(200)
    _, acf, _ = autocorrelation(r, 5)
    q = 200 * 202 * sum(acf[k] ** 2 / (200 - k) for k in range(1, 6))
    assert whiteness_test(r, 5).statistic == pytest.approx(q, rel=1e-12)
    assert whiteness_test(r, 5, n_params=2).dof == 3


def test_whiteness_null_rate():
    """Ljung-Box p-values are close to uniform for white noise."""
    rng = np.random.default_rng(2)
    p = np.array([whiteness_test(x, 10).p_value for x in rng.standard_normal((400, 400))])
    assert abs(float(np.mean(p < 0.05)) - 0.05) < 0.035


# --------------------------------------------------------------------------------------
# Cross-correlation.
# --------------------------------------------------------------------------------------


def test_cross_correlation_finds_the_lag():
    rng = np.random.default_rng(3)
    n, lag = 2000, 7
    u_in = rng.standard_normal(n)
    r_in = rng.standard_normal(n)
    r_in[lag:] += 0.5 * u_in[:-lag]  # the residual follows the input 7 samples later
    lags, ccf, band = cross_correlation(r_in, u_in, max_lag=15)
    assert lags[0] == -15 and lags[-1] == 15 and ccf.size == 31
    assert int(lags[np.argmax(np.abs(ccf))]) == lag
    assert ccf[lags == lag][0] == pytest.approx(0.5 / math.sqrt(1.25), abs=0.05)
    assert np.count_nonzero(np.abs(ccf) > band) <= 3
    # Direct definition at one lag.
    x, y = r_in - r_in.mean(), u_in - u_in.mean()
    direct = np.sum(x[lag:] * y[: n - lag]) / math.sqrt(np.sum(x * x) * np.sum(y * y))
    assert ccf[lags == lag][0] == pytest.approx(direct, rel=1e-10)
    direct_neg = np.sum(x[: n - 3] * y[3:]) / math.sqrt(np.sum(x * x) * np.sum(y * y))
    assert ccf[lags == -3][0] == pytest.approx(direct_neg, rel=1e-8, abs=1e-12)
    sentence = describe(cross=(lags, ccf, band), dt=0.01)[0]
    assert sentence.startswith("residual correlates with past e_a: peak r = 0.4")
    assert "at lag 7 (0.07 s)" in sentence


def test_cross_correlation_bartlett_band_is_wider_for_coloured_signals():
    rng = np.random.default_rng(4)
    r, u = ar1(rng, 1000, 0.9), ar1(rng, 1000, 0.9)
    white = cross_correlation(r, u, 20).band
    bart = cross_correlation(r, u, 20, band="bartlett").band
    assert bart > 2 * white
    with pytest.raises(ValueError, match="same length"):
        cross_correlation(r, u[:-1], 5)


# --------------------------------------------------------------------------------------
# Spectrum.
# --------------------------------------------------------------------------------------


def test_power_spectrum_integrates_to_the_variance():
    rng = np.random.default_rng(5)
    x = rng.standard_normal(4096)
    f, p = power_spectrum(x, 0.01, nperseg=256)
    assert f[-1] == pytest.approx(50.0)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.1)


def test_spectrum_peaks_find_buried_sinusoids():
    rng = np.random.default_rng(6)
    dt, n = 0.01, 2000
    t = np.arange(n) * dt
    r = 0.4 * np.sin(2 * np.pi * 3.37 * t) + 0.2 * np.sin(2 * np.pi * 11.9 * t + 1.0)
    r = r + rng.standard_normal(n)  # SNR: signal power 0.1 against noise power 1
    peaks = spectrum_peaks(r, dt, n_peaks=2)
    bin_hz = 1 / (n // 2 * dt)
    assert len(peaks) == 2
    assert abs(peaks[0].frequency_hz - 3.37) < bin_hz
    assert abs(peaks[1].frequency_hz - 11.9) < bin_hz
    f0, frac0 = peaks[0]
    assert 0.05 < frac0 < 0.2  # 0.08 of the power is in the first sinusoid
    assert peaks[0].power_fraction > peaks[1].power_fraction
    assert describe(peaks=peaks)[0].startswith("residual spectrum peaks at 3.3")
    # A pure tone: nearly all the power in its peak.
    pure = spectrum_peaks(np.sin(2 * np.pi * 5.0 * t), dt, n_peaks=1)[0]
    assert pure.frequency_hz == pytest.approx(5.0, abs=0.05)
    assert pure.power_fraction > 0.99


# --------------------------------------------------------------------------------------
# Correlation with candidate signals.
# --------------------------------------------------------------------------------------


def test_correlation_p_value_matches_student_t():
    stats = pytest.importorskip("scipy.stats")
    for rho, nu in [(0.1, 998), (0.41, 118), (-0.3, 20), (0.02, 5000)]:
        t = rho * math.sqrt(nu / (1 - rho**2))
        assert correlation_p_value(rho, nu) == pytest.approx(2 * stats.t.sf(abs(t), nu), rel=1e-9)
    assert correlation_p_value(0.5, 0) == 1.0


def test_correlation_p_value_closed_forms_and_conventions():
    # nu = 1: t is Cauchy, p = 1 - (2/pi) asin|rho|; nu = 2: p = 1 - |rho|.
    rng = np.random.default_rng(5)
    for rho in rng.uniform(-0.999, 0.999, 30):
        one = 1 - 2 / math.pi * math.asin(abs(rho))
        assert correlation_p_value(rho, 1) == pytest.approx(one, rel=1e-10)
        assert correlation_p_value(rho, 2) == pytest.approx(1 - abs(rho), rel=1e-10)
        # No degrees of freedom left: no evidence (scipy's betainc answers NaN).
        assert correlation_p_value(rho, -float(rng.exponential(3.0))) == 1.0
    assert correlation_p_value(1.0, 50) == 0.0 and correlation_p_value(-1.0, 50) == 0.0
    assert math.isnan(correlation_p_value(math.nan, 50))
    assert math.isnan(correlation_p_value(0.3, math.nan))


def test_normal_quantile_is_two_sided():
    # P(|N(0, 1)| > z) = 1 - confidence, checked with math.erfc.
    for conf in np.random.default_rng(6).uniform(0.01, 0.999999, 30):
        z = _normal_quantile(float(conf))
        assert math.erfc(z / math.sqrt(2)) == pytest.approx(1 - conf, rel=1e-9)
    for bad in (0.0, 1.0, 1.5, math.nan):
        with pytest.raises(ValueError, match="confidence"):
            _normal_quantile(bad)


def test_regressor_correlation_finds_coulomb_signature():
    rng = np.random.default_rng(7)
    dt, n = 0.01, 1500
    t = np.arange(n) * dt
    theta_dot = np.sin(2 * np.pi * 0.4 * t) * np.exp(-0.2 * t)
    e_a = 3.0 * np.cos(2 * np.pi * 0.4 * t) * np.exp(-0.3 * t)
    r = 0.05 * np.sign(theta_dot) + 0.05 * rng.standard_normal(n)
    cands = candidate_regressors(theta_dot, e_a)
    assert set(cands) == {"theta_dot", "sgn(theta_dot)", "e_a", "|e_a|<e_0", "constant"}
    out = regressor_correlations(r, cands)
    best = max(out, key=lambda k: abs(out[k].corr))
    assert best == "sgn(theta_dot)"
    corr, p = out["sgn(theta_dot)"]
    assert corr > 0.6 and p < 1e-6
    assert out["constant"].centered is False
    sentences = describe(correlations=out)
    assert sentences[0].startswith("residual correlates with sgn(theta_dot) (r = 0.")


def test_effective_n_lowers_significance_for_autocorrelated_data():
    rng = np.random.default_rng(8)
    n = 2000
    r, x = ar1(rng, n, 0.95), ar1(rng, n, 0.95)  # independent, both smooth
    naive = regressor_correlations(r, {"x": x}, effective_n=False)["x"]
    fixed = regressor_correlations(r, {"x": x})["x"]
    assert fixed.corr == naive.corr
    assert fixed.n_effective < n / 10
    assert fixed.n_effective == pytest.approx(effective_sample_size(r, x))
    assert fixed.p_value > naive.p_value
    assert fixed.p_value_white == pytest.approx(naive.p_value)
    # Over many independent smooth pairs the naive test rejects far too often; the
    # corrected one near its level.
    naive_rej, fixed_rej = 0, 0
    for seed in range(100):
        g = np.random.default_rng(100 + seed)
        c = regressor_correlations(ar1(g, 600, 0.9), {"x": ar1(g, 600, 0.9)})["x"]
        naive_rej += c.p_value_white < 0.05
        fixed_rej += c.p_value < 0.05
    assert naive_rej > 30
    assert fixed_rej < 15
    # Mean of an AR(1): N (1 - a)/(1 + a).
    assert effective_sample_size(r) == pytest.approx(n * (1 - 0.95) / (1 + 0.95), rel=0.3)


# --------------------------------------------------------------------------------------
# Modes.
# --------------------------------------------------------------------------------------


def test_modal_shift_matches_and_measures():
    model = [(1.50, 1.0), (9.40, 0.5), (26.3, 0.4)]
    data = [(27.0, 0.9), (1.38, 2.2)]  # out of order; the second mode not identified
    cmp = modal_shift(model, data)
    assert isinstance(cmp, ModalComparison)
    assert [p.mode for p in cmp.pairs] == [1, 3]
    first, third = cmp.pairs
    assert first.relative_shift == pytest.approx((1.38 - 1.50) / 1.50)
    assert first.damping_difference == pytest.approx(1.2)
    assert third.data_frequency_hz == 27.0
    assert cmp.unmatched_model == [(9.40, 0.5)] and cmp.unmatched_data == []
    # Too far apart to match.
    assert modal_shift([(1.0, 1.0)], [(2.0, 1.0)]).pairs == []
    # The nearest match wins when two data modes compete.
    close = modal_shift([(10.0, 1.0)], [(8.5, 1.0), (10.4, 1.0)])
    assert close.pairs[0].data_frequency_hz == 10.4
    assert close.unmatched_data == [(8.5, 1.0)]
    with pytest.raises(ValueError, match="frequency > 0"):
        modal_shift([(0.0, 1.0)], data)


def test_modal_shift_sentences():
    model = [(1.50, 1.0), (9.40, 0.5)]
    air = modal_shift(model, [(1.38, 2.2), (9.3, 0.6)])
    vac = modal_shift(model, [(1.385, 1.1), (9.6, 0.5)])
    one = describe_modal_shifts(air)
    assert one[0] == (
        "first-mode frequency 8 % below the model, damping 1.2 percentage points above the model's"
    )
    both = describe(modal={"air": air, "vacuum": vac})
    assert both[0].startswith("first-mode frequency 8 % below the model in air and vacuum alike")
    assert (
        "second-mode frequency 1 % below the model in air, 2 % above the model in vacuum"
        in (both[1])
    )


# --------------------------------------------------------------------------------------
# Sentences.
# --------------------------------------------------------------------------------------


def test_describe_whiteness_sentence():
    rng = np.random.default_rng(9)
    bad = whiteness_test(ar1(rng, 1000, 0.9), 20)
    text = describe(whiteness=bad)[0]
    assert text.startswith("residual is not white: Ljung-Box Q = ")
    assert "on 20 lags, p < 1e-6;" in text and "of 20 lags outside the 99 % band" in text
    good = describe(whiteness=whiteness_test(rng.standard_normal(1000), 20))[0]
    assert good.startswith("residual is consistent with white noise")
    none = describe(
        correlations=regressor_correlations(
            rng.standard_normal(500), {"e_a": rng.standard_normal(500)}
        )
    )
    assert none == ["residual correlates with none of e_a at the 1 % level"]

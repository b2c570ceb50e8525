"""The residual's noise model (`fitting.statistics._noise`, issue 32 item 4) on
synthetic residuals, no ODE: it recovers an AR(1) coefficient up to 0.95, mains hum
at its alias (a line at Nyquist included), a quantisation grid and its floor; the
innovations of noise it describes pass the whiteness test at about its level; and a
structured misfit where the panel responds neither inflates the floor nor passes for
noise. The seeds here are not the benchmark's (`benchmarks/verdict_controls.py`
draws from `default_rng([seed, 32])`, seeds 1000 on)."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import scipy.signal

from benchmarks.noise_model import direct as explained_direct
from fitting.statistics._noise import (
    NoisePolicy,
    _explained,
    estimate_noise,
    grid_step,
    whitened_series,
)
from fitting.statistics._whiteness import whiteness_test
from jslew import InvalidInput


def ar1(n: int, phi: float, rng) -> np.ndarray:
    """Stationary AR(1) of unit variance."""
    w = rng.standard_normal(n)
    if phi:
        w[1:] = scipy.signal.lfilter([math.sqrt(1 - phi**2)], [1, -phi], w[1:], zi=[phi * w[0]])[0]
    return w


def slew(t: np.ndarray, scale: float = 200.0) -> np.ndarray:
    """A slew-like signal: a step response with a lightly damped mode, settled within
    the record, `scale` times the unit noise."""
    return scale * (1 - np.exp(-0.8 * t) * (np.cos(2.1 * t) + 0.4 * np.sin(2.1 * t))) + (
        0.2 * scale * np.exp(-0.3 * t) * np.sin(2 * np.pi * 3.3 * t)
    )


def innovations_p(r, noise) -> float:
    z = whitened_series(r, noise)
    return whiteness_test(z, 20, n_params=noise.order).p_value


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8, 0.95])
def test_ar1_coefficient_and_variance_are_recovered(phi):
    """AR(1) noise on 8 s at 50 Hz beside a slew: the lag-one coefficient within 0.06
    (its sampling spread is about 0.02 at 0.95), the variance within the AR(1)
    sample variance's own spread, and the innovations white."""
    rng = np.random.default_rng([7, int(100 * phi)])
    t = np.arange(401) * 0.02
    phis, ratios, pvals = [], [], []
    for _ in range(30):
        x = ar1(t.size, phi, rng)
        nm = estimate_noise(x, 0.02, y=slew(t) + x)
        phis.append(nm.phi)
        ratios.append(nm.variance / np.mean((x - x.mean()) ** 2))
        pvals.append(innovations_p(x, nm))
    assert abs(np.median(phis) - phi) < 0.06, (phi, np.median(phis))
    assert abs(np.median(ratios) - 1) < 0.1, np.median(ratios)
    assert np.mean(np.array(pvals) < 0.01) <= 0.1, pvals


@pytest.mark.parametrize(
    ("mains", "rate", "n", "apparent"),
    [
        (50.0, 100.0, 801, 50.0),  # at Nyquist, odd N: half a bin beyond the last bin
        (50.0, 100.0, 800, 50.0),  # at Nyquist, even N: the last bin
        (60.0, 100.0, 801, 40.0),  # aliased
        (60.0, 50.0, 401, 10.0),  # aliased
        (50.0, 200.0, 1601, 50.0),
    ],
)
def test_hum_is_found_at_its_alias_and_counted_as_noise(mains, rate, n, apparent):
    rng = np.random.default_rng([11, int(mains), int(rate), n])
    t = np.arange(n) / rate
    for _ in range(5):
        hum = 0.8 * np.sin(2 * np.pi * mains * t + rng.uniform(0, 2 * np.pi))
        x = rng.standard_normal(n) + hum
        nm = estimate_noise(x, 1 / rate)
        # At Nyquist the line is (-1)^t 0.8 sin(phase): found where it has power.
        if np.mean(hum**2) > 0.05:
            assert any(abs(f - apparent) < 0.1 for f in nm.hum_hz), (nm.hum_hz, apparent)
        truth = np.mean((x - x.mean()) ** 2)
        assert abs(nm.variance / truth - 1) < 0.15, (nm.variance, truth)
        assert innovations_p(x, nm) > 1e-3
        # Without the line the innovations are not white (a line this strong).
        if abs(np.mean(hum**2)) > 0.1:
            assert whiteness_test(x - x.mean(), 20).p_value < 1e-3


def test_no_hum_is_found_in_white_noise_and_a_mode_is_not_hum():
    """False alarms at about the policy's level; a line away from mains aliases (a
    mode) is never taken as hum."""
    rng = np.random.default_rng(5)
    t = np.arange(801) / 100.0
    found = 0
    for _ in range(60):
        x = rng.standard_normal(t.size)
        found += bool(estimate_noise(x, 0.01).hum_hz)
    assert found <= 3, found
    mode = 3 * np.sin(2 * np.pi * 7.3 * t)
    assert estimate_noise(rng.standard_normal(t.size) + mode, 0.01).hum_hz == ()


def test_quantisation_grid_floor_and_whiteness():
    """A channel on a coarse ADC grid (step 2 to 12 noise sigmas): the grid is found,
    the floor is sigma^2 + q^2/12 on average and the residual's noise per record, and
    the innovations pass where the plain residual, whose rounding error follows the
    signal, fails."""
    rng = np.random.default_rng(13)
    t = np.arange(401) * 0.02
    sig = slew(t, 50.0)
    ratios, realised, p_model, p_plain = [], [], [], []
    for _ in range(40):
        q = rng.uniform(2, 12)
        y = q * np.round((sig + rng.standard_normal(t.size)) / q)
        assert grid_step(y) == pytest.approx(q, rel=1e-9)
        r = sig - y
        nm = estimate_noise(r, 0.02, y=y)
        assert nm.grid == pytest.approx(q, rel=1e-9)
        ratios.append(nm.variance / (1 + q**2 / 12))
        realised.append(nm.variance / np.mean((r - r.mean()) ** 2))
        p_model.append(innovations_p(r, nm))
        p_plain.append(whiteness_test(r - r.mean(), 20).p_value)
    # On average q^2/12; per record the rounding error's own realisation (a settled
    # signal sits at one grid value for seconds), all of it counted.
    assert abs(np.median(ratios) - 1) < 0.1, ratios
    assert abs(np.median(realised) - 1) < 0.05, realised
    assert max(np.abs(np.array(realised) - 1)) < 0.3, realised  # the band's spread
    assert np.mean(np.array(p_model) < 0.01) <= 0.1, p_model
    assert np.mean(np.array(p_plain) < 0.01) > 0.2  # the rounding error is not white
    assert grid_step(sig + rng.standard_normal(t.size)) == 0.0  # floats: no grid


def test_floor_is_not_inflated_by_a_misfit_where_the_panel_responds():
    """White noise plus a structured misfit in the slew's band (a slow transient and
    a ringing mode, 20x the noise variance): the noise band is white and the floor is
    the noise's; without the data (the whole residual) the misfit would be
    counted. The misfit's innovations are not white."""
    rng = np.random.default_rng(17)
    t = np.arange(401) * 0.02
    ratios, whole, p = [], [], []
    for k in range(20):
        noise = rng.standard_normal(t.size)
        misfit = 6 * np.exp(-0.5 * t) * np.sin(2 * np.pi * 0.35 * t + k) + 4 * np.exp(
            -0.3 * t
        ) * np.sin(2 * np.pi * 3.3 * t)
        r = misfit - noise  # model - data, the data slew + noise
        nm = estimate_noise(r, 0.02, y=slew(t) + noise)
        ratios.append(nm.variance / np.mean(noise**2))
        whole.append(estimate_noise(r, 0.02).variance / np.mean(noise**2))
        p.append(innovations_p(r, nm))
    # A floor averages its channels (8 in the lab's pair of records): over any 8 of
    # these records it is within 20 % of the noise; one record's estimate spreads by
    # the band's own sampling (180 of 200 bins, about 10 % rms).
    ratios = np.array(ratios)
    assert abs(np.median(ratios) - 1) < 0.1, ratios
    assert max(abs(np.mean(ratios[i : i + 8]) - 1) for i in range(0, 13)) < 0.2, ratios
    assert np.median(whole) > 1.3, whole  # the misfit, counted as noise
    assert max(p) < 1e-3, p


def test_policy_is_checked():
    with pytest.raises(InvalidInput, match="whiteness_lags = 3 must exceed max_ar_order = 4"):
        NoisePolicy(whiteness_lags=3)
    with pytest.raises(InvalidInput, match="max_ar_order"):
        NoisePolicy(max_ar_order=-1)


def test_a_white_residual_keeps_a_white_model_beside_a_coloured_band():
    """A residual that is white as a whole (Burg by BIC: order 0; Ljung-Box raw p 0.28)
    whose noise band alone looks coloured (Whittle's AR(3) there) is white noise: the
    band's bins are the whole's, so a colour the whole does not show is not the
    noise's. tests/data/white_residual_coloured_band.npz is such a residual as the
    loop met it: the vacuum pot channel of benchmarks/realistic.py's "short slow (10 s
    at 50 Hz)" at seed 2, its final fit (the truth's own residual is the same to 2 %),
    pure white lab noise; the band's model made its innovations fail the test (Q 52)."""
    d = np.load(pathlib.Path(__file__).parent / "data" / "white_residual_coloured_band.npz")
    dt = float(np.median(np.diff(d["t"])))
    raw = whiteness_test(d["r"] - d["r"].mean(), 20, n_params=0)
    assert raw.p_value > 0.1  # white as a whole
    nz = estimate_noise(d["r"], dt, y=d["y"])
    assert nz.order == 0, nz.ar
    z = whitened_series(d["r"], nz)
    assert whiteness_test(z, 20, n_params=nz.order).p_value > 0.1
    assert abs(nz.variance / np.var(d["r"]) - 1) < 0.1  # at the band's level, near the whole's


@pytest.mark.parametrize("n", [101, 500, 501, 4701])
def test_the_hum_searchs_explained_sums_are_the_direct_ones(n):
    """`_explained` (chirp-z projections, closed-form Gram sums) against direct sums
    (`benchmarks.noise_model.direct`: cosine and sine regressors at every frequency),
    on the hum search's grids: a tenth of a bin apart, near 0, in the middle, and
    reaching Nyquist (the point appended, exactly at it on an even length)."""
    rng = np.random.default_rng(n)
    x = rng.normal(size=n) + 0.3 * np.cos(2 * np.pi * 0.123 * np.arange(n))
    for lo, hi in ((0.5, 3.0), (1.0, 7.3), (40.37, 52.9), (n / 2 - 12.3, n / 2)):
        grid = np.arange(lo, hi + 1e-9, 0.1)
        if hi >= n / 2 - 1e-9:
            grid = np.append(grid[grid < n / 2], n / 2)
        fast, direct = _explained(x, grid / n), explained_direct(x, grid / n)
        assert np.max(np.abs(fast - direct)) <= 1e-9 * np.max(np.abs(direct))

"""Tests of the Eigensystem Realization Algorithm (`jslew.era`:
`jslew.analysis._realisation`, `jslew.analysis._stabilisation`,
`jslew.analysis._windows`, `jslew.analysis._stabilisation_plot`)."""

import math
import os

import numpy as np
import pytest

from jslew.analysis._era import era
from jslew.analysis._realisation import DEFAULT_CMI_THRESHOLD, EraResult
from jslew.analysis._stabilisation import choose_order, stabilisation
from jslew.analysis._stabilisation_plot import plot_stabilisation
from jslew.analysis._windows import free_decay_window

DT = 0.01
T_END = 20.0
FREQS = np.array([0.38, 2.4, 6.7])  # Hz, undamped natural frequencies
ZETAS = np.array([0.07, 0.037, 0.013])  # damping ratios
SHAPES = np.array(  # one row per mode, one column per output
    [
        [1.0, 0.6, -0.3, 0.9],
        [0.5, -1.0, 0.8, 0.2],
        [-0.4, 0.3, 1.0, -0.7],
    ]
)
AMPS = np.array([1.0, 0.5, 0.3])
PHASES = np.array([0.3, -1.1, 2.0])


def _decay(t=None):
    """Three damped modes seen by four outputs: sum_j a_j s_j e^{-zeta w t} cos."""
    if t is None:
        t = np.arange(round(T_END / DT)) * DT
    y = np.zeros((t.size, SHAPES.shape[1]))
    for f, z, s, a, p in zip(FREQS, ZETAS, SHAPES, AMPS, PHASES, strict=True):
        w = 2 * np.pi * f
        wd = w * np.sqrt(1 - z * z)
        y += a * (np.exp(-z * w * t) * np.cos(wd * t + p))[:, None] * s[None, :]
    return t, y


def _noisy(y, snr_db=40.0, seed=1234):
    rms = np.sqrt(np.mean(y**2))
    sigma = rms / 10 ** (snr_db / 20)
    return y + np.random.default_rng(seed).standard_normal(y.shape) * sigma


def _match(modes, f):
    return min(modes, key=lambda md: abs(md.frequency_hz - f))


def test_noise_free_exact_given_order():
    t, y = _decay()
    res = era(y, DT, order=6)
    assert isinstance(res, EraResult)
    assert res.order == 6 and res.order_reason == "given"
    assert len(res.modes) == 3 and res.real_poles == []
    for j, md in enumerate(res.modes):  # sorted by frequency
        assert md.frequency_hz == pytest.approx(FREQS[j], rel=1e-6)
        assert md.damping_pct == pytest.approx(100 * ZETAS[j], rel=1e-6)
        # shape: the true shape scaled so its largest-|.| element is 1
        true = SHAPES[j] / SHAPES[j][np.argmax(np.abs(SHAPES[j]))]
        np.testing.assert_allclose(md.shape, true, atol=1e-8)
        # amplitude/phase at the reference sensor
        ref = np.argmax(np.abs(SHAPES[j]))
        assert md.amplitude == pytest.approx(AMPS[j] * abs(SHAPES[j][ref]), rel=1e-6)
        expect_phase = PHASES[j] + (math.pi if SHAPES[j][ref] < 0 else 0.0)
        dphase = np.angle(np.exp(1j * (md.phase_rad - expect_phase)))
        assert abs(dphase) < 1e-6
        assert md.mpc == pytest.approx(1.0, abs=1e-8)
        assert md.emac == pytest.approx(1.0, abs=1e-6)
        assert md.cmi == pytest.approx(100.0, abs=1e-4)
        assert md.is_structural
    # the realised model reproduces the record
    np.testing.assert_allclose(res.predict(y.shape[0]), y, atol=1e-8)
    rows = res.table()
    assert [r["mode"] for r in rows] == [1, 2, 3]
    assert set(rows[0]) == {
        "mode",
        "frequency_hz",
        "damping_pct",
        "emac",
        "mpc",
        "cmi",
        "msv",
        "is_structural",
    }
    assert max(r["msv"] for r in rows) == 1.0 and all(0 < r["msv"] <= 1 for r in rows)
    freqs = [r["frequency_hz"] for r in rows]
    assert freqs == sorted(freqs)


def test_single_output_1d():
    _, y = _decay()
    res = era(y[:, 1], DT, order=6)
    assert len(res.modes) == 3
    for j, md in enumerate(res.modes):
        assert md.frequency_hz == pytest.approx(FREQS[j], rel=1e-6)
        assert md.damping_pct == pytest.approx(100 * ZETAS[j], rel=1e-6)
        assert md.mpc == 1.0


def test_noisy_automatic_order():
    _, y = _decay()
    yn = _noisy(y, 40.0)
    res = era(yn, DT)
    assert 6 <= res.order <= 40
    assert "lowest order" in res.order_reason
    struct = res.structural_modes
    assert len(struct) == 3
    for j, md in enumerate(struct):
        assert md.frequency_hz == pytest.approx(FREQS[j], rel=0.01)
        assert md.damping_pct == pytest.approx(100 * ZETAS[j], rel=0.05)
        assert md.cmi > 90.0
    assert choose_order(yn, DT) == res.order


def test_noise_modes_flagged_at_high_order():
    _, y = _decay()
    yn = _noisy(y, 40.0, seed=7)
    res = era(yn, DT, order=30)
    assert len(res.modes) > 3
    struct = [md for md in res.modes if md.is_structural]
    assert len(struct) == 3
    for j, md in enumerate(struct):
        assert md.frequency_hz == pytest.approx(FREQS[j], rel=0.01)
    noise = [md for md in res.modes if not md.is_structural]
    assert noise and all(md.cmi < DEFAULT_CMI_THRESHOLD for md in noise)
    assert max(md.cmi for md in noise) < 40.0


def test_real_pole_recovered():
    t, y = _decay()
    shape = np.array([0.4, -0.2, 0.1, 0.3])
    yr = y + np.exp(-0.5 * t)[:, None] * shape[None, :]
    res = era(yr, DT, order=7)
    assert len(res.modes) == 3 and len(res.real_poles) == 1
    pole = res.real_poles[0]
    assert pole.eigenvalue.real == pytest.approx(-0.5, rel=1e-6)
    assert abs(pole.eigenvalue.imag) < 1e-9
    assert pole.damping_pct == pytest.approx(100.0)
    assert pole.frequency_hz == pytest.approx(0.5 / (2 * np.pi), rel=1e-6)
    assert pole.amplitude == pytest.approx(0.4, rel=1e-6)
    np.testing.assert_allclose(pole.shape.real, shape / 0.4, atol=1e-8)
    # noisy, automatic order: the real pole is found with the three modes
    resn = era(_noisy(yr, 40.0, seed=3), DT)
    assert resn.order % 2 == 1
    poles = [p for p in resn.real_poles if p.is_structural]
    assert len(poles) == 1
    assert poles[0].eigenvalue.real == pytest.approx(-0.5, rel=0.02)
    assert len(resn.structural_modes) == 3


def test_stabilisation_flags(tmp_path):
    _, y = _decay()
    yn = _noisy(y, 40.0, seed=11)
    orders = list(range(2, 25, 2))
    stab = stabilisation(yn, DT, orders)
    assert [e.order for e in stab] == orders
    assert not any(stab[0].freq_stable) and not any(stab[0].damp_stable)
    for e in stab:
        assert len(e.modes) == len(e.freq_stable) == len(e.damp_stable)
        # damping-stable implies frequency-stable
        assert all(f or not d for f, d in zip(e.freq_stable, e.damp_stable, strict=True))
    for e in stab:
        if e.order < 10:
            continue
        for f in FREQS:
            i = min(range(len(e.modes)), key=lambda i: abs(e.modes[i].frequency_hz - f))
            assert e.modes[i].frequency_hz == pytest.approx(f, rel=0.01)
            assert e.stable[i] and e.modes[i].is_structural
        # every structural mode is one of the three true ones
        for md in e.modes:
            if md.is_structural:
                assert np.min(np.abs(FREQS - md.frequency_hz) / FREQS) < 0.01
    # the third mode first appears at order 6, so order 6 is not all-stable;
    # choose_order settles at the next order at which the three are stable.
    n = choose_order(yn, DT, max_order=24)
    by_order = {e.order: e for e in stab}
    struct = [i for i, md in enumerate(by_order[n].modes) if md.is_structural]
    assert len(struct) == 3 and all(by_order[n].stable[i] for i in struct)

    png = tmp_path / "stab.png"
    out = plot_stabilisation(stab, png, title="test")
    assert out == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.listdir(tmp_path) == ["stab.png"]  # no temp file left behind


def _slew_record(seed=0):
    """A bang-bang command from 1 to 3 s driving a damped 1.2 Hz oscillator."""
    from scipy.signal import cont2discrete, dlsim

    dt = 0.01
    t = np.arange(1000) * dt
    u = np.where((t >= 1.0) & (t < 2.0), 5.0, 0.0) - np.where((t >= 2.0) & (t < 3.0), 5.0, 0.0)
    w, z = 2 * np.pi * 1.2, 0.02
    a = np.array([[0.0, 1.0], [-(w**2), -2 * z * w]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[1.0, 0.0], [0.0, 1.0 / w]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, np.zeros((2, 1))), dt, method="zoh")
    _, ysig, _ = dlsim((ad, bd, cd, dd, dt), u[:, None])
    noisy_cmd = u + 0.01 * np.random.default_rng(seed).standard_normal(t.size)
    return t, ysig, noisy_cmd, dt


def test_free_decay_window_after_command_pulse():
    t, ysig, cmd, dt = _slew_record()
    t0, t1, reason = free_decay_window(t, ysig, cmd)
    assert t0 == pytest.approx(3.0, abs=1e-9)
    assert t1 == pytest.approx(t[-1])
    assert "command" in reason and "peak" in reason
    # ERA on the window finds the oscillator exactly (the response is free there)
    mask = (t >= t0) & (t <= t1)
    res = era(ysig[mask], dt, order=2)
    assert res.modes[0].frequency_hz == pytest.approx(1.2, rel=1e-6)
    assert res.modes[0].damping_pct == pytest.approx(2.0, rel=1e-6)

    # without a command: the envelope peak
    t0s, _, reason_s = free_decay_window(t, ysig)
    dev = np.abs(ysig - np.median(ysig[-100:], axis=0))
    env = (dev / dev.max(axis=0)).max(axis=1)
    assert t0s == pytest.approx(t[np.argmax(env)])
    assert "envelope" in reason_s

    # trimming the tail
    _, t1e, reason_e = free_decay_window(t, ysig, cmd, end_fraction=0.9)
    assert t0 < t1e < t[-1] and "end_fraction" not in reason_e
    assert "0.9 x" in reason_e

    # an all-zero command falls back to the signal
    _, _, reason_z = free_decay_window(t, ysig, np.zeros_like(t))
    assert "identically zero" in reason_z


@pytest.fixture(scope="module")
def decay():
    return _decay()[1]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(dt=0.0), r"dt must be finite and > 0"),
        (dict(dt=-0.01), r"dt must be finite and > 0"),
        (dict(dt=float("nan")), r"dt must be finite and > 0"),
        (dict(dt=DT, order=1), r"order must be >= 2"),
        (dict(dt=DT, order=2.5), r"order must be an integer"),
        (dict(dt=DT, order=True), r"order must be an integer"),
        (dict(dt=DT, order=6, rows=1000, cols=1001), r"rows \+ cols <= T"),
        (dict(dt=DT, order=6, rows=1), r"rows\*m >= order"),
        (dict(dt=DT, order=6, rows=10, cols=5), r"cols >= order"),
        (dict(dt=DT, rows=0), r"rows must be >= 1"),
        (dict(dt=DT, max_order=1), r"max_order must be >= 2"),
        (dict(dt=DT, cmi_threshold=150), r"cmi_threshold must be a percentage"),
        (dict(dt=DT, freq_tol=0), r"freq_tol must be a finite relative tolerance"),
    ],
)
def test_era_bad_arguments(decay, kwargs, match):
    with pytest.raises(ValueError, match=match):
        era(decay, **kwargs)


def test_era_bad_data(decay):
    y = decay.copy()
    y[10, 2] = np.nan
    with pytest.raises(ValueError, match=r"y contains NaN or inf"):
        era(y, DT, order=6)
    y[10, 2] = np.inf
    with pytest.raises(ValueError, match=r"y contains NaN or inf"):
        era(y, DT, order=6)
    with pytest.raises(ValueError, match=r"y is constant"):
        era(np.full((500, 3), 2.5), DT)
    with pytest.raises(ValueError, match=r"y must have shape \(T, m\)"):
        era(np.zeros((10, 2, 2)), DT)
    with pytest.raises(ValueError, match=r"y must be real-valued"):
        era(decay.astype(complex), DT, order=6)
    # window too short for the order with default rows/cols
    with pytest.raises(ValueError, match=r"window too short for order=6"):
        era(decay[:8], DT, order=6)
    with pytest.raises(ValueError, match=r"window too short"):
        era(decay[:3, :1], DT)
    # rank: a single impulse has a rank-1 Hankel matrix
    imp = np.zeros((200, 1))
    imp[0] = 1.0
    with pytest.raises(ValueError, match=r"exceeds the numerical rank"):
        era(imp, DT, order=4)


def test_stabilisation_and_window_bad_input(decay, tmp_path):
    with pytest.raises(ValueError, match=r"orders must be >= 2"):
        stabilisation(decay, DT, [1, 2])
    with pytest.raises(ValueError, match=r"orders must contain at least one"):
        stabilisation(decay, DT, [])
    with pytest.raises(ValueError, match=r"damp_tol must be a finite"):
        stabilisation(decay, DT, [2, 4], damp_tol=-1)
    with pytest.raises(ValueError, match=r"result_list is empty"):
        plot_stabilisation([], tmp_path / "x.png")

    t = np.arange(100) * 0.01
    sig = np.sin(t)
    with pytest.raises(ValueError, match=r"no free decay: the command"):
        free_decay_window(t, sig, np.ones_like(t))
    with pytest.raises(ValueError, match=r"threshold must be a fraction"):
        free_decay_window(t, sig, threshold=1.5)
    with pytest.raises(ValueError, match=r"t must be finite and strictly increasing"):
        free_decay_window(t[::-1], sig)
    with pytest.raises(ValueError, match=r"command must have shape"):
        free_decay_window(t, sig, np.ones(5))
    with pytest.raises(ValueError, match=r"signal must have shape"):
        free_decay_window(t, sig[:50])

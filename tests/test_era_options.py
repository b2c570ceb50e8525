"""ERA as a modal engineer runs it: the Hankel size, MSV, mode shapes and
MAC, against `pyyeti.era.ERA` (an independent implementation) on the same noisy
traces and against the model's linear modes."""

import numpy as np
import pytest

import jslew
from jslew.analysis._slew_identification import simulate_slew

pyyeti_era = pytest.importorskip("pyyeti.era")

TS = np.arange(1001) / 50.0  # 20 s at 50 Hz
CHANS = ("e_o1", "e_o2")
SEEDS = range(3)
ORDER = 6
DT = 0.04


@pytest.fixture(scope="module")
def decay():
    """The vacuum slew's free decay (from the strain peak, 0.52 s) at the root and 22 %
    gauges at 25 Hz (DT), and the model's linear modes with their shapes at those gauges."""
    model = jslew.paper("vacuum", "output_feedback")
    tr = jslew.Trace.from_simulation(simulate_slew(model, TS), model, slew_deg=30.0)
    y = tr.window(0.52, TS[-1]).as_array(list(CHANS))[::2]  # 25 Hz: a smaller SVD
    return y, jslew.modal_table(model, channels=CHANS)


def _noisy(y, seed):
    rng = np.random.default_rng(seed)
    return y + 0.02 * np.std(y, axis=0) * rng.standard_normal(y.shape)


def test_largest_hankel_fills_the_window_within_the_cap():
    assert jslew.largest_hankel(1475, 2) == (737, 738)
    rows, cols = jslew.largest_hankel(40_000, 3)
    assert rows * 3 * cols * 8 <= jslew.analysis._realisation.HANKEL_MAX_BYTES
    assert (
        rows * 3 * cols * 8 > 0.95 * jslew.analysis._realisation.HANKEL_MAX_BYTES
    )  # as large as allowed
    assert rows + cols <= 40_000 and abs(rows - cols) <= 1
    small = jslew.largest_hankel(1000, 2, max_bytes=80_000)
    assert small[0] * 2 * small[1] * 8 <= 80_000
    with pytest.raises(ValueError, match=r"T must be >= 3 \(samples in the window\); got 2"):
        jslew.largest_hankel(2, 1)


def test_same_modes_as_pyyeti_and_closer_to_the_truth_than_short_block_rows(decay):
    """At one order and Hankel size, jslew and pyyeti give the same frequencies,
    damping and MSV on every seed, far inside the seeds' scatter; both are the
    linear modes to within that scatter, and the largest Hankel matrix gives the
    first mode's damping where the default 2 %-of-the-record block rows miss it."""
    y, lin = decay
    rows, cols = jslew.largest_hankel(*y.shape)
    ours, theirs, short = [], [], []
    for seed in SEEDS:
        yn = _noisy(y, seed)
        r = jslew.era(yn, DT, order=ORDER, rows=rows, cols=cols)
        e = pyyeti_era.ERA(yn.T, 1 / DT, svd_tol=ORDER, auto=True, alpha=rows, beta=cols,
                           show_plot=False, verbose=False, all_lower_limits=0.0,
                           damp_range=(0.0, 1.0))  # fmt: skip
        modes = r.modes[:2]
        ours.append([(md.frequency_hz, md.damping_pct, md.msv) for md in modes])
        msv = np.asarray(e.indicators["MSV"] if hasattr(e, "indicators") else e.MSV)
        theirs.append(list(zip(e.freqs_hz[:2], 100 * e.zeta[:2], msv[:2], strict=True)))
        short.append(jslew.era(yn, DT, order=ORDER).modes[0].damping_pct)
    ours, theirs = np.array(ours), np.array(theirs)  # (seed, mode, [f, zeta, msv])
    scatter = ours.std(axis=0, ddof=1)[:, :2]
    assert np.all(scatter > 0)
    assert np.all(np.abs(ours - theirs)[:, :, :2] < 0.01 * scatter), (ours, theirs)
    np.testing.assert_allclose(ours[:, 1, 2] / ours[:, 0, 2], theirs[:, 1, 2] / theirs[:, 0, 2],
                               rtol=1e-6)  # fmt: skip
    for k in range(2):
        truth = (lin.modes[k].frequency_hz, lin.modes[k].damping_pct)
        mean = ours[:, k, :2].mean(axis=0)
        sem = scatter[k] / np.sqrt(len(SEEDS))
        assert np.all(np.abs(mean - truth) < 4 * sem + 1e-3 * np.abs(truth)), (k, mean, truth)
    zeta1 = lin.modes[0].damping_pct
    assert abs(np.mean(short) - zeta1) > 10 * abs(ours[:, 0, 1].mean() - zeta1)


def test_mode_shapes_and_mac_against_the_model(decay):
    y, lin = decay
    rows, cols = jslew.largest_hankel(*y.shape)
    r = jslew.era(_noisy(y, 0), DT, order=ORDER, rows=rows, cols=cols)
    shapes = [md.shape for md in r.modes[:2]]
    model = [[m.shape[c] for c in CHANS] for m in lin.modes]
    cross = jslew.mac_matrix(shapes, model)
    assert cross[0, 0] > 0.999 and cross[1, 1] > 0.99
    assert cross[0, 1] < 0.9 and cross[1, 0] < 0.9
    auto = jslew.mac_matrix(shapes)
    np.testing.assert_allclose(np.diag(auto), 1.0)
    assert auto[0, 1] == pytest.approx(auto[1, 0]) and auto[0, 1] < 0.9
    assert r.modes[0].msv == 1.0 and 0 < r.modes[1].msv < 1
    # MAC is blind to a complex factor, and refuses shapes that do not match.
    assert jslew.mac(shapes[0], (2 - 1j) * shapes[0]) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="shapes must be 1-d of one length"):
        jslew.mac([1.0, 2.0], [1.0])

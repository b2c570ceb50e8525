"""The error figure (MODEL-SPEC section 9): its defining properties."""

import math

import numpy as np
import pytest

from jslew.analysis._error import channel_errors, error_figure, nrmse
from jslew.io._read import read_trace
from jslew.io._traces import Trace, write_trace


def _measured(n=400, seed=0, channels=("e_p", "e_o1", "e_a")):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)
    return Trace(
        t=t,
        channels={
            c: rng.normal(size=n) + 2.0 * np.sin(3.0 * t + k) + 0.7 * k
            for k, c in enumerate(channels)
        },
        atmosphere="air",
    )


def _scaled(measured, factors):
    """The model `y + c (y - mean y)`, whose nrmse is exactly `|c|`."""
    return Trace(
        t=measured.t,
        channels={c: y + factors[c] * (y - y.mean()) for c, y in measured.channels.items()},
    )


def test_self_error_is_zero():
    y = _measured()
    assert error_figure(y, y) == 0.0
    assert channel_errors(y, y) == {"e_p": 0.0, "e_o1": 0.0, "e_a": 0.0}
    assert error_figure([y, _measured(seed=1)], [y, _measured(seed=1)]) == 0.0


@pytest.mark.parametrize("c", [-2.0, -0.5, 0.0, 0.3, 1.0, 3.0])
def test_scaling(c):
    y = _measured()
    model = _scaled(y, {name: c for name in y.channel_names})
    errors = channel_errors(y, model)
    for value in errors.values():
        assert value == pytest.approx(abs(c), rel=1e-12, abs=1e-15)
    assert error_figure(y, model) == pytest.approx(abs(c), rel=1e-12, abs=1e-15)


def test_best_constant_scores_one():
    y = _measured()
    model = Trace(t=y.t, channels={c: np.full_like(v, v.mean()) for c, v in y.channels.items()})
    assert error_figure(y, model) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("d", [-0.3, 0.01, 1.0, 5.0])
@pytest.mark.parametrize("amplitude", [0.5, 2.0])
def test_offset_on_sinusoid(d, amplitude):
    # y = A sin(2 pi f t) over whole periods: mean 0, rms(y) = A / sqrt(2), so
    # a model y + d has nrmse = |d| / (A / sqrt 2) = sqrt(2) |d| / A.
    n, periods = 1000, 7
    t = np.arange(n) / n
    y = amplitude * np.sin(2 * np.pi * periods * t)
    assert nrmse(y, y + d) == pytest.approx(math.sqrt(2) * abs(d) / amplitude, 1e-12)
    measured = Trace(t=t, channels={"e_o1": y})
    model = Trace(t=t, channels={"e_o1": y + d})
    assert error_figure(measured, model) == pytest.approx(
        math.sqrt(2) * abs(d) / amplitude, rel=1e-12
    )


def test_traces_combine_as_rms_of_channel_nrmses():
    # Each channel weighs the same, whatever its trace's length.
    a = _measured(n=400, seed=0, channels=("e_p", "e_a"))
    b = _measured(n=57, seed=1, channels=("e_o1",))
    factors_a = {"e_p": 0.1, "e_a": -0.2}
    factors_b = {"e_o1": 0.5}
    model_a, model_b = _scaled(a, factors_a), _scaled(b, factors_b)
    expected = math.sqrt((0.1**2 + 0.2**2 + 0.5**2) / 3)
    assert error_figure([a, b], [model_a, model_b]) == pytest.approx(expected, 1e-12)
    assert error_figure((a, b), (model_a, model_b)) == pytest.approx(expected, 1e-12)
    # One trace alone: the rms over its own channels.
    assert error_figure(a, model_a) == pytest.approx(math.sqrt((0.1**2 + 0.2**2) / 2), 1e-12)


def test_extra_model_channels_are_ignored():
    y = _measured(channels=("e_p",))
    model = Trace(t=y.t, channels={"e_p": y.channels["e_p"], "e_a": np.ones_like(y.t)})
    assert channel_errors(y, model) == {"e_p": 0.0}


def test_model_times_within_file_precision_are_accepted(tmp_path):
    # Measured read back from a file (10 digits); model at the unrounded times.
    y = _measured()
    write_trace(tmp_path / "m.csv", y, precision=10)
    measured = read_trace(tmp_path / "m.csv")
    assert not np.array_equal(measured.t, y.t)
    assert error_figure(measured, y) < 1e-8


def test_constant_channel_refused():
    t = np.linspace(0.0, 1.0, 11)
    y = Trace(t=t, channels={"e_p": np.sin(t), "e_o2": np.full(11, 0.1)})
    with pytest.raises(ValueError, match="channel 'e_o2'.*constant"):
        channel_errors(y, y)
    with pytest.raises(ValueError, match="channel 'e_o2'.*constant"):
        error_figure(y, y)
    with pytest.raises(ValueError, match="constant"):
        nrmse(np.zeros(5), np.zeros(5))


def test_overflowing_channel_refused_not_dropped():
    """A channel whose rms overflows a float64 would weigh 0 (scale inf) or score
    NaN: it is refused, naming it, never silently left out of the figure."""
    y = np.array([0.0, 1e200, 0.0, 1.0])
    with pytest.raises(ValueError, match="channel 'e_o1'.*overflows a float64"):
        nrmse(y, np.zeros(4), channel="e_o1")
    with pytest.raises(ValueError, match="overflows a float64"):
        nrmse(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1e200, 0.0]))


def test_model_lacking_channel_refused():
    y = _measured(channels=("e_p", "e_a"))
    model = Trace(t=y.t, channels={"e_p": y.channels["e_p"]})
    with pytest.raises(ValueError, match="lacks measured channel.*'e_a'"):
        channel_errors(y, model)


def test_model_sample_times_must_match():
    y = _measured()
    shifted = Trace(t=y.t + 1e-3, channels=y.channels)
    with pytest.raises(ValueError, match="not sampled at the times.*sample 0"):
        channel_errors(y, shifted)
    shorter = y.window(0.0, 2.0)
    with pytest.raises(ValueError, match="samples"):
        channel_errors(y, shorter)


def test_pairing_refused():
    a, b = _measured(seed=0), _measured(seed=1)
    with pytest.raises(ValueError, match="both be a Trace or both a sequence"):
        error_figure(a, [a])
    with pytest.raises(ValueError, match="2 measured traces but 1 model"):
        error_figure([a, b], [a])
    with pytest.raises(ValueError, match="no traces"):
        error_figure([], [])
    bad = Trace(t=b.t, channels={"e_p": b.channels["e_p"]})
    with pytest.raises(ValueError, match="trace pair 1: .*lacks"):
        error_figure([a, b], [a, bad])


def test_nrmse_checks_arrays():
    with pytest.raises(ValueError, match="channel 'e_p': model samples have shape"):
        nrmse(np.arange(3.0), np.arange(4.0), channel="e_p")
    with pytest.raises(ValueError, match=r"shape \(T,\)"):
        nrmse(np.ones((2, 2)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="model samples must be finite"):
        nrmse(np.arange(3.0), [0.0, np.nan, 1.0])

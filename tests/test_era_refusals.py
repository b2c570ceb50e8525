"""Issue 33 items 5, 6 and 14 (ERA): ERA refuses what it cannot identify, a dead
channel or a window too short for any mode, in one line naming the file, the channel
or window and the rule; a mode that grows, or has fewer than two periods in the
window, or whose indicators say noise, is never structural nor matched to a model
mode. Synthetic decays (no simulation): the three modes of `tests/test_era.py`."""

import dataclasses
import json

import numpy as np
import pytest

import jslew
from jslew.analysis._stabilisation import stabilisation
from jslew.analysis._windows import dead_channels
from jslew.cli._main import main
from tests.helpers import EXAMPLES
from tests.test_cli_era import _one_error_line
from tests.test_era import AMPS, FREQS, PHASES, SHAPES, ZETAS, _noisy

DT = 0.02
T = np.arange(750) * DT  # 15 s at 50 Hz
GAUGES = ("e_o1", "e_o2", "e_o3")


def _modes(zetas=ZETAS, t=T):
    """The three modes at three gauges, damping ratios `zetas` (negative: growing)."""
    y = np.zeros((t.size, 3))
    for f, z, s, a, p in zip(FREQS, zetas, SHAPES[:, :3], AMPS, PHASES, strict=True):
        w = 2 * np.pi * f
        y += a * (np.exp(-z * w * t) * np.cos(w * np.sqrt(1 - z * z) * t + p))[:, None] * s
    return y


def _trace(path, y, t=T):
    channels = {c: y[:, j] for j, c in enumerate(GAUGES[: y.shape[1]])}
    tr = jslew.Trace(t=t, channels=channels, atmosphere="vacuum", controller="output_feedback")
    jslew.write_trace(path, tr)
    return str(path)


def _era_json(tmp_path, args):
    out = tmp_path / "era.json"
    assert main(["era", *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_a_dead_gauge_is_refused_naming_it_and_how_to_leave_it_out(tmp_path, capsys):
    """Item 5: an all-zero gauge was used silently (mode 1's damping moved, a mode
    went missing); now refused, in the default channels and when picked, with the
    fix; leaving it out identifies the modes."""
    y = _noisy(_modes())
    y[:, 1] = 0.0
    path = _trace(tmp_path / "dead.csv", y)
    out = tmp_path / "era.json"
    assert main(["era", path, "--json", str(out)]) == 2
    line = _one_error_line(capsys)
    assert "dead.csv: the record: ERA cannot identify from a dead channel" in line
    assert "e_o2 is all zeros" in line and "default channels" in line
    assert line.endswith("leave it out with --channels e_o1,e_o3")
    assert not out.exists()
    assert main(["era", path, "--channels", "e_o1,e_o2"]) == 2
    line = _one_error_line(capsys)
    assert "e_o2 is all zeros" in line and "leave it out of --channels (--channels e_o1)" in line
    # Dead in the window only (alive before it): refused naming the window.
    late = y.copy()
    late[:, 1] = np.where(T < 5.0, y[:, 0], 0.0)
    path_late = _trace(tmp_path / "late.csv", late)
    assert main(["era", path_late, "--t-start", "6"]) == 2
    line = _one_error_line(capsys)
    assert "late.csv: the window [6, 14.98] s:" in line and "e_o2 is all zeros" in line
    # The fix the line gives works, and finds the three modes.
    res = _era_json(tmp_path, [path, "--channels", "e_o1,e_o3", "--no-model"])
    found = [r["frequency_hz"] for r in res["modes"] if r["is_structural"]]
    assert len(found) == 3 and np.allclose(sorted(found), FREQS, rtol=0.01)
    # The library refuses the same output, naming its column and the rule.
    with pytest.raises(jslew.InvalidInput, match=r"dead output: y\[:, 1\] is all zeros"):
        jslew.era(y, DT)
    # The case: the bundled air record with its e_o2 gauge zeroed.
    air = jslew.read_trace(EXAMPLES / "air.csv")
    channels = {**air.channels, "e_o2": np.zeros_like(air.t)}
    jslew.write_trace(tmp_path / "air.csv", dataclasses.replace(air, channels=channels))
    assert main(["era", str(tmp_path / "air.csv")]) == 2
    line = _one_error_line(capsys)
    assert "air.csv: the record:" in line and "e_o2 is all zeros" in line
    assert line.endswith("--channels e_o1")


@pytest.mark.parametrize(
    "dead, rule",
    [
        (lambda y, rng: np.full(len(y), 0.3), r"is constant \(0\.3\)"),
        # a dead gauge flickering by one converter step: 3 levels, std below a step
        (lambda y, rng: 1e-3 * (rng.random(len(y)) < 0.05) * rng.choice([-1, 1], len(y)),
         r"varies within its own quantisation: standard deviation .* below one step"),
        (lambda y, rng: 1e-9 * y[:, 1], r"is negligible against y\[:, 0\]"),
    ],
)  # fmt: skip
def test_each_dead_channel_rule(dead, rule):
    rng = np.random.default_rng(0)
    y = _modes()
    y[:, 1] = dead(y, rng)
    with pytest.raises(jslew.InvalidInput, match=rule):
        jslew.era(y, DT)
    with pytest.raises(jslew.InvalidInput, match=rule):
        stabilisation(y, DT, [4, 6])
    with pytest.raises(jslew.InvalidInput, match=rule):
        jslew.choose_order(y, DT)


def test_live_channels_are_not_dead():
    """Quantised to 1e-3 of a unit amplitude, in units 1e4 apart, a two-level impulse:
    each has signal, and none is refused."""
    y = _modes()
    assert dead_channels(np.round(y / 1e-3) * 1e-3, GAUGES) == []
    assert dead_channels(y * [1.0, 1e-4, 1.0], GAUGES) == []
    impulse = np.zeros((200, 1))
    impulse[0] = 1.0
    assert dead_channels(impulse, ["y"]) == []


def test_a_window_too_short_for_any_mode_is_refused_naming_the_file(tmp_path, capsys):
    """Item 6: ERA on 4 samples exited 0 with an 18.9 Hz, -75 %-damped "structural"
    mode matched to model mode 2; item 14: `era` on 3 samples or a constant trace
    did not name the file. A mode ERA reports needs two periods in the window below
    the Nyquist frequency: 5 samples or fewer leave no such frequency."""
    y = _modes()
    path = _trace(tmp_path / "trace.csv", y)
    assert main(["era", path, "--t-start", "1", "--t-end", "1.06"]) == 2
    line = _one_error_line(capsys)
    assert "trace.csv: window too short: the window [1, 1.06] s: 4 samples" in line
    assert "2 periods in the window" in line and "at least 6 samples" in line
    path3 = _trace(tmp_path / "three.csv", y[:3], T[:3])
    assert main(["era", path3]) == 2
    line = _one_error_line(capsys)
    assert "three.csv: window too short: the record (t = 0 .. 0.04 s): 3 samples" in line
    flat = _trace(tmp_path / "flat.csv", np.full((200, 2), 0.01), T[:200])
    assert main(["era", flat]) == 2
    line = _one_error_line(capsys)
    assert "flat.csv: the record:" in line and "e_o1 is constant (0.01)" in line
    assert "no channel is left to identify from" in line
    # Given rows and columns that use 5 samples: refused, naming them.
    assert main(["era", path, "--rows", "2", "--cols", "3", "--order", "2"]) == 2
    assert "rows + cols (2 + 3): 5 samples" in _one_error_line(capsys)
    # The library: 5 samples refused, 6 realised.
    with pytest.raises(jslew.InvalidInput, match=r"window too short: y: 5 samples"):
        jslew.era(y[:5], DT, order=2)
    assert jslew.era(y[:6], DT, order=2).order == 2


def test_growing_short_and_inconsistent_modes_are_never_structural_nor_matched(tmp_path):
    """Item 6's mode: a consistent (CMI high) but growing mode, and a mode with fewer
    than two periods in the window, are noise; no noise mode is matched to a model
    mode, whatever the window."""
    grow = _modes(zetas=[ZETAS[0], -0.01, ZETAS[2]])
    res = jslew.era(grow, DT, order=6)
    md = min(res.modes, key=lambda m: abs(m.frequency_hz - FREQS[1]))
    assert md.frequency_hz == pytest.approx(FREQS[1], rel=1e-6)
    assert md.damping_pct == pytest.approx(-1.0, rel=1e-4) and md.cmi > 99  # consistent
    assert not md.is_structural and md not in res.structural_modes
    assert len(res.structural_modes) == 2
    for entry in stabilisation(grow, DT, [4, 6, 8]):
        assert all(m.damping_pct >= 0 for m in entry.modes if m.is_structural)
    js = _era_json(tmp_path, [_trace(tmp_path / "grow.csv", grow), "--order", "6"])
    row = min(js["modes"], key=lambda r: abs(r["frequency_hz"] - FREQS[1]))
    assert not row["is_structural"] and row["model_mode"] is None
    assert any(r.startswith("growing: damping -1 % < 0") for r in row["noise_reasons"])
    assert js["structural_rule"]["min_periods"] == 2

    # 2 s: the 0.38 Hz mode is found (CMI high) but spans 0.76 periods.
    path = _trace(tmp_path / "decay.csv", _modes())
    short = jslew.era(_modes()[:101], DT, order=6)
    slow = short.modes[0]
    assert slow.frequency_hz == pytest.approx(FREQS[0], rel=1e-6) and slow.cmi > 99
    assert not slow.is_structural
    js = _era_json(tmp_path, [path, "--t-start", "0", "--t-end", "2", "--order", "6"])
    row = js["modes"][0]
    assert row["model_mode"] is None and "0.76 of the 2 periods" in row["noise_reasons"][0]
    assert js["structural_rule"]["min_frequency_hz"] == pytest.approx(1.0)
    # Short windows: no row is matched unless structural, nor structural if it
    # grows or spans fewer than two periods.
    for t_end in (0.1, 0.16, 0.3, 0.6):
        js = _era_json(tmp_path, [path, "--t-start", "0", "--t-end", str(t_end)])
        span = js["structural_rule"]["span_s"]
        for r in js["modes"]:
            periods = r["frequency_hz"] * np.sqrt(1 - (r["damping_pct"] / 100) ** 2) * span
            assert r["is_structural"] == (r["cmi"] >= 50 and r["damping_pct"] >= 0
                                          and periods >= 2), (t_end, r)  # fmt: skip
            assert r["model_mode"] is None or r["is_structural"], (t_end, r)

"""`jslew era`: identify the modes of a trace, say what was used; clear errors."""

import json

import numpy as np
import pytest

import jslew
from jslew.analysis._slew_identification import simulate_slew
from jslew.cli._main import main

TS = np.arange(1501) / 50.0  # as tests/test_table3.py: one compile for both


@pytest.fixture(scope="module")
def vacuum_trace(tmp_path_factory):
    model = jslew.paper("vacuum", "output_feedback")
    sim = simulate_slew(model, TS)
    path = tmp_path_factory.mktemp("era") / "vacuum.csv"
    jslew.write_trace(path, jslew.Trace.from_simulation(sim, model, slew_deg=30.0))
    return path, jslew.modal_table(model)


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jslew era: error: ")
    return err[0]


def test_era_prints_table_and_what_it_used(vacuum_trace, tmp_path, capsys):
    path, lin = vacuum_trace
    out_json, png = tmp_path / "era.json", tmp_path / "stab.png"
    assert main(["era", str(path), "--json", str(out_json), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "window: [0.52, 30] s" in text and "peak of the strain envelope" in text
    assert "command rule" in text  # what the command rule would have given
    assert "channels: e_o1, e_o2, e_o3" in text
    assert "order: " in text and "frequency_hz" in text
    res = json.loads(out_json.read_text())
    assert res["channels"] == ["e_o1", "e_o2", "e_o3"]
    assert res["window"]["t_start"] == pytest.approx(0.52)
    assert res["order"] >= 6 and res["order_reason"]
    # noise-free linear record: ERA recovers the linear analysis
    for md in lin.modes:
        best = min(res["modes"], key=lambda r: abs(r["frequency_hz"] - md.frequency_hz))
        assert best["is_structural"]
        assert best["frequency_hz"] == pytest.approx(md.frequency_hz, rel=1e-4)
        assert best["damping_pct"] == pytest.approx(md.damping_pct, abs=0.01)
    assert png.stat().st_size > 5000


def test_era_given_window_channels_and_order(vacuum_trace, tmp_path, capsys):
    path, lin = vacuum_trace
    out_json = tmp_path / "era.json"
    args = ["era", str(path), "--t-start", "2", "--t-end", "20", "--order", "8"]
    assert main(args + ["--channels", "e_o1,e_o2", "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "start: given, t=2" in text and "(given)" in text
    res = json.loads(out_json.read_text())
    assert (res["window"]["t_start"], res["window"]["t_end"]) == (2.0, 20.0)
    assert res["order"] == 8 and res["order_reason"] == "given"
    f1 = min(res["modes"], key=lambda r: abs(r["frequency_hz"] - 0.378))
    assert f1["damping_pct"] == pytest.approx(lin.modes[0].damping_pct, abs=1e-3)


def test_window_too_short_for_the_order(vacuum_trace, capsys):
    path, _ = vacuum_trace
    args = ["era", str(path), "--t-start", "5", "--t-end", "5.3", "--order", "20"]
    assert main(args) == 2
    line = _one_error_line(capsys)
    assert "window [5, 5.3] s (16 samples)" in line and "window too short for order=20" in line


def test_constant_signal(tmp_path, capsys):
    path = tmp_path / "flat.csv"
    t = np.arange(200) / 50.0
    flat = np.full_like(t, 0.01)
    jslew.write_trace(path, jslew.Trace(t=t, channels={"e_o1": flat, "e_o2": flat}))
    assert main(["era", str(path)]) == 2
    assert "constant" in _one_error_line(capsys)
    assert main(["era", str(path), "--t-start", "1"]) == 2
    assert "constant" in _one_error_line(capsys)


def test_nan_in_the_trace(tmp_path, capsys):
    path = tmp_path / "nan.csv"
    rows = [f"{k / 50:.2f},{np.cos(k / 10):.6f}" for k in range(100)]
    rows[30] = f"{30 / 50:.2f},nan"
    path.write_text("t,e_o1\n" + "\n".join(rows) + "\n")
    assert main(["era", str(path)]) == 2
    line = _one_error_line(capsys)
    assert "nan.csv" in line and "line" in line
    t = np.arange(100) / 50.0
    y = np.cos(2 * np.pi * t) * np.exp(-t)
    y[60] = np.nan  # inside both windows below
    with pytest.raises(ValueError, match="NaN"):
        jslew.identify_slew(t, {"e_o1": y}, [1.0], channels=["e_o1"])
    with pytest.raises(ValueError, match="NaN"):
        jslew.identify_slew(t, {"e_o1": y}, [1.0], channels=["e_o1"], t_start=1.0, order=2)


def test_absurd_value_in_the_trace(tmp_path, capsys):
    """Issue 12 item 6: one 1e308 cell was an OverflowError traceback in ERA's MPC;
    now one line naming the file, the line and the column, before any work."""
    path = tmp_path / "big.csv"
    rows = [f"{k / 50:.2f},{np.cos(k / 10):.6f}" for k in range(100)]
    rows[30] = f"{30 / 50:.2f},1e308"
    path.write_text("t,e_o1\n" + "\n".join(rows) + "\n")
    assert main(["era", str(path), "--json", str(tmp_path / "era.json")]) == 2
    line = _one_error_line(capsys)
    assert "big.csv, line 32: field 2 (e_o1) = 1e308" in line and "below 1e+100" in line
    assert not (tmp_path / "era.json").exists()
    y = np.cos(np.arange(100) / 10.0)
    y[30] = 1e200  # the same rule in the library: ERA squares its samples
    with pytest.raises(ValueError, match="below 1e\\+100 in magnitude; sample 30"):
        jslew.era(y, 0.02)


def test_bad_options(vacuum_trace, capsys):
    path, _ = vacuum_trace
    assert main(["era", str(path), "--channels", "e_o9"]) == 2
    assert "unknown channel 'e_o9'" in _one_error_line(capsys)
    assert main(["era", str(path), "--t-start", "10", "--t-end", "3"]) == 2
    assert "need t_start < t_end" in _one_error_line(capsys)
    assert main(["era", str(path), "--order", "1"]) == 2
    assert "--order = 1" in _one_error_line(capsys)
    assert main(["era", str(path), "--t-start", "40", "--t-end", "50"]) == 2
    assert "outside the record" in _one_error_line(capsys)


def test_window_rule_handles_a_command_that_never_settles():
    """With torque shaping the command is a filter state that creeps home: the rule
    starts at the strain peak and says that the command rule never holds."""
    t = np.arange(1000) / 50.0
    strain = np.sin(2 * np.pi * 0.4 * t) * np.exp(-0.8 * t) * (1 - np.exp(-3 * t))
    command = 0.6 * np.exp(-0.04 * t) * (1 - np.exp(-6 * t))
    t0, t1, reason = jslew.slew_window(t, strain, command)
    assert t0 == pytest.approx(t[np.argmax(np.abs(strain))]) and t1 == t[-1]
    assert "never holds" in reason


def test_era_hankel_size_shapes_msv_and_model_mac(vacuum_trace, tmp_path, capsys):
    """The Hankel size by default fills the window (within the memory cap) or is given;
    the JSON adds each mode's shape at the gauges, its MSV, the MAC between the modes
    and against the model's linear modes, beside every key it had."""
    path, lin = vacuum_trace
    out = tmp_path / "era.json"
    assert main(["era", str(path), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    n = res["window"]["samples"]
    assert (res["rows"], res["cols"]) == (n // 2, n - n // 2)
    assert "largest the window allows" in res["hankel_rule"]
    assert {"trace", "window", "channels", "dt", "order", "order_reason", "rows", "cols",
            "modes", "real_poles"} <= set(res)  # fmt: skip
    model = res["model"]
    assert (model["atmosphere"], model["controller"]) == ("vacuum", "output_feedback")
    for k, md in enumerate(lin.modes):
        row = min(res["modes"], key=lambda r: abs(r["frequency_hz"] - md.frequency_hz))
        assert row["model_mode"] == k + 1 and row["model_mac"] > 0.999
        assert set(row["shape"]) == {"e_o1", "e_o2", "e_o3"} and 0 < row["msv"] <= 1
        assert max(abs(v) for v in row["shape"].values()) == pytest.approx(1.0)
        assert model["modes"][k]["frequency_hz"] == pytest.approx(md.frequency_hz)
    mac = np.array(res["mac_modes"])
    np.testing.assert_allclose(np.diag(mac), 1.0)
    assert "model mode 1 (MAC" in capsys.readouterr().out

    args = ["era", str(path), "--rows", "40", "--cols", "900", "--order", "6"]
    assert main(args + ["--no-model", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert (res["rows"], res["cols"], res["hankel_rule"]) == (40, 900, "given")
    assert res["model"] is None and "--no-model" in res["model_note"]
    capsys.readouterr()
    assert main(["era", str(path), "--rows", "0"]) == 2
    assert "--rows = 0: must be >= 1" in _one_error_line(capsys)
    assert main(["era", str(path), "--rows", "1000", "--cols", "1000", "--order", "6"]) == 2
    assert "need rows + cols <= T" in _one_error_line(capsys)


def test_era_caps_the_hankel_matrix_and_bounds_its_memory(vacuum_trace, tmp_path, capsys):
    """Issue 12 item 4: ERA of a 2e5-row record sat in the SVD for minutes at 5.7 GB. The
    default Hankel matrix shrinks to the --max-hankel cap (the window's first samples
    then), and the output says so (a note, and `hankel_cap` in the JSON); the memory
    estimate of the matrices is checked against --max-memory before the SVD."""
    path, lin = vacuum_trace
    out_json = tmp_path / "era.json"
    assert main(["era", str(path), "--max-hankel", "60000", "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    res = json.loads(out_json.read_text())
    cap = res["hankel_cap"]
    assert cap["limited"] is True and cap["max_entries"] == 60000
    assert cap["samples_used"] == res["rows"] + res["cols"] < cap["samples_available"]
    assert res["rows"] * len(res["channels"]) * res["cols"] <= 60000
    assert f"uses the first {cap['samples_used']} of the window's" in text
    first = min(res["modes"], key=lambda r: abs(r["frequency_hz"] - lin.modes[0].frequency_hz))
    assert first["frequency_hz"] == pytest.approx(lin.modes[0].frequency_hz, rel=1e-3)
    # The default cap leaves this record alone: the JSON says so.
    assert main(["era", str(path), "--order", "8", "--json", str(out_json)]) == 0
    assert "uses the first" not in capsys.readouterr().out
    assert json.loads(out_json.read_text())["hankel_cap"]["limited"] is False
    # A memory limit the Hankel matrices exceed: refused before the SVD.
    assert main(["era", str(path), "--max-hankel", "0", "--max-memory", "1MB"]) == 2
    line = _one_error_line(capsys)
    assert "Hankel entries) needs about" in line and "above the limit of 1 MB" in line

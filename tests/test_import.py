"""`jslew import` and `read_trace(..., mapping=...)`: lab files as a DAQ writes them
(other headers and units, a pre-trigger stretch, another rate) back to the traces the
virtual lab made; one fit on an imported record against the project's own format;
every refusal with its message.

One `lab_traces` call (an air slew at 200 Hz, 4 s, and a vacuum slew at 100 Hz, 5 s:
two compilations); the fits share one compilation (same shape: 101 samples at 25 Hz).
"""

import json
import os
import struct

import numpy as np
import pytest
import scipy.io

import fitting
import jslew
from jslew.cli._main import main
from jslew.io.importers import TraceImportError, TraceMapping, import_trace, split_pairs

PRE = 0.5  # s of pre-trigger stretch in every lab file
OFFSET = 12.0  # the DAQ's clock at the file's first sample, s
SLEW = 30.0
V_PER_USTRAIN = 2.115 * 5.0 / 4 * 1e-6  # the paper's bridge (MODEL-SPEC section 6)
C_P = 0.17  # V/rad
MAP = {"e_p": "Pot", "e_o1": "SG1", "e_o2": "SG2", "e_a": "Cmd"}
META = dict(atmosphere="air", controller="output_feedback", slew_deg=SLEW)


@pytest.fixture(scope="module")
def lab():
    exps = [
        jslew.LabExperiment("air", "output_feedback", SLEW, duration=4.0, rate=200.0),
        jslew.LabExperiment("vacuum", "output_feedback", SLEW, duration=5.0, rate=100.0),
    ]
    return jslew.lab_traces(
        exps, jslew.LabTruth(n_modes=3), noise=jslew.LabNoise(relative=0.005), seed=3
    )


def _with_pretrigger(trace, pre=PRE, offset=OFFSET):
    """The DAQ's view: `pre` s at rest before the slew (the pot at the start angle, the
    strains and the command at 0 V), on a clock that reads `offset` at the first sample."""
    dt = float(trace.t[1] - trace.t[0])
    n = int(round(pre / dt))
    t = offset + np.concatenate([np.arange(n) * dt, trace.t + n * dt])
    rest = {"e_p": -C_P * np.radians(SLEW), "e_o1": 0.0, "e_o2": 0.0, "e_a": 0.0}
    cols = {c: np.concatenate([np.full(n, rest[c]), y]) for c, y in trace.channels.items()}
    return t, cols


def _write_csv(path, trace):
    """`;`-separated, a ms clock, the pot in V, SG1 in mV, SG2 in microstrain, Cmd in V
    without a unit; a comment line first."""
    t, c = _with_pretrigger(trace)
    lines = ["# DAQ export, run 7", "Time [ms];Pot [V];SG1 [mV];SG2 [ustrain];Cmd"]
    for i in range(t.size):
        lines.append(
            f"{t[i] * 1e3:.4f};{c['e_p'][i]:.10g};{c['e_o1'][i] * 1e3:.10g};"
            f"{c['e_o2'][i] / V_PER_USTRAIN:.10g};{c['e_a'][i]:.10g}"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_mat(path, trace):
    t, c = _with_pretrigger(trace)
    data = {"time": t, "Pot": c["e_p"], "SG1": c["e_o1"], "SG2": c["e_o2"], "Cmd": c["e_a"]}
    scipy.io.savemat(path, data)
    return path


def _write_mat73(path, trace):
    """A MATLAB v7.3 file: HDF5 with MATLAB's 512-byte header and column vectors,
    which h5py sees as (1, N)."""
    import h5py

    t, c = _with_pretrigger(trace)
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, y in (("time", t), ("Pot", c["e_p"]), ("SG1", c["e_o1"]), ("SG2", c["e_o2"]),
                        ("Cmd", c["e_a"])):  # fmt: skip
            ds = f.create_dataset(name, data=np.asarray(y)[None, :])
            ds.attrs["MATLAB_class"] = np.bytes_("double")
    head = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 ."
    with open(path, "r+b") as f:
        f.write(head.ljust(116, b" ") + b"\x00" * 8 + struct.pack("<H", 0x0200) + b"IM")
    return path


def _write_tdms(path, trace, pot_every=2):
    """LabVIEW: waveform channels (start offset and increment, no time channel), units
    in `unit_string`; the pot on a slower task (every `pot_every`-th sample)."""
    from nptdms import ChannelObject, TdmsWriter

    t, c = _with_pretrigger(trace)
    dt = float(t[1] - t[0])

    def chan(name, y, unit, step=1):
        props = {"unit_string": unit, "wf_increment": dt * step, "wf_start_offset": t[0]}
        return ChannelObject("Run 7", name, np.asarray(y[::step]), properties=props)

    with TdmsWriter(str(path)) as w:
        w.write_segment([
            chan("Pot", c["e_p"], "V", pot_every),
            chan("SG1", c["e_o1"] * 1e3, "mV"),
            chan("SG2", c["e_o2"] / V_PER_USTRAIN, "µε"),
            chan("Cmd", c["e_a"], "V"),
        ])  # fmt: skip
    return path


def _write_hdf5(path, trace):
    """Datasets under a group, the rate and units as attributes; the pot as an angle
    in degrees, SG2 wired with the opposite sign."""
    import h5py

    t, c = _with_pretrigger(trace)
    with h5py.File(path, "w") as f:
        g = f.create_group("run7")
        for name, y, unit in (("pot", np.degrees(c["e_p"] / C_P), "deg"),
                              ("sg1", c["e_o1"], "V"), ("sg2", -c["e_o2"], "V"),
                              ("cmd", c["e_a"], "V")):  # fmt: skip
            ds = g.create_dataset(name, data=y)
            ds.attrs["units"] = unit
            ds.attrs["sample_rate"] = 1.0 / float(t[1] - t[0])
    return path


def _assert_close(imported, original, rel_rms=0.01, rel_max=0.03):
    """The imported trace on the original's clock, each channel within `rel_rms` (rms)
    and `rel_max` (largest) of the channel's rms about its mean."""
    n = imported.t.size
    np.testing.assert_allclose(imported.t, original.t[:n], atol=1e-9)
    assert n >= original.t.size - 1
    for c, y in original.channels.items():
        scale = np.std(y)
        d = imported.channels[c] - y[:n]
        assert np.sqrt(np.mean(d**2)) < rel_rms * scale, (c, np.sqrt(np.mean(d**2)) / scale)
        assert np.max(np.abs(d)) < rel_max * scale, (c, np.max(np.abs(d)) / scale)


def _every(trace, k):
    return jslew.Trace(
        t=trace.t[::k], channels={c: y[::k] for c, y in trace.channels.items()}, **META
    )


# --------------------------------------------------------------------------- #
# Round trips
# --------------------------------------------------------------------------- #


def test_csv_round_trip_with_units_pretrigger_and_rate(lab, tmp_path):
    clean = lab.clean["air"]
    raw = _write_csv(tmp_path / "run7.csv", clean)
    mapping = TraceMapping(channels={**MAP, "e_o1": "SG1 [mV]"}, rate=25.0)
    imp = import_trace(raw, mapping, **META)
    _assert_close(imp.trace, _every(clean, 8))
    rec = imp.record
    assert rec["format"] == "csv" and rec["clock"]["column"] == "Time [ms]"
    assert rec["trigger"]["channel"] == "e_a"
    assert rec["trigger"]["t_file_s"] == pytest.approx(OFFSET + PRE, abs=1e-9)
    assert rec["trigger"]["samples_dropped"]["e_p"] == 100
    assert rec["resample"]["up"] == 1 and rec["resample"]["down"] == 8
    assert rec["channels"]["e_o2"]["to_volts"] == pytest.approx(V_PER_USTRAIN)
    assert rec["channels"]["e_a"]["unit_from"] == "assumed"
    assert imp.trace.meta["import_e_o1"].startswith("column 'SG1 [mV]', unit mV (file)")
    assert (imp.trace.atmosphere, imp.trace.slew_deg) == ("air", SLEW)
    # Without a pre-trigger stretch nor a rate change, the import is the identity
    # (to the file's 10 digits).
    plain = tmp_path / "plain.csv"
    jslew.write_trace(plain, clean, precision=None)
    same = jslew.read_trace(plain, mapping=TraceMapping(), **META)
    np.testing.assert_array_equal(same.t, clean.t)
    for c, y in clean.channels.items():
        np.testing.assert_array_equal(same.channels[c], y)


def test_pot_rule_finds_the_start_without_the_command(lab, tmp_path):
    raw = _write_csv(tmp_path / "run7.csv", lab.traces["air"])
    mapping = TraceMapping(channels={k: v for k, v in MAP.items() if k != "e_a"})
    imp = import_trace(raw, mapping, **META)
    t0 = imp.record["trigger"]["t_file_s"]
    assert imp.record["trigger"]["channel"] == "e_p"
    assert abs(t0 - (OFFSET + PRE)) < 0.02  # within 4 samples at 200 Hz
    assert 0 <= imp.trace.t[0] < 0.005  # the first sample kept, on the slew's clock


def test_mat_round_trips_v5_and_v73(lab, tmp_path):
    clean = lab.clean["air"]
    mapping = TraceMapping(channels=MAP, rate=50.0)
    for writer, fmt in ((_write_mat, "mat"), (_write_mat73, "mat-v7.3")):
        imp = import_trace(writer(tmp_path / f"{fmt}.mat", clean), mapping, **META)
        assert imp.record["format"] == fmt and imp.record["clock"]["column"] == "time"
        _assert_close(imp.trace, _every(clean, 4))


def test_tdms_round_trip_channels_at_two_rates(lab, tmp_path):
    clean = lab.clean["air"]
    raw = _write_tdms(tmp_path / "run7.tdms", clean)
    imp = import_trace(raw, TraceMapping(channels=MAP, rate=25.0), **META)
    assert imp.record["clock"]["column"] is None and "own clock" in imp.record["clock"]["rule"]
    assert imp.record["channels"]["e_o2"]["unit"] == "µε"
    _assert_close(imp.trace, _every(clean, 8))
    # Without --rate the channels go to the slowest channel's rate (the pot's 100 Hz).
    slow = import_trace(raw, TraceMapping(channels=MAP), **META)
    assert slow.record["rate_hz"] == pytest.approx(100.0)
    _assert_close(slow.trace, _every(clean, 2))


def test_hdf5_round_trip_angle_and_sign(lab, tmp_path):
    clean = lab.clean["vacuum"]  # 100 Hz, another length
    raw = _write_hdf5(tmp_path / "run7.h5", clean)
    mapping = TraceMapping(
        channels={"e_p": "pot", "e_o1": "sg1", "e_o2": "run7/sg2", "e_a": "cmd"},
        signs={"e_o2": -1},
        rate=25.0,
    )
    imp = import_trace(raw, mapping, atmosphere="vacuum", controller="output_feedback")
    assert imp.record["channels"]["e_p"]["kind"] == "angle"
    assert imp.record["channels"]["e_o2"]["factor"] == -1.0
    ref = _every(clean, 4)
    _assert_close(imp.trace, jslew.Trace(t=ref.t, channels=ref.channels))


def test_fit_on_an_imported_record_matches_the_own_format(lab, tmp_path):
    """A lab recording at 200 Hz with a pre-trigger stretch, imported at 25 Hz, against
    the same slew recorded by the lab at 25 Hz in the project's format. The import's
    own error (the fit on the imported noise-free record against the truth) is under
    half the fit's standard error; on the noisy records the estimates differ by less
    than two standard errors of their difference (the noise samples differ: the
    import averages eight where the 25 Hz recorder kept one)."""
    own = tmp_path / "own.csv"
    jslew.write_trace(own, _every(lab.traces["air"], 8), precision=None)
    mapping = TraceMapping(channels=MAP, rate=25.0)
    kw = dict(rtol=1e-7, atol=1e-9, max_ode_steps=4096)
    fits = {}
    for name, trace in (
        ("own", jslew.read_trace(own)),
        ("imported", jslew.read_trace(_write_csv(tmp_path / "a.csv", lab.traces["air"]),
                                      mapping=mapping, **META)),
        ("imported_clean", jslew.read_trace(_write_csv(tmp_path / "b.csv", lab.clean["air"]),
                                            mapping=mapping, **META)),
    ):  # fmt: skip
        r = fitting.fit(fitting.Problem([trace], ["C1"], **kw), starts=1)
        assert r.converged, r.status
        fits[name] = r
    own_fit, imp, clean = fits["own"], fits["imported"], fits["imported_clean"]
    se = own_fit.stderr["C1"]
    assert abs(clean.values["C1"] - 2.78) < 0.5 * se, (clean.values, se)
    diff = abs(own_fit.values["C1"] - imp.values["C1"])
    assert diff < 2 * np.hypot(se, imp.stderr["C1"]), (own_fit.values, imp.values, se)
    png = tmp_path / "fit.png"
    fitting.reports._report.plot_fit(imp, png)
    assert png.stat().st_size > 5000


# --------------------------------------------------------------------------- #
# The command line
# --------------------------------------------------------------------------- #


def _err(capsys, command="import"):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"jslew {command}: error: "), err
    return err[0]


def test_cli_import_writes_trace_and_record(lab, tmp_path, capsys):
    raw = _write_csv(tmp_path / "run7.csv", lab.clean["air"])
    out = tmp_path / "air.csv"
    args = ["import", str(raw), "-o", str(out), "--map", 'e_p=Pot,e_o1="SG1 [mV]",e_o2=SG2',
            "--map", "e_a=Cmd", "--rate", "25", "--atmosphere", "air", "--controller",
            "output_feedback", "--slew-deg", "30", "--meta", "rig=panel A"]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "200 Hz -> 25 Hz" in text and "steps on" in text
    tr = jslew.read_trace(out)
    assert tr.meta["import_record"] == "air.import.json" and tr.meta["rig"] == "panel A"
    rec = json.loads((tmp_path / "air.import.json").read_text())
    assert rec["jslew-import"] == 1 and rec["trace"] == "air.csv" and len(rec["sha256"]) == 64
    _assert_close(tr, _every(lab.clean["air"], 8))
    # An existing output is kept unless --force; the input is never the output.
    assert main(args) == 2
    assert "exists; give --force" in _err(capsys)
    assert main(["import", str(raw), "-o", str(raw), "--map", "e_p=Pot", "--force"]) == 2
    assert "is the input file" in _err(capsys)
    # A refusal leaves nothing behind.
    bad = tmp_path / "bad.csv"
    assert main(["import", str(raw), "-o", str(bad), "--map", "e_p=Potx"]) == 2
    assert "no column 'Potx'" in _err(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["air.csv", "air.import.json",
                                                          "run7.csv"]  # fmt: skip


def test_fit_and_era_take_the_mapping_options(lab, tmp_path, capsys):
    raw = _write_csv(tmp_path / "vac.csv", lab.clean["vacuum"])
    out = tmp_path / "era.json"
    args = ["era", str(raw), "--map", "e_p=Pot,e_o1=SG1,e_o2=SG2,e_a=Cmd", "--atmosphere",
            "vacuum", "--controller", "output_feedback", "--json", str(out)]  # fmt: skip
    assert main(args) == 0
    res = json.loads(out.read_text())
    assert res["channels"] == ["e_o1", "e_o2"]
    f1 = min(res["modes"], key=lambda r: abs(r["frequency_hz"] - 0.378))
    assert f1["frequency_hz"] == pytest.approx(0.378, rel=0.01)
    # The 4.5 s window holds 1.7 periods of mode 1: found, but not structural nor
    # matched (issue 33: two periods); modes 2 and 3 are matched.
    assert f1["model_mode"] is None and "of the 2 periods" in f1["noise_reasons"][0]
    assert [r["model_mode"] for r in res["modes"] if r["is_structural"]] == [2, 3]
    capsys.readouterr()
    assert main(["fit", "--vacuum", str(raw), "--map", "e_p=Pot,e_o1=SG1", "--unit",
                 "e_o1=furlong"]) == 2  # fmt: skip
    line = _err(capsys, "fit")
    assert "mapping units (--unit): e_o1='furlong': unit not understood" in line


# --------------------------------------------------------------------------- #
# Refusals: one line naming the file, the field and the rule
# --------------------------------------------------------------------------- #


def _csv(tmp_path, header, rows, name="lab.csv"):
    path = tmp_path / name
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


ROWS = [f"{k * 0.01:.2f},{-0.09 + 0.001 * k:.4f},{0.01 * np.sin(k):.5f}" for k in range(20)]


@pytest.mark.parametrize(
    "header, rows, mapping, match",
    [
        ("t,Time [s],Pot", ROWS, {"e_p": "Pot"}, r"lab\.csv: 2 columns could be the time \('t' "
         r"and 'Time \[s\]'\): name the clock with --map t=COLUMN"),
        ("t,Pot,SG1 [mV/V]", ROWS, {"e_p": "Pot", "e_o1": "SG1 [mV/V]"},
         r"lab\.csv: column 'SG1 \[mV/V\]': unit 'mV/V' not understood \(known: s, ms"),
        ("t,Pot,Cmd [ustrain]", ROWS, {"e_p": "Pot", "e_a": "Cmd [ustrain]"},
         r"column 'Cmd \[ustrain\]': unit 'ustrain' is a unit of strain; channel e_a takes "
         r"voltage"),
        ("t,Pot,SG1", ROWS[:5] + ROWS[4:], {"e_p": "Pot"},
         r"lab\.csv: column 't': the clock is not strictly increasing: sample 5 is at 0\.04 s, "
         r"sample 4 at 0\.04 s"),
        ("clock,Pot,SG1", ROWS, {"e_p": "Pot"}, r"lab\.csv: no clock: no column looks like the "
         r"time .* --map t=COLUMN or give --sample-rate HZ"),
        ("t,Pot,SG1", ROWS, {"e_p": "Pot2"}, r"lab\.csv: no column 'Pot2' \(the file has 't', "
         r"'Pot', 'SG1'\)"),
        ("t,Pot,SG1", ROWS, {"e_o1": "SG1"}, r"lab\.csv: cannot find the slew's start: map e_a "
         r"\(the command\) or e_p \(the pot\), or give --trigger SECONDS or --trigger none"),
        ("t,Pot,SG1", ROWS, {"e_p": "Pot", "e_o1": "Pot"},
         r"mapping channels \(--map\): column 'Pot' is mapped to both e_p and e_o1"),
        ("t,Pot,SG1", ROWS, {"e_x": "Pot"}, r"mapping channels \(--map\): unknown channel 'e_x'"),
    ],
)  # fmt: skip
def test_refusals(tmp_path, header, rows, mapping, match):
    path = _csv(tmp_path, header, rows)
    with pytest.raises(TraceImportError, match=match):
        import_trace(path, TraceMapping(channels=mapping))


def test_refusals_of_values_rates_and_files(tmp_path):
    rows = list(ROWS)
    rows[2] = "0.02,abc,0.1"
    path = _csv(tmp_path, "t,Pot,SG1", rows)
    with pytest.raises(TraceImportError, match=r"lab\.csv, line 4: column 'Pot': the field is "
                       r"not a number \('abc'\)"):  # fmt: skip
        import_trace(path, TraceMapping(channels={"e_p": "Pot"}))
    rows[2] = "0.02,nan,0.1"
    path = _csv(tmp_path, "t,Pot,SG1", rows)
    with pytest.raises(TraceImportError, match=r"line 4: column 'Pot': the field is 'nan'; NaN"):
        import_trace(path, TraceMapping(channels={"e_p": "Pot"}))
    path = _csv(tmp_path, "t,Pot,SG1", ROWS)
    m = {"e_p": "Pot"}
    with pytest.raises(TraceImportError, match=r"column 'Pot': rate 31.7 Hz is not the file's "
                       r"100 Hz times a ratio of small integers"):  # fmt: skip
        import_trace(path, TraceMapping(channels=m, rate=31.7, trigger="none"))
    jitter = [f"{k * 0.01 + (0.003 if k % 3 == 0 else 0):.3f},{0.001 * k:.4f},0" for k in range(20)]
    path = _csv(tmp_path, "t,Pot,SG1", jitter, "jitter.csv")
    with pytest.raises(TraceImportError, match=r"jitter\.csv: column 'Pot': the clock is not "
                       r"uniform .* give no --rate"):  # fmt: skip
        import_trace(path, TraceMapping(channels=m, rate=50.0, trigger="none"))
    with pytest.raises(TraceImportError, match=r"trigger 5 s is outside the record \(0 \.\. 0\.19"):
        import_trace(_csv(tmp_path, "t,Pot,SG1", ROWS), TraceMapping(channels=m, trigger=5.0))
    for suffix, what in ((".tdms", "TDMS"), (".h5", "HDF5"), (".mat", "MATLAB")):
        junk = tmp_path / f"junk{suffix}"
        junk.write_bytes(b"not a lab file at all" * 10)
        with pytest.raises(TraceImportError, match=rf"junk\{suffix}: not a readable {what} file"):
            import_trace(junk, TraceMapping(channels=m))
    with pytest.raises(TraceImportError, match=r"lab\.xyz: cannot tell the format from the "
                       r"suffix '\.xyz'"):  # fmt: skip
        import_trace(tmp_path / "lab.xyz")
    with pytest.raises(TraceImportError, match=r"mapping signs \(--sign\): e_p=2 must be"):
        TraceMapping(signs={"e_p": 2})
    with pytest.raises(TraceImportError, match=r"mapping trigger \(--trigger\) = 'soon'"):
        TraceMapping(trigger="soon")
    with pytest.raises(TraceImportError, match=r"--map: e_p is given twice"):
        split_pairs("e_p=a,e_p=b", "map")
    assert split_pairs('e_p=Pot,e_o1="SG1, left [mV]"', "map") == {
        "e_p": "Pot",
        "e_o1": "SG1, left [mV]",
    }
    assert issubclass(TraceImportError, jslew.TraceError)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]

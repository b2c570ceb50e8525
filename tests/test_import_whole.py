"""Lab files are whole or refused (issue 33, items 2, 13 and 14): channels shorter
than the time axis are refused naming both lengths unless `--cut-to-shortest`, which
the record then states; files cut short (TDMS segments, HDF5, `.mat`, a CSV's last
line) and empty `.mat` files give one line; values and non-numbers are reported where
they are in the file.

Small synthetic files written here; no simulation, no compilation.
"""

import json
import struct

import numpy as np
import pytest
import scipy.io

import jslew
from jslew.cli._main import main
from jslew.io.importers import TraceImportError, TraceMapping, import_trace
from tests.test_import import ROWS, _csv, _err

RATE = 100.0
MAP = {"e_p": "pot", "e_o1": "sg1"}


def _signal(n, f=0.7):
    return np.sin(2 * np.pi * f * np.arange(n) / RATE)


def _hdf5(path, lengths, attrs=None):
    """Datasets `name -> length` at RATE (an attribute), each with `attrs` more."""
    import h5py

    with h5py.File(path, "w") as f:
        for name, n in lengths.items():
            ds = f.create_dataset(name, data=_signal(n))
            ds.attrs["sample_rate"] = RATE
            for k, v in (attrs or {}).get(name, {}).items():
                ds.attrs[k] = v
    return path


def _tdms(path, segments):
    """One `(channel, samples)` list per segment, waveform channels at RATE."""
    from nptdms import ChannelObject, TdmsWriter

    with TdmsWriter(str(path)) as w:
        for seg in segments:
            w.write_segment([
                ChannelObject("run", name, y, properties={"wf_increment": 1 / RATE,
                              "wf_start_offset": 0.0})
                for name, y in seg
            ])  # fmt: skip
    return path


def _segment_ends(data: bytes) -> list[int]:
    """The byte offsets where the TDMS segments end (read off the lead-ins)."""
    ends, pos = [], 0
    while pos < len(data):
        pos += 28 + struct.unpack("<Q", data[pos + 12 : pos + 20])[0]
        ends.append(pos)
    return ends


# --------------------------------------------------------------------------- #
# A channel shorter than the time axis
# --------------------------------------------------------------------------- #


def test_hdf5_shorter_channel_is_refused_or_cut_and_recorded(tmp_path):
    """The issue's case: a 20 s record whose gauge channel holds 7.5 s. Refused with
    both lengths; with the cut, the pot is cut to 750 samples and the record and the
    trace say so."""
    path = _hdf5(tmp_path / "run.h5", {"pot": 2000, "sg1": 750})
    with pytest.raises(TraceImportError, match=r"run\.h5: column 'sg1': 750 samples at 100 Hz, "
                       r"t = 0 \.\. 7\.49 s; column 'pot' has 2000 at 100 Hz, t = 0 \.\. 19\.99 s "
                       r".*--cut-to-shortest"):  # fmt: skip
        import_trace(path, TraceMapping(channels=MAP, trigger="none"))
    imp = import_trace(path, TraceMapping(channels=MAP, trigger="none", cut_to_shortest=True))
    assert imp.trace.t.size == 750
    cut = imp.record["cut"]
    assert cut["channels"] == {"e_p": {"column": "pot", "from": 2000, "to": 750}}
    assert cut["t_file_s"] == pytest.approx([0.0, 7.49])
    assert "e_p ('pot') 2000 -> 750 samples" in imp.trace.meta["import_cut"]
    np.testing.assert_array_equal(imp.trace.channels["e_p"], _signal(2000)[:750])
    # Channels of equal spans are not cut, and say so.
    whole = _hdf5(tmp_path / "whole.h5", {"pot": 750, "sg1": 750})
    assert import_trace(whole, TraceMapping(channels=MAP, trigger="none"))
    again = TraceMapping(channels=MAP, trigger="none", cut_to_shortest=True)
    assert import_trace(whole, again).record["cut"] is None


def test_clock_column_longer_than_a_channel(tmp_path):
    """On a clock column every channel has its length exactly; the cut also cuts the
    clock, which the record names as `t`."""
    path = tmp_path / "run.mat"
    t = np.arange(2000) / RATE
    scipy.io.savemat(path, {"time": t, "pot": _signal(2000), "sg1": _signal(1999)})
    rule = r"run\.mat: column 'sg1': 1999 samples, the clock 'time' has 2000 \(a channel shorter"
    with pytest.raises(TraceImportError, match=rule):
        import_trace(path, TraceMapping(channels=MAP, trigger="none"))
    imp = import_trace(path, TraceMapping(channels=MAP, trigger="none", cut_to_shortest=True))
    assert imp.trace.t.size == 1999 and imp.trace.t[-1] == pytest.approx(19.98)
    assert imp.record["cut"]["channels"] == {
        "e_p": {"column": "pot", "from": 2000, "to": 1999},
        "t": {"column": "time", "from": 2000, "to": 1999},
    }
    # Without a clock, on a given sample rate: the same rule.
    scipy.io.savemat(path, {"pot": _signal(2000), "sg1": _signal(1999)})
    with pytest.raises(TraceImportError, match=r"column 'sg1': 1999 samples at 100 Hz"):
        import_trace(path, TraceMapping(channels=MAP, trigger="none", sample_rate=RATE))


def test_tdms_channel_in_fewer_segments_and_half_rate_channel(tmp_path):
    """A channel written in fewer segments is shorter (refused); a channel at half
    the rate spans the same time and is no cut (accepted as before)."""
    y = _signal(300)
    path = _tdms(tmp_path / "run.tdms", [[("pot", y[:150]), ("sg1", y[:150])],
                                         [("pot", y[150:])]])  # fmt: skip
    with pytest.raises(TraceImportError, match=r"column 'run/sg1': 150 samples .* column "
                       r"'run/pot' has 300"):  # fmt: skip
        import_trace(path, TraceMapping(channels=MAP, trigger="none"))
    from nptdms import ChannelObject, TdmsWriter

    half = tmp_path / "half.tdms"
    with TdmsWriter(str(half)) as w:
        w.write_segment([
            ChannelObject("run", "pot", y[:299:2], properties={"wf_increment": 2 / RATE}),
            ChannelObject("run", "sg1", y[:299], properties={"wf_increment": 1 / RATE}),
        ])  # fmt: skip
    imp = import_trace(half, TraceMapping(channels=MAP, trigger="none"))
    assert imp.record["cut"] is None and imp.record["rate_hz"] == pytest.approx(50.0)


def test_cli_cut_to_shortest_on_import_and_on_the_other_commands(tmp_path, capsys):
    path = _hdf5(tmp_path / "run.h5", {"pot": 2000, "sg1": 750})
    out = tmp_path / "out.csv"
    args = ["import", str(path), "-o", str(out), "--map", "e_p=pot,e_o1=sg1", "--trigger",
            "none"]  # fmt: skip
    assert main(args) == 2
    assert "column 'sg1': 750 samples" in _err(capsys) and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]
    assert main([*args, "--cut-to-shortest"]) == 0
    capsys.readouterr()
    rec = json.loads((tmp_path / "out.import.json").read_text())
    assert rec["cut"]["channels"]["e_p"] == {"column": "pot", "from": 2000, "to": 750}
    assert "2000 -> 750" in jslew.read_trace(out).meta["import_cut"]
    # The option alone makes era read its input as a lab file (and pass the length
    # check); without it the file is refused as not a trace file.
    assert main(["era", str(path), "--trigger", "none", "--map", "e_o1=sg1,e_p=pot"]) == 2
    assert "column 'sg1': 750 samples" in _err(capsys, "era")
    assert main(["era", str(path)]) == 2
    assert "an HDF5 lab file, not a trace file" in _err(capsys, "era")
    with pytest.raises(TraceImportError, match=r"cut_to_shortest = 'yes': must be True"):
        TraceMapping(cut_to_shortest="yes")


# --------------------------------------------------------------------------- #
# Files cut short
# --------------------------------------------------------------------------- #


def test_tdms_cut_short_is_refused_wherever_it_is_cut(tmp_path):
    """npTDMS reads a cut file leniently; every cut inside a segment is refused (a cut
    exactly between segments leaves a whole, shorter file: nothing declares more)."""
    y = _signal(600)
    whole = _tdms(tmp_path / "whole.tdms", [[("pot", y[k:k + 200]), ("sg1", y[k:k + 200])]
                                            for k in (0, 200, 400)])  # fmt: skip
    data = whole.read_bytes()
    assert import_trace(whole, TraceMapping(channels=MAP, trigger="none")).trace.t.size == 600
    ends = _segment_ends(data)
    assert ends[-1] == len(data) and len(ends) == 3
    cuts = sorted({*range(1, len(data), 97), len(data) - 600, len(data) - 1} - set(ends))
    cut = tmp_path / "cut.tdms"
    for n in cuts:
        cut.write_bytes(data[:n])
        with pytest.raises(TraceImportError, match=r"cut\.tdms: not a readable TDMS file"):
            import_trace(cut, TraceMapping(channels=MAP, trigger="none"))
    cut.write_bytes(data[:-600])
    rule = r"segment 2 at byte \d+: the segment declares \d+ bytes, the file holds \d+ from there"
    with pytest.raises(TraceImportError, match=rule + r" \(600 bytes missing\)"):
        import_trace(cut, TraceMapping(channels=MAP, trigger="none"))
    # A segment its writer never closed (LabVIEW stopped): the length left unset.
    unclosed = bytearray(data)
    unclosed[ends[1] + 12 : ends[1] + 20] = b"\xff" * 8
    cut.write_bytes(bytes(unclosed))
    with pytest.raises(TraceImportError, match=r"segment 2 at byte \d+: the segment was never "
                       r"closed"):  # fmt: skip
        import_trace(cut, TraceMapping(channels=MAP, trigger="none"))


def test_hdf5_cut_short_and_against_its_attributes(tmp_path):
    path = _hdf5(tmp_path / "run.h5", {"pot": 500, "sg1": 500})
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[:-600])
    rule = rf"\({len(data) - 600} bytes, its superblock declares {len(data)}\)"
    with pytest.raises(
        TraceImportError, match=r"cut\.h5: not a readable HDF5 file: cut short " + rule
    ):
        import_trace(cut, TraceMapping(channels=MAP, trigger="none"))
    declared = _hdf5(tmp_path / "n.h5", {"pot": 500, "sg1": 500}, {"sg1": {"n_samples": 2000}})
    with pytest.raises(TraceImportError, match=r"n\.h5: column 'sg1': 500 samples, its "
                       r"attribute says 2000: the file is not whole"):  # fmt: skip
        import_trace(declared, TraceMapping(channels=MAP, trigger="none"))
    timed = _hdf5(tmp_path / "d.h5", {"pot": 500, "sg1": 500}, {"pot": {"duration": 20.0}})
    with pytest.raises(TraceImportError, match=r"d\.h5: column 'pot': 500 samples at 100 Hz "
                       r"span 5 s, the file's duration attribute says 20 s"):  # fmt: skip
        import_trace(timed, TraceMapping(channels=MAP, trigger="none"))
    # A duration counted either way (n dt or (n - 1) dt) is whole.
    for duration in (5.0, 4.99):
        ok = _hdf5(tmp_path / "ok.h5", {"pot": 500, "sg1": 500}, {"pot": {"duration": duration}})
        assert import_trace(ok, TraceMapping(channels=MAP, trigger="none")).trace.t.size == 500


def test_mat_empty_short_and_cut_give_one_line(tmp_path, capsys):
    """The issue's empty and 19-byte `.mat` files, through import, era and fit; then a
    file cut at every 53rd byte, in v5 and v7.3: each is one refusal naming it."""
    empty, short = tmp_path / "empty.mat", tmp_path / "short.mat"
    empty.write_bytes(b"")
    short.write_bytes(b"MATLAB 5.0 MAT-file")
    rules = {empty: r"the file is empty \(0 bytes\)", short: r"cut short or damaged \(19 bytes"}
    for path, rule in rules.items():
        with pytest.raises(TraceImportError, match=rf"{path.name}: not a readable MATLAB file: "
                           + rule):  # fmt: skip
            import_trace(path, TraceMapping(channels=MAP))
        for args, command in (
            (["import", str(path), "-o", str(tmp_path / "o.csv"), "--map", "e_p=pot"], "import"),
            (["era", str(path)], "era"),
            (["era", str(path), "--map", "e_p=pot"], "era"),
            (["fit", "--air", str(path)], "fit"),
        ):
            assert main(args) == 2
            line = _err(capsys, command)
            assert path.name in line and "not a readable MATLAB file" in line, line
    t = np.arange(300) / RATE
    whole = tmp_path / "whole.mat"
    scipy.io.savemat(whole, {"time": t, "pot": _signal(300), "sg1": _signal(300)})
    data = whole.read_bytes()
    cut = tmp_path / "cut.mat"
    for n in range(1, len(data), 53):
        cut.write_bytes(data[:n])
        with pytest.raises(TraceImportError, match=r"cut\.mat: "):
            import_trace(cut, TraceMapping(channels=MAP, trigger="none"))
    from tests.test_import import _write_mat73

    y = _signal(300)
    trace = jslew.Trace(t=t, channels={"e_p": y, "e_o1": y, "e_o2": y, "e_a": y})
    v73 = _write_mat73(tmp_path / "v73.mat", trace)
    cut.write_bytes(v73.read_bytes()[:-600])
    with pytest.raises(TraceImportError, match=r"cut\.mat: not a readable MATLAB file: cut "
                       r"short or damaged \(\d+ bytes; .*truncated file"):  # fmt: skip
        import_trace(cut, TraceMapping(channels={"e_p": "Pot"}))


def test_csv_last_line_cut_short(tmp_path):
    path = _csv(tmp_path, "t,Pot,SG1", [*ROWS, "0.20,-0.07"])
    with pytest.raises(TraceImportError, match=r"lab\.csv, line 22: row has 2 fields, the "
                       r"header has 3 \(the last line: the file looks cut short"):  # fmt: skip
        import_trace(path, TraceMapping(channels={"e_p": "Pot"}))
    # A short row inside the file is no cut: said without the hint.
    path = _csv(tmp_path, "t,Pot,SG1", [*ROWS[:5], "0.05,-0.07", *ROWS[6:]])
    with pytest.raises(TraceImportError, match=r"line 7: row has 2 fields, the header has 3$"):
        import_trace(path, TraceMapping(channels={"e_p": "Pot"}))


# --------------------------------------------------------------------------- #
# Where a value is, and what a non-numeric column holds
# --------------------------------------------------------------------------- #


def test_huge_value_is_reported_at_the_files_line_as_a_plain_number(tmp_path):
    """The issue's 1e300 after a pre-trigger stretch: the file's line, not the sample
    index after the cut at the slew's start, and no `np.float64(...)`."""
    rows = [f"{k * 0.01:.2f},{0.0 if k < 50 else 0.001 * k:.4f},{0.0:.1f}" for k in range(500)]
    rows[400] = rows[400].rsplit(",", 1)[0] + ",1e300"
    path = _csv(tmp_path, "# DAQ\nt,Pot,SG1", rows)  # header on line 2: row k on line k + 3
    with pytest.raises(TraceImportError) as e:
        import_trace(path, TraceMapping(channels={"e_p": "Pot", "e_o1": "SG1"}))
    assert "lab.csv, line 403: column 'SG1': 1e300 is not below 1e+100" in str(e.value)
    assert "np.float64" not in str(e.value) and "sample" not in str(e.value)
    # Within a float64 but pushed past the limit by the calibration: the line again.
    rows[400] = rows[400].rsplit(",", 1)[0] + ",2e96"
    path = _csv(tmp_path, "# DAQ\nt,Pot,SG1", rows)
    with pytest.raises(TraceImportError, match=r"lab\.csv: column 'SG1': line 403 is 2e\+96 V "
                       r"\(2e\+101 V after the factor 100000\): not below 1e\+100 V"):  # fmt: skip
        import_trace(path, TraceMapping(channels={"e_p": "Pot", "e_o1": "SG1"},
                                        scales={"e_o1": 1e5}))  # fmt: skip
    # A binary file names the sample's index in the file.
    big = _hdf5(tmp_path / "big.h5", {"pot": 500, "sg1": 500})
    import h5py

    with h5py.File(big, "r+") as f:
        f["sg1"][123] = 1e300
    with pytest.raises(TraceImportError, match=r"big\.h5: column 'sg1': sample 123 is 1e\+300 V"):
        import_trace(big, TraceMapping(channels=MAP, trigger="none"))
    # The trace's own check prints a plain number too.
    with pytest.raises(jslew.TraceError, match=r"got 1e\+300 at sample 1$"):
        jslew.Trace(t=[0.0, 1.0], channels={"e_p": [0.0, 1e300]})


def test_a_column_of_non_numbers_is_said_so(tmp_path):
    """Not "no column 'Pot'": the column is there and holds text (HDF5, `.mat`, TDMS),
    with where its first non-number is."""
    import h5py

    path = tmp_path / "run.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("Pot", data=np.array([b"1.5", b"2.5", b"high", b"3"]))
        f.create_dataset("sg1", data=_signal(10)).attrs["sample_rate"] = RATE
        f.create_dataset("flag", data=np.arange(10) > 3)
    with pytest.raises(TraceImportError, match=r"run\.h5: column 'Pot': holds non-numbers "
                       r"\(text; the first non-number, sample 2, is 'high'\)"):  # fmt: skip
        import_trace(path, TraceMapping(channels={"e_p": "Pot", "e_o1": "sg1"}))
    with pytest.raises(TraceImportError, match=r"column 'flag': holds non-numbers \(true/false"):
        import_trace(path, TraceMapping(channels={"e_p": "flag"}))
    mat = tmp_path / "run.mat"
    scipy.io.savemat(mat, {"time": np.arange(10) / RATE, "Pot": "run 7", "sg1": _signal(10)})
    rule = r"a MATLAB char array; text; the first non-number, sample 0, is 'run 7'"
    with pytest.raises(
        TraceImportError, match=r"run\.mat: column 'Pot': holds non-numbers \(" + rule
    ):
        import_trace(mat, TraceMapping(channels={"e_p": "Pot", "e_o1": "sg1"}))
    tdms = _tdms(tmp_path / "run.tdms", [[("e_p", np.array(["up", "down"])), ("sg1", _signal(10))]])
    # Called as a trace channel, a text column is not skipped silently either.
    with pytest.raises(TraceImportError, match=r"column 'run/e_p': holds non-numbers \(text; "
                       r"the first non-number, sample 0, is 'up'\)"):  # fmt: skip
        import_trace(tdms, TraceMapping(channels={"e_o1": "sg1"}, trigger="none"))
    # A column that does not exist is still "no column".
    with pytest.raises(TraceImportError, match=r"run\.h5: no column 'Pot2'"):
        import_trace(path, TraceMapping(channels={"e_p": "Pot2"}))

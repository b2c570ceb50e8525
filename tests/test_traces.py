"""Trace files (MODEL-SPEC section 8): round trips and every refusal rule."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

from jslew.io._read import read_trace
from jslew.io._traces import (
    ATMOSPHERES,
    CHANNELS,
    CONTROLLERS,
    Trace,
    TraceError,
    write_trace,
)

SPEC_EXAMPLE = """\
# jslew-trace: 1
# atmosphere: air
# controller: output_feedback
# slew_deg: 30
t,e_p,e_o1,e_o2,e_a
0.00,-0.0890,0.0,0.0,3.870
0.01,-0.0880,0.1,-0.2,3.850
"""


def _trace(n=50, seed=0, **kwargs):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.01, n))
    channels = {name: rng.normal(size=n) * 3.0 for name in CHANNELS}
    fields = dict(
        atmosphere="vacuum",
        controller="torque_shaping",
        slew_deg=30.0,
        meta={"rig": "panel A", "date": "2024-05-01T10:00:00", "note": "a: b"},
    )
    fields.update(kwargs)
    return Trace(t=t, channels=channels, **fields)


def _file(tmp_path, text, name="trace.csv"):
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def _refused(path, line, rule):
    """`pytest.raises` for a refusal naming the file, the line and the rule."""
    return pytest.raises(TraceError, match=rf"^{re.escape(str(path))}, line {line}: .*{rule}")


def _listing(directory):
    return sorted(p.name for p in Path(directory).iterdir())


# --------------------------------------------------------------------------- #
# Constants and Trace
# --------------------------------------------------------------------------- #


def test_constants():
    assert CHANNELS == ("e_p", "e_o1", "e_o2", "e_o3", "e_a")
    assert ATMOSPHERES == ("air", "vacuum")
    assert CONTROLLERS == ("output_feedback", "torque_shaping")
    assert issubclass(TraceError, ValueError)


def test_trace_normalises_and_copies():
    t = np.array([0.0, 0.1, 0.2])
    e_a = [1, 2, 3]
    e_p = np.array([4.0, 5.0, 6.0])
    trace = Trace(t=t, channels={"e_a": e_a, "e_p": e_p}, slew_deg=15)
    assert trace.channel_names == ("e_p", "e_a")  # CHANNELS order
    assert trace.slew_deg == 15.0 and isinstance(trace.slew_deg, float)
    assert trace.channels["e_a"].dtype == np.float64
    e_p[0] = 99.0  # the trace holds a copy
    assert trace.channels["e_p"][0] == 4.0
    with pytest.raises(ValueError):
        trace.t[0] = 1.0  # read-only
    with pytest.raises(AttributeError):
        trace.atmosphere = "air"  # frozen
    np.testing.assert_array_equal(trace.as_array(), [[4.0, 1.0], [5.0, 2.0], [6.0, 3.0]])
    np.testing.assert_array_equal(trace.as_array(["e_a"]), [[1.0], [2.0], [3.0]])
    with pytest.raises(ValueError, match="'e_o1' not in this trace"):
        trace.as_array(["e_o1"])
    with pytest.raises(ValueError, match="sequence of channel names"):
        trace.as_array("e_p")


def test_trace_equality_ignores_source():
    a = _trace()
    b = Trace(
        t=a.t,
        channels=a.channels,
        atmosphere=a.atmosphere,
        controller=a.controller,
        slew_deg=a.slew_deg,
        meta=a.meta,
        source="elsewhere.csv",
    )
    assert a == b
    assert a != _trace(seed=1)
    assert a != _trace(slew_deg=31.0)
    assert a != _trace(meta={})
    with pytest.raises(TypeError):
        hash(a)


def test_window():
    trace = Trace(
        t=np.arange(10.0),
        channels={"e_p": np.arange(10.0) ** 2},
        atmosphere="air",
        meta={"k": "v"},
        source="x.csv",
    )
    w = trace.window(2.0, 5.0)
    np.testing.assert_array_equal(w.t, [2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(w.channels["e_p"], [4.0, 9.0, 16.0, 25.0])
    assert (w.atmosphere, w.meta, w.source) == ("air", {"k": "v"}, "x.csv")
    with pytest.raises(TraceError, match="holds 1 sample"):
        trace.window(2.5, 3.5)
    with pytest.raises(TraceError, match="t_start <= t_end"):
        trace.window(5.0, 2.0)
    with pytest.raises(TraceError, match="finite"):
        trace.window(0.0, np.inf)


@pytest.mark.parametrize(
    "fields, rule",
    [
        (dict(t=[0.0, np.nan, 2.0]), "t must be finite"),
        (dict(t=[0.0, 1.0, 1.0]), "t must be strictly increasing"),
        (dict(t=[[0.0, 1.0, 2.0]]), "t must be one-dimensional"),
        (dict(t=[0.0]), "at least 2 samples"),
        (dict(channels={}), "at least one channel"),
        (dict(channels={"e_x": [1.0, 2.0, 3.0]}), "unknown channel 'e_x'"),
        (dict(channels={"e_p": [1.0, 2.0]}), "'e_p' has 2 samples but t has 3"),
        (dict(channels={"e_p": [1.0, np.inf, 2.0]}), "'e_p' must be finite"),
        (dict(channels={"e_p": [1.0, -1e100, 2.0]}), "'e_p' must be finite and below 1e+100"),
        (dict(t=[0.0, 1.0, 1e300]), "t must be finite and below 1e+100 in magnitude"),
        (dict(atmosphere="water"), "unknown atmosphere 'water'"),
        (dict(controller="pid"), "unknown controller 'pid'"),
        (dict(slew_deg=np.nan), "slew_deg must be finite"),
        (dict(slew_deg="thirty"), "slew_deg must be a number"),
        (dict(meta={"atmosphere": "air"}), "reserved"),
        (dict(meta={"a:b": "c"}), "without ':'"),
        (dict(meta={"k": "two\nlines"}), "no line breaks"),
        (dict(meta={"k": 1}), "str to str"),
    ],
)
def test_trace_refuses(fields, rule):
    kwargs = dict(t=[0.0, 1.0, 2.0], channels={"e_p": [1.0, 2.0, 3.0]})
    kwargs.update(fields)
    with pytest.raises(TraceError, match=f"^Trace: .*{re.escape(rule)}"):
        Trace(**kwargs)


# --------------------------------------------------------------------------- #
# Round trips
# --------------------------------------------------------------------------- #


def test_round_trip_exact_with_repr(tmp_path):
    trace = _trace()
    path = tmp_path / "trace.csv"
    write_trace(path, trace, precision=None)
    back = read_trace(path)
    assert back == trace  # bit for bit, metadata included
    assert back.source == str(path)
    assert back.meta == trace.meta and list(back.meta) == list(trace.meta)


@pytest.mark.parametrize("precision", [3, 6, 10, 17])
def test_round_trip_to_precision(tmp_path, precision):
    trace = _trace()
    path = tmp_path / "trace.csv"
    write_trace(path, trace, precision=precision)
    back = read_trace(path)

    def rounded(x):
        return np.array([float(f"%.{precision}g" % v) for v in x])

    np.testing.assert_array_equal(back.t, rounded(trace.t))
    for name in CHANNELS:
        np.testing.assert_array_equal(back.channels[name], rounded(trace.channels[name]))
    assert (back.atmosphere, back.controller, back.slew_deg, back.meta) == (
        trace.atmosphere,
        trace.controller,
        trace.slew_deg,
        trace.meta,
    )
    # Writing what was read gives the same file again.
    again = tmp_path / "again.csv"
    write_trace(again, back, precision=precision)
    assert again.read_bytes() == path.read_bytes()


def test_round_trip_unknown_metadata_and_subset(tmp_path):
    trace = Trace(t=[0.0, 0.5], channels={"e_a": [1.0, -1.0], "e_o2": [0.0, 0.25]})
    path = tmp_path / "trace.csv"
    write_trace(path, trace)
    assert path.read_text() == "# jslew-trace: 1\nt,e_o2,e_a\n0,0,1\n0.5,0.25,-1\n"
    back = read_trace(path)
    assert back == trace
    assert (back.atmosphere, back.controller, back.slew_deg) == (None, None, None)


def test_overrides_beat_metadata(tmp_path):
    path = _file(tmp_path, SPEC_EXAMPLE)
    plain = read_trace(path)
    assert (plain.atmosphere, plain.controller, plain.slew_deg) == (
        "air",
        "output_feedback",
        30.0,
    )
    over = read_trace(path, atmosphere="vacuum", controller="torque_shaping", slew_deg="45.5")
    assert (over.atmosphere, over.controller, over.slew_deg) == (
        "vacuum",
        "torque_shaping",
        45.5,
    )
    np.testing.assert_array_equal(over.t, plain.t)
    # Overrides also fill metadata the file lacks.
    bare = _file(tmp_path, "t,e_p\n0,1\n1,2\n", name="bare.csv")
    assert read_trace(bare, slew_deg=10).slew_deg == 10.0


def test_reads_spec_example(tmp_path):
    trace = read_trace(_file(tmp_path, SPEC_EXAMPLE))
    assert trace.channel_names == ("e_p", "e_o1", "e_o2", "e_a")
    np.testing.assert_array_equal(trace.t, [0.0, 0.01])
    np.testing.assert_array_equal(trace.channels["e_a"], [3.87, 3.85])
    assert trace.meta == {}


def test_reads_lenient_layout(tmp_path):
    # BOM, CRLF line ends, blank lines, spaces around fields, no final newline,
    # columns out of CHANNELS order, metadata with a ':' in its value.
    text = (
        "\ufeff# recorded: 10:32:05\r\n\r\n#rig:A\r\n"
        " t , e_a , e_p \r\n0, 1.5 ,-2e-3\r\n\r\n1e-1,+.5,3.\r\n\r\n"
    )
    trace = read_trace(_file(tmp_path, text.encode("utf-8")))
    assert trace.channel_names == ("e_p", "e_a")
    np.testing.assert_array_equal(trace.t, [0.0, 0.1])
    np.testing.assert_array_equal(trace.channels["e_p"], [-2e-3, 3.0])
    np.testing.assert_array_equal(trace.channels["e_a"], [1.5, 0.5])
    assert trace.meta == {"recorded": "10:32:05", "rig": "A"}


# --------------------------------------------------------------------------- #
# Refusals: one test per rule; each names the file, the line and the rule.
# --------------------------------------------------------------------------- #


def test_refuses_missing_file(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(TraceError, match=rf"^{re.escape(str(path))}: .*no such file"):
        read_trace(path)


def test_refuses_unreadable_path(tmp_path):
    with pytest.raises(TraceError, match=rf"^{re.escape(str(tmp_path))}: cannot read"):
        read_trace(tmp_path)  # a directory


def test_refuses_non_utf8(tmp_path):
    path = _file(tmp_path, b"t,e_p\n0,\xff\n")
    with pytest.raises(TraceError, match=rf"^{re.escape(str(path))}: .*not UTF-8"):
        read_trace(path)


@pytest.mark.parametrize("text", ["", "\n\n  \n"])
def test_refuses_empty_file(tmp_path, text):
    path = _file(tmp_path, text)
    with _refused(path, 1, "file is empty"):
        read_trace(path)


def test_refuses_metadata_without_header(tmp_path):
    path = _file(tmp_path, "# jslew-trace: 1\n# atmosphere: air\n")
    with _refused(path, 3, "no header row"):
        read_trace(path)


def test_refuses_data_without_header(tmp_path):
    path = _file(tmp_path, "# slew_deg: 30\n0.0,1.0\n0.1,2.0\n")
    with _refused(path, 2, "no header row: expected 't,<channels>', found data"):
        read_trace(path)


def test_refuses_header_not_starting_with_t(tmp_path):
    path = _file(tmp_path, "time,e_p\n0,1\n1,2\n")
    with _refused(path, 1, "header must start with column 't', found 'time'"):
        read_trace(path)


def test_refuses_unknown_channel(tmp_path):
    path = _file(tmp_path, "# slew_deg: 30\nt,e_p,e_x\n0,1,2\n1,2,3\n")
    with _refused(path, 2, "unknown channel 'e_x'"):
        read_trace(path)


@pytest.mark.parametrize("header", ["t,e_p,e_p", "t,e_p,t"])
def test_refuses_duplicate_column(tmp_path, header):
    path = _file(tmp_path, f"{header}\n0,1,2\n1,2,3\n")
    with _refused(path, 1, "duplicate column"):
        read_trace(path)


def test_refuses_empty_column_name(tmp_path):
    path = _file(tmp_path, "t,e_p,\n0,1,2\n1,2,3\n")
    with _refused(path, 1, "empty column name"):
        read_trace(path)


def test_refuses_no_channels(tmp_path):
    path = _file(tmp_path, "t\n0\n1\n")
    with _refused(path, 1, "header has no channels"):
        read_trace(path)


@pytest.mark.parametrize("row", ["0.2,1", "0.2,1,2,3", "0.2,1,2,"])
def test_refuses_wrong_field_count(tmp_path, row):
    path = _file(tmp_path, f"t,e_p,e_a\n0,1,2\n0.1,1,2\n{row}\n")
    with _refused(path, 4, "row has .* fields, header has 3"):
        read_trace(path)


@pytest.mark.parametrize("field", ["abc", "1_0", "", "0x10", "1;5", "1.2.3", "1e"])
def test_refuses_non_numeric_field(tmp_path, field):
    path = _file(tmp_path, f"t,e_p,e_a\n0,1,2\n0.1,1,{field}\n")
    with _refused(path, 3, r"field 3 \(e_a\) is not a number"):
        read_trace(path)


@pytest.mark.parametrize("field", ["nan", "NaN", "inf", "-Infinity", "1e999"])
def test_refuses_non_finite_field(tmp_path, field):
    path = _file(tmp_path, f"t,e_p\n0,1\n0.1,{field}\n0.2,3\n")
    with _refused(path, 3, r"field 2 \(e_p\) is not finite"):
        read_trace(path)


@pytest.mark.parametrize("field", ["1e308", "-1.7e308", "1e100", "-2.5e150"])
def test_refuses_absurd_magnitude(tmp_path, field):
    """Issue 12 item 6: a 1e308 cell crashed `jslew era` (OverflowError) and was
    silently weighted out of `jslew fit`'s error figure; the reader refuses it,
    naming the file, the line and the column."""
    path = _file(tmp_path, f"t,e_p,e_o1\n0,1,2\n0.1,3,{field}\n0.2,3,4\n")
    with _refused(path, 3, r"field 3 \(e_o1\) = .*must be finite and below 1e\+100 in magnitude"):
        read_trace(path)


def test_accepts_large_but_sane_values(tmp_path):
    path = _file(tmp_path, "t,e_p\n0,-9.9e99\n0.1,1e-300\n")
    assert read_trace(path).channels["e_p"].tolist() == [-9.9e99, 1e-300]


def test_refuses_non_finite_time(tmp_path):
    path = _file(tmp_path, "t,e_p\n0,1\ninf,2\n")
    with _refused(path, 3, r"field 1 \(t\) is not finite"):
        read_trace(path)


@pytest.mark.parametrize("t2", ["0.1", "0.05"])
def test_refuses_t_not_strictly_increasing(tmp_path, t2):
    path = _file(tmp_path, f"t,e_p\n0,1\n0.1,2\n{t2},3\n0.3,4\n")
    with _refused(path, 4, "t must be strictly increasing"):
        read_trace(path)


@pytest.mark.parametrize("text, line", [("t,e_p\n", 1), ("# a: b\nt,e_p\n\n0,1\n", 4)])
def test_refuses_fewer_than_two_samples(tmp_path, text, line):
    path = _file(tmp_path, text)
    with _refused(path, line, "at least 2 samples"):
        read_trace(path)


def test_refuses_unknown_atmosphere(tmp_path):
    path = _file(tmp_path, SPEC_EXAMPLE.replace("atmosphere: air", "atmosphere: Air"))
    with _refused(path, 2, r"unknown atmosphere 'Air' \(known: air, vacuum\)"):
        read_trace(path)


def test_refuses_unknown_controller(tmp_path):
    path = _file(tmp_path, SPEC_EXAMPLE.replace("output_feedback", "pid"))
    with _refused(path, 3, "unknown controller 'pid'"):
        read_trace(path)


@pytest.mark.parametrize(
    "value, rule",
    [
        ("thirty", "must be a number"),
        ("30 deg", "must be a number"),
        ("", "must be a number"),
    ],
)
def test_refuses_non_numeric_slew(tmp_path, value, rule):
    path = _file(tmp_path, SPEC_EXAMPLE.replace("slew_deg: 30", f"slew_deg: {value}"))
    with _refused(path, 4, f"slew_deg {rule}"):
        read_trace(path)


@pytest.mark.parametrize("value", ["nan", "-inf", "1e400"])
def test_refuses_non_finite_slew(tmp_path, value):
    path = _file(tmp_path, SPEC_EXAMPLE.replace("slew_deg: 30", f"slew_deg: {value}"))
    with _refused(path, 4, "slew_deg must be finite"):
        read_trace(path)


def test_refuses_metadata_even_when_overridden(tmp_path):
    # The file breaks a rule; an override does not make it a valid file.
    path = _file(tmp_path, SPEC_EXAMPLE.replace("atmosphere: air", "atmosphere: ?"))
    with _refused(path, 2, "unknown atmosphere"):
        read_trace(path, atmosphere="air")


@pytest.mark.parametrize(
    "kwargs, rule",
    [
        (dict(atmosphere="water"), "unknown atmosphere 'water'"),
        (dict(controller="pid"), "unknown controller 'pid'"),
        (dict(slew_deg="x"), "slew_deg must be a number"),
        (dict(slew_deg=float("inf")), "slew_deg must be finite"),
    ],
)
def test_refuses_bad_override(tmp_path, kwargs, rule):
    path = _file(tmp_path, SPEC_EXAMPLE)
    with pytest.raises(
        TraceError,
        match=rf"^{re.escape(str(path))}: command-line override: {re.escape(rule)}",
    ):
        read_trace(path, **kwargs)


@pytest.mark.parametrize("line", ["# just a comment", "#: value", "#"])
def test_refuses_malformed_metadata(tmp_path, line):
    path = _file(tmp_path, f"# jslew-trace: 1\n{line}\nt,e_p\n0,1\n1,2\n")
    with _refused(path, 2, "malformed metadata line .* expected '# key: value'"):
        read_trace(path)


def test_refuses_repeated_metadata_key(tmp_path):
    path = _file(tmp_path, "# rig: A\n# slew_deg: 30\n# rig: B\nt,e_p\n0,1\n1,2\n")
    with _refused(path, 3, r"metadata key 'rig' repeated \(first on line 1\)"):
        read_trace(path)


@pytest.mark.parametrize("line", ["# comment", "# atmosphere: air"])
def test_refuses_hash_line_after_header(tmp_path, line):
    path = _file(tmp_path, f"t,e_p\n0,1\n{line}\n1,2\n")
    with _refused(path, 3, "metadata or comment line after the header"):
        read_trace(path)


def test_refuses_unknown_format_version(tmp_path):
    # Refused for the version, before the (new-format) lines after it.
    path = _file(tmp_path, "# rig: A\n# jslew-trace: 2\n# what is this\nt;e_p\n")
    with _refused(path, 2, "unknown format version '2'"):
        read_trace(path)


def test_refused_file_returns_nothing_half_read(tmp_path):
    # Good rows first, the fault on the last line: no trace at all comes back.
    rows = "".join(f"{0.01 * i},{i}\n" for i in range(1000))
    path = _file(tmp_path, f"t,e_p\n{rows}9.99,nan\n")
    result = None
    with _refused(path, 1002, "not finite"):
        result = read_trace(path)
    assert result is None


def test_spec_annotated_values_are_refused(tmp_path):
    # The spec's example annotates the allowed values; in a real file a value
    # is the whole stripped text after ':', so the annotation is refused.
    path = _file(tmp_path, "# atmosphere: air   (air | vacuum)\nt,e_p\n0,1\n1,2\n")
    with _refused(path, 1, r"unknown atmosphere 'air   \(air \| vacuum\)'"):
        read_trace(path)


# --------------------------------------------------------------------------- #
# Writing
# --------------------------------------------------------------------------- #


def test_write_is_atomic_and_leaves_no_temp_files(tmp_path):
    path = tmp_path / "trace.csv"
    write_trace(path, _trace(seed=0))
    first = path.read_bytes()
    write_trace(path, _trace(seed=1))  # replaces
    assert path.read_bytes() != first
    assert _listing(tmp_path) == ["trace.csv"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_failed_write_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "trace.csv"
    write_trace(path, _trace(seed=0))
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk gone"):
        write_trace(path, _trace(seed=1))
    assert path.read_bytes() == before
    assert _listing(tmp_path) == ["trace.csv"]


def test_write_refuses_t_collapsing_at_precision(tmp_path):
    trace = Trace(t=[1.0, 1.0 + 1e-12, 2.0], channels={"e_p": [0.0, 1.0, 2.0]})
    path = tmp_path / "trace.csv"
    path.write_text("old")
    with pytest.raises(TraceError, match="not strictly increasing.*higher precision"):
        write_trace(path, trace, precision=10)
    assert path.read_text() == "old"
    assert _listing(tmp_path) == ["trace.csv"]
    write_trace(path, trace, precision=None)
    assert read_trace(path) == trace


@pytest.mark.parametrize("precision", [0, 18, 2.5, True, "10"])
def test_write_refuses_bad_precision(tmp_path, precision):
    with pytest.raises(ValueError, match="precision must be an int in 1..17"):
        write_trace(tmp_path / "trace.csv", _trace(), precision=precision)
    assert _listing(tmp_path) == []


def test_write_refuses_non_trace(tmp_path):
    with pytest.raises(TraceError, match="trace must be a Trace"):
        write_trace(tmp_path / "trace.csv", {"t": [0, 1]})
    assert _listing(tmp_path) == []

"""Issue 33 items 1, 7 and 8: no output replaces an input or another output (through
links too); a record off the model's clock is refused unless shifted on purpose; one
record given as both `--air` and `--vacuum` is refused.

The property over output paths: for every command that writes, an output that is an
input, a symbolic link to one, a hard link of one, or (through a link) another of
the command's own outputs is refused in one line (exit 2) before any work, and the
folder is left byte for byte as it was. The refusals come before any work, so the
work itself (a fit, a solve, a sweep, ERA, an import) is replaced by a tripwire: the
test fails if a command gets that far. Every case runs in this process on a trace of
six samples.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import fitting
import fitting.loop._loop
import fitting.reports._loop_report as loop_report
import jslew
import jslew.analysis._table3
import jslew.cli._era
import jslew.io.importers
import jslew.solve._solve
import jslew.sweeps._config
import jslew.sweeps._run
from jslew.cli._main import main
from jslew.io._record_clock import align_start

WORK = {  # (module, name) of each command's work: reaching one fails the test (the
    # commands import their work as they run, so the tripwire sits where it is defined)
    "fit": (fitting, "Problem"),
    "closeloop": (fitting.loop._loop, "close_loop"),
    "era": (jslew.cli._era, "era"),
    "table3": (jslew.analysis._table3, "table3"),
    "simulate": (jslew.solve._solve, "simulate"),
    "paper": (jslew.solve._solve, "simulate"),
    "import": (jslew.io.importers, "import_trace"),
    "sweep": (jslew.sweeps._run, "run_sweep"),
}


@pytest.fixture
def tripwires(monkeypatch):
    for module, name in set(WORK.values()):

        def started(*args, _name=name, **kwargs):
            raise AssertionError(f"{_name} ran although the command should have refused")

        monkeypatch.setattr(module, name, started)


def _trace(t, atmosphere="air", e_a=None) -> jslew.Trace:
    t = np.asarray(t, float)
    x = t - t[0]
    channels = {"e_p": -0.09 + 0.01 * x, "e_o1": 1e-3 * np.sin(x), "e_a": 3.8 + 0 * x}
    if e_a is not None:
        channels["e_a"] = np.asarray(e_a, float)
    return jslew.Trace(
        t=t, channels=channels, atmosphere=atmosphere, controller="output_feedback", slew_deg=30
    )


def _snapshot(root: Path) -> dict:
    """Every entry under `root`: a link's target, a file's bytes and inode, a folder."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = os.path.join(folder, name)
            key = os.path.relpath(path, root)
            if os.path.islink(path):
                out[key] = ("link", os.readlink(path))
            elif os.path.isdir(path):
                out[key] = ("folder",)
            else:
                out[key] = ("file", Path(path).read_bytes(), os.stat(path).st_ino)
    return out


# --------------------------------------------------------------------------- #
# (a) The property over output paths
# --------------------------------------------------------------------------- #

# command: (argv for the output path X, the input X may stand for (None: the command
# reads no file), and another output of the same call). The inputs are A.csv, V.csv and
# sweep.toml in the current folder. A folder command's X is the folder `out`, and its
# output that stands for the input or the other output is one of the files it writes
# there (its first `owned` name; the other output, its second).
FILE_COMMANDS = {
    "era --json": (lambda x: ["era", "A.csv", "--json", x, "--plot", "p.png"], "A.csv", "p.png"),
    "era --plot": (lambda x: ["era", "A.csv", "--json", "j.json", "--plot", x], "A.csv", "j.json"),
    "fit --json": (
        lambda x: ["fit", "--air", "A.csv", "--vacuum", "V.csv", "--json", x, "--plot", "p.png"],
        "V.csv",
        "p.png",
    ),  # fmt: skip
    "fit --plot": (
        lambda x: ["fit", "--air", "A.csv", "--json", "j.json", "--plot", x],
        "A.csv",
        "j.json",
    ),  # fmt: skip
    "import --out": (
        lambda x: ["import", "A.csv", "-o", x, "--map", "e_p=e_p"],
        "A.csv",
        "x.import.json",
    ),  # fmt: skip
    "simulate --out": (lambda x: ["simulate", "--out", x, "--plot", "s.png"], None, "s.png"),
    "table3 --md": (lambda x: ["table3", "--json", "t.json", "--md", x], None, "t.json"),
}
FOLDER_COMMANDS = {
    "closeloop --out": (
        lambda inp: ["closeloop", "--air", "A.csv", "--vacuum", inp, "--out", "out"],
        "V.csv",
        ("report.json", "report.md"),
    ),  # fmt: skip
    "sweep --out": (
        lambda inp: ["sweep", inp, "--out", "out"],
        "sweep.toml",
        ("manifest.json", "samples.npy"),
    ),  # fmt: skip
    "paper --out": (
        lambda inp: ["paper", "--out", "out"],
        None,
        ("summary.txt", "air_output_feedback.csv"),
    ),  # fmt: skip
}
VARIANTS = ["the input", "a symlink to the input", "a hard link of the input", "a sibling"]


def _inputs(root: Path) -> None:
    jslew.write_trace(root / "A.csv", _trace(np.arange(6) * 0.1))
    jslew.write_trace(root / "V.csv", _trace(np.arange(6) * 0.1, "vacuum"))
    (root / "sweep.toml").write_text("[parameters]\n")


def _file_case(root: Path, command: str, variant: str) -> tuple[list[str], tuple[str, ...]]:
    """The tree and the argv of `variant`; what the refusal names."""
    argv, source, other = FILE_COMMANDS[command]
    option = command.split(" ")[1]
    x = "x.png" if option == "--plot" else "x.csv"
    if variant == "the input":
        return argv(source), (f"{option} {source}",)
    if variant == "a sibling":
        (root / other).write_text("an earlier output\n")
        os.symlink(other, root / x)
        return argv(x), ("the same file as --",)
    if variant == "a symlink to the input":
        os.symlink(source, root / x)
    else:
        os.link(root / source, root / x)
    return argv(x), (f"{option} {x}",)


def _folder_case(root: Path, command: str, variant: str) -> tuple[list[str], tuple[str, ...]]:
    argv, source, (mine, other) = FOLDER_COMMANDS[command]
    out = root / "out"
    out.mkdir()
    if variant == "the input":
        os.replace(root / source, out / mine)  # the input lies where the command writes
        return argv(f"out/{mine}"), (f"--out out (its {mine})",)
    if variant == "a sibling":
        (out / other).write_text("an earlier output\n")
        os.link(out / other, out / mine)
        return argv(source), ("the same file as --out (its ", f"its {mine})", f"its {other})")
    if variant == "a symlink to the input":
        os.symlink(os.path.join("..", source), out / mine)
    else:
        os.link(root / source, out / mine)
    return argv(source), (f"--out out (its {mine})",)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("command", [*FILE_COMMANDS, *FOLDER_COMMANDS])
def test_an_output_never_replaces_an_input_or_another_output(
    command, variant, tmp_path, monkeypatch, capsys, tripwires
):
    reads = {**FILE_COMMANDS, **FOLDER_COMMANDS}[command][1]
    if reads is None and variant != "a sibling":
        pytest.skip(f"{command.split()[0]} reads no file")
    root = tmp_path / "root"
    root.mkdir()
    monkeypatch.chdir(root)
    _inputs(root)
    case = _file_case if command in FILE_COMMANDS else _folder_case
    argv, named = case(root, command, variant)
    before = _snapshot(root)
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith(f"jslew {argv[0]}: error: "), err
    assert all(part in err[0] for part in named), err
    if variant != "a sibling":
        assert "is the input file" in err[0] and "which it would replace" in err[0], err
    assert _snapshot(root) == before, "nothing written, nothing replaced"


def test_an_input_inside_a_folder_the_command_writes_is_refused(
    tmp_path, monkeypatch, capsys, tripwires
):
    """A sweep's config inside `--out`'s `chunks/`, which the sweep writes."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out" / "chunks").mkdir(parents=True)
    config = tmp_path / "out" / "chunks" / "sweep.toml"
    config.write_text("[parameters]\n")
    before = _snapshot(tmp_path)
    assert main(["sweep", "out/chunks/sweep.toml", "--out", "out"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lies in its chunks/, which this command writes" in err[0], err
    assert _snapshot(tmp_path) == before
    # The folder's other files are not the sweep's: a config beside them is no output.
    os.replace(config, tmp_path / "out" / "sweep.toml")
    monkeypatch.setattr(jslew.sweeps._config.SweepConfig, "from_toml", lambda path: None)
    with pytest.raises(AssertionError, match="run_sweep ran"):
        main(["sweep", "out/sweep.toml", "--out", "out"])


# --------------------------------------------------------------------------- #
# (b) A record's clock: the model's slew starts at t = 0
# --------------------------------------------------------------------------- #


def test_a_record_whose_clock_starts_late_is_refused(tmp_path, capsys, tripwires):
    """The issue's repro: a record whose clock starts at t = 100 s was fitted against
    the model's settled tail (C1 = 9.5 +- 4e7, exit 0); refused before any fit."""
    late = tmp_path / "late.csv"
    jslew.write_trace(late, _trace(100 + np.arange(6) * 0.1, "vacuum"))
    for argv in (["fit", "--vacuum", str(late)], ["closeloop", "--vacuum", str(late), "--out",
                                                  str(tmp_path / "report")]):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert f"{late}: its first time is t = 100 s" in err[0], err
        assert "within 2 sample intervals (0.2 s) of t = 0" in err[0], err
        assert "--t-zero" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.csv"]
    # Within the tolerance, or before t = 0 (a pre-trigger stretch): the model's clock.
    for t in (0.1 + np.arange(6) * 0.1, np.arange(-2, 4) * 0.1):
        same, shift = align_start(_trace(t))
        assert np.array_equal(same.t, t) and shift.shift_s == 0 and not shift.shifted
    with pytest.raises(jslew.InvalidInput, match="first time is t = 0.21 s"):
        align_start(_trace(0.21 + np.arange(6) * 0.1))


def test_t_zero_shifts_the_clock_and_the_report_says_so(tmp_path, monkeypatch, capsys, tripwires):
    late = tmp_path / "late.csv"
    jslew.write_trace(late, _trace(100 + np.arange(6) * 0.1, "vacuum"))
    # fit: the experiment the fit would get starts at t = 0 (the fit itself is not run).
    seen = {}

    def problem(experiments, *args, **kwargs):
        seen["t"] = experiments[0].trace.t
        raise jslew.JslewError("stopped before the fit")

    monkeypatch.setattr(fitting, "Problem", problem)
    assert main(["fit", "--vacuum", str(late), "--t-zero", "first"]) == 2
    assert "stopped before the fit" in capsys.readouterr().err
    assert seen["t"][0] == 0 and seen["t"][-1] == pytest.approx(0.5, abs=1e-12)

    # closeloop: its report (JSON and Markdown) says which shift, and how.
    res = SimpleNamespace(selected=(), rounds=[], baseline=None, final=None, warnings=())
    got = {}

    def canned(traces, **kwargs):
        got["traces"] = traces
        return res

    monkeypatch.setattr(fitting.loop._loop, "close_loop", canned)
    monkeypatch.setattr(loop_report, "loop_report", lambda r: _canned_report())
    monkeypatch.setattr(loop_report, "plot_fit", lambda *a, **k: None)
    monkeypatch.setattr(loop_report, "plot_candidates", lambda *a, **k: None)
    out = tmp_path / "report"
    assert main(["closeloop", "--vacuum", str(late), "--t-zero", "first", "--out", str(out),
                 "--quiet"]) == 0  # fmt: skip
    assert "clock: " in capsys.readouterr().out
    (trace,) = got["traces"]
    assert trace.t[0] == 0 and trace.t.size == 6
    clock = json.loads((out / "report.json").read_text())["clock"]["vacuum"]
    assert clock["file"] == str(late) and clock["t_zero"] == "first"
    assert clock["first_t_s"] == 100 and clock["shift_s"] == 100
    assert clock["samples_dropped"] == 0 and "first sample is the slew's start" in clock["rule"]
    assert "clock of the vacuum record" in (out / "report.md").read_text()


def test_t_zero_auto_finds_the_start_as_import_does():
    """`auto` reuses the importer's rule (the command steps on): the samples before
    the start are left out and the clock starts there; a time given is taken as is."""
    t = 50 + np.arange(8) * 0.1
    e_a = np.where(np.arange(8) >= 3, 3.8, 0.0)
    shifted, shift = align_start(_trace(t, e_a=e_a), "auto")
    assert shift.shift_s == pytest.approx(50.3) and shift.samples_dropped == 3
    assert shifted.t[0] == pytest.approx(0, abs=1e-12) and shifted.t.size == 5
    assert shifted.channels["e_a"][0] == 3.8 and "steps on" in shift.rule
    # A record on the model's clock that begins after the slew: --t-zero 0 says so.
    kept, shift = align_start(_trace(2 + np.arange(6) * 0.1), "0")
    assert kept.t[0] == pytest.approx(2) and shift.shift_s == 0 and shift.shifted
    with pytest.raises(jslew.InvalidInput, match="must be 'auto', 'first' or a finite time"):
        align_start(_trace(t), "start")
    with pytest.raises(jslew.InvalidInput, match="leaves 0 sample"):
        align_start(_trace(t), 99)


def test_an_experiment_on_another_clock_is_refused_from_python_too():
    """The library applies the command's clock rule: a `fitting.Experiment` of a record
    starting at t = 100 s (fitted as it is, C1 = 9.5 +- 4e7) is refused, one line; one
    whose clock `jslew.align_start` set, or given `t_min`, is taken."""
    late = _trace(100 + np.arange(50) * 0.1)
    with pytest.raises(jslew.InvalidInput, match=r"first time is t = 100 s.*align_start"):
        fitting.Experiment(late)
    shifted, _ = jslew.align_start(late, "first")
    assert fitting.Experiment(shifted).trace.t[0] == 0
    # On the model's clock, beginning after the slew: t_zero = 0 declares it, or t_min.
    after = _trace(2 + np.arange(50) * 0.1)
    with pytest.raises(jslew.InvalidInput, match="first time is t = 2 s"):
        fitting.Experiment(after)
    declared, shift = jslew.align_start(after, 0.0)
    assert shift.shift_s == 0 and fitting.Experiment(declared).trace.t[0] == 2
    assert fitting.Experiment(after, t_min=2.0).t_min == 2.0


def _canned_report() -> dict:
    return {
        "error_before": 0.5,
        "error_after": 0.5,
        "noise_floor": 0.5,
        "selected_effects": [],
        "params_before": {},
        "params_after": {},
        "stderr_before": {},
        "stderr_after": {},
        "candidates": [],
        "vacuum_from_air": None,
        "rounds": [],
        "verdict": "canned",
    }


# --------------------------------------------------------------------------- #
# (c) One record as both --air and --vacuum
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("how", ["a copy", "a hard link", "an edited header"])
@pytest.mark.parametrize("command", ["fit", "closeloop"])
def test_one_record_as_air_and_vacuum_is_refused(command, how, tmp_path, capsys, tripwires):
    """The issue's repro: a file without an atmosphere in its header, given as both,
    was fitted as both; an edited copy (header only) is the same record too."""
    a, v = tmp_path / "A.csv", tmp_path / "V.csv"
    jslew.write_trace(a, _trace(np.arange(6) * 0.1, None))
    if how == "a copy":
        v.write_bytes(a.read_bytes())
    elif how == "a hard link":
        os.link(a, v)
    else:
        jslew.write_trace(v, _trace(np.arange(6) * 0.1, "vacuum"))
    argv = [command, "--air", str(a), "--vacuum", str(v)]
    assert main(argv + (["--out", str(tmp_path / "r")] if command == "closeloop" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"--air {a} and --vacuum {v}: one record given twice" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["A.csv", "V.csv"]

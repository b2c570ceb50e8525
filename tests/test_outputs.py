"""Output paths (issue 12 items 1 and 8): nothing a user had is deleted or replaced
by an output path; a bad one is refused in one line before any work.

The property: for every writing command and any kind of output path (a new one
under missing folders, an existing file, a folder with other files, `.`, a
read-only folder, a path under a file), the command either writes exactly its own
files and leaves everything else as it was, or refuses in one line (exit 2) and
changes nothing.

`closeloop` takes 1-2 minutes for real; here its computation (`close_loop`, the
report's numbers and fit plots) is replaced by a canned result, so that what is
tested is what the command does with its output folder: the path check, the
writer, the files it owns.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest
from matplotlib.figure import Figure

import fitting.loop._loop
import fitting.reports._loop_report as loop_report
import jslew.sweeps._run
from jslew.cli._main import main
from jslew.io._atomic import save_figure, write_json
from jslew.sweeps._store import SWEEP_FILES

ROOT = Path(__file__).resolve().parents[1]
VACUUM = str(ROOT / "jslew" / "examples" / "vacuum.csv")
AS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

REPORT = {
    "error_before": 0.5,
    "error_after": 0.01,
    "noise_floor": 0.005,
    "selected_effects": ["gear_compliance"],
    "params_before": {"C1": 2.0},
    "params_after": {"C1": 2.1},
    "stderr_before": {"C1": 0.1},
    "stderr_after": {"C1": None},
    "candidates": [{"effect": "gear_compliance", "score": 10.0}],
    "vacuum_from_air": None,
    "rounds": [],
    "verdict": "canned",
}


def _tiny_figure(result, path, **kwargs):
    fig = Figure(figsize=(1, 1))
    fig.add_subplot().plot([0, 1])
    save_figure(fig, path)


@pytest.fixture
def canned_closeloop(monkeypatch):
    """`jslew closeloop` with its 1-2 minutes of fitting replaced by a canned
    result; everything from the path check to the files written is the real one."""
    res = SimpleNamespace(
        selected=("gear_compliance",), rounds=[], baseline=None, final=None, warnings=()
    )
    monkeypatch.setattr(fitting.loop._loop, "close_loop", lambda traces, **kw: res)
    monkeypatch.setattr(loop_report, "loop_report", lambda r: dict(REPORT))
    monkeypatch.setattr(loop_report, "plot_fit", _tiny_figure)
    return res


@pytest.fixture
def no_sweep(monkeypatch):
    """`jslew sweep` refusals only: reaching the sweep itself fails the test."""

    def started(*args, **kwargs):
        raise AssertionError("the sweep started although its output path is bad")

    monkeypatch.setattr(jslew.sweeps._run, "run_sweep", started)


# command: (kind, argv for an output path, the files it owns in a folder)
COMMANDS = {
    "simulate": ("file", lambda x: ["simulate", "--t-end", "1", "--rate", "10", "--out", x], ()),
    "era": ("file", lambda x: ["era", VACUUM, "--t-start", "9", "--json", x], ()),
    "closeloop": (
        "folder",
        lambda x: ["closeloop", "--example", "--out", x],
        loop_report.LOOP_FILES,
    ),
    "sweep": ("folder", lambda x: ["sweep", "no-config.toml", "--out", x], SWEEP_FILES),
}
VARIANTS = [
    "missing parents",
    "existing file",
    "folder with files",
    "cwd",
    "read-only",
    "under a file",
]
WRITES = {
    "file": {"missing parents", "existing file"},
    "folder": {"missing parents", "folder with files", "cwd"},
}


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every folder (None) and file (its bytes) under `root`."""
    out: dict[str, bytes | None] = {}
    for folder, dirs, files in os.walk(root):
        for d in dirs:
            out[os.path.relpath(os.path.join(folder, d), root)] = None
        for f in files:
            path = os.path.join(folder, f)
            out[os.path.relpath(path, root)] = Path(path).read_bytes()
    return out


def _setup(root: Path, variant: str, kind: str) -> tuple[Path, str]:
    """The tree the user has, and the output path they give: `(cwd, path)`."""
    (root / "notes.txt").write_text("the user's notes\n")
    d = root / "d"
    (d / "sub").mkdir(parents=True)
    (d / "keep.txt").write_text("keep me\n")
    (d / "sub" / "inner.txt").write_text("me too\n")
    name = "out.json" if kind == "file" else "report"
    if variant == "missing parents":
        return root, str(root / "a" / "b" / name)
    if variant == "existing file":
        return root, "notes.txt"
    if variant == "folder with files":
        return root, "d"
    if variant == "cwd":
        return d, "."
    if variant == "read-only":
        ro = root / "ro"
        ro.mkdir()
        (ro / "keep.txt").write_text("keep me\n")
        ro.chmod(0o555)
        return root, str(ro / name) if kind == "file" else str(ro)
    if variant == "under a file":
        return root, str(root / "notes.txt" / name)
    raise AssertionError(variant)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("command", list(COMMANDS))
def test_output_path_property(command, variant, tmp_path, monkeypatch, capsys, request):
    if variant == "read-only" and AS_ROOT:
        pytest.skip("root writes into read-only folders; 'under a file' fails for everyone")
    kind, argv, owned = COMMANDS[command]
    writes = variant in WRITES[kind]
    if command == "closeloop":
        request.getfixturevalue("canned_closeloop")
    if command == "sweep":
        if writes:
            pytest.skip("a real sweep into a folder with other files: tests/test_sweep.py")
        request.getfixturevalue("no_sweep")
    root = tmp_path / "root"
    root.mkdir()
    cwd, target = _setup(root, variant, kind)
    monkeypatch.chdir(cwd)
    before = _snapshot(root)
    rc = main(argv(target))
    after = _snapshot(root)
    err = capsys.readouterr().err.strip().splitlines()
    try:
        if not writes:
            assert rc == 2
            assert len(err) == 1 and err[0].startswith(f"jslew {command}: error: --")
            assert target in err[0]
            assert after == before
            return
        assert rc == 0, err
        out = (cwd / target).resolve()
        mine = {out} if kind == "file" else {out / n for n in owned if not n.endswith("/")}
        changed = {(root / k).resolve() for k in after if after[k] != before.get(k, b"")}
        made = {p for p in changed if after[os.path.relpath(p, root)] is None}
        assert changed - made == {p for p in mine if p.exists()} == mine, "exactly its files"
        assert all(p in out.parents or p == out for p in made), "only the folders it needs"
        assert {k: v for k, v in before.items() if (root / k).resolve() not in mine} == {
            k: after[k] for k in before if (root / k).resolve() not in mine
        }, "everything else as it was"
        assert not [k for k in after if os.path.basename(k).startswith(".")], "no temporaries"
    finally:
        if variant == "read-only":
            (root / "ro").chmod(0o755)


def test_closeloop_no_longer_deletes_the_folder(tmp_path, canned_closeloop, capsys):
    """Issue 12 item 1, the repro: `mkdir d; echo x > d/keep; jslew closeloop --example
    --out d` removed `keep` (the old folder was renamed aside and deleted)."""
    d = tmp_path / "d"
    d.mkdir()
    (d / "keep").write_text("x\n")
    (d / "report.json").write_text("{}\n")  # an earlier report: the command's own file
    assert main(["closeloop", "--example", "--out", str(d)]) == 0
    assert (d / "keep").read_text() == "x\n"
    assert sorted(p.name for p in d.iterdir()) == sorted(["keep", *loop_report.LOOP_FILES])
    assert '"verdict": "canned"' in (d / "report.json").read_text()
    assert (d / "candidates.png").read_bytes()[:4] == b"\x89PNG"
    notes = tmp_path / "notes.txt"
    notes.write_text("mine\n")
    assert main(["closeloop", "--example", "--out", str(notes)]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert notes.read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "notes.txt"]


def test_closeloop_refuses_before_any_work(tmp_path, monkeypatch, capsys):
    """Issue 12 item 8: an unwritable output was found after 55 s of fitting."""

    def started(*args, **kwargs):
        raise AssertionError("the fit started although the output folder is bad")

    monkeypatch.setattr(fitting.loop._loop, "close_loop", started)
    (tmp_path / "d" / "report.json").mkdir(parents=True)
    assert main(["closeloop", "--example", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "report.json is not a regular file" in err[0]


def test_closeloop_report_is_whole_or_not_at_all(tmp_path, canned_closeloop, monkeypatch):
    """A report that fails half-way (the second figure) replaces none of the old
    report's files, leaves no temporary file and no folder it made."""
    d = tmp_path / "d"
    d.mkdir()
    old = {n: f"old {n}\n" for n in loop_report.LOOP_FILES}
    for n, text in old.items():
        (d / n).write_text(text)
    calls = []

    def second_fails(result, path, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device", path)
        _tiny_figure(result, path)

    monkeypatch.setattr(loop_report, "plot_fit", second_fails)
    with pytest.raises(OSError, match=f"cannot write {d / 'fit_after.png'}: No space left"):
        loop_report.write_loop_report(canned_closeloop, d)
    assert {p.name: p.read_text() for p in d.iterdir()} == old
    calls.clear()
    with pytest.raises(OSError, match="No space left"):
        loop_report.write_loop_report(canned_closeloop, tmp_path / "new" / "report")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_write_error_names_the_target_not_the_temporary(tmp_path):
    """Issue 12 item 8: a failed write's message named `.out.json.abc123.json`."""
    target = tmp_path / "out.json"
    target.mkdir()  # the rename onto a folder fails, after the temporary is written
    with pytest.raises(OSError) as e:
        write_json(target, {"a": 1})
    assert str(e.value).startswith(f"cannot write {target}: ")
    assert ".out.json." not in str(e.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_same_file_for_two_options_refused(tmp_path, capsys):
    path = str(tmp_path / "same.png")
    assert main(["era", VACUUM, "--json", path, "--plot", path]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the same file as --json" in err[0]
    assert not os.path.exists(path)

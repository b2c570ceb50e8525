"""The loop's progress (issue 14 item 8): `jslew closeloop` prints the stages that
`close_loop` reports through its `progress` callback to stderr with the elapsed time
(silent with `--quiet`), its stdout unchanged. That `close_loop` reports every stage as
it starts, a line for each refit and exactly the refits its rounds hold, is checked on
the bundled example's whole run (`tests/test_example.py`), not on a loop of its own."""

from __future__ import annotations

import re
from types import SimpleNamespace

import fitting.loop._loop
import fitting.reports._loop_report as loop_report
from jslew.cli._main import main

STAGE = re.compile(r"^\[ *\d+\.\d s\] (.+)$")


def _canned(monkeypatch):
    """`jslew closeloop` with `close_loop` replaced by one that reports three stages
    and returns a canned result (what is tested is the CLI's plumbing)."""
    seen = {}

    def fake(traces, **kw):
        seen.update(kw)
        say = kw.get("progress")
        for stage in ("baseline fit", "round 1: diagnostics", "round 1: score tests"):
            if say is not None:
                say(stage)
        return SimpleNamespace(selected=(), rounds=[], baseline=None, final=None, warnings=())

    report = {
        "error_before": 0.5,
        "error_after": 0.5,
        "noise_floor": 0.005,
        "vacuum_from_air": None,
        "verdict": "canned",
    }
    monkeypatch.setattr(fitting.loop._loop, "close_loop", fake)
    monkeypatch.setattr(loop_report, "write_loop_report", lambda res, out, **options: dict(report))
    return seen


def test_cli_prints_stages_to_stderr_and_quiet_silences_them(tmp_path, monkeypatch, capsys):
    seen = _canned(monkeypatch)
    out = str(tmp_path / "report")
    assert main(["closeloop", "--example", "--out", out]) == 0
    loud = capsys.readouterr()
    assert callable(seen["progress"])
    lines = loud.err.splitlines()
    stages = [STAGE.match(x).group(1) for x in lines if STAGE.match(x)]
    assert len(stages) == len(lines), lines  # every stderr line is a stage with its time
    assert stages == [
        "baseline fit",
        "round 1: diagnostics",
        "round 1: score tests",
        f"writing the report into {out}",
    ], lines

    assert main(["closeloop", "--example", "--out", out, "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert seen["progress"] is None
    assert quiet.err == ""
    assert quiet.out == loud.out  # stdout is the same either way
    assert quiet.out.startswith("jslew closeloop: 2 trace(s)")

"""The loop's progress (issue 14 item 8): `close_loop` reports each stage as it starts
through its `progress` callback, and `jslew closeloop` prints them to stderr with the
elapsed time (silent with `--quiet`), its stdout unchanged."""

from __future__ import annotations

import re
from types import SimpleNamespace

import fitting.loop._loop
import fitting.reports._loop_report as loop_report
import jslew
from fitting import close_loop
from jslew.cli._main import main

STAGE = re.compile(r"^\[ *\d+\.\d s\] (.+)$")


def test_close_loop_reports_its_stages_in_order():
    """One round on short traces (2 s at 20 Hz, 2 modes) holding sensor offsets: the
    baseline fit, the round's diagnostics and score tests, a line for each candidate
    refitted (exactly those the round's report says were refitted) and the
    vacuum-from-air fits."""
    experiments = tuple(
        jslew.LabExperiment(atmosphere=a, duration=2.0, rate=20.0) for a in ("air", "vacuum")
    )
    truth = jslew.LabTruth(
        effects=[jslew.make_effect("sensor_offset", offset_e_p=0.02, offset_e_o1=0.004)],
        parameters={"C_v": 2e-5},
        n_modes=2,
    )
    run = jslew.lab_traces(experiments, truth, noise=jslew.LabNoise(relative=0.005), seed=1)
    stages: list[str] = []
    res = close_loop(
        list(run.traces.values()), n_modes=2, max_rounds=1, starts=1, progress=stages.append
    )
    assert stages[0].startswith("baseline fit (C1, C2, C_v free"), stages
    assert stages[1:3] == ["round 1: diagnostics", "round 1: score tests"], stages
    assert stages[-1].startswith("vacuum from air"), stages
    refits = [s.removeprefix("round 1: refit ") for s in stages[3:-1]]
    assert all(s.startswith("round 1: refit ") for s in stages[3:-1]), stages
    refitted = {c.effect for c in res.rounds[0].candidates if c.refit is not None}
    assert sorted(refits) == sorted(refitted) and len(refits) == len(refitted), (stages, refitted)
    assert "sensor_offset" in refits
    assert res.vacuum_from_air is not None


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
    monkeypatch.setattr(loop_report, "write_loop_report", lambda res, out: dict(report))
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

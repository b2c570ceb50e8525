"""The bundled example's close-the-loop result does not move when the house is
rebuilt: `jslew closeloop --example` against the reference in
tests/data/example_closeloop.json (made by tests/data/make_example_golden.py from the
commit named in it).

Tolerances say what "unchanged" means without sitting on rounding. The loop's fits
stop where the cost is within `fit_lr_tol` = 1e-3 likelihood-ratio units of its
linearised minimum (`fitting.close_loop`), so another machine's rounding may stop a
fit a step earlier or later: each error figure (the root of a cost, over m >= 1000
residuals) may move by lr_tol / (2 m) <= 5e-7 relative, so they must agree to 1e-6;
each estimate by up to sqrt(lr_tol) = 0.03 of its standard error either way, so
within 0.1 of it; the standard errors (from the Jacobian at the stop) to 1e-3
relative and the vacuum prediction (not a minimum, first order in the estimate) to
1e-4. (Against a fit run to the step tests' end, the reference of e780036, the stop
moved them by 5e-9, 0.006 standard errors, 7e-5 and 1.1e-6.) The selection and the
order of the candidates must be the same.

The same run holds the command's contract: progress on stderr, one line a stage (a
line for each refit as the loop takes it, exactly those the report's rounds say
were refitted); the report's JSON keys and files; a missing input refused with exit
status 2.
"""

from __future__ import annotations

import json
import pathlib

import pytest

from tests.helpers import EXAMPLES

GOLDEN = pathlib.Path(__file__).resolve().parent / "data" / "example_closeloop.json"


# The suite's longest test (a few minutes: the whole loop, every candidate compiled):
# the second command's (`python -m pytest -q -m family`, which CI runs too), so that
# the first stays within its time (issue 35). The loop's behaviours are the first's
# (tests/test_loop.py and its neighbours), the command's plumbing too
# (tests/test_loop_progress.py, tests/test_outputs.py).
@pytest.mark.slow
@pytest.mark.family
def test_the_bundled_example_closes_the_loop_as_before(tmp_path, capsys):
    from jslew.cli import main

    ref = json.loads(GOLDEN.read_text())
    out = tmp_path / "report"
    assert main(["closeloop", "--example", "--out", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    # Progress on stderr, one line a stage with the elapsed time, in the loop's order.
    err = capsys.readouterr().err.splitlines()
    stages = [line.split("] ", 1)[1] for line in err if line.startswith("[") and " s] " in line]
    assert stages[0].startswith("baseline fit"), err
    assert stages[1:3] == ["round 1: diagnostics", "round 1: score tests"], err
    assert stages[-2].startswith("vacuum from air"), err
    assert stages[-1] == f"writing the report into {out}", err
    # A line for each refit as the loop takes it, exactly the refits each round's report holds
    # (its candidates' rows say whether they were refitted; the model order's row is
    # "refit with n modes").
    for rd in rep["rounds"]:
        head = f"round {rd['round']}: refit "
        said = sorted(
            "n_modes" if s.startswith(head + "with ") else s.removeprefix(head)
            for s in stages
            if s.startswith(head)
        )
        refitted = sorted(
            c["effect"]
            for c in rd["candidates"]
            if c["error_if_added_method"].startswith(("refitted", "refit did not converge"))
        )
        # (A round that picks refitted something; the last may find nothing to refit.)
        assert said == refitted and (said or rd["chosen"] is None), (rd["round"], said, refitted)
    for key in (
        "error_before",
        "error_after",
        "selected_effects",
        "params_before",
        "params_after",
        "candidates",
        "vacuum_from_air",
    ):
        assert key in rep
    assert {"effect", "score", "p_value", "error_if_added"} <= set(rep["candidates"][0])
    assert {"error_before", "error_after"} <= set(rep["vacuum_from_air"])
    for f in ("report.md", "fit_before.png", "fit_after.png", "candidates.png"):
        assert (out / f).stat().st_size > 0
    # The baseline's standard errors are fitting.fit's (C_v was once reported +- 1e5
    # times its value, in identity coordinates).
    assert 0 < rep["stderr_before"]["C_v"] < 0.2 * rep["params_before"]["C_v"]
    assert not any("C_v is not established" in w for w in rep["warnings"]), rep["warnings"]
    # What the loop names is the example's truth (jslew/examples/truth.json: gear
    # compliance, 5 modes against the fit's 3): each selected effect is in it, the model
    # order grew to its count, and the model's effects stand at the final estimates.
    truth = json.loads((EXAMPLES / "truth.json").read_text())["truth"]
    assert set(rep["selected_effects"]) <= {e["name"] for e in truth["effects"]} | {"n_modes"}
    assert rep["model"]["n_modes"] == truth["n_modes"], rep["model"]["n_modes"]
    for effect in rep["model"]["effects"]:
        for name, value in effect["parameters"].items():
            if name in rep["params_after"]:
                assert value == rep["params_after"][name], (effect["name"], name)
    # Round 1's gear compliance refit leaves ~0.005 % of the sum of squares above its
    # floor (the missing modes, 1.3x it): the candidates the score predicts under a
    # quarter of its drop are passed over (`fitting.loop.RefitPolicy.explained_share`), the
    # others refitted.
    first = rep["rounds"][0]["candidates"]
    passed = [c for c in first if "of the sum of squares above that floor" in c["decision"]]
    assert passed and len(passed) < len(first), [c["decision"] for c in first]
    for c in passed:  # printed to 4 digits: one lies within 0.1 % of the rule's 25 %
        share = float(c["decision"].split("predicts this candidate ")[1].split(" %")[0])
        assert share <= 25, c["decision"]
    # The result is the reference's.
    assert rep["selected_effects"] == ref["selected_effects"]
    assert rep["explained"] == ref["explained"]
    assert [c["effect"] for c in rep["candidates"]] == ref["candidates"]
    for key in ("error_before", "error_after", "noise_floor"):
        assert rep[key] == pytest.approx(ref[key], rel=1e-6, abs=0), key
    for when in ("before", "after"):
        params, stderr = rep[f"params_{when}"], ref[f"stderr_{when}"]
        assert set(params) == set(ref[f"params_{when}"])
        for name, value in ref[f"params_{when}"].items():
            assert abs(params[name] - value) <= 0.1 * stderr[name], (when, name)
            assert rep[f"stderr_{when}"][name] == pytest.approx(stderr[name], rel=1e-3)
    for key, value in ref["vacuum_from_air"].items():
        assert rep["vacuum_from_air"][key] == pytest.approx(value, rel=1e-4, abs=0), key
    assert main(["closeloop", "--air", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "missing.csv" in capsys.readouterr().err

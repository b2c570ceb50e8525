"""Close the loop on realistic lab data (issue 14, "Tests"): several departures at once.

Cases of `benchmarks/realistic.py`'s family (its `CASES`: the virtual lab, air and
vacuum, 8 s at 50 Hz, a 3-mode truth and fit, 0.5 % noise), each holding departures
from the canonical model at magnitudes a lab meets, and the no-effect controls with
white and with coloured noise (AR(1) 0.6 and 60 Hz hum). The loop
(`benchmarks.realistic.loop`: its defaults but one start) must name every departure
present (selected, or in an alias group with a selected one), name nothing absent
outside such a group, end within 1.5x the true noise floor (the noise-free truth's
error against the noisy data) and call the data explained. The whole family (twelve
cases, up to ten minutes each) is the benchmark; the suite runs the ones that fit its
budget, each on its own seed (the benchmark's table is seed 1).
"""

import pytest

from benchmarks.realistic import CASES, judge_case, loop

#: Case -> noise seed: the family's cheapest case with two departures (a structure
#: and an effect, 100 s), coloured noise with an effect, and the two no-effect
#: controls (15-25 s each). Each is right on seeds 2 and 3 (benchmarks/README.md).
TESTED = {
    "structure+friction": 2,
    "coloured+added mass": 2,
    "control (white)": 2,
    "control (coloured)": 2,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(TESTED))
def test_loop_names_every_departure_and_nothing_else(name):
    case = CASES[name]
    traces, floor = case.traces(seed=TESTED[name])
    res = loop(case, traces)
    row = judge_case(case, res, floor)
    why = [r.reasons for r in res.rounds], res.aliases
    assert not row["missing"], (row["missing"], res.selected, why)
    assert not row["spurious"], (row["spurious"], res.selected, why)
    if case.present:
        assert row["baseline_over_floor"] >= 3, row  # the departures are visible
    assert row["error_over_floor"] <= 1.5, row
    assert res.verdict_label == "explained", res.verdict

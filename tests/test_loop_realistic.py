"""Close the loop on realistic lab data (issue 14, "Tests"): several departures at once.

Every case of `benchmarks/realistic.py`'s family (its `CASES`: the virtual lab, air and
vacuum, 8 s at 50 Hz, a 3-mode truth and fit, 0.5 % noise), each holding departures
from the canonical model at magnitudes a lab meets, and the no-effect controls with
white and with coloured noise (AR(1) 0.6 and 60 Hz hum). The loop
(`benchmarks.realistic.loop`: its defaults but one start) must name every departure
present (selected, or in an alias group with a selected one), name nothing absent
outside such a group, end within 1.5x the true noise floor (the noise-free truth's
error against the noisy data) and call the data explained. Each case runs on seed 2
(the benchmark's table is seed 1): the cases of one shape share their compiled
programs within a worker, so after a worker's first case each costs its loop's
solver steps.

A family, not a unit: it runs in the second command (`python -m pytest -q -m family`,
which `.ci/run` runs after the README's), so that the README's test command stays
within its budget.
"""

import pytest

from benchmarks.realistic import CASES, judge_case, loop

#: The family, the longest first (by their time in the suite, 2026-12-21), so that
#: the two workers' work stealing (`conftest.py`) leaves no long case to the end.
TESTED = (
    "tip mass+k_p (torque shaping)",
    "three effects",
    "calibration+deadband",
    "4-mode truth+offset",
    "short slow (10 s at 50 Hz)",
    "tip mass+k_1 (output feedback)",
    "slew+compliance",
    "structure+friction",
    "delay+deadband",
    "coloured+added mass",
    "control (white)",
    "control (coloured)",
)
assert sorted(TESTED) == sorted(CASES)
SEED = 2


@pytest.mark.family
@pytest.mark.slow
@pytest.mark.parametrize("name", TESTED)
def test_loop_names_every_departure_and_nothing_else(name):
    case = CASES[name]
    traces, floor = case.traces(seed=SEED)
    res = loop(case, traces)
    row = judge_case(case, res, floor)
    why = [r.reasons for r in res.rounds], res.aliases
    assert not row["missing"], (row["missing"], res.selected, why)
    assert not row["spurious"], (row["spurious"], res.selected, why)
    if case.present:
        assert row["baseline_over_floor"] >= 3, row  # the departures are visible
    assert row["error_over_floor"] <= 1.5, row
    assert res.verdict_label == "explained", res.verdict

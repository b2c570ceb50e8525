"""The loop on random lab cases at fixed seeds (issue 32, "Tests"): `close_loop` with
its defaults (`benchmarks.random_lab.run_case`: the traces and nothing else, no
`max_rounds`, no `n_modes`, no start count) on cases that `benchmarks/random_lab.py`
draws, whose truths differ from the fit's code (near-exact non-smooth laws, more
modes, a finer drag rule, a tight solver). Each must be right by the issue's rule
(`benchmarks.random_lab.judge`): every departure present named, nothing absent
named, the final error within 1.5x the true floor, the verdict "explained".

The seeds are the benchmark's (`benchmarks/README.md`, random lab), chosen among its
short cases so that two fit the second command's time: 502 (output feedback, 16.5 s
at 50 Hz, a 4-mode truth with a point spring and a mass-scale error, white noise and
a coarse ADC) and 508 (torque shaping, 13 s at 200 Hz, a 4-mode truth with a
mass-scale error, under AR(1), 50 Hz hum and quantisation). The benchmark's rate is
measured on seeds these tests never use; these hold what it found against later
changes. A family, not a unit: `python -m pytest -q -m family` (CI runs it after the
README's command), about 5 minutes a case on one core.
"""

import pytest

from benchmarks.random_lab import run_case

SEEDS = (502, 508)


@pytest.mark.family
@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_the_loop_is_right_on_a_random_lab_case(seed):
    row = run_case(seed)
    assert row["present"], row  # the case holds something to find
    assert row["right"], (row["why"], row["selected"], row["present"], row.get("rounds"))

"""The effect seam (issue 2 item 5): effects plug in without editing the core, and
are exactly canonical at their null."""

import numpy as np
import pytest

import jslew
from tests.helpers import TS_SHORT, model, sim


@pytest.mark.parametrize("controller", ["output_feedback", "torque_shaping"])
@pytest.mark.parametrize(
    "effects",
    [
        (jslew.GearCompliance(),),
        (jslew.MotorInductance(),),
        (jslew.GearCompliance(c_g=0.3), jslew.MotorInductance()),
    ],
    ids=["gear_compliance", "motor_inductance", "both"],
)
def test_effects_are_exactly_canonical_at_null(controller, effects):
    base = sim(model("air", controller), TS_SHORT)
    m = jslew.paper("air", controller, effects=effects)
    s = sim(m, TS_SHORT)
    for k in base.outputs:
        assert np.max(np.abs(np.asarray(s.outputs[k]) - np.asarray(base.outputs[k]))) < 1e-12
    assert int(s.num_steps) == int(base.num_steps)


def test_gear_compliance_softens_the_first_mode():
    """A mesh compliance of 1e-3 rad/(N m) lowers the first mode ~13 % (the paper's
    backlash softening); the shift vanishes linearly with the compliance."""
    rigid = jslew.modal_table(jslew.paper("vacuum")).modes[0].frequency_hz

    def first(c):
        effects = (jslew.GearCompliance(compliance=c),)
        return jslew.modal_table(jslew.paper("vacuum", effects=effects)).modes[0].frequency_hz

    assert first(1e-3) < 0.9 * rigid
    cs = np.array([1e-4, 1e-5, 1e-6])
    gaps = np.array([rigid - first(c) for c in cs])
    assert np.all(gaps > 0)
    slope = np.polyfit(np.log(cs), np.log(gaps), 1)[0]
    assert abs(slope - 1) < 0.05


def test_motor_inductance_adds_an_electrical_pole_and_converges_to_static_law():
    base = jslew.modal_table(jslew.paper("vacuum"))
    ind = jslew.modal_table(jslew.paper("vacuum", effects=(jslew.MotorInductance(L_a=0.010),)))
    # L_a / R_a = 2.4 ms: a fast pole near -R_a / L_a = -410 1/s.
    assert min(ind.real_poles) < -300
    assert len(ind.real_poles) == len(base.real_poles) + 1
    assert abs(ind.modes[0].frequency_hz / base.modes[0].frequency_hz - 1) < 0.01
    s_base = sim(model("air"), TS_SHORT)
    gaps = []
    for L in (1e-2, 1e-3, 1e-4):
        s = sim(jslew.paper("air", effects=(jslew.MotorInductance(L_a=L),)), TS_SHORT)
        gaps.append(float(np.max(np.abs(s.outputs["e_o1"] - s_base.outputs["e_o1"]))))
    assert gaps[0] > gaps[1] > gaps[2]

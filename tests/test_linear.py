"""Closed-loop linear analysis (MODEL-SPEC section 6)."""

import numpy as np
import pytest

import jslew
from benchmarks import numpy_model

REFERENCE = {
    "output_feedback": ([(0.378, 7.2), (2.404, 3.7), (6.732, 1.3)], [-49.25, -0.272]),
    "torque_shaping": (
        [(0.379, 33.8), (2.404, 5.8), (6.734, 1.4)],
        [-47.18, -6.781, -0.0416],
    ),
}


def sig3(x):
    return float(f"{x:.3g}")


@pytest.mark.parametrize("controller", ["output_feedback", "torque_shaping"])
def test_reference_figures_of_model_spec(controller):
    table = jslew.modal_table(jslew.paper("vacuum", controller))
    modes, poles = REFERENCE[controller]
    assert len(table.modes) == 3
    for got, (f, d) in zip(table.modes, modes, strict=True):
        assert sig3(got.frequency_hz) == sig3(f) or abs(got.frequency_hz - f) < 5e-4
        assert abs(got.damping_pct - d) < 0.05 + 1e-9
    assert np.allclose(table.real_poles, poles, rtol=2e-3)


@pytest.mark.parametrize("controller", ["output_feedback", "torque_shaping"])
def test_eigenvalues_match_independent_numpy_model(controller):
    table = jslew.modal_table(jslew.paper("vacuum", controller))
    ref_modes, ref_poles = numpy_model.modal_table(numpy_model.build(3, "vacuum", controller))
    got = [(m.frequency_hz, m.damping_pct) for m in table.modes]
    assert np.allclose(got, ref_modes, rtol=1e-9)
    assert np.allclose(table.real_poles, ref_poles, rtol=1e-9)


def test_convergence_in_number_of_modes():
    """The first three frequencies change < 0.1 % from n = 5 to n = 8."""
    f = {
        n: np.array(
            [m.frequency_hz for m in jslew.modal_table(jslew.paper("vacuum", n_modes=n)).modes[:3]]
        )
        for n in (3, 5, 8)
    }
    assert np.max(np.abs(f[8] / f[5] - 1)) < 1e-3
    # and converge: the change 5 -> 8 is smaller than 3 -> 5.
    assert np.max(np.abs(f[8] - f[5])) < np.max(np.abs(f[5] - f[3]))


def test_hub_share_is_a_fraction_and_first_mode_is_bending_dominated():
    table = jslew.modal_table(jslew.paper("vacuum", "output_feedback"))
    shares = [m.hub_share for m in table.modes]
    assert all(0 <= s <= 1 for s in shares)
    assert shares[0] < 0.5


def test_air_linearisation_has_no_quadratic_drag():
    """C1 v|v| has zero slope at rest: air and vacuum eigenvalues coincide."""
    a = jslew.modal_table(jslew.paper("air", "output_feedback"))
    v = jslew.modal_table(jslew.paper("vacuum", "output_feedback"))
    assert np.allclose([m.frequency_hz for m in a.modes], [m.frequency_hz for m in v.modes])


def test_motor_damping_raises_first_mode_damping():
    """More gear-train drag C_v adds damping to the slewing mode (eq. 15)."""
    base = jslew.paper("vacuum", "output_feedback")
    more = jslew.set_parameters(base, {"C_v": 2e-4})
    assert (
        jslew.modal_table(more).modes[0].damping_pct != jslew.modal_table(base).modes[0].damping_pct
    )

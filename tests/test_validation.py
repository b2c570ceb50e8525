"""Every bad-input rule of the core gets a clear error naming the field and rule."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import jslew


@pytest.fixture(scope="module")
def m():
    return jslew.paper("air", "output_feedback")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("EI", -1.0, r"Panel.EI = -1.0: must be > 0"),
        ("EI", 0.0, r"Panel.EI = 0.0: must be > 0"),
        ("length", 0.0, r"Panel.length = 0.0: must be > 0"),
        ("rho", -3.0, r"Panel.rho = -3.0: must be > 0"),
        ("EI", float("nan"), r"Panel.EI = nan: must be finite"),
    ],
)
def test_panel_rules(m, field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(m.panel, **{field: jnp.asarray(value)})


def test_parameter_rules_through_set_parameters(m):
    with pytest.raises(ValueError, match=r"Panel.rho = -1.0: must be > 0"):
        jslew.set_parameters(m, {"rho": -1.0})
    with pytest.raises(ValueError, match=r"Motor.C_v = -1e-05: must be >= 0"):
        jslew.set_parameters(m, {"C_v": -1e-5})
    with pytest.raises(ValueError, match=r"Atmosphere.C1 = -2.0: must be >= 0"):
        jslew.set_parameters(m, {"C1": -2.0})
    with pytest.raises(ValueError, match=r"Motor.R_a = 0.0: must be > 0"):
        jslew.set_parameters(m, {"R_a": 0.0})
    with pytest.raises(ValueError, match=r"parameter 'Cv' does not exist.*known: .*C_v"):
        jslew.set_parameters(m, {"Cv": 1.0})


def test_number_of_modes_rule():
    for n in (0, -1, 2.5):
        with pytest.raises(ValueError, match=r"n_modes = .*: must be an integer >= 1"):
            jslew.paper("air", n_modes=n)


def test_gauges_must_lie_on_the_panel(m):
    with pytest.raises(ValueError, match=r"Sensors.gauge_xi = \[0.0, 0.22, 1.2\]: gauges must"):
        dataclasses.replace(m.sensors, gauge_xi=jnp.array([0.0, 0.22, 1.2]))
    with pytest.raises(ValueError, match=r"gauges must lie on the panel"):
        dataclasses.replace(m.sensors, gauge_xi=jnp.array([-0.1, 0.22, 0.5]))


def test_one_gain_per_gauge(m):
    s = dataclasses.replace(m.sensors, gauge_xi=jnp.array([0.0, 0.5]))
    with pytest.raises(ValueError, match=r"controller.k_o has 3 gains but .* 2 gauges"):
        dataclasses.replace(m, sensors=s)


def test_model_options(m):
    with pytest.raises(ValueError, match=r"SlewModel.drag = 'quadratic': must be 'full' or"):
        dataclasses.replace(m, drag="quadratic")
    with pytest.raises(ValueError, match=r"controller = 'pid': must be one of"):
        jslew.paper("air", "pid")
    with pytest.raises(ValueError, match=r"atmosphere = 'water': must be 'air' or 'vacuum'"):
        jslew.paper("water")
    with pytest.raises(ValueError, match=r"each effect at most once"):
        jslew.paper("air", effects=(jslew.MotorInductance(), jslew.MotorInductance()))
    with pytest.raises(ValueError, match=r"panels = 0: must be an integer >= 1"):
        dataclasses.replace(m, drag_quadrature=(0, 4))


def test_simulate_arguments(m):
    with pytest.raises(ValueError, match=r"ts: sample times must be finite, >= 0"):
        jslew.simulate(m, np.array([0.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match=r"ts: sample times must be finite, >= 0"):
        jslew.simulate(m, np.array([-1.0, 1.0]))
    with pytest.raises(ValueError, match=r"simulate.rtol = 0.0: tolerances must be > 0"):
        jslew.simulate(m, np.array([0.0, 1.0]), rtol=0.0)
    with pytest.raises(ValueError, match=r"GearCompliance.compliance = -1.0: must be >= 0"):
        jslew.GearCompliance(compliance=-1.0)
    with pytest.raises(ValueError, match=r"MotorInductance.L_a = -0.01: must be >= 0"):
        jslew.MotorInductance(L_a=-0.01)

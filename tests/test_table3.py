"""The paper's Table 3 on the model (`jslew table3`, `jslew.analysis._table3` and the modules
it draws on: `jslew.analysis._slew_identification`, `jslew.analysis._equivalent_linearisation`,
`jslew.analysis._parameter_readings`).

One `jslew table3` run (four 30 s slews: air and vacuum, both controllers) serves
every test here, through its JSON rows.
"""

import json
import math

import numpy as np
import pytest

import jslew
from jslew.analysis._equivalent_linearisation import _g_harmonic, _h_slope
from jslew.analysis._slew_identification import simulate_slew
from jslew.cli._main import main

TS = np.arange(1501) / 50.0  # table3's default record: 30 s at 50 Hz (shares its compile)
KEYS = {
    "atmosphere",
    "controller",
    "mode",
    "method",
    "frequency_hz",
    "damping_pct",
    "paper_analysis_frequency_hz",
    "paper_analysis_damping_pct",
    "paper_experiment_frequency_hz",
    "paper_experiment_damping_pct",
}


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    d = tmp_path_factory.mktemp("table3")
    assert main(["table3", "--json", str(d / "t3.json"), "--md", str(d / "t3.md")]) == 0
    rows = json.loads((d / "t3.json").read_text())
    by_key = {(r["atmosphere"], r["controller"], r["mode"], r["method"]): r for r in rows}
    return rows, by_key, (d / "t3.md").read_text()


def _zeta(by_key, atm, ctrl, mode, method):
    return by_key[(atm, ctrl, mode, method)]["damping_pct"]


def test_rows_carry_the_paper_side_by_side(table):
    rows, by_key, md = table
    assert len(rows) == 24  # 2 controllers x (vacuum: 2 methods + air: 2 methods) x 3 modes
    assert all(KEYS <= set(r) for r in rows)
    r = by_key[("air", "output_feedback", 1, "era_simulated")]
    assert (r["paper_analysis_frequency_hz"], r["paper_analysis_damping_pct"]) == (0.28, 8.4)
    assert (r["paper_experiment_frequency_hz"], r["paper_experiment_damping_pct"]) == (0.25, 13.9)
    r = by_key[("vacuum", "torque_shaping", 1, "linear_eigenvalues")]
    assert (r["paper_analysis_frequency_hz"], r["paper_analysis_damping_pct"]) == (0.22, 33.6)
    # the paper has no experimental mode 3 ("unable to identify"): null, not a number
    for r in rows:
        if r["mode"] == 3:
            assert r["paper_experiment_frequency_hz"] is None
            assert r["paper_experiment_damping_pct"] is None
    assert "| air | output_feedback | 1 | era_simulated |" in md


def test_era_on_noise_free_linear_simulation_equals_linear_analysis(table):
    _, by_key, _ = table
    for ctrl in jslew.CONTROLLER_NAMES:
        for mode in (1, 2, 3):
            lin = by_key[("vacuum", ctrl, mode, "linear_eigenvalues")]
            idf = by_key[("vacuum", ctrl, mode, "era_simulated")]
            assert idf["frequency_hz"] == pytest.approx(lin["frequency_hz"], rel=1e-5)
            assert idf["damping_pct"] == pytest.approx(lin["damping_pct"], abs=1e-3)
    # and the vacuum figures are MODEL-SPEC section 6's reference figures
    assert _zeta(by_key, "vacuum", "output_feedback", 1, "linear_eigenvalues") == pytest.approx(
        7.2, abs=0.05
    )
    assert _zeta(by_key, "vacuum", "torque_shaping", 1, "linear_eigenvalues") == pytest.approx(
        33.8, abs=0.05
    )


def _raise(by_key, ctrl, mode, method):
    vac = _zeta(by_key, "vacuum", ctrl, mode, "linear_eigenvalues")
    return _zeta(by_key, "air", ctrl, mode, method) - vac


@pytest.mark.parametrize("method", ["era_simulated", "equivalent_linearisation"])
def test_air_raises_first_mode_damping_with_output_feedback(table, method):
    _, by_key, _ = table
    # the paper: analysis 3.7 -> 8.4 %, experiment 8.6 -> 13.9 %; the model: 7.2 -> 18-19 %
    assert _raise(by_key, "output_feedback", 1, method) > 5.0


@pytest.mark.parametrize("method", ["era_simulated", "equivalent_linearisation"])
def test_air_raises_first_mode_damping_less_with_torque_shaping(table, method):
    """Conclusion 3: the smoother the controller, the less the air damping matters."""
    _, by_key, _ = table
    shaped = _raise(by_key, "torque_shaping", 1, method)
    plain = _raise(by_key, "output_feedback", 1, method)
    assert 0.0 < shaped < 0.5 * plain


@pytest.mark.parametrize("method", ["era_simulated", "equivalent_linearisation"])
@pytest.mark.parametrize("ctrl", ["output_feedback", "torque_shaping"])
def test_modes_2_and_3_barely_change_with_air(table, ctrl, method):
    _, by_key, _ = table
    first = _raise(by_key, ctrl, 1, method)
    for mode in (2, 3):
        vac = by_key[("vacuum", ctrl, mode, "linear_eigenvalues")]
        air = by_key[("air", ctrl, mode, method)]
        assert air["frequency_hz"] == pytest.approx(vac["frequency_hz"], rel=5e-3)
        d = air["damping_pct"] - vac["damping_pct"]
        assert -0.5 < d < 2.0 and d < 0.25 * first


def test_equivalent_linearisation_agrees_with_era_in_air(table):
    """Two independent routes to the air damping of the first mode: ERA on the
    nonlinear response and the describing-function linear model."""
    _, by_key, _ = table
    for ctrl in jslew.CONTROLLER_NAMES:
        idf = by_key[("air", ctrl, 1, "era_simulated")]
        eq = by_key[("air", ctrl, 1, "equivalent_linearisation")]
        assert abs(idf["damping_pct"] - eq["damping_pct"]) < 2.5
        assert eq["frequency_hz"] == pytest.approx(idf["frequency_hz"], rel=0.02)


def test_describing_functions_match_quadrature():
    phi = (np.arange(4096) + 0.5) * 2 * np.pi / 4096
    for u in (0.0, 0.3, -0.7, 0.999, 1.0, 2.5, -3.0):
        s = u + np.cos(phi)
        assert _g_harmonic(np.array(u)) == pytest.approx(2 * np.mean(s * np.abs(s) * np.cos(phi)))
        assert _h_slope(np.array(u)) == pytest.approx(2 * np.mean(np.abs(s)), rel=1e-6)
    assert _g_harmonic(np.array(0.0)) == pytest.approx(8 / (3 * math.pi))  # harmonic motion
    assert _h_slope(np.array(0.0)) == pytest.approx(4 / math.pi)


def test_equivalent_linearisation_without_quadratic_drag_is_the_linear_analysis():
    model = jslew.paper("vacuum", "output_feedback")
    sim = simulate_slew(model, TS)
    eq = jslew.equivalent_linearisation(model, sim, t_start=0.5)
    lin = jslew.modal_table(model)
    assert eq.converged and np.allclose(eq.c, 0.0)
    for (f, d), md in zip(eq.modes, lin.modes, strict=True):
        assert f == pytest.approx(md.frequency_hz, rel=1e-12)
        assert d == pytest.approx(md.damping_pct, rel=1e-10)
    with pytest.raises(ValueError, match="window \\[29.99, 30\\] s holds 1 samples"):
        jslew.equivalent_linearisation(model, sim, t_start=29.99)

"""The virtual lab (issue 5 item 2): seeded, reproducible "measured" traces with the
requested noise, written apart from their truth; and the bundled example traces.

One truth model (4 modes, a compliant mesh, air, output feedback, 4 s) is simulated:
`jslew.lab_traces` compiles it once and every call here reuses that.
"""

import json

import numpy as np
import pytest

import jslew
from tests.helpers import EXAMPLES

TRUTH = jslew.LabTruth(
    effects=(jslew.make_effect("gear_compliance", **{"1/k_g": 5e-4, "c_g": 1.0}),),
    n_modes=4,
)
EXPERIMENT = jslew.LabExperiment("air", duration=4.0, rate=100.0)
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")


def _run(noise, seed=7):
    return jslew.lab_traces([EXPERIMENT], TRUTH, noise=noise, seed=seed, rtol=1e-8)


def test_same_seed_same_traces_other_seed_other_noise():
    noise = jslew.LabNoise(relative=0.01)
    a, b, c = _run(noise, 7), _run(noise, 7), _run(noise, 8)
    assert a.traces["air"] == b.traces["air"]
    assert a.truth == b.truth
    assert a.clean["air"] == c.clean["air"]
    assert not np.array_equal(a.traces["air"].channels["e_o1"], c.traces["air"].channels["e_o1"])


def test_noise_has_requested_level():
    run = _run(jslew.LabNoise(relative=0.01))
    clean, noisy = run.clean["air"], run.traces["air"]
    assert noisy.channel_names == CHANNELS
    ratios = []
    for k in CHANNELS:
        y = clean.channels[k]
        rms = np.sqrt(np.mean((y - y.mean()) ** 2))
        ratios.append(np.std(noisy.channels[k] - y) / rms)
        # The error figure of the truth against its own measurement: the noise floor.
        assert jslew.nrmse(noisy.channels[k], y) == pytest.approx(0.01, rel=0.2)
    # 4 x 401 samples: the pooled level to a few %.
    assert np.sqrt(np.mean(np.square(ratios))) == pytest.approx(0.01, rel=0.08)


def test_noise_laws_absolute_and_quantised():
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 60, 200_000))
    rms = np.sqrt(np.mean((y - y.mean()) ** 2))
    rel = jslew.LabNoise(relative=0.02).apply(y, rng) - y
    assert np.std(rel) == pytest.approx(0.02 * rms, rel=0.01)
    ab = jslew.LabNoise(absolute=1e-3).apply(y, rng) - y
    assert np.std(ab) == pytest.approx(1e-3, rel=0.01)
    assert abs(np.mean(ab)) < 2e-5  # white, zero mean
    both = jslew.LabNoise(relative=0.02, absolute=0.01)
    assert both.sigma(y) == pytest.approx(np.hypot(0.02 * rms, 0.01), rel=1e-12)
    q = jslew.LabNoise(quantum=0.01)
    yq = q.apply(y, rng)
    np.testing.assert_allclose(yq / 0.01, np.round(yq / 0.01), atol=1e-9)
    assert np.max(np.abs(yq - y)) <= 0.005 + 1e-12
    assert q.noise_floor(y) == pytest.approx(0.01 / np.sqrt(12) / rms, rel=1e-12)
    np.testing.assert_array_equal(jslew.LabNoise().apply(y, rng), y)


def test_written_traces_do_not_name_the_truth(tmp_path):
    run = _run(jslew.LabNoise(relative=0.005, quantum=1e-6))
    paths = jslew.write_lab(tmp_path, run)
    assert set(paths) == {"air", "truth"}
    text = paths["air"].read_text()
    for word in ("gear_compliance", "1/k_g", "c_g", "compliance", "truth", "n_modes"):
        assert word not in text
    trace = jslew.read_trace(paths["air"])
    assert (trace.atmosphere, trace.controller, trace.slew_deg) == (
        "air",
        "output_feedback",
        30.0,
    )
    for k in CHANNELS:
        np.testing.assert_allclose(
            trace.channels[k], run.traces["air"].channels[k], rtol=1e-7, atol=1e-12
        )
    truth, record = jslew.read_lab_truth(paths["truth"])
    assert record["seed"] == 7 and record["noise"]["relative"] == 0.005
    assert record["experiments"][0]["file"] == "air.csv"
    assert [jslew.describe_effect(e) for e in truth.effects] == [
        jslew.describe_effect(e) for e in TRUTH.effects
    ]
    assert truth.n_modes == 4 and truth.drag == "full"


def test_truth_round_trips_parameters():
    t = jslew.LabTruth(
        effects=(jslew.make_effect("coulomb_friction", T_c=0.5, width=1e-4),),
        parameters={"C_v": 2e-6, "C1": 3.0},
        n_modes=6,
    )
    record = json.loads(json.dumps(t.to_dict()))
    again = jslew.LabTruth.from_dict(record)
    assert again.parameters == {"C_v": 2e-6, "C1": 3.0}
    assert record["values"]["air"]["C1"] == 3.0 and record["values"]["air"]["T_c"] == 0.5
    m = again.model("vacuum", "torque_shaping")
    assert m.n_modes == 6 and float(jslew.get_parameter(m, "C_v")) == 2e-6
    assert float(m.effect("coulomb_friction").width) == 1e-4


def test_a_controllers_own_parameter_applies_under_that_controller():
    """Torque shaping's `a` in a truth: set in that controller's models, absent from
    output feedback's (which has no such parameter), the shared ones set in both."""
    ts = jslew.paper("air", "torque_shaping")
    a = 1.1 * float(jslew.get_parameter(ts, "a"))
    truth = jslew.LabTruth(parameters={"a": a, "EI": 1.05 * float(jslew.get_parameter(ts, "EI"))})
    for atmosphere in ("air", "vacuum"):
        shaped = truth.model(atmosphere, "torque_shaping")
        fed = truth.model(atmosphere, "output_feedback")
        assert float(jslew.get_parameter(shaped, "a")) == pytest.approx(a)
        assert "a" not in jslew.parameter_names(fed)
        ei = float(jslew.get_parameter(jslew.paper(atmosphere, "output_feedback"), "EI"))
        assert float(jslew.get_parameter(fed, "EI")) == pytest.approx(1.05 * ei)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: jslew.LabNoise(relative=-0.01), r"LabNoise\.relative"),
        (lambda: jslew.LabNoise(quantum=float("inf")), r"LabNoise\.quantum"),
        (lambda: jslew.LabExperiment(rate=0.0), r"LabExperiment\.rate = 0\.0"),
        (lambda: jslew.LabExperiment("mars"), r"LabExperiment\.atmosphere = 'mars'"),
        (lambda: jslew.LabExperiment(channels=("e_x",)), r"LabExperiment\.channels"),
        (lambda: jslew.LabExperiment(name="a/b"), r"LabExperiment\.name"),
        (lambda: jslew.LabTruth(parameters={"EI": -1.0}), r"Panel\.EI"),
        (lambda: jslew.LabTruth(parameters={"zeta": 1.0}), "'zeta' does not exist"),
        (lambda: jslew.lab_traces([EXPERIMENT, EXPERIMENT]), "must be distinct"),
        (lambda: jslew.lab_traces([EXPERIMENT], seed=-1), "seed = -1"),
    ],
)
def test_bad_lab_settings_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# --------------------------------------------------------------------------- #
# The bundled example (examples/make_example_traces.py)
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("name", ["air", "vacuum"])
def test_bundled_example_traces(name):
    path = EXAMPLES / f"{name}.csv"
    assert path.stat().st_size < 200_000
    text = path.read_text()
    assert "gear_compliance" not in text and "compliance" not in text
    trace = jslew.read_trace(path)
    assert trace.atmosphere == name and trace.controller == "output_feedback"
    assert trace.slew_deg == 30.0
    assert trace.channel_names == CHANNELS
    np.testing.assert_allclose(trace.t, np.arange(2001) / 100.0, atol=1e-12)
    # 30 deg slew: e_p starts at c_p * theta(0).
    assert trace.channels["e_p"][0] == pytest.approx(-0.17 * np.pi / 6, rel=0.02)


def test_bundled_truth_softens_first_mode():
    truth, record = jslew.read_lab_truth(EXAMPLES / "truth.json")
    assert [e.name for e in truth.effects] == ["gear_compliance"]
    assert record["noise"]["relative"] == 0.005
    assert sorted(e["file"] for e in record["experiments"]) == ["air.csv", "vacuum.csv"]
    # The unnamed effect softens the first closed-loop mode by ~10 % (n = 3 here:
    # the modes the fit model has).
    effects = truth.effects
    soft = jslew.modal_table(jslew.paper("vacuum", effects=effects)).modes[0]
    rigid = jslew.modal_table(jslew.paper("vacuum")).modes[0]
    assert 0.85 < soft.frequency_hz / rigid.frequency_hz < 0.95

"""Departures and what the library lacks, as close-the-loop candidates (issue 14 items
1 and 2; MODEL-SPEC section 7a).

- jslew: `gauge_calibration`, `point_mass` and `point_spring` each obey their law (a
  tip mass's Rayleigh-Ritz frequency converges on the exact frequency equation; a
  point spring's stiffness is its strain energy; a gauge's scale is a loop gain and a
  record scale).
- the virtual lab makes such data: a trigger delay shifts the record, the logged slew
  is not the slew made, the atmosphere's truth parameters stay out of vacuum.
- fitting: the whole candidate library in one composite at its nulls is the canonical
  model (1e-12; `tests/test_effects.py` checks every registered effect's vector field
  bit for bit); the record parameters (`delay@<record>`, `slew_deg@<record>`) have
  Jacobian columns equal to finite differences; every candidate class, on lab data
  holding it, is significant under the score test and one refit recovers its truth
  within its interval, and on data without any departure no departure is significant.
  Few compilations: every lab data set here has the same shape (air and vacuum, output
  feedback, 8 s at 50 Hz), so one composite model's programs serve every case.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import jslew
from fitting.loop import _loop as L
from fitting.loop._departures import model_order_indicated, refit_model_order
from fitting.loop._verdict import more_modes_blocks, residual_error
from fitting.optimisation._layout import score_jacobian, score_residuals
from fitting.problem._problem import FreeParameter, Problem
from fitting.statistics._score import keep_effect
from tests.helpers import LOOP_FIT_OPTIONS, TS_SHORT, sim

TRUTH_C_V = 1e-5
OPTIONS = LOOP_FIT_OPTIONS
ALPHA = 0.01


def _gap(a, b, channels=None):
    return max(
        float(np.max(np.abs(np.asarray(a.outputs[k]) - np.asarray(b.outputs[k]))))
        for k in (channels or b.outputs)
    )


# --------------------------------------------------------------------------- #
# jslew: the new effects
# --------------------------------------------------------------------------- #


def test_tip_mass_frequency_converges_on_the_exact_frequency_equation():
    """A clamped-free beam with a tip mass m (held root: the flexible block of eq. 14)
    has $1 + \\cos\\beta\\cosh\\beta + \\mu\\beta(\\cos\\beta\\sinh\\beta -
    \\sin\\beta\\cosh\\beta) = 0$, $\\mu = m/(\\rho l)$, $\\omega = \\beta^2
    \\sqrt{EI/\\rho}/l^2$; Rayleigh-Ritz on the bare beam's modes converges on it from
    above."""
    m_tip, rho, EI, length = 0.6, 3.08, 328.3, 3.9
    mu = m_tip / (rho * length)

    def eq(b):
        return (
            1
            + math.cos(b) * math.cosh(b)
            + mu * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b))
        )

    beta = scipy.optimize.brentq(eq, 0.5, 1.875)
    exact = beta**2 * math.sqrt(EI / rho) / length**2
    errors = []
    for n in (2, 4, 8):
        m = jslew.paper("vacuum", n_modes=n, effects=(jslew.make_effect("point_mass", m_p=m_tip),))
        s = jslew.assemble(m).structure
        mass, stiff = np.asarray(s.mass)[1:, 1:], np.asarray(s.stiffness)[1:, 1:]
        w1 = math.sqrt(min(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real))
        errors.append((w1 - exact) / exact)
        # The hub's rotary inertia gains m l^2 (the rigid-body term).
        bare = jslew.assemble(jslew.paper("vacuum", n_modes=n)).structure
        assert float(s.mass[0, 0] - bare.mass[0, 0]) == pytest.approx(m_tip * length**2, rel=1e-12)
    assert all(e >= -1e-12 for e in errors), errors
    assert errors[2] < 2e-3 and errors[2] < errors[0] / 3, errors


def test_point_spring_stiffness_is_its_strain_energy():
    """$q^\\top \\Delta k\\, q = k_r\\,y'(x_r)^2$, the slope by central differences of
    the mode shapes (not the slopes `jslew` uses)."""
    k_r, xi = 40.0, 0.6
    m0 = jslew.paper("vacuum")
    m1 = jslew.paper("vacuum", effects=(jslew.make_effect("point_spring", k_r=k_r, xi_r=xi),))
    dk = np.asarray(jslew.assemble(m1).structure.stiffness - jslew.assemble(m0).structure.stiffness)
    assert np.all(dk[0] == 0) and np.all(dk[:, 0] == 0)
    length, h = 3.9, 1e-5
    slope = jslew.mode_shapes(3, np.array([xi + h])) - jslew.mode_shapes(3, np.array([xi - h]))
    slope = np.asarray(slope)[:, 0] / (2 * h * length)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.standard_normal(3)
        assert q @ dk[1:, 1:] @ q == pytest.approx(k_r * (slope @ q) ** 2, rel=1e-8)


def test_gauge_scale_is_a_loop_gain_and_a_record_scale():
    """Gauge e_o1 reading s c_s: the controller sees s e_o1 (the loop of gain s k_1),
    the record says s e_o1 of that loop; the other channels are that loop's."""
    s = 1.1
    cal = jslew.paper("air", effects=(jslew.make_effect("gauge_calibration", c_s_e_o1=s),))
    gain = jslew.set_parameters(jslew.paper("air"), {"k_1": s * 6.5})
    a, b = sim(cal, TS_SHORT), sim(gain, TS_SHORT)
    np.testing.assert_allclose(a.outputs["e_o1"], s * np.asarray(b.outputs["e_o1"]), atol=1e-12)
    assert _gap(a, b, ("e_p", "e_o2", "e_a")) <= 1e-12


# --------------------------------------------------------------------------- #
# The virtual lab
# --------------------------------------------------------------------------- #


def test_lab_delay_shifts_the_record_and_the_log_keeps_the_stated_slew():
    rate = 50.0
    plain = jslew.LabExperiment("air", duration=4, rate=rate)
    late = dataclasses.replace(plain, delay=3 / rate, actual_slew_deg=31.5)
    truth = jslew.LabTruth(n_modes=3)
    a = jslew.lab_traces([plain], truth).clean["air"]
    b = jslew.lab_traces([late], truth).clean["air"]
    c = jslew.lab_traces([dataclasses.replace(plain, slew_deg=31.5)], truth).clean["air"]
    assert b.slew_deg == 30.0
    for ch in a.channels:
        y, shifted, made = (np.asarray(t.channels[ch]) for t in (a, b, c))
        # At rest until the slew starts (three samples), then the slew made, 31.5 deg.
        np.testing.assert_allclose(shifted[:4], made[0], atol=1e-12)
        np.testing.assert_allclose(shifted[3:], made[:-3], atol=1e-9)
        assert not np.allclose(made, y)


def test_lab_atmosphere_parameters_stay_out_of_vacuum():
    exp = jslew.LabExperiment("vacuum", duration=2, rate=20)
    plain = jslew.lab_traces([exp], jslew.LabTruth(n_modes=3)).clean["vacuum"]
    drag = jslew.lab_traces([exp], jslew.LabTruth(parameters={"C2": 0.5}, n_modes=3))
    for ch in plain.channels:
        np.testing.assert_array_equal(drag.clean["vacuum"].channels[ch], plain.channels[ch])
    air = jslew.LabTruth(parameters={"C2": 0.5}, n_modes=3).model("air", "output_feedback")
    assert float(jslew.get_parameter(air, "C2")) == 0.5


# --------------------------------------------------------------------------- #
# Record parameters in the fits
# --------------------------------------------------------------------------- #


def _experiments(air=None, vacuum=None, duration=8.0, rate=50.0):
    return [
        jslew.LabExperiment("air", duration=duration, rate=rate, **(air or {})),
        jslew.LabExperiment("vacuum", duration=duration, rate=rate, **(vacuum or {})),
    ]


def _traces(exps, parameters=None, effects=(), n_modes=3, seed=1, relative=0.005):
    truth = jslew.LabTruth(
        parameters={"C_v": TRUTH_C_V, **(parameters or {})}, effects=effects, n_modes=n_modes
    )
    run = jslew.lab_traces(exps, truth, noise=jslew.LabNoise(relative=relative), seed=seed)
    return [run.traces[e.name] for e in exps]


@eqx.filter_jit
def _residuals(u, layout):
    return score_residuals(u, layout)[0]


#: The Jacobian compiled once (the finite differences beside it reuse `_residuals`).
_jacobian = eqx.filter_jit(score_jacobian)


def test_record_parameters_null_truth_and_jacobian():
    exps = _experiments({"delay": 0.03, "actual_slew_deg": 31.0}, {"delay": -0.02}, 4.0, 25.0)
    traces = _traces(exps, parameters={"C_v": 0.0}, relative=0.0)  # the preset's C_v
    names = ["C1", "delay@air", "delay@vacuum", "slew_deg@air"]
    prob = Problem(traces, [FreeParameter(n) for n in names], n_modes=3)
    plain = Problem(traces, ["C1"], n_modes=3)
    assert prob.record_keys == ("air", "vacuum") and prob.owners[1:] == ("record",) * 3
    assert list(prob.initial) == [2.78, 0.0, 0.0, 30.0]
    layout = prob.layout()
    null = jnp.asarray(prob.coordinates(dict(zip(prob.names, prob.initial, strict=True))))
    r0 = _residuals(jnp.asarray([math.log(2.78)]), plain.layout())
    r1 = _residuals(null, layout)
    np.testing.assert_array_equal(np.asarray(r1), np.asarray(r0))  # exactly canonical
    at_truth = {"C1": 2.78, "delay@air": 0.03, "delay@vacuum": -0.02, "slew_deg@air": 31.0}
    truth = jnp.asarray(prob.coordinates(at_truth))
    assert float(jnp.linalg.norm(_residuals(truth, layout))) < 1e-6
    for u in (null, truth):
        _, jac, _ = _jacobian(u, layout)
        for j in range(1, 4):
            h = 1e-6 * max(1.0, abs(float(u[j])))
            e = jnp.zeros(4).at[j].set(h)
            fd = (_residuals(u + e, layout) - _residuals(u - e, layout)) / (2 * h)
            assert float(jnp.linalg.norm(jac[:, j] - fd) / jnp.linalg.norm(fd)) < 1e-4, names[j]


def test_record_parameter_refusals():
    traces = _traces(_experiments(duration=2.0, rate=20.0), relative=0.0)
    with pytest.raises(ValueError, match="no record 'mars'; the records are air, vacuum"):
        Problem(traces, ["delay@mars"])
    with pytest.raises(ValueError, match="belongs to its record"):
        Problem(traces, [FreeParameter("delay@air", belongs_to="air")])


# --------------------------------------------------------------------------- #
# The candidates in the loop's machinery
# --------------------------------------------------------------------------- #

#: One lab case per candidate class: (the lab's departure, the candidate, its
#: parameter and truth). Magnitudes as a lab meets them: a few percent, tens of ms,
#: a degree and a half, a few hundred grams.
CASES = {
    "EI": (dict(parameters={"EI": 328.3 * 0.96}), "EI", 328.3 * 0.96),
    "c_s_e_o1": (
        dict(effects=(jslew.make_effect("gauge_calibration", c_s_e_o1=1.04),)),
        "c_s_e_o1",
        1.04,
    ),
    "c_p": (dict(parameters={"c_p": 0.17 * 0.97}), "c_p", 0.17 * 0.97),
    "k_1": (dict(parameters={"k_1": 6.5 * 1.1}), "k_1", 6.5 * 1.1),
    "delay": (dict(air={"delay": 0.03}), "delay@air", 0.03),
    "slew_deg": (dict(air={"actual_slew_deg": 31.5}), "slew_deg@air", 31.5),
    "point_mass": (
        dict(effects=(jslew.make_effect("point_mass", m_p=0.3, xi_p=1.0),)),
        "m_p",
        0.3,
    ),
}


def _lab_case(air=None, vacuum=None, **truth):
    return _traces(_experiments(air, vacuum), **truth)


def _setting(data):
    """The loop's whole library (effects and departures) and its composite for `data`
    (every case has the same shape: the same compiled programs)."""
    base = Problem(data, L.baseline_parameters("full"), n_modes=3, options=L.SOLVE_OPTIONS)
    specs = L.candidate_specs(base.channels, "full", base)
    return base, specs, L._composite_model(base, specs, base.free)


def _baseline(data):
    """The loop's baseline fit of `data` (from near the truth: few solver steps) and
    its score tests: `(base, specs, comp, fit, scores)`."""
    base, specs, comp = _setting(data)
    start = {"C1": 2.78, "C2": 0.0, "C_v": TRUTH_C_V}
    free = [dataclasses.replace(p, initial=start[p.name]) for p in base.free]
    fit = comp.fit(free, starts=1, throw=False, **OPTIONS)
    assert fit.converged, fit.status
    scores, failed = L._score_all(fit, base, [], {}, specs)
    assert not failed, failed
    return base, specs, comp, fit, scores


def test_composite_at_the_null_is_the_canonical_model():
    """Every candidate of the library (effects, departures, records' parameters) in one
    composite at its null: the residuals of the canonical model, to 1e-12."""
    data = _lab_case()
    base, specs, _ = _setting(data)
    effects, nulls, _ = L._composite(base, specs, {})
    free = list(base.free) + [
        FreeParameter(n, transform="identity", initial=v) for n, v in nulls.items()
    ]
    prob = base.replace(free=tuple(free), effects=tuple(effects))
    assert {"EI", "c_s_e_o1", "k_1", "delay@air", "slew_deg@vacuum", "m_p", "k_r"} <= set(
        prob.names
    )
    at = {"C1": 2.78, "C2": 0.0, "C_v": TRUTH_C_V}
    r0 = _residuals(jnp.asarray(base.coordinates(at)), base.layout())
    r1 = _residuals(jnp.asarray(prob.coordinates({**at, **nulls})), prob.layout())
    assert float(jnp.max(jnp.abs(r1 - r0))) <= 1e-12


def test_spec_library_names_every_class():
    base, specs, _ = _setting(_lab_case())
    names = [s.name for s in specs]
    for n in ("EI", "rho", "I_m", "c_s_e_o1", "c_s_e_o2", "c_p", "k_p", "k_1", "k_2",
              "k_3", "delay", "slew_deg", "point_mass", "point_spring"):  # fmt: skip
        assert n in names, n
    delay = specs[names.index("delay")]
    assert delay.tested == ("delay@air", "delay@vacuum") and not delay.one_sided("delay@air")
    assert specs[names.index("EI")].null == {"EI": 328.3}
    assert specs[names.index("point_mass")].one_sided("m_p")
    assert not any(n in names for n in base.names)  # the baseline's are no candidates


#: The candidates that are no section 7 effect.
DEPARTURES = ("EI", "rho", "I_m", "c_s_e_o1", "c_s_e_o2", "c_p", "k_p", "k_1", "k_2", "k_3",
              "delay", "slew_deg", "point_mass", "point_spring")  # fmt: skip


def test_no_departure_is_significant_without_one():
    *_, scores = _baseline(_lab_case())
    n_cand = len(scores)
    for name in DEPARTURES:
        assert scores[name][1].p_value >= ALPHA / n_cand, (name, scores[name][1].p_value)


#: The README's command refits one departure class; the others are the family's
#: (`python -m pytest -q -m family`, which CI runs too).
EVERY_RUN = ("c_s_e_o1",)


@pytest.mark.slow
@pytest.mark.parametrize(
    "case", [c if c in EVERY_RUN else pytest.param(c, marks=pytest.mark.family) for c in CASES]
)
def test_departure_is_found_and_one_refit_recovers_it(case):
    truth, param, value = dict(CASES[case][0]), CASES[case][1], CASES[case][2]
    air, vacuum = truth.pop("air", None), truth.pop("vacuum", None)
    base, specs, comp, fit, scores = _baseline(_lab_case(air, vacuum, **truth))
    spec, sc = scores[case]
    assert sc.p_value < ALPHA / len(scores), (case, sc.p_value)
    refit = L._refit(comp, fit, spec, sc, {}, 1, **OPTIONS)
    assert refit.converged, refit.status
    est, se = refit.values[param], refit.stderr[param]
    assert abs(est - value) < 4 * se, (case, est, se, value)
    assert refit.error < 1.1 * L.noise_floor(refit), (refit.error, L.noise_floor(refit))
    if case in ("delay", "slew_deg"):
        # A record's parameter is no SlewModel parameter: the verdict's and the model
        # order's re-simulation applies it as the fit does (it once refused it), so
        # with no mode added its residuals are the fit's, to the solvers' tolerance
        # (with the delay or the fitted slew left out they are another model's).
        same = more_modes_blocks(refit, extra=0)
        assert same is not None
        error = residual_error(same)
        assert abs(error / refit.error - 1) < 1e-4, (error, refit.error)
        assert more_modes_blocks(refit, extra=1) is not None


@pytest.mark.slow
def test_more_modes_in_the_truth_make_model_order_a_candidate():
    base, _, _, fit, _ = _baseline(_lab_case(n_modes=4))
    indicated, why = model_order_indicated(fit, base)
    assert indicated, why
    refit = refit_model_order(fit, {}, starts=1, **OPTIONS)
    assert refit.converged and refit.context.problem.n_modes == 4
    dec = keep_effect(fit.cost, refit.cost, refit.n_obs, 1, len(fit.names), n_candidates=20,
                      alpha=ALPHA, n_one_sided=0, name="4 modes")  # fmt: skip
    assert dec.keep, dec.reason
    assert refit.error < 1.1 * L.noise_floor(refit)
    # Without a fourth mode in the truth the spectrum does not ask for one.
    base, _, _, fit, _ = _baseline(_lab_case())
    assert not model_order_indicated(fit, base)[0]


@pytest.mark.slow
def test_model_order_refit_keeps_the_selected_effects():
    """More modes for a model that already holds an effect (an offset here): the refit
    with one mode more keeps the effect's parameters free beside the model's own and
    reaches the floor (the effect's parameters exist only with the effect)."""
    offsets = {"offset_e_p": 0.004, "offset_e_o1": 0.004}
    data = _lab_case(n_modes=4, effects=(jslew.make_effect("sensor_offset", **offsets),))
    base, specs, comp, fit, scores = _baseline(data)
    spec, sc = scores["sensor_offset"]
    with_offset = L._refit(comp, fit, spec, sc, {}, 1, **OPTIONS)
    assert with_offset.converged, with_offset.status
    values = {n: float(with_offset.values[n]) for n in spec.refit}
    refit = refit_model_order(with_offset, {"sensor_offset": values}, starts=1, **OPTIONS)
    assert refit.converged and refit.context.problem.n_modes == 4, refit.status
    assert set(spec.refit) <= set(refit.names)
    assert refit.error < 1.1 * L.noise_floor(refit), (refit.error, L.noise_floor(refit))
    for n, v in offsets.items():
        assert abs(refit.values[n] - v) < 4 * refit.stderr[n], (n, refit.values[n])

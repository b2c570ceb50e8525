"""Tests of the `fitting` package on traces the model itself made (issue 4, item 7).

Every fit here has the same shape (air + vacuum, 201 samples, free C1, C2, C_v, four
starts), so one compilation of the solver serves them all, the profile, the air-only
fit and the CLI; the unidentifiable set compiles once more. Short traces (8 s at
25 Hz) and rtol 1e-7 keep the rest cheap.
"""

import dataclasses
import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import jslew
from jslew.cli._main import main
from tests.helpers import EXAMPLES

TS = np.linspace(0.0, 8.0, 201)
CHANNELS = ("e_p", "e_o1", "e_o2", "e_a")
# C_v N_g^2 = 17.7 N m s/rad against the back-EMF k_t k_b N_g^2 / R_a = 190: it matters.
TRUTH = {"C1": 2.78, "C2": 0.5, "C_v": 2e-5}
FREE = ("C1", "C2", "C_v")
KW = dict(rtol=1e-7, atol=1e-9, max_ode_steps=4096)
NOISE = 0.005


@pytest.fixture(scope="module")
def clean():
    """Noise-free outputs of the model at TRUTH (one compiled solve): the 30 deg slew in
    air and in vacuum, and a 0.03 deg slew in air (`tiny`)."""
    base = jslew.paper("air", "output_feedback")

    def sim(c1, c2, slew):
        m = jslew.set_parameters(base, {"C1": c1, "C2": c2, "C_v": TRUTH["C_v"]})
        return jslew.simulate(
            m, TS, slew_deg=slew, rtol=KW["rtol"], atol=KW["atol"], throw=False
        ).outputs

    # Vacuum is the air model with C1 = C2 = 0: without effects the core never reads the
    # atmosphere's name.
    c1, c2 = TRUTH["C1"], TRUTH["C2"]
    out = jax.jit(jax.vmap(sim))(
        jnp.array([c1, 0.0, c1]), jnp.array([c2, 0.0, c2]), jnp.array([30.0, 30.0, 0.03])
    )
    return {
        name: {c: np.asarray(out[c][i]) for c in CHANNELS}
        for i, name in enumerate(("air", "vacuum", "tiny"))
    }


def _trace(channels, atm, **kw):
    return jslew.Trace(
        t=kw.pop("t", TS),
        channels=channels,
        atmosphere=atm,
        controller="output_feedback",
        slew_deg=30.0,
        **kw,
    )


def _noisy(clean, seed=0):
    rng = np.random.default_rng(seed)
    out = {}
    for name in ("air", "vacuum", "tiny"):
        chans = clean[name]
        noisy = {c: y + NOISE * np.std(y) * rng.standard_normal(y.shape) for c, y in chans.items()}
        out[name] = _trace(noisy, "vacuum" if name == "vacuum" else "air")
    return out


@pytest.fixture(scope="module")
def noisy(clean):
    # The standard errors are calibrated: over seeds 0-39 the z-scores (estimate -
    # truth) / stderr of C1, C2, C_v have means within 0.2 of 0 and standard deviations
    # 0.8-1.1, so about one seed in ten has some |z| > 2 (seed 0 does: 2.3 for C1).
    return _noisy(clean, seed=1)


@pytest.fixture(scope="module")
def problem(noisy):
    return fitting.Problem([noisy["air"], noisy["vacuum"]], FREE, **KW)


@pytest.fixture(scope="module")
def noisy_fit(problem):
    return fitting.fit(problem)


def test_recovery_with_noise(noisy_fit):
    r = noisy_fit
    assert r.converged, r.status
    assert r.solver == "levenberg_marquardt"
    for name, truth in TRUTH.items():
        assert abs(r.values[name] - truth) < 2 * r.stderr[name], (name, r.values, r.stderr)
        lo, hi = r.intervals[name]
        assert lo < truth < hi
    for name in ("C1", "C_v"):
        assert abs(r.values[name] / TRUTH[name] - 1) < 0.05
    # The weighted cost is the section 9 error squared; with 0.5 % noise per channel
    # the error is the noise level.
    assert r.error == pytest.approx(math.sqrt(r.cost))
    measured = [e.measured for e in r.experiments]
    model = [e.model for e in r.experiments]
    assert jslew.error_figure(measured, model) == pytest.approx(r.error, rel=1e-9)
    assert 0.8 * NOISE < r.error < 1.2 * NOISE
    assert r.error_before > 5 * r.error
    # s^2 ~ (noise / sqrt(T N))^2, the covariance is symmetric, correlations in [-1, 1].
    assert r.residual_variance == pytest.approx(NOISE**2 / (201 * 8), rel=0.2)
    np.testing.assert_allclose(r.correlation, r.correlation.T)
    np.testing.assert_allclose(np.diag(r.correlation), 1.0)
    assert np.all(np.abs(r.correlation) <= 1 + 1e-12)
    assert r.warnings == ()
    assert all(s.converged for s in r.starts)
    d = r.to_dict()
    assert {"params", "stderr", "intervals_95", "correlations", "error", "converged"} <= set(d)
    json.dumps(d, allow_nan=False)


def test_decrement_stop_ends_within_lr_tol_of_the_minimum(problem, noisy_fit):
    """`lr_tol` also stops a fit where the Gauss-Newton decrement (the decrease of the
    sum of squares the linearised model still offers) is below it in likelihood-ratio
    units: the cost then lies within about `lr_tol` of the minimum in those units
    (`n_obs` residuals, variance cost / n_obs), each estimate within about
    sqrt(lr_tol) of its standard error. 1e-2, the loosest a fit would use, with room
    for the model's curvature; a tolerance that is no positive number is refused."""
    tol = 1e-2
    r = fitting.fit(problem, lr_tol=tol)
    assert r.converged, r.status
    full = noisy_fit
    assert r.n_obs * (r.cost - full.cost) / full.cost < 3 * tol, (r.cost, full.cost)
    for name in full.values:
        assert abs(r.values[name] - full.values[name]) < 3 * math.sqrt(tol) * full.stderr[name]
    for bad in (0.0, -1e-3, "1e-3", True):
        with pytest.raises(jslew.InvalidInput, match="lr_tol"):
            fitting.fit(problem, lr_tol=bad)


def test_noise_free_recovery(clean):
    start = {"C1": 2.0, "C2": 0.2, "C_v": 1e-5}
    free = [fitting.FreeParameter(n, initial=v) for n, v in start.items()]
    traces = [_trace(clean["air"], "air"), _trace(clean["vacuum"], "vacuum")]
    r = fitting.fit(fitting.Problem(traces, free, **KW))
    assert r.converged
    for name, truth in TRUTH.items():
        assert r.values[name] == pytest.approx(truth, rel=1e-6)
    assert r.error < 1e-7


def test_multistart_rescues_a_bad_start(problem, noisy_fit):
    # C2 = 1e-30, "zero" in a log coordinate: the residuals' slope in log C2 is 1e-30
    # times their slope in C2, so a start there stays on that plateau with C1 and C_v
    # compensating (optimistix converges, to the wrong point; the warnings say C2 is
    # not determined there).
    bad = {"C1": 2.0, "C2": 1e-30, "C_v": 1e-5}
    alone = fitting.fit(problem, starts=[bad] * 4)
    assert alone.values["C2"] < 1e-20
    assert alone.cost > 20 * noisy_fit.cost
    assert any("C2" in w for w in alone.warnings), alone.warnings

    others = [{"C1": 4.0, "C2": 1.0, "C_v": 5e-5}, {"C1": 1.0, "C2": 0.1, "C_v": 1e-6}]
    rescued = fitting.fit(problem, starts=[bad, *others, bad])
    assert rescued.converged
    assert rescued.cost == pytest.approx(noisy_fit.cost, rel=1e-6)
    for name in FREE:
        assert rescued.values[name] == pytest.approx(noisy_fit.values[name], rel=1e-4)
    assert any("higher cost" in w for w in rescued.warnings), rescued.warnings
    assert rescued.starts[0].cost > 20 * rescued.cost


def test_failed_fit_is_not_a_result(problem):
    # C_v = 1 makes the hub pole -1.4e4 1/s: the explicit solver needs ~2e4 steps, more
    # than max_ode_steps = 4096, so every simulation from these starts fails and the
    # solver cannot move (the failure's residual is flat). Reported, never a result.
    bad = {"C1": 2.0, "C2": 0.2, "C_v": 1.0}
    with pytest.raises(fitting.FitError) as info:
        fitting.fit(problem, starts=[bad] * 4)
    message = str(info.value)
    assert "did not converge from any of 4 starts" in message
    assert message.count("simulation failed at the end point") == 4
    assert "max_steps_reached" in message


def test_profile_likelihood(noisy_fit):
    prof = fitting.profile(noisy_fit, "C1")
    assert prof.values.size == 8 and prof.converged.all()
    assert not prof.lower_cost_found
    # Near the minimum the profile is the quadratic of the Wald standard error.
    z = (prof.values - noisy_fit.values["C1"]) / noisy_fit.stderr["C1"]
    np.testing.assert_allclose(prof.delta_chi2, z**2, rtol=0.2, atol=0.05)
    lo, hi = prof.interval
    wlo, whi = noisy_fit.intervals["C1"]
    assert lo == pytest.approx(wlo, abs=0.1 * (whi - wlo))
    assert hi == pytest.approx(whi, abs=0.1 * (whi - wlo))
    with pytest.raises(ValueError, match="not a free parameter"):
        fitting.profile(noisy_fit, "EI")


def test_air_to_vacuum(problem):
    x = fitting.air_to_vacuum(problem)
    assert x.converged
    assert [e.held_out for e in x.fit.experiments] == [False, True]
    # The air fit alone determines C_v well enough to predict vacuum to the noise.
    assert abs(x.fit.values["C1"] / TRUTH["C1"] - 1) < 0.05
    assert abs(x.fit.values["C_v"] / TRUTH["C_v"] - 1) < 0.05
    assert 0.8 * NOISE < x.error < 1.3 * NOISE
    assert 0 < x.error_stderr < 0.2 * x.error
    # The literal preset (C_v = 0) predicts the vacuum trace far worse.
    assert x.preset_error > 10 * x.error
    d = x.to_dict()
    assert d["error"] == pytest.approx(x.error)
    with pytest.raises(ValueError, match="both air and vacuum"):
        fitting.air_to_vacuum(fitting.Problem([problem.experiments[0]], FREE, **KW))


def test_unidentifiable_set_is_flagged(noisy):
    # At 0.03 deg the panel moves 1000 times slower: the quadratic drag C1 v|v| is a
    # millionth of what it was, against the linear forces, so the data cannot tell C1;
    # the linear C2 and C_v stay determined. (An exactly degenerate set, k_t and R_a,
    # which enter only as k_t / R_a, is in test_fit_modal.py: same analysis.)
    tiny = dataclasses.replace(noisy["tiny"], slew_deg=0.03)
    r = fitting.fit(fitting.Problem([tiny, noisy["vacuum"]], FREE, **KW), throw=False)
    assert r.converged, r.status
    flagged = [w for w in r.warnings if "log C1" in w]
    assert flagged, r.warnings
    assert not [w for w in r.warnings if "C_v" in w]
    assert r.intervals["C1"][1] / r.intervals["C1"][0] > 100
    assert abs(r.values["C_v"] / TRUTH["C_v"] - 1) < 0.05
    assert abs(r.values["C2"] / TRUTH["C2"] - 1) < 0.05


def test_bad_input_refused(noisy):
    air, vac = noisy["air"], noisy["vacuum"]
    short = _trace({c: y for c, y in vac.channels.items() if c != "e_o2"}, "vacuum")
    with pytest.raises(ValueError, match="lacks channel.*e_o2"):
        fitting.Problem([air, short], FREE, **KW)
    with pytest.raises(ValueError, match="no overlapping time"):
        fitting.Experiment(_trace(air.channels, "air", t=TS - 20.0))
    with pytest.raises(ValueError, match="no overlapping time"):
        fitting.Experiment(air, t_min=9.0)
    with pytest.raises(ValueError, match="free parameter 'C3' does not exist"):
        fitting.Problem([air], ["C1", "C3"], **KW)
    with pytest.raises(ValueError, match="belongs to the air"):
        fitting.Problem([vac], ["C1", "C_v"], **KW)
    with pytest.raises(ValueError, match="initial nan"):
        fitting.Problem([air], [fitting.FreeParameter("C1", initial=math.nan)], **KW)
    with pytest.raises(ValueError, match="initial -1.0 must be > 0"):
        fitting.Problem([air], [fitting.FreeParameter("C1", initial=-1.0)], **KW)
    with pytest.raises(ValueError, match="must be finite"):
        fitting.Problem([air], FREE[:1], fixed={"EI": math.inf}, **KW)
    with pytest.raises(ValueError, match="given twice"):
        fitting.Problem([air], ["C1", "C1"], **KW)
    with pytest.raises(ValueError, match="atmosphere None unknown"):
        fitting.Experiment(jslew.Trace(t=TS, channels=air.channels, controller="output_feedback"))
    with pytest.raises(ValueError, match="solver 'newton'"):
        fitting.fit(fitting.Problem([air], ["C1"], **KW), solver="newton")


def test_cli(tmp_path, noisy, capsys):
    a, v = tmp_path / "A.csv", tmp_path / "V.csv"
    jslew.write_trace(a, noisy["air"], precision=None)
    jslew.write_trace(v, noisy["vacuum"], precision=None)
    out, png = tmp_path / "fit.json", tmp_path / "fit.png"
    opts = ["--rtol", "1e-7", "--atol", "1e-9", "--max-ode-steps", "4096"]
    rc = main(["fit", "--air", str(a), "--vacuum", str(v), "--json", str(out), "--plot", str(png)]
              + opts)  # fmt: skip
    assert rc == 0
    report = json.loads(out.read_text())
    assert report["converged"] is True
    assert set(report["params"]) == set(FREE)
    assert set(report["stderr"]) == set(FREE)
    assert abs(report["params"]["C_v"] / TRUTH["C_v"] - 1) < 0.05
    assert report["error"] == pytest.approx(NOISE, rel=0.2)
    vfa = report["vacuum_from_air"]
    assert vfa["converged"] is True and vfa["error"] == pytest.approx(NOISE, rel=0.3)
    assert {"intervals_95", "correlations", "warnings", "method"} <= set(report)
    assert png.stat().st_size > 10_000
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # no temporary left
    assert "vacuum from air" in capsys.readouterr().out

    # Bad input: one clear line, exit 2, nothing written.
    bad = tmp_path / "bad.csv"
    text = a.read_text().splitlines()
    text[8] = text[8].split(",", 1)[0] + ",nan" + "," + text[8].split(",", 2)[2]
    bad.write_text("\n".join(text) + "\n")
    capsys.readouterr()
    assert main(["fit", "--air", str(bad), "--json", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.csv, line 9" in err[0], err
    assert main(["fit", "--vacuum", str(v), "--free", "C1"]) == 2
    assert "belongs to the air" in capsys.readouterr().err
    assert main(["fit", "--vacuum", str(v), "--free", "Cv"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_cli_reports_a_failed_fit(tmp_path, noisy, noisy_fit, monkeypatch, capsys):
    # A fit that did not converge is no result: converged false, params null, exit 2.
    failed = dataclasses.replace(noisy_fit, converged=False, status="optimistix: max steps")
    monkeypatch.setattr(fitting, "fit", lambda *a, **k: failed)
    a = tmp_path / "A.csv"
    jslew.write_trace(a, noisy["air"], precision=None)
    out = tmp_path / "fit.json"
    rc = main(["fit", "--air", str(a), "--json", str(out), "--rtol", "1e-7", "--atol", "1e-9"])
    assert rc == 2
    assert "did not converge" in capsys.readouterr().err
    report = json.loads(out.read_text())
    assert report["converged"] is False
    assert report["params"] is None and report["stderr"] is None and report["error"] is None
    assert report["last_iterate"]["params"]["C1"] == pytest.approx(noisy_fit.values["C1"])


def test_standard_errors_do_not_depend_on_the_coordinate():
    """The delta method: a parameter fitted in a log or in a signed (identity) coordinate
    has the same standard error at the same estimate (issue 12: identity coordinates
    were scaled the wrong way, se(C_v) = 1.4e4 for C_v = 9e-6)."""
    from fitting.optimisation._result import analyse
    from fitting.problem._transform import make_transform

    rng = np.random.default_rng(0)
    values = np.array([4.5, 8.7e-3, 9.3e-6])
    jac_v = rng.standard_normal((400, 3)) * np.array([1.0, 20.0, 3e4])  # dr/dv
    r = 0.01 * rng.standard_normal(400)
    log = [make_transform("log")] * 3
    signed = [make_transform("log"), make_transform("identity"), make_transform("identity")]
    a = analyse(FREE, log, np.log(values), jac_v * values, r, 400)
    b = analyse(FREE, signed, np.array([np.log(values[0]), *values[1:]]),
                jac_v * np.array([values[0], 1.0, 1.0]), r, 400)  # fmt: skip
    for n in FREE:
        assert b["stderr"][n] == pytest.approx(a["stderr"][n], rel=1e-9), n
    np.testing.assert_allclose(b["correlation"], a["correlation"], atol=1e-9)


def test_transforms_are_classes_and_the_class_is_the_compiled_structure():
    """The string a user passes makes the class; each transform inverts its value, its
    slope is the derivative, and it admits exactly its open range; the class is the
    pytree's structure (a new program) while `Bounded`'s bounds are leaves (traced)."""
    from fitting.problem._transform import Bounded, Identity, Log, make_transform

    assert type(fitting.FreeParameter("C2", transform="identity").resolved_transform()) is Identity
    assert type(make_transform("log")) is Log
    bounded = make_transform("bounded", 0.0, 2.0)
    assert type(bounded) is Bounded
    for t, v in ((Log(), 3e-5), (Identity(), -0.7), (bounded, 1.5)):
        u = t.coordinate(v)
        assert float(t.value(u)) == pytest.approx(v, rel=1e-12)
        assert float(t.slope(u)) == pytest.approx(float(jax.grad(t.value)(u)), rel=1e-12)
        lo, hi = t.interval()
        assert t.admits(v) and not t.admits(lo) and not t.admits(hi) and not t.admits(math.nan)
    structure = jax.tree_util.tree_structure
    assert structure(Bounded(0.0, 2.0)) == structure(Bounded(-1.0, 5.0))
    assert structure(Log()) != structure(Identity())
    with pytest.raises(ValueError, match=r"bounds \(2.0, 1.0\): need finite lower < upper"):
        Bounded(2.0, 1.0)
    with pytest.raises(ValueError, match="must be one of log, bounded, identity"):
        make_transform("logit")


def test_an_estimate_at_a_bound_restarts_just_inside_it():
    """A bounded estimate whose logistic saturated is its bound in floating point (the
    loop's mesh damping at 150 on tests/test_loop's dead-zone data under torque
    shaping; the restart from it was refused): `FreeParameter.restarted` starts it
    1e-6 of the range inside, where the coordinate is finite; values inside, and
    unbounded ranges, are left as they are."""
    from fitting.problem._transform import make_transform

    bounded = make_transform("bounded", 0.0, 150.0)
    at_bound = float(bounded.value(40.0))
    assert at_bound == 150.0 and not bounded.admits(at_bound)
    p = fitting.FreeParameter("c_g", initial=1.0, lower=0.0, upper=150.0)
    for value, start in ((at_bound, 150.0 - 1.5e-4), (0.0, 1.5e-4), (-3.0, 1.5e-4), (7.0, 7.0)):
        q = p.restarted(value)
        assert q.initial == pytest.approx(start, rel=1e-12) and bounded.admits(q.initial)
        assert math.isfinite(bounded.coordinate(q.initial))
        assert (q.name, q.lower, q.upper) == (p.name, p.lower, p.upper)
    assert fitting.FreeParameter("C1").restarted(0.0).initial == 0.0  # log: admits decides


# The README's example records at the defaults (4 starts, 3 modes, 20 s): the second
# command's (`-m family`, which CI runs), as the example's close-the-loop is; fits in
# the signed coordinates are the first command's too (tests/test_composite.py,
# tests/test_loop.py: a drag run to zero refitted signed).
@pytest.mark.slow
@pytest.mark.family
def test_bundled_example_fits_with_default_options(tmp_path, capsys):
    """Issue 12 item 7: `jslew fit` on the README's example records exited 2, the air-only
    fit at its step limit (log C2 running off towards the truth 0). In the loop's signed
    coordinates both fits converge, and C_v (truth > 0) is established by the data."""
    out = tmp_path / "fit.json"
    air, vacuum = os.path.join(EXAMPLES, "air.csv"), os.path.join(EXAMPLES, "vacuum.csv")
    assert main(["fit", "--air", air, "--vacuum", vacuum, "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["converged"] is True and report["vacuum_from_air"]["converged"] is True
    for section in (report, report["vacuum_from_air"]):
        lo, hi = section["intervals_95"]["C_v"]
        assert 0 < lo < section["params"]["C_v"] < hi
    assert "NOT CONVERGED" not in capsys.readouterr().out


def test_cli_refuses_swapped_records_and_warns_of_mixed_controllers(
    tmp_path, noisy, monkeypatch, capsys
):
    """Issue 12 item 8: an air record given as --vacuum is refused in one line, before
    any fit; records of different controllers are fitted with a warning."""
    a, v = tmp_path / "A.csv", tmp_path / "V.csv"
    jslew.write_trace(a, noisy["air"], precision=None)
    jslew.write_trace(v, noisy["vacuum"], precision=None)
    assert main(["fit", "--air", str(a), "--vacuum", str(a)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "atmosphere: air, but it is given as --vacuum" in err[0], err

    other = tmp_path / "V_ts.csv"
    jslew.write_trace(other, dataclasses.replace(noisy["vacuum"], controller="torque_shaping"))

    def stop(*args, **kwargs):
        raise jslew.JslewError("stopped before the fit")

    monkeypatch.setattr(fitting, "Problem", stop)
    assert main(["fit", "--air", str(a), "--vacuum", str(other)]) == 2
    err = capsys.readouterr().err
    assert "warning: " in err and "with output_feedback and" in err and "torque_shaping" in err


def test_covariance_is_the_least_squares_one_in_any_coordinates():
    """`analyse` on a linear least-squares problem with columns of very different
    scales (a value of order 3 beside one of order 1e-5): the standard errors are the
    textbook s^2 (X^T X)^-1, whether the coordinates are the values themselves
    (identity, scaled relative to the value inside) or their logs (delta method)."""
    from fitting.optimisation._result import analyse
    from fitting.problem._transform import make_transform

    rng = np.random.default_rng(3)
    n = 400
    v = np.array([3.0, 2e-5, -0.04])
    x = np.stack([rng.normal(size=n), 1e5 * rng.normal(size=n), rng.normal(size=n)], axis=1)
    x[:, 2] += 0.5 * x[:, 0]  # correlated columns
    r = 0.01 * rng.normal(size=n)
    r -= x @ np.linalg.lstsq(x, r, rcond=None)[0]  # residuals at the least-squares estimate
    s2 = float(r @ r) / (n - 3)
    expected = np.sqrt(np.diag(s2 * np.linalg.inv(x.T @ x)))
    identity = make_transform("identity")
    names = ("a", "b", "c")
    plain = analyse(names, [identity] * 3, v, x, r, n)
    # a and b as log coordinates: u = log v, dr/du = v dr/dv.
    log = make_transform("log")
    u = np.array([math.log(v[0]), math.log(v[1]), v[2]])
    logs = analyse(names, [log, log, identity], u, x * np.array([v[0], v[1], 1.0]), r, n)
    for stats in (plain, logs):
        se = np.array([stats["stderr"][k] for k in names])
        assert np.allclose(se, expected, rtol=1e-8), (se, expected)
        assert not stats["warnings"], stats["warnings"]
    scale = np.outer(expected, expected)
    assert np.allclose(plain["covariance"] / scale, s2 * np.linalg.inv(x.T @ x) / scale, atol=1e-8)


def test_problem_takes_solve_options(clean):
    """`fitting.Problem(options=...)`: the same problem as its keywords (`max_ode_steps`
    is the options' `max_steps`), a fit's own step limit where the options leave it,
    one line refusing a keyword that disagrees, and `replace` keeping the rest."""
    traces = [_trace(clean["air"], "air")]
    options = jslew.SolveOptions(rtol=1e-7, atol=1e-9, max_steps=4096, divergence_bound=1e5)
    p = fitting.Problem(traces, FREE, options=options)
    assert (p.rtol, p.atol, p.max_ode_steps) == (1e-7, 1e-9, 4096)
    assert p.describe() == fitting.Problem(traces, FREE, **KW).describe()
    assert p.layout().options == p.options and p.options.divergence_bound == 1e5
    loose = fitting.Problem(traces, FREE, options=jslew.SolveOptions(rtol=1e-6))
    assert loose.max_ode_steps == fitting.Problem(traces, FREE).max_ode_steps == 16_384
    with pytest.raises(
        jslew.InvalidInput,
        match=r"^Problem: max_ode_steps = 100 and options.max_steps = 4096 disagree",
    ):
        fitting.Problem(traces, FREE, options=options, max_ode_steps=100)
    changed = p.replace(rtol=1e-8)
    assert changed.rtol == 1e-8 and changed.options.divergence_bound == 1e5

"""Issue 33, part D: solver and fit options refused where they enter; derivatives right
at rest (a slew of 0, an angle gain of 0); a batch member's bad input or failure
never fails another; requests no solve or memory can hold refused at once.

Short traces and two modes keep the compilations few and cheap.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import jslew
from jslew.cli._main import main
from tests.helpers import EXAMPLES

TS = np.linspace(0.0, 2.0, 21)
CONTROLLERS = ("output_feedback", "torque_shaping")


def _model(controller="output_feedback", atmosphere="air"):
    return jslew.paper(atmosphere, controller, n_modes=2)


# -- item 4: tolerances, step limits and starts ------------------------------------------


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(rtol=-1.0), r"^simulate\.rtol = -1\.0: tolerances must be > 0$"),
        (dict(atol=0.0), r"^simulate\.atol = 0\.0: tolerances must be > 0$"),
        (dict(rtol=float("nan")), r"^simulate\.rtol = nan: must be finite$"),
        (dict(max_steps=0), r"^simulate\.max_steps = 0: must be an integer >= 1$"),
        (dict(divergence_bound=0.0), r"^simulate\.divergence_bound = 0\.0: must be > 0$"),
        (dict(dt0=-1e-3), r"^simulate\.dt0 = -0\.001: must be > 0$"),
    ],
)
def test_solve_options_are_refused_where_they_enter(kw, message):
    with pytest.raises(jslew.InvalidInput, match=message):
        jslew.simulate(_model(), TS, **kw)
    field = next(iter(kw))
    with pytest.raises(jslew.InvalidInput, match=rf"^SolveOptions\.{field} = "):
        jslew.SolveOptions(**kw)


@pytest.fixture(scope="module")
def problem():
    traces = [jslew.read_trace(EXAMPLES / f) for f in ("air.csv", "vacuum.csv")]
    return fitting.Problem(traces, ("C1", "C2"), n_modes=2)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(rtol=-1.0), r"rtol = -1\.0: must be > 0"),
        (dict(atol=0.0), r"atol = 0\.0: must be > 0"),
        (dict(rtol=float("inf")), r"rtol = inf: must be finite"),
        (dict(lr_tol=-1e-3), r"lr_tol = -0\.001: must be > 0, or None"),
        (dict(max_steps=0), r"max_steps = 0: must be an integer >= 1"),
        (dict(starts=0), r"starts = 0: must be an integer >= 1"),
        (dict(starts=[]), r"starts = \[\]: needs at least one start"),
        (dict(spread=0.0), r"spread = 0\.0: must be > 0"),
    ],
)
def test_fit_options_are_refused_before_any_work(problem, kw, message):
    """Issue 33 item 4: `rtol = -1` 'converged' at a non-minimum, `max_steps = 0`
    returned the start as the estimate. Every fit refuses them, naming itself and the
    option, before it compiles anything."""
    with pytest.raises(jslew.InvalidInput, match=r"^fit\." + message):
        fitting.fit(problem, **kw)
    comp = fitting.Composite(problem, [], list(problem.free))
    with pytest.raises(jslew.InvalidInput, match=r"^Composite\.fit\." + message):
        comp.fit(list(problem.free), **kw)
    if "lr_tol" not in kw:
        modal = fitting.ModalProblem(fitting.table3_targets("analysis", "vacuum"), ["EI"])
        with pytest.raises(jslew.InvalidInput, match=r"^fit_modal\." + message):
            fitting.fit_modal(modal, **kw)


def test_loop_options_go_through_the_same_check():
    """`close_loop` refuses its fit options by their own names, before it reads a trace."""
    for kw, message in [
        (dict(fit_rtol=-1.0), r"^close_loop\.fit_rtol = -1\.0: must be > 0$"),
        (dict(fit_atol=0.0), r"^close_loop\.fit_atol = 0\.0: must be > 0$"),
        (dict(fit_lr_tol=0.0), r"^close_loop\.fit_lr_tol = 0\.0: must be > 0, or None$"),
        (dict(max_steps=0), r"^close_loop\.max_steps = 0: must be an integer >= 1$"),
        (dict(refit_starts=0), r"^close_loop\.refit_starts = 0: must be an integer >= 1"),
    ]:
        with pytest.raises(jslew.InvalidInput, match=message):
            fitting.close_loop([], **kw)


@pytest.mark.parametrize(
    "flag, value, rule",
    [
        ("--max-steps", "0", "must be an integer >= 1"),
        ("--starts", "0", "must be an integer >= 1"),
        ("--modes", "0", "must be an integer >= 1"),
        ("--max-ode-steps", "0", "must be an integer >= 1"),
        ("--rtol", "0", "must be > 0"),
        ("--atol", "-1e-9", "must be > 0"),
    ],
)
def test_fit_cli_refuses_a_bad_number_naming_its_flag(tmp_path, capsys, flag, value, rule):
    """Issue 33 item 14: `jslew fit --max-steps 0` printed 'error 0 (before 0)'; the
    refusal names the flag as typed (it once named `fit.max_steps`, the option it
    becomes), before any work."""
    out = tmp_path / "fit.json"
    argv = ["fit", "--air", str(EXAMPLES / "air.csv"), "--vacuum", str(EXAMPLES / "vacuum.csv")]
    assert main([*argv, f"{flag}={value}", "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{flag} = " in err[0] and err[0].endswith(rule), err
    assert not out.exists()


# -- item 10: derivatives at rest ---------------------------------------------------------


def _signal(model, ts=TS):
    def f(slew, k_p):
        m = jslew.set_parameters(model, {"k_p": k_p})
        return jnp.sum(jslew.simulate(m, ts, slew_deg=slew, throw=False).outputs["e_o1"])

    return jax.jit(f), jax.jit(jax.grad(f, argnums=(0, 1)))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_derivatives_at_rest_equal_finite_differences(controller):
    """Issue 33 item 10: `jax.grad` by `slew_deg` at 0 was 1.09e7 against a finite
    difference of 0.00487, and 6 times off at 1e-10 degrees; by `k_p` at 0 it was 5e16.
    At rest the error estimate is 0 and the steps grew until one spanned the record;
    below about atol / rtol the tolerance resolved nothing of a small slew's response.
    The response is odd in the slew; its quadratic drag (a part in S|S|) leaves the
    central difference an error O(h), 7e-5 at h = 1e-3 degrees."""
    model = _model(controller)
    k_p = float(model.controller.k_p)
    f, grad = _signal(model)
    h = 1e-5
    for slew in (0.0, 1e-9):
        fd = (f(slew + h, k_p) - f(slew - h, k_p)) / (2 * h)
        got = grad(slew, k_p)[0]
        assert abs(got / fd - 1) < 1e-5, (slew, float(got), float(fd))
    # At slew 0 the model is at rest: the record is exactly the rest, not 1e-152 noise.
    assert float(f(0.0, k_p)) == 0.0
    # With no angle gain nothing moves at any slew: every derivative starts at rest.
    h = 1e-5 * abs(k_p)
    fd = (f(30.0, h) - f(30.0, -h)) / (2 * h)
    got = grad(30.0, 0.0)[1]
    assert abs(got / fd - 1) < 1e-4, (float(got), float(fd))


def test_batch_derivative_at_rest_equals_solo():
    """The lockstep engine (the fits' and `simulate_batch`'s) holds the same rule per
    member: forward-mode tangents by each member's slew at [0, 30] are the solo ones."""
    model = _model()
    models = jax.vmap(lambda _: model)(jnp.arange(2))

    def total(slews):
        sims = jslew.simulate_batch(models, TS, slew_deg=slews, adjoint=diffrax.ForwardMode())
        return jnp.sum(sims.outputs["e_o1"], axis=1)

    slews = jnp.array([0.0, 30.0])
    _, tangent = jax.jvp(total, (slews,), (jnp.ones(2),))
    f, grad = _signal(model)
    k_p = float(model.controller.k_p)
    for i, s in enumerate((0.0, 30.0)):
        solo = float(grad(s, k_p)[0])
        assert abs(float(tangent[i]) / solo - 1) < 1e-5, (s, float(tangent[i]), solo)


# -- item 11: a batch's members are independent -------------------------------------------


def test_nan_member_does_not_fail_its_neighbour():
    """Issue 33 item 11: `simulate_batch(..., slew_deg=[30, nan])` failed both members
    (max_steps_reached, NaN): the NaN state made the shared error norm NaN."""
    model = _model()
    models = jax.vmap(lambda _: model)(jnp.arange(2))
    out = jslew.simulate_batch(models, TS, slew_deg=jnp.array([30.0, jnp.nan]))
    assert [jslew.STATUS[int(s)] for s in out.status] == ["ok", "invalid_parameter"]
    solo = jslew.simulate(model, TS, slew_deg=30.0)
    np.testing.assert_allclose(out.outputs["e_o1"][0], solo.outputs["e_o1"], atol=1e-8)
    assert np.all(np.isnan(out.outputs["e_o1"][1]))
    vmapped = jax.vmap(lambda s: jslew.simulate(model, TS, slew_deg=s, throw=False))(
        jnp.array([30.0, jnp.nan])
    )
    assert [jslew.STATUS[int(s)] for s in vmapped.status] == ["ok", "invalid_parameter"]
    np.testing.assert_allclose(vmapped.outputs["e_o1"][0], solo.outputs["e_o1"], atol=1e-12)


def test_members_that_fail_do_not_fail_the_others():
    """A member that needs more than `max_steps` (a panel 1e4 times stiffer: its modes
    100 times faster) stopped the shared steps of all; one that diverges is frozen.
    Each now gets its own status, the healthy member its solo result."""
    model = _model()
    ei = float(model.panel.EI)
    k_p = float(model.controller.k_p)
    models = jax.vmap(lambda e, k: jslew.set_parameters(model, {"EI": e, "k_p": k}))(
        jnp.array([ei, 1e4 * ei, ei]), jnp.array([k_p, k_p, 4000.0])
    )
    out = jslew.simulate_batch(models, TS, max_steps=1000, divergence_bound=1e3)
    names = [jslew.STATUS[int(s)] for s in out.status]
    assert names == ["ok", "max_steps_reached", "diverged"], names
    solo = jslew.simulate(model, TS, max_steps=1000)
    np.testing.assert_allclose(out.outputs["e_o1"][0], solo.outputs["e_o1"], atol=1e-8)
    assert np.all(np.isnan(out.outputs["e_o1"][1:]))


# -- items 13, 14: requests refused before any work ---------------------------------------


def test_modes_no_solve_can_finish_are_refused_at_once(tmp_path, capsys):
    """Issue 33 item 14: `--modes 1000` ran for minutes. Dopri8 amplifies a mode's error
    100-fold per step beyond 8 / omega, so a record of T seconds needs at least
    T omega_max / 8 steps: beyond max_steps the solve is not started."""
    model = jslew.paper("air", "output_feedback", n_modes=300)
    ts = np.linspace(0.0, 30.0, 31)
    with pytest.raises(
        jslew.SolveError,
        match=r"^jslew.simulate: the solver reached max_steps before t_end; raise max_steps or "
        r"loosen rtol/atol; not started, as no solve can finish: with n_modes = 300 ",
    ):
        jslew.simulate(model, ts)
    out = jslew.simulate(model, ts, throw=False)
    assert jslew.STATUS[int(out.status)] == "max_steps_reached" and int(out.num_steps) == 0
    assert np.all(np.isnan(out.outputs["e_o1"])) and out.states["w"].shape == (31, 301)
    csv = tmp_path / "x.csv"
    assert main(["simulate", "--modes", "300", "--t-end", "30", "--out", str(csv)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the first" in err[0] and "mode(s) fit" in err[0], err
    assert not csv.exists()


def test_table3_memory_is_checked_before_any_work(tmp_path, capsys):
    """Issue 33 item 13: `jslew table3 --rate 1e9` / `--t-end 1e9` had no memory check."""
    md = tmp_path / "t.md"
    for argv in (["--rate", "1e9"], ["--t-end", "1e9"], ["--t-end", "1e300", "--rate", "1e300"]):
        assert main(["table3", *argv, "--md", str(md)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert "needs about" in err[0] and "--max-memory" in err[0] or "finite" in err[0], err
    assert not md.exists()
    with pytest.raises(jslew.InvalidInput, match=r"^table3: 30000000001 samples .* needs about"):
        jslew.table3(rate=1e9)

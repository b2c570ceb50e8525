"""Issue 34 items 1 and 3: a fit's search settings as one object (`fitting.FitOptions`,
beside `jslew.SolveOptions`), its keyword shortcuts turned into it in one place
(`fitting.optimisation._options.fit_options`), and errors by kind in the loop."""

from __future__ import annotations

import dataclasses
import re
import types

import numpy as np
import pytest

import fitting
import jslew
from fitting.loop import _loop
from fitting.optimisation._modal import modal_residuals
from tests.helpers import EXAMPLES, LOOP_FIT_OPTIONS


def _modal_problem():
    return fitting.ModalProblem(fitting.table3_targets("analysis", "vacuum"), ["EI"])


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(rtol=-1.0), r"^FitOptions\.rtol = -1\.0: must be > 0$"),
        (dict(lr_tol=0.0), r"^FitOptions\.lr_tol = 0\.0: must be > 0, or None$"),
        (dict(max_steps=0), r"^FitOptions\.max_steps = 0: must be an integer >= 1$"),
        (dict(starts=[]), r"^FitOptions\.starts = \[\]: needs at least one start$"),
        (dict(spread=float("nan")), r"^FitOptions\.spread = nan: must be finite$"),
    ],
)
def test_fit_options_are_checked_as_they_are_made(kw, message):
    """The one rule table (`check_fit_options`) checks the object too, naming its field."""
    with pytest.raises(jslew.InvalidInput, match=message):
        fitting.FitOptions(**kw)


def test_a_keyword_and_the_object_that_disagree_are_one_refusal():
    """Every fit refuses a shortcut that contradicts its `options`, naming both, before
    any work; one that agrees, or a keyword alone, is taken; a misspelt one is Python's
    TypeError."""
    modal = _modal_problem()
    options = fitting.FitOptions(max_steps=50)
    with pytest.raises(jslew.InvalidInput, match=r"^fit_modal: max_steps = 40 and options"):
        fitting.fit_modal(modal, options=options, max_steps=40)
    with pytest.raises(jslew.InvalidInput, match=r"^fit_modal\.options = .*FitOptions"):
        fitting.fit_modal(modal, options=jslew.SolveOptions())
    with pytest.raises(TypeError, match="unexpected keyword argument 'rtoll'"):
        fitting.fit_modal(modal, rtoll=1e-6)
    traces = [jslew.read_trace(EXAMPLES / f) for f in ("air.csv", "vacuum.csv")]
    problem = fitting.Problem(traces, ["C1", "C_v"])
    with pytest.raises(jslew.InvalidInput, match=r"^fit: starts = 3 and options\.starts = 4"):
        fitting.fit(problem, options=fitting.FitOptions(), starts=3)
    comp = fitting.Composite(problem, [], list(problem.free))
    with pytest.raises(jslew.InvalidInput, match=r"^Composite\.fit: lr_tol = None and options"):
        comp.fit(list(problem.free), options=fitting.FitOptions(lr_tol=1e-3), lr_tol=None)


def test_the_modal_fit_by_options_is_the_fit_by_keywords():
    """`fit_modal(options=...)` and the same settings as keywords are one fit, and its
    result keeps what it was made with (the context built once for every fit)."""
    modal = _modal_problem()
    options = fitting.FitOptions(starts=1, max_steps=30, rtol=1e-7)
    by_object = fitting.fit_modal(modal, options=options).result
    by_keywords = fitting.fit_modal(modal, starts=1, max_steps=30, rtol=1e-7).result
    assert by_object.converged and by_keywords.converged
    assert by_object.values == by_keywords.values
    assert by_object.iterations == by_keywords.iterations
    ctx = by_object.context
    assert ctx.fn is modal_residuals and ctx.max_steps == 30 and ctx.batch == 1
    assert ctx.solver.rtol == 1e-7 and ctx.solver.atol == 1e-10  # StepStopped forwards


def _loop_fits(monkeypatch):
    """`close_loop` on the bundled example with every composite fit recorded and
    answered "not converged" (no solve): what options each fit was given."""
    calls = []

    def not_converged(self, free, effects=None, **kw):
        calls.append(kw)
        values = {p.name: 0.1 for p in free}
        return types.SimpleNamespace(converged=False, status="max_steps", values=values)

    monkeypatch.setattr(fitting.Composite, "fit", not_converged)
    traces = [jslew.read_trace(EXAMPLES / f) for f in ("air.csv", "vacuum.csv")]
    return traces, calls


def test_a_baseline_that_does_not_converge_is_a_fit_error(monkeypatch):
    """Issue 34 item 3: the loop's baseline that did not converge was an `InvalidInput`;
    it is a `FitError` (a `JslewError`, so the command line prints one line), and the
    baseline fits ran with the loop's options, the shortcuts applied."""
    traces, calls = _loop_fits(monkeypatch)
    with pytest.raises(fitting.FitError, match=r"^the baseline fit did not converge \(max_"):
        fitting.close_loop(traces, fit_rtol=1e-5, fit_lr_tol=None)
    assert issubclass(fitting.FitError, jslew.JslewError)
    assert len(calls) == 2  # the fit, and again with C1 signed
    expected = dataclasses.replace(_loop.FIT_OPTIONS, rtol=1e-5, lr_tol=None)
    assert all(c["options"] == expected for c in calls)  # None: the decrement test off
    assert _loop.FIT_OPTIONS.lr_tol == LOOP_FIT_OPTIONS["lr_tol"] == 1e-3


def test_the_loop_takes_its_options_as_objects(monkeypatch):
    """`close_loop(fit=..., solve=...)`: the object is used whole; a shortcut that
    contradicts it, or `solve` and `options` that disagree, is refused naming both."""
    traces, calls = _loop_fits(monkeypatch)
    fit = fitting.FitOptions(starts=1, max_steps=20)
    with pytest.raises(fitting.FitError):
        fitting.close_loop(traces, fit=fit, starts=1)  # agreeing: taken
    assert len(calls) == 2 and all(c["options"] == fit for c in calls)
    with pytest.raises(jslew.InvalidInput, match=r"^close_loop: fit_atol = 1e-09 and fit\.atol"):
        fitting.close_loop(traces, fit=fit, fit_atol=1e-9)
    with pytest.raises(jslew.InvalidInput, match=r"^close_loop: solve and options"):
        fitting.close_loop(
            traces, solve=jslew.SolveOptions(rtol=1e-7), options=jslew.SolveOptions()
        )
    with pytest.raises(jslew.InvalidInput, match=r"rtol = 1e-07 and solve\.rtol = 1e-06"):
        fitting.close_loop(traces, solve=jslew.SolveOptions(rtol=1e-6), rtol=1e-7)
    assert len(calls) == 2  # the refusals came before any fit


def _decay(t):
    return np.where(t < 0.3, np.sin(np.pi * t / 0.3), np.exp(0.3 - t) * np.cos(19 * (t - 0.3)))


@pytest.mark.parametrize(
    "channels, why",
    [
        ({"e_o1": _decay(np.arange(0, 1.5, 0.01))}, "free decay too short"),
        ({"e_o1": np.ones(150)}, "signal is constant: there is no decay to find"),
        ({"e_p": np.ones(150)}, r"no gauge channel \(e_o1, e_o2\) fitted"),
    ],
)
def test_an_era_the_diagnostics_cannot_make_is_a_finding_not_an_exception(channels, why):
    """Issue 34 item 3: "free decay too short" was an `InvalidInput` raised and caught
    inside the loop; the diagnostics' ERA now says why it cannot be made."""
    t = np.arange(150) * 0.01
    ef = types.SimpleNamespace(
        measured=types.SimpleNamespace(t=t, channels=channels),
        model=types.SimpleNamespace(channels=channels),
    )
    sentences, reason = _loop._era_shift(ef, 0.01)
    assert sentences == [] and reason is not None
    assert re.fullmatch(why, reason), reason


def test_a_trace_of_a_failed_simulation_is_a_solve_error():
    """A failed solve is a `jslew.SolveError`, also where a trace is asked of it."""
    sim = jslew.Simulation(
        ts=np.zeros(2), outputs={}, states=None, status=np.asarray(1), num_steps=np.asarray(0)
    )
    with pytest.raises(jslew.SolveError, match=r"^simulation failed \(max_steps_reached\)"):
        jslew.Trace.from_simulation(sim, jslew.paper(), slew_deg=30.0)


def test_a_misspelt_solver_setting_is_refused_by_name():
    """`simulate`'s shortcuts are declared once (`SolveShortcuts`): a name that is no
    field is Python's TypeError, before any work."""
    with pytest.raises(TypeError, match="simulate_batch\\(\\) got an unexpected keyword"):
        jslew.simulate_batch(jslew.paper(), np.linspace(0.0, 1.0, 3), r_tol=1e-6)
    with pytest.raises(TypeError, match="simulate\\(\\) got an unexpected keyword"):
        jslew.simulate(jslew.paper(), np.linspace(0.0, 1.0, 3), r_tol=1e-6)

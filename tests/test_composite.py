"""A fit inside the composite model (every candidate effect present, pinned at its
null) is the fit of the smaller model: the same estimate, the same Jacobian."""

import numpy as np

import jslew
from fitting import Composite, FreeParameter, Problem, fit

EXPERIMENTS = tuple(
    jslew.LabExperiment(
        atmosphere=atm, controller="output_feedback", slew_deg=30.0, duration=4.0, rate=20.0
    )
    for atm in ("air", "vacuum")
)


def test_fit_in_composite_equals_fit_of_the_smaller_model():
    truth = jslew.LabTruth(parameters={"C_v": 2e-5}, n_modes=2)
    run = jslew.lab_traces(EXPERIMENTS, truth, noise=jslew.LabNoise(relative=0.005), seed=7)
    free = (FreeParameter("C1"), FreeParameter("C_v", transform="identity", initial=1e-5))
    base = Problem(list(run.traces.values()), free, n_modes=2)
    plain = fit(base, starts=1)
    effects = [jslew.make_effect(n) for n in ("backlash", "coulomb_friction", "added_mass")]
    parameters = [*free, FreeParameter("T_c", initial=0.1), FreeParameter("mu_a", initial=0.3)]
    comp = Composite(base, effects, parameters)
    inside = comp.fit(free, starts=1)
    assert inside.converged and plain.converged
    assert inside.names == plain.names
    for n in plain.names:
        assert abs(inside.values[n] / plain.values[n] - 1) < 1e-6, (n, inside.values, plain.values)
        assert abs(inside.stderr[n] / plain.stderr[n] - 1) < 1e-4, (n, inside.stderr, plain.stderr)
    assert abs(inside.error / plain.error - 1) < 1e-9
    # The vacuum experiment was stacked with the air one: one lockstep group.
    assert len(comp.layout().groups) == 1
    # Freeing an effect parameter (T_c) reuses the same slot count and finds ~0 friction.
    more = comp.fit([*free, FreeParameter("T_c", initial=0.05)], {"coulomb_friction": {}}, starts=1)
    assert more.converged
    assert more.cost <= inside.cost * (1 + 1e-9)
    assert np.isfinite(more.stderr["T_c"])


def test_loop_baseline_stderr_is_the_plain_fits_in_any_coordinates():
    """The loop's baseline (`fitting.loop._loop.BASELINE`: C2 and C_v as identity
    coordinates, inside the loop's composite model, at the loop's fit tolerances) has
    the standard errors, in physical units, of `fitting.fit` with log coordinates on
    the same data: the same estimate, so the same linearisation (se(v) = v se(log v)).
    So does what `close_loop`'s report writes as `stderr_before`."""
    from fitting.loop._loop import (
        BASELINE,
        SOLVE_OPTIONS,
        LoopResult,
        Round,
        _composite_model,
        candidate_specs,
        noise_floor,
    )
    from fitting.reports._loop_report import loop_report, report_markdown

    # `LabTruth.parameters` apply in every atmosphere: C2 goes to the air's truth only
    # (in vacuum it is the preset's 0, as `Problem` holds it there).
    traces = [
        jslew.lab_traces(
            [e],
            jslew.LabTruth(parameters={**c2, "C_v": 2e-5}, n_modes=2),
            noise=jslew.LabNoise(relative=0.005),
            seed=7,
        ).traces[e.name]
        for e, c2 in zip(EXPERIMENTS, ({"C2": 0.5}, {}), strict=True)
    ]
    logs = fit(Problem(traces, ["C1", "C2", "C_v"], n_modes=2), starts=1)
    base = Problem(traces, BASELINE, n_modes=2, options=SOLVE_OPTIONS)
    comp = _composite_model(base, candidate_specs(base.channels, "full"), base.free)
    loop = comp.fit(base.free, starts=1, rtol=1e-6, atol=1e-8, max_steps=60)
    assert logs.converged and loop.converged
    assert [t.kind for t in loop.context.problem.transforms] == ["log", "identity", "identity"]
    for n in ("C1", "C2", "C_v"):
        assert abs(loop.values[n] / logs.values[n] - 1) < 1e-3, (n, loop.values, logs.values)
        # Well determined: C_v to a few per cent, not +- many times its value.
        assert logs.stderr[n] < 0.2 * logs.values[n], (n, logs.stderr)
        assert abs(loop.stderr[n] / logs.stderr[n] - 1) < 0.03, (n, loop.stderr, logs.stderr)
    assert not any("not established" in w for w in loop.warnings), loop.warnings

    res = LoopResult(
        rounds=[Round(0, loop, (), [], [], None, [])],
        selected=(),
        final=loop,
        baseline=loop,
        noise_floor=noise_floor(loop),
        explained=True,
        verdict="",
        vacuum_from_air=None,
        timings={},
        problem_config=loop.context.problem.describe(),
    )
    rep = loop_report(res)
    for n in ("C1", "C2", "C_v"):
        assert abs(rep["stderr_before"][n] / logs.stderr[n] - 1) < 0.03, (n, rep["stderr_before"])
    row = next(x for x in report_markdown(rep).splitlines() if x.startswith("| C_v |"))
    written = float(row.split("|")[2].split("±")[1])  # two significant digits
    assert abs(written / logs.stderr["C_v"] - 1) < 0.06, (row, logs.stderr)

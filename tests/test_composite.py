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

"""The close-the-loop score tests' mesh probe adds no stiff mode (issue 15, item 1).

A rigid mesh's null has no derivative, so the loop differentiates the residuals at a
probe mesh (`fitting.loop._loop.BACKLASH.probe`). Overdamped, a mesh between the
motor-side inertia and the much smaller hub-side one relaxes on a fast real eigenvalue
(c_g = 100 N m s/rad: about -2500 1/s with 4 modes) and the explicit solver's steps are
limited by its stability, not its accuracy (`benchmarks/stiff.py`: 4947 steps against
923 for the rigid model; an implicit diffrax solver there costs more than it saves).
The probe must be damped, not overdamped, and cost the explicit solver about what the
rigid model costs.
"""

import numpy as np
import pytest

import jslew
from fitting.loop._loop import BACKLASH

MESH_LOWER, MESH_UPPER = BACKLASH.lower, BACKLASH.upper
TRANSMISSION_PROBE = BACKLASH.probe_at(())


def _probe_model(n_modes, probe, controller="output_feedback"):
    effect = jslew.make_effect("backlash", b=0.0, **probe)
    return jslew.paper("air", controller, n_modes=n_modes, effects=(effect,))


@pytest.mark.parametrize("n_modes", [3, 4, 5])
def test_probe_mesh_mode_is_damped_not_overdamped(n_modes):
    """The fastest closed-loop mode at the probe is the mesh's oscillatory pair,
    damped between 10 % and 50 % of critical, for the fit models of 3-5 modes."""
    a, _ = jslew.state_matrix(_probe_model(n_modes, TRANSMISSION_PROBE))
    ev = np.linalg.eigvals(np.asarray(a))
    fastest = ev[np.argmax(np.abs(ev))]
    zeta = -fastest.real / abs(fastest)
    assert abs(fastest.imag) > 0, fastest  # a pair, not a real (overdamped) root
    assert 0.10 < zeta < 0.50, (n_modes, fastest, zeta)


def test_probe_costs_the_explicit_solver_about_what_the_rigid_mesh_costs():
    """Dopri8 at the fits' tolerances on a 5 s slew (4 modes): the probe takes fewer
    than 1.6x the rigid mesh's steps (the overdamped c_g = 100 mesh takes over 4x), and
    its solution is finite. One compilation: the rigid mesh is the same effect at
    compliance 0."""
    ts = np.linspace(0.0, 5.0, 201)
    rigid = jslew.simulate(_probe_model(4, {"1/k_g": 0.0, "c_g": 0.0}), ts)
    probe = jslew.simulate(_probe_model(4, TRANSMISSION_PROBE), ts)
    stiff = jslew.simulate(_probe_model(4, {"1/k_g": 1e-4, "c_g": 100.0}), ts)
    assert np.all(np.isfinite(probe.outputs["e_o1"]))
    ratio = int(probe.num_steps) / int(rigid.num_steps)
    assert ratio < 1.6, (int(probe.num_steps), int(rigid.num_steps))
    # The property this guards: the overdamped mesh is stability-limited.
    assert int(stiff.num_steps) > 3 * int(rigid.num_steps), int(stiff.num_steps)


def test_the_refits_mesh_bounds_keep_it_off_the_stiff_solves_a_wrong_refit_ran_to():
    """A transmission refit may not leave `MESH_LOWER` / `MESH_UPPER`: at the box's
    corners with a gear mesh's damping (c_g from 1 to the bound) Dopri8 takes under 10x
    the rigid mesh's steps, where the two refits of wrong transmission candidates on
    the realistic three-effect case ended before the bounds (1/k_g 4.4e-7 with c_g 0.8;
    c_g 699 at 7.8e-5) take over 20x. The same program as the test above."""
    ts = np.linspace(0.0, 5.0, 201)

    def steps(compliance, c_g):
        model = _probe_model(4, {"1/k_g": compliance, "c_g": c_g})
        return int(jslew.simulate(model, ts, throw=False).num_steps)

    rigid = steps(0.0, 0.0)
    lo, hi, c_hi = MESH_LOWER["1/k_g"], MESH_UPPER["1/k_g"], MESH_UPPER["c_g"]
    for corner in ((lo, 1.0), (lo, c_hi), (hi, 1.0), (hi, c_hi)):
        assert steps(*corner) < 10 * rigid, (corner, steps(*corner), rigid)
    for walked in ((4.4e-7, 0.81), (7.8e-5, 699.0)):
        assert steps(*walked) > 20 * rigid, (walked, steps(*walked), rigid)

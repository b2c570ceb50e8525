"""`jslew.Trace.from_simulation` (the io layer's; `Simulation` is the solve layer's, below
it): a successful simulation as a section 8 trace of its model (a failed one is refused
by its status: tests/test_fit_options.py). A simulation made by hand: the conversion,
not the solve, is under test."""

import jax.numpy as jnp
import numpy as np

import jslew
from jslew.solve._status import OK


def _simulation(status):
    ts = jnp.linspace(0.0, 0.2, 5)
    outputs = {"e_p": jnp.sin(ts), "e_o1": jnp.cos(ts), "e_a": 2.0 * ts}
    return jslew.Simulation(
        ts=ts, outputs=outputs, states=None, status=jnp.asarray(status), num_steps=jnp.asarray(7)
    )


def test_a_simulation_becomes_a_trace_of_its_model():
    model = jslew.paper("air", "torque_shaping", n_modes=1)
    sim = _simulation(OK)
    tr = jslew.Trace.from_simulation(sim, model, slew_deg=20.0, channels=("e_a", "e_p"))
    assert tr.channel_names == ("e_p", "e_a")  # CHANNELS order, the channels asked for
    np.testing.assert_array_equal(tr.t, np.asarray(sim.ts))
    np.testing.assert_array_equal(tr.channels["e_p"], np.asarray(sim.outputs["e_p"]))
    assert (tr.atmosphere, tr.controller, tr.slew_deg) == ("air", "torque_shaping", 20.0)
    whole = jslew.Trace.from_simulation(sim, model, slew_deg=20.0, meta={"source": "x"})
    assert whole.channel_names == ("e_p", "e_o1", "e_a") and whole.meta == {"source": "x"}

"""Shared problems and compiled functions for the tests (few jit compilations)."""

from __future__ import annotations

import functools
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jslew

TS_SHORT = np.linspace(0.0, 6.0, 61)  # 6 s at 10 Hz

#: The bundled example's records and truth (`jslew/examples/`).
EXAMPLES = Path(jslew.__file__).parent / "examples"


def _loop_fit_options() -> dict:
    from fitting.loop._loop import FIT_OPTIONS

    return dict(
        rtol=FIT_OPTIONS.rtol,
        atol=FIT_OPTIONS.atol,
        lr_tol=FIT_OPTIONS.lr_tol,
        max_steps=FIT_OPTIONS.max_steps,
    )


#: The options of every fit `fitting.close_loop` makes (its default `FIT_OPTIONS`'
#: `rtol`, `atol`, `lr_tol`, `max_steps`), for tests of the loop's parts: their fits
#: are the loop's, and share its compiled programs (the solver's options are static).
LOOP_FIT_OPTIONS = _loop_fit_options()


def model(atmosphere="air", controller="output_feedback", n_modes=3, drag="full"):
    """The paper's model, built once per argument set. Concrete whoever calls first:
    a call inside a traced function (a test's `jit`-ed lambda) would otherwise cache
    that trace's tracers, and the next test to call it would leak them."""
    return _model(atmosphere, controller, n_modes, drag)


@functools.cache
def _model(atmosphere, controller, n_modes, drag):
    with jax.ensure_compile_time_eval():
        return jslew.paper(atmosphere, controller, n_modes=n_modes, drag=drag)


@eqx.filter_jit
def _sim(m, ts, rtol, atol):
    return jslew.simulate(m, ts, rtol=rtol, atol=atol, throw=False)


def sim(m, ts, rtol=1e-8, atol=1e-10):
    """`jslew.simulate` compiled once per model structure and trace length (the
    tolerances are traced, so changing them does not recompile)."""
    return _sim(m, jnp.asarray(ts), jnp.asarray(rtol), jnp.asarray(atol))


def fd_eps(x: float) -> float:
    return float(np.sqrt(np.finfo(float).eps) * max(abs(x), 1e-3))

"""The CLI's compiled programs are held by JAX's persistent compilation cache
(`jslew.solve._compile`): they carry no host callback, and a second process loads them."""

import os
import re
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import fitting
import jslew
from fitting.optimisation._layout import row_scale, score_residuals
from fitting.optimisation._optimise import make_solver, multistart, no_pin
from jslew.solve._compile import host_checks
from jslew.solve._solve import _simulate

CALLBACK = re.compile(r"custom_call @\w*callback")


def tiny_problem(n=7, offset=0.0, **problem_kw):
    """A fit of C1 to an air record of `n` samples over 0.6 s (1 mode by default)."""
    t = np.linspace(0.0, 0.6, n)
    trace = jslew.Trace(
        t=t,
        channels={"e_p": np.sin(t) + offset, "e_a": np.cos(t)},
        atmosphere="air",
        controller="output_feedback",
        slew_deg=30.0,
    )
    return fitting.Problem(
        [fitting.Experiment(trace, atmosphere="air")],
        [fitting.FreeParameter("C1", initial=2.0)],
        **{"n_modes": 1, **problem_kw},
    )


def test_the_fit_and_simulate_lower_without_host_callbacks_under_host_checks():
    def check(message):  # a new message is a new trace (it is a static argument)
        return jax.jit(lambda x: eqx.error_if(x, x < 0, message)).lower(1.0).as_text()

    assert CALLBACK.search(check("x < 0 (outside host_checks)"))
    with host_checks():
        assert not CALLBACK.search(check("x < 0 (inside host_checks)"))

    # 7 samples: a shape no other test traces. JAX's in-memory tracing cache does not
    # know equinox's mode: a check traced outside the block with the same shapes and
    # message would come back with its callback.
    t = np.linspace(0.0, 0.6, 7)
    problem = tiny_problem()
    u0s = np.atleast_2d(problem.coordinates(problem.initial))
    solver = make_solver("levenberg_marquardt")
    f = jnp.asarray
    with host_checks():
        fit = multistart.lower(
            score_residuals, row_scale, solver, u0s, np.zeros(1), no_pin(1), problem.layout(), 100
        ).as_text()
        # `jslew.simulate`'s solve: diffrax checks `SaveAt(ts)` there.
        sim_args = (jslew.paper("vacuum"), f(t), f(30.0), f(1e-8), f(1e-10), None, 1000)
        sim = _simulate.lower(*sim_args, None, f(1e6), None, None).as_text()
    assert "stablehlo.while" in fit and "stablehlo.while" in sim
    assert not CALLBACK.search(fit) and not CALLBACK.search(sim)


# A fresh process: the command, counting JAX's persistent-cache hits.
RUN = """
import sys
from jax._src import monitoring
hits = []
monitoring.register_event_listener(
    lambda event, **kw: hits.append(event) if event.endswith("/cache_hits") else None
)
import jslew.cli._main
code = jslew.cli._main.main(sys.argv[1:])
print(f"cache hits: {len(hits)}", file=sys.stderr)
sys.exit(code)
"""


def test_a_second_process_loads_the_simulation_from_the_cache(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "JSLEW_NO_CACHE"}
    env["JSLEW_CACHE_DIR"] = str(tmp_path / "cache")

    def run(name):
        out = tmp_path / name
        argv = ["simulate", "--t-end", "1", "--rate", "10", "--out", str(out)]
        p = subprocess.run(
            [sys.executable, "-c", RUN, *argv], env=env, capture_output=True, text=True
        )
        assert p.returncode == 0, p.stderr
        hits = int(re.search(r"cache hits: (\d+)", p.stderr).group(1))
        return hits, sorted(os.listdir(tmp_path / "cache")), jslew.read_trace(out)

    hits1, files1, first = run("first.csv")
    assert hits1 == 0 and any(f.startswith("jit__simulate-") for f in files1)
    hits2, files2, second = run("second.csv")
    assert hits2 >= 1 and files2 == files1  # loaded, nothing compiled anew
    for c in first.channels:
        np.testing.assert_array_equal(second.channels[c], first.channels[c])

"""The CLI's cache of programs keyed by what they are traced from
(`jslew.solve._executables`): a hit runs the program the miss compiled without tracing
it; anything that changes the trace changes the key; what the key cannot state is not
cached; a damaged entry is a miss; a fresh process loads the fit and gets the same fit."""

import json
import os
import re
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
from test_compile_cache import tiny_problem

import fitting
import jslew
from fitting.optimisation._layout import row_scale, score_residuals
from jslew.solve import _executables as programs
from jslew.solve._compile import filter_jit

TRACES = []


def _scaled(x, factor, *, power=1):
    TRACES.append(1)  # runs once per trace
    return {"y": jnp.sin(x) * factor**power, "n": x.shape[0]}


scaled = filter_jit(_scaled)


@pytest.fixture
def keyable(monkeypatch):
    """This module's functions keyable, as if it were one of the packages whose source
    is in the key."""
    monkeypatch.setattr(programs, "_CODE", (*programs._CODE, __name__.split(".")[0]))


@pytest.fixture
def cache(tmp_path, monkeypatch, keyable):
    """The cache on, in `tmp_path`."""
    monkeypatch.setattr(programs, "_memory", {})
    programs.use_executable_cache(tmp_path / "programs")
    yield tmp_path / "programs"
    programs.use_executable_cache(None)


def _entries(folder):
    return sorted(p.name for p in folder.iterdir() if p.suffix == ".program")


def test_a_hit_runs_the_compiled_program_without_tracing(cache):
    x = np.linspace(0.0, 1.0, 5)
    TRACES.clear()
    first = scaled(x, 2.0)
    assert len(TRACES) == 1 and len(_entries(cache)) == 1
    assert first["n"] == 5  # a static output comes back with the program
    np.testing.assert_allclose(first["y"], 2 * np.sin(x), rtol=1e-15)

    programs._memory.clear()  # as a new process: the entry is read from the folder
    other = x[::-1].copy()  # new values, same shape: the same program
    again = scaled(other, 2.0)
    assert len(TRACES) == 1 and again["n"] == 5
    assert again["y"].dtype == np.float64
    np.testing.assert_allclose(again["y"], 2 * np.sin(other), rtol=1e-15)


@pytest.mark.parametrize(
    "change",
    [
        lambda x: ((x[:4], 2.0), {}),  # another shape
        lambda x: ((x.astype(np.float32), 2.0), {}),  # another dtype
        lambda x: ((x, 2.5), {}),  # a static value
        lambda x: ((x, 2), {}),  # a static of another type
        lambda x: ((x, 2.0), {"power": 2}),  # a keyword
        lambda x: ((jnp.asarray(x), jnp.asarray(2.0)), {}),  # a static made an array
    ],
)
def test_what_changes_the_trace_changes_the_key(change, keyable):
    x = np.linspace(0.0, 1.0, 5)
    base = programs._key(_scaled, (x, 2.0), {})
    args, kwargs = change(x)
    assert programs._key(_scaled, args, kwargs) != base
    assert programs._key(_scaled, (x + 1.0, 2.0), {}) == base  # values are inputs


def test_the_key_states_the_fit_and_its_settings():
    """The layout of a fit is keyed, and its static settings (modes, tolerances, the
    solver's step limit) and the data's length are in the key, the data's values not."""

    def key(n_modes=1, rtol=1e-8, n=7, offset=0.0, max_steps=100):
        problem = tiny_problem(n, offset, n_modes=n_modes, rtol=rtol)
        u0s = np.atleast_2d(problem.coordinates(problem.initial))
        solver = fitting.optimisation._optimise.make_solver("levenberg_marquardt")
        pin = fitting.optimisation._optimise.no_pin(1)
        args = (score_residuals, row_scale, solver, u0s, np.zeros(1), pin, problem.layout())
        fun = fitting.optimisation._optimise.multistart.__wrapped__  # what filter_jit keys
        return programs._key(fun, (*args, max_steps), {})

    base = key()
    assert key(offset=0.01) == base
    for changed in (key(n_modes=2), key(rtol=1e-9), key(n=8), key(max_steps=101)):
        assert changed != base


def test_what_the_key_cannot_state_is_not_cached(cache):
    x = np.linspace(0.0, 1.0, 3)

    class Factor(float):  # a type the key does not know
        pass

    out = scaled(x, Factor(2.0))  # traced and run by equinox.filter_jit as before
    assert out["n"] == 3 and _entries(cache) == []
    np.testing.assert_allclose(out["y"], 2 * np.sin(x), rtol=1e-15)
    with pytest.raises(programs._Refused):
        programs._key(_scaled, (x, object()), {})
    with pytest.raises(programs._Refused):  # a function of a module outside the key
        programs._key(json.dumps, (), {})


def test_a_damaged_entry_is_a_miss_and_is_written_again(cache):
    x = np.linspace(0.0, 1.0, 6)
    TRACES.clear()
    scaled(x, 2.0)
    (name,) = _entries(cache)
    whole = (cache / name).read_bytes()
    (cache / name).write_bytes(whole[: len(whole) // 2])  # a truncated write
    programs._memory.clear()
    out = scaled(x, 2.0)
    assert len(TRACES) == 2  # traced again
    np.testing.assert_allclose(out["y"], 2 * np.sin(x), rtol=1e-15)
    assert _entries(cache) == [name]  # written again whole: it loads
    assert not [p for p in cache.iterdir() if p.name.startswith(".tmp-")]
    programs._memory.clear()
    np.testing.assert_array_equal(scaled(x, 2.0)["y"], out["y"])
    assert len(TRACES) == 2


# A fresh process: the command, counting the programs it loads and compiles.
RUN = """
import sys
from jax import monitoring
from jslew.solve import _executables as programs
events = []
monitoring.register_event_listener(lambda event, **kw: events.append(event))
import jslew.cli._main
code = jslew.cli._main.main(sys.argv[1:])
print(
    f"loaded {events.count(programs.LOADED)} compiled {events.count(programs.COMPILED)} "
    f"refused {events.count(programs.REFUSED)}",
    file=sys.stderr,
)
sys.exit(code)
"""


def test_a_second_fit_process_loads_its_program_and_fits_the_same(tmp_path):
    """Two `jslew fit` processes on one cache: the second loads the fit's program (no
    tracing, no compile: JAX's LAPACK kernels, which lineax's QR calls, are made ready
    for a program that was never lowered in that process) and reports the same fit."""
    t = np.linspace(0.0, 1.0, 21)
    sim = jslew.simulate(jslew.paper("vacuum", n_modes=1), t)
    rng = np.random.default_rng(0)
    channels = {c: np.asarray(sim.outputs[c]) for c in ("e_p", "e_a")}
    channels = {c: y + 0.01 * np.std(y) * rng.standard_normal(y.shape) for c, y in channels.items()}
    path = tmp_path / "vacuum.csv"
    jslew.write_trace(
        path,
        jslew.Trace(
            t=t, channels=channels, atmosphere="vacuum", controller="output_feedback", slew_deg=30
        ),
    )
    env = {k: v for k, v in os.environ.items() if k != "JSLEW_NO_CACHE"}
    env["JSLEW_CACHE_DIR"] = str(tmp_path / "cache")

    def run(name):
        out = tmp_path / name
        argv = ["fit", "--vacuum", str(path), "--modes", "1", "--starts", "1"]
        argv += ["--initial", "C_v=1e-5", "--json", str(out)]
        p = subprocess.run(
            [sys.executable, "-c", RUN, *argv], env=env, capture_output=True, text=True
        )
        assert p.returncode == 0, p.stderr
        counts = re.search(r"loaded (\d+) compiled (\d+) refused (\d+)", p.stderr).groups()
        files = sorted(os.listdir(tmp_path / "cache" / "programs"))
        return tuple(map(int, counts)), files, json.loads(out.read_text())

    (loaded, compiled, refused), files, first = run("first.json")
    assert loaded == 0 and compiled >= 1 and refused == 0 and len(files) == compiled
    (loaded, compiled, refused), again, second = run("second.json")
    assert (loaded, compiled, refused) == (len(files), 0, 0) and again == files
    assert second == first  # the same fit, to the last digit

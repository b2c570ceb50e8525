"""Issue 35: a command's start-up. `jslew --help` and `jslew COMMAND --help` build the
parsers from the standard library and the model's names alone, and `import jslew` /
`import fitting` load their public names on first use: none of them imports JAX (a
fresh interpreter each, since this test process has JAX loaded already)."""

from __future__ import annotations

import json
import subprocess
import sys

#: What a parser must not load: JAX and what stands on it, the model, plotting, Dask,
#: the lab-file readers, the loop.
HEAVY = ("jax", "equinox", "diffrax", "matplotlib", "distributed", "h5py", "nptdms",
         "scipy", "pandas", "jslew.model._model", "fitting.loop._loop")  # fmt: skip

PROBE = r"""
import contextlib, io, json, sys
from jslew.cli._main import build_parser, main
helps = {}
commands = [None] + list(build_parser()._subparsers._group_actions[0].choices)
for command in commands:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main(["--help"] if command is None else [command, "--help"])
        except SystemExit as e:
            helps[str(command)] = (e.code, len(out.getvalue()))
print(json.dumps({"helps": helps, "modules": sorted(sys.modules)}))
"""


def _fresh(code: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_help_of_every_command_loads_no_jax():
    seen = _fresh(PROBE)
    helps = seen["helps"]
    assert {"None", "simulate", "era", "sweep", "import", "fit", "closeloop"} <= set(helps)
    assert all(code == 0 and size > 100 for code, size in helps.values()), helps
    loaded = [m for m in HEAVY if m in seen["modules"]]
    assert not loaded, f"--help imported {loaded}"


def test_importing_the_packages_loads_no_jax_and_turns_on_float64():
    seen = _fresh(
        "import json, sys; import jslew, fitting; before = sorted(sys.modules);"
        "import jax.numpy as jnp; x = jnp.zeros(1);"
        "print(json.dumps({'modules': before, 'dtype': str(x.dtype),"
        " 'names': len(dir(jslew)), 'simulate': callable(jslew.simulate)}))"
    )
    assert not [m for m in HEAVY if m in seen["modules"]]
    assert seen["dtype"] == "float64"  # jax imported after jslew: x64 still on
    assert seen["simulate"] and seen["names"] > 100

"""The CLI's check mode (`jslew.solve._host_checks`): the `jslew` command asks equinox
through its documented `EQX_ON_ERROR` variable, read when equinox is imported; only a
process that imported equinox before uses the fallback on equinox's module."""

import os
import re
import subprocess
import sys

import equinox as eqx
import jax
import pytest

from jslew.solve import _host_checks
from jslew.solve._host_checks import check_mode, host_checks

CALLBACK = re.compile(r"custom_call @\w*callback")

# A fresh interpreter: the command's start-up (`_run`, with the cache on) and its work
# (here a check lowered and its mode read) inside, as `jslew` runs a command; the
# fallback on equinox's module must not be taken.
RUN = """
import argparse, os, re, sys
from jslew.cli import _main
from jslew.solve import _host_checks

def refused():
    raise AssertionError("the fallback on equinox's module was taken")

_host_checks._equinox_module = refused

def work(args):
    import equinox as eqx
    import jax
    from jslew.solve._executables import _trace_settings
    text = jax.jit(lambda x: eqx.error_if(x, x < 0, "x < 0")).lower(1.0).as_text()
    assert not re.search(r"custom_call @\\w*callback", text), "a host callback"
    assert _trace_settings().endswith("eqx=nan"), _trace_settings()
    return 0

args = argparse.Namespace(no_cache=False, command="check", func=work)
assert "equinox" not in sys.modules
code = _main._run(args)
print("env after:", os.environ.get("EQX_ON_ERROR", "unset"))
print("mode after:", _host_checks.check_mode())
sys.exit(code)
"""


@pytest.mark.parametrize("user", [None, "raise"], ids=["unset", "user-set"])
def test_the_command_sets_equinoxs_variable_before_equinox_loads(tmp_path, user):
    env = {k: v for k, v in os.environ.items() if k not in ("JSLEW_NO_CACHE", "EQX_ON_ERROR")}
    env["JSLEW_CACHE_DIR"] = str(tmp_path / "cache")
    if user is not None:
        env["EQX_ON_ERROR"] = user
    p = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    # The user's environment as it was, for any process started after the command.
    assert f"env after: {user or 'unset'}" in p.stdout
    # equinox, imported inside the command, raises again after it (a program calling
    # `jslew.cli.main` before its own JAX work once got NaN for its failed checks).
    assert f"mode after: {user or 'raise'}" in p.stdout


def test_a_process_with_equinox_loaded_switches_for_the_block_only():
    assert "equinox" in sys.modules
    before = check_mode()
    assert before == "raise", "the suite runs in equinox's default mode"

    def lowered(message):  # a new message is a new trace (a static argument)
        return jax.jit(lambda x: eqx.error_if(x, x < 0, message)).lower(1.0).as_text()

    with host_checks():
        assert check_mode() == _host_checks.HOST_MODE
        assert os.environ.get("EQX_ON_ERROR") is None  # the variable is too late here
        assert not CALLBACK.search(lowered("x < 0 (test_host_checks, inside)"))
    assert check_mode() == before
    assert CALLBACK.search(lowered("x < 0 (test_host_checks, after)"))

"""How equinox's runtime checks compile in the CLI's programs: `host_checks`.

JAX's persistent compilation cache does not keep a program that calls back to the host,
and a traced `equinox.error_if` is such a callback. The CLI's programs need none: every
check they make is also made on the host or returned as a status
(`jslew.solve._compile`). So the CLI traces them under equinox's `EQX_ON_ERROR=nan`
mode: a failed check gives NaN (and so a failed status), without a callback.

equinox's documented switch is the environment variable `EQX_ON_ERROR`, read once, when
equinox is imported. The `jslew` command imports no equinox before its command runs
(`jslew.cli._main`; tests/test_startup.py), so there `host_checks` sets the variable
and equinox, imported in the block, reads it (after the block its mode is set back to
what the environment gives, so that a program calling `jslew.cli.main` keeps
equinox's errors for its own work). A process that imported equinox before
(the test suite, a benchmark, a program that calls `jslew.cli.main` after its own JAX
work) has its mode fixed already: for it alone, the block sets equinox's module copy of
the mode (`equinox._errors.EQX_ON_ERROR`, which `error_if` reads at trace time; equinox
is pinned in pyproject.toml) and restores it after. This fallback is the one place
jslew writes another package's private state.

The standard library only: the command line enters the block before JAX loads.
"""

from __future__ import annotations

import contextlib
import os
import sys

#: equinox's environment variable for how a failed runtime check is handled.
VARIABLE = "EQX_ON_ERROR"

#: The mode the CLI's programs are traced in: a failed check returns NaN.
HOST_MODE = "nan"


@contextlib.contextmanager
def host_checks():
    """Within this block, `equinox.error_if` traces as under `EQX_ON_ERROR=nan`, so that
    the programs traced here can be held by the persistent compilation cache. For
    callers whose programs' every check is also made on the host or returned as a
    status (the CLI's): their errors are raised there, with the same messages.

    - equinox not imported yet (the `jslew` command): `EQX_ON_ERROR=nan` in the
      environment for the block, restored after; equinox imported in the block keeps
      the mode it read only for the block: after it, its module copy is set back to
      what the environment gives (the one fallback, as below).
    - equinox imported already: its module copy of the mode is set for the block and
      restored after (module docstring). JAX's in-memory tracing cache does not know
      the mode: a program (or a check) traced before the block with the same shapes
      comes back from it with its callback (and is not cached on disk), and one traced
      in the block comes back without, after it, in the same process.
    """
    switch = _environment if "equinox" not in sys.modules else _equinox_module
    with switch():
        yield


@contextlib.contextmanager
def _environment():
    """equinox's public switch: `EQX_ON_ERROR` for the block, for an equinox imported in
    it; the variable as it was after (a process started later inherits the user's)."""
    before = os.environ.get(VARIABLE)
    os.environ[VARIABLE] = HOST_MODE
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(VARIABLE, None)
        else:
            os.environ[VARIABLE] = before
        # An equinox imported in the block read the CLI's mode, and would keep it for
        # the rest of the process: a program that calls `jslew.cli.main` and then does
        # its own JAX work would get NaN where equinox raises. Its mode goes back to
        # what the process's environment gives (equinox's default "raise" where unset).
        errors = _equinox_errors() if "equinox" in sys.modules else None
        if errors is not None:
            errors.EQX_ON_ERROR = before if before is not None else "raise"


@contextlib.contextmanager
def _equinox_module():
    """The fallback for an equinox imported already: its module copy of the mode for the
    block (module docstring)."""
    errors = _equinox_errors()
    if errors is None:  # another equinox: nothing to switch, the programs stay uncached
        yield
        return
    before = errors.EQX_ON_ERROR
    errors.EQX_ON_ERROR = HOST_MODE
    try:
        yield
    finally:
        errors.EQX_ON_ERROR = before


def check_mode() -> str:
    """The mode equinox's checks trace in now (`"raise"`, `"nan"`, ...), for the program
    cache's key (`jslew.solve._executables`); `"unknown"` where equinox is not imported
    or keeps it elsewhere. Read from equinox's module: equinox has no public getter."""
    if "equinox" not in sys.modules:
        return "unknown"
    errors = _equinox_errors()
    return errors.EQX_ON_ERROR if errors is not None else "unknown"


def _equinox_errors():
    """equinox's module that holds the mode `error_if` reads, or None (another equinox)."""
    from equinox import _errors

    return _errors if isinstance(getattr(_errors, "EQX_ON_ERROR", None), str) else None

"""How jslew's and fitting's programs are compiled: `filter_jit` and the CLI's cache.

Every program compiled from the host gets `COMPILER_OPTIONS`
(`jslew.solve._compiler_options`, which the CLI also sets for its whole process).

The CLI keeps its compiled programs on disk, in JAX's persistent compilation cache
(`use_persistent_cache`, folder `cache_dir()`), so that a command compiles once per
machine rather than once per run. JAX does not cache a program that calls back to the
host, and a traced `equinox.error_if` is such a callback. The CLI's programs carry none:

- `jslew.simulate` raises a failed solve's message on the host, from its status;
- the solves and fits run with `throw=False` (diffrax, optimistix): their outcome is
  a status (`jslew.Status`, the fits' `converged` and `FitError`);
- what is left is diffrax's check on `SaveAt(ts)`, which the host has already made
  (`jslew.simulate` checks `ts`; a `Trace`'s times are strictly increasing and a fit's
  window starts at t >= 0; the sweeps', lab's and Table 3's grids are made from
  checked settings). The CLI traces its programs under `host_checks()`
  (`jslew.solve._host_checks`), where such a check compiles as under `EQX_ON_ERROR=nan`
  (a failed check gives NaN, and so a failed status), without a callback.

The options and the check mode are defined in the modules below this one, because the
program cache (`jslew.solve._executables`, which this module calls) keys by both; they
are named here too, beside the cache, as the one set-up the CLI, the suite and the
benchmarks take.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from ._compiler_options import COMPILER_OPTIONS, set_process_flags
from ._host_checks import host_checks

__all__ = [
    "CACHE_MIN_COMPILE_SECS",
    "COMPILER_OPTIONS",
    "cache_dir",
    "filter_jit",
    "host_checks",
    "set_process_flags",
    "use_persistent_cache",
]


def filter_jit(fun):
    """`equinox.filter_jit(fun)` with `COMPILER_OPTIONS`, for the functions the
    project calls from the host only (fits, lab traces, sweep chunks): JAX refuses
    compiler options on a jit nested in another trace, so `jslew.simulate` and the
    other functions users may call inside their own `jax.jit` keep plain
    `equinox.filter_jit`. The CLI sets the option process-wide (`jslew.cli._main`).

    Where the CLI's cache is on (`use_persistent_cache`), a call is first looked up by
    what it is traced from (`jslew.solve._executables`): a hit skips the tracing too."""
    import equinox as eqx

    from ._executables import cached_call

    jitted = eqx.filter_jit(fun, compiler_options=COMPILER_OPTIONS)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        return cached_call(fun, jitted, args, kwargs)

    call.lower = jitted.lower  # equinox's ahead-of-time lowering, uncached
    return call


#: The smallest compile time, s, of a program the CLI writes to the persistent cache:
#: its solves and fits (0.3-3 s each) are kept, the many small programs of eager JAX
#: operations (milliseconds; reading them back costs about as much) are not.
CACHE_MIN_COMPILE_SECS = 0.2


def cache_dir() -> Path:
    """The CLI's compilation cache folder: `$JSLEW_CACHE_DIR`, else
    `$XDG_CACHE_HOME/jslew/xla`, else `~/.cache/jslew/xla`."""
    if os.environ.get("JSLEW_CACHE_DIR"):
        return Path(os.environ["JSLEW_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jslew" / "xla"


def use_persistent_cache(folder: str | os.PathLike) -> None:
    """Keep this process's compiled programs in JAX's persistent compilation cache in
    `folder` (made, readable by its owner only: a cache entry is code this process runs)
    and load them from there. Call it before JAX compiles anything: JAX decides once per
    process whether it uses the cache. The cache key is JAX's: the program, the JAX
    version, the backend and its compile options, `XLA_FLAGS` included
    (`jax._src.cache_key`). A folder that cannot be made is an `OSError`.

    The host-called programs (`filter_jit`: the fits, the lab's traces) are kept as well
    in `folder/programs`, keyed by what they are traced from
    (`jslew.solve._executables`), so that a hit needs no tracing either."""
    import jax

    from ._executables import use_executable_cache

    folder = Path(folder)
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    use_executable_cache(folder / "programs")
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_SECS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

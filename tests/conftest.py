import os
import sys

import jax

from jslew.solve._compile import set_process_flags

jax.config.update("jax_enable_x64", True)
# The compiler options of the CLI and the fits for every program of the suite (about
# half the XLA compile time; `jslew.solve._compile`).
set_process_flags()
# The CLI's compilation cache stays off for the suite (`jslew.solve._compile`): no test may
# depend on what an earlier run left there. tests/test_compile_cache.py asks for its own.
os.environ["JSLEW_NO_CACHE"] = "1"

# A loop's refits run ahead on threads by default (`fitting.loop._ahead`), as many as
# the process may use CPUs. The suite's two xdist workers already keep both cores busy:
# there a refit run ahead only competes with the other worker, and one started and then
# passed over is CPU lost. So the suite's loops (the CLI's too) default to one worker;
# tests/test_run_ahead.py tests the threads, and asks for them by number.
import fitting.loop._loop as _loop  # noqa: E402

_loop.default_workers = lambda: 1

# Let tests import the benchmarks' independent numpy model.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def pytest_collection_modifyitems(config, items):
    """The long close-the-loop cases first, the bundled example's (the longest) at their
    head, the rest in file order. The two xdist workers (`pyproject.toml`) schedule by
    work stealing: each starts on half the list, and a worker that runs out takes half
    of the other's queue, so the long cases end up spread over both instead of one
    worker running them alone at the end (as under `--dist load`, in a 40-minute run
    whose workers used 55 and 10 minutes of CPU)."""
    items.sort(
        key=lambda item: (
            item.get_closest_marker("slow") is None,
            "test_example.py" not in item.nodeid,
        )
    )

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

# Let tests import the benchmarks' independent numpy model.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def pytest_collection_modifyitems(config, items):
    """The long close-the-loop cases first (stable otherwise), so that the two xdist
    workers (`pyproject.toml`) start them at once and finish together instead of one
    running the longest case alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)

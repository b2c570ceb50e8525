import os
import sys

import jax

jax.config.update("jax_enable_x64", True)

# Let tests import the benchmarks' independent numpy model.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

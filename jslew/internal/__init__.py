"""jslew's API for its sibling packages (`fitting`), as `optimistix.internal` is
optimistix's: the pieces of jslew's machinery that a package built on jslew needs
but a user of the simulator does not.

This module is documented and kept; jslew's underscored modules are not. A sibling
package imports from jslew only `jslew` (the public API) and `jslew.internal`
(tests/test_layering.py checks it). Nothing here is re-exported from `jslew`.

- Files: `atomic_path`, `atomic_paths` (write a file, or a set of files together,
  whole or not at all), `check_folder_target` (the rules a report folder must pass
  before any work starts), `save_figure`, `write_text` (atomic writes of a figure and
  of text).
- Compilation: `filter_jit` (`equinox.filter_jit` with jslew's compiler options,
  for functions called from the host only: fits, lab traces, sweep chunks).
- Parameters: `parameter_checks` (the model's parameter rules as a boolean vector,
  traceable: a solve's invalid-parameter status); `PAST_TIP` (the farthest station
  of a point mass or spring, as a fraction of the span: a fit's bound).
- Solving: `lockstep` (the lockstep engine of `jslew.simulate_batch`: a batch of
  members as one ODE, with their forward sensitivities on request) and its result
  `Lockstep`; `linearise_leaves` (a function's output leaves with their derivatives,
  and which depend on its input at all); `solve_options` (a function's
  `jslew.SolveOptions` from its `options=` and its keyword shortcuts, one refusal where
  they disagree).
- The command line: `add_mapping_options`, `check_outputs`, `finite_float`,
  `read_input` (the options and output checks shared by every `jslew` sub-command;
  a sibling package adds its sub-commands through the entry-point group
  `jslew.commands`, each entry point a `register(subparsers)` function).
"""

from ..cli._common import (
    add_mapping_options as add_mapping_options,
    check_outputs as check_outputs,
    finite_float as finite_float,
    read_input as read_input,
)
from ..io._atomic import (
    atomic_path as atomic_path,
    atomic_paths as atomic_paths,
    check_folder_target as check_folder_target,
    save_figure as save_figure,
    write_text as write_text,
)
from ..model._parameters import parameter_checks as parameter_checks
from ..model.effects._point_mass import PAST_TIP as PAST_TIP
from ..solve._compile import filter_jit as filter_jit
from ..solve._lockstep import (
    Lockstep as Lockstep,
    linearise_leaves as linearise_leaves,
    lockstep as lockstep,
)
from ..solve._options import solve_options as solve_options

__all__ = [
    "PAST_TIP",
    "Lockstep",
    "add_mapping_options",
    "atomic_path",
    "atomic_paths",
    "check_folder_target",
    "check_outputs",
    "filter_jit",
    "finite_float",
    "linearise_leaves",
    "lockstep",
    "parameter_checks",
    "read_input",
    "save_figure",
    "solve_options",
    "write_text",
]

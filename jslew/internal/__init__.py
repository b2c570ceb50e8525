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
- Records: `late_start` (why a record is not on the model's clock: `jslew.align_start`'s
  rule, which a fit's experiment applies too) and `CLOCK_KEY` (the metadata key of a
  record whose clock `align_start` set).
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
- Packages: `lazy_exports` (a package's public names, imported on first use: its
  `__getattr__`, `__dir__` and `__all__`).
- The command line: `add_mapping_options`, `add_t_zero_option`, `check_outputs`,
  `check_distinct_records`, `finite_float`, `read_input`, `read_record` (the options,
  the output and input checks and the readers shared by every `jslew` sub-command;
  a sibling package adds its sub-commands through the entry-point group
  `jslew.commands`, each entry point a `register(subparsers)` function).
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        ".._lazy": ("lazy_exports",),
        "..cli._common": (
            "add_mapping_options",
            "add_t_zero_option",
            "check_distinct_records",
            "check_outputs",
            "finite_float",
            "read_input",
            "read_record",
        ),
        "..io._record_clock": ("CLOCK_KEY", "late_start"),
        "..io._atomic": (
            "atomic_path",
            "atomic_paths",
            "check_folder_target",
            "save_figure",
            "write_text",
        ),
        "..model._parameters": ("parameter_checks",),
        "..model.effects._point_mass": ("PAST_TIP",),
        "..solve._compile": ("filter_jit",),
        "..solve._lockstep": (
            "Lockstep",
            "linearise_leaves",
            "lockstep",
        ),
        "..solve._options": ("solve_options",),
    },
)

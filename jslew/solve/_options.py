"""How a simulation is solved, as one object (diffrax groups its options the same way:
`PIDController(rtol, atol)`, `SaveAt(ts=...)`), accepted as `options=` by
`jslew.simulate`, `jslew.simulate_batch`, `jslew.SweepConfig`, `fitting.Problem` and
`fitting.close_loop`; their keywords of the same names stay as shortcuts.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import numpy as np

from .._exceptions import InvalidInput

#: The fields of `SolveOptions`, in order.
FIELDS = ("rtol", "atol", "solver", "max_steps", "divergence_bound", "dt0")


class SolveOptions(eqx.Module):
    """The solver settings of a simulation. A field left `None` takes the default of
    the function it is given to.

    **Fields:**

    - `rtol`: relative tolerance of the step-size controller (dimensionless), > 0:
      each step's error estimate must be within `atol + rtol |y|`, in the max norm
      over all states (`optimistix.max_norm`).
    - `atol`: absolute tolerance, > 0, in each state's own unit (rad, rad/s, modal
      coordinates, A, V); `rtol` and `atol` may be traced in `jslew.simulate`.
    - `solver`: a diffrax solver; `None`: `diffrax.Dopri8()`.
    - `max_steps`: the most solver steps (accepted and rejected) before the solve
      stops as `max_steps_reached`; `None`: the caller's default (200 000 for
      `simulate` and `simulate_batch`, 16 384 for a fit's trial point, 100 000 for a
      sweep).
    - `divergence_bound`: a state magnitude (the states' own units), > 0, beyond
      which a solve stops (`simulate`) or a member is frozen (`simulate_batch`, the
      fits) as `diverged`.
    - `dt0`: the first step, s, > 0; `None`: chosen by the step-size controller.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    solver: diffrax.AbstractSolver | None = None
    max_steps: int | None = None
    divergence_bound: float = 1e6
    dt0: float | None = None

    def __check_init__(self):
        if self.solver is not None and not isinstance(self.solver, diffrax.AbstractSolver):
            raise InvalidInput(
                f"SolveOptions.solver = {self.solver!r}: must be a diffrax solver or None"
            )
        steps = self.max_steps
        if steps is not None and (
            isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1
        ):
            raise InvalidInput(f"SolveOptions.max_steps = {steps!r}: must be an integer >= 1")


def _same(a, b) -> bool:
    if a is b:
        return True
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((a, b))):
        return False
    if isinstance(a, eqx.Module) or isinstance(b, eqx.Module) or a is None or b is None:
        return a == b
    return bool(np.all(np.asarray(a) == np.asarray(b)))


def solve_options(
    owner: str,
    options: SolveOptions | None,
    defaults: SolveOptions,
    names: dict[str, str] | None = None,
    **given,
) -> SolveOptions:
    """The options a function runs with: `options` (else `defaults`), its `None`
    fields filled from `defaults`, and the keyword shortcuts `given` (those not
    `None`) applied.

    **Arguments:**

    - `owner`: the function, named in the error (e.g. `"simulate"`).
    - `options`: the caller's `SolveOptions`, or `None`.
    - `defaults`: the function's own defaults.
    - `names`: a keyword's name where it is not the field's (`fitting.Problem`'s
      `max_ode_steps` for `max_steps`).
    - `given`: the keyword shortcuts, by field name.

    **Raises:** `InvalidInput` (one line naming both) when a keyword and a field of
    `options` are both given and disagree.
    """
    names = names or {}
    if options is not None and not isinstance(options, SolveOptions):
        raise InvalidInput(f"{owner}.options = {options!r}: must be a jslew.SolveOptions")
    base = defaults if options is None else options
    out = {f: getattr(base, f) for f in FIELDS}
    for f in FIELDS:
        if out[f] is None:
            out[f] = getattr(defaults, f)
    for f, value in given.items():
        if value is None:
            continue
        if options is not None and getattr(options, f) is not None:
            if not _same(value, getattr(options, f)):
                raise InvalidInput(
                    f"{owner}: {names.get(f, f)} = {value!r} and options.{f} = "
                    f"{getattr(options, f)!r} disagree; give one of them"
                )
        out[f] = value
    return SolveOptions(**out)

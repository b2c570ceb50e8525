"""How a simulation is solved, as one object (diffrax groups its options the same way:
`PIDController(rtol, atol)`, `SaveAt(ts=...)`), accepted as `options=` by
`jslew.simulate`, `jslew.simulate_batch`, `jslew.SweepConfig`, `fitting.Problem` and
`fitting.close_loop` (also as `solve=`); their keywords of the same names stay as
shortcuts (`SolveShortcuts`), turned into the object in one place, `solve_options`.
"""

from __future__ import annotations

from typing import TypedDict

import diffrax
import equinox as eqx
import jax
import numpy as np

from .._exceptions import InvalidInput
from ..model._validation import check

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
      coordinates, A, V); `rtol` and `atol` may be traced in `jslew.simulate`. A slew
      whose angle is below `atol / rtol` radians is solved at `rtol` times its angle
      instead, so that its response is resolved (`jslew.solve._near_rest`).
    - `solver`: a diffrax solver; `None`: `diffrax.Dopri8()`.
    - `max_steps`: an integer >= 1, the most solver steps (accepted and rejected)
      before the solve stops as `max_steps_reached`; `None`: the caller's default
      (200 000 for `simulate` and `simulate_batch`, 16 384 for a fit's trial point,
      100 000 for a sweep).
    - `divergence_bound`: a state magnitude (the states' own units), > 0, beyond
      which a solve stops (`simulate`) or a member is frozen (`simulate_batch`, the
      fits) as `diverged`.
    - `dt0`: the first step, s, > 0; `None`: chosen by the step-size controller.

    Every given (concrete) field is checked here, `check_option`: a negative, zero or
    non-finite tolerance, bound or first step, or a step limit below 1, is refused
    in one line naming the field and the rule.
    """

    rtol: float = 1e-8
    atol: float = 1e-10
    solver: diffrax.AbstractSolver | None = None
    max_steps: int | None = None
    divergence_bound: float = 1e6
    dt0: float | None = None

    def __check_init__(self):
        for f in FIELDS:
            check_option("SolveOptions", f, f, getattr(self, f))


class SolveShortcuts(TypedDict, total=False):
    """The keyword shortcuts for `SolveOptions`' fields that `jslew.simulate` and
    `jslew.simulate_batch` take (`**shortcuts`); one left out, or `None`, is not given."""

    rtol: float | None
    atol: float | None
    solver: diffrax.AbstractSolver | None
    max_steps: int | None
    divergence_bound: float | None
    dt0: float | None


#: The rule of each positive field (`check_option`), in words.
_POSITIVE = {
    "rtol": "tolerances must be > 0",
    "atol": "tolerances must be > 0",
    "divergence_bound": "must be > 0",
    "dt0": "must be > 0",
}


def check_option(owner: str, name: str, field: str, value) -> None:
    """Refuse (`InvalidInput`, one line naming `owner.name`, the value and the rule) a
    value of the `SolveOptions` field `field` that breaks its rule: `rtol`, `atol`,
    `divergence_bound`, `dt0` finite and > 0, `max_steps` an integer >= 1, `solver`
    a diffrax solver; `None` passes (a default fills it). A traced value is not
    checked (the solve cannot read it): `rtol` and `atol` may be traced in
    `jslew.simulate`. The one check of a solve's options, for `SolveOptions` and for
    every function's keyword shortcuts (`solve_options`)."""
    if value is None:
        return
    if field == "solver":
        if not isinstance(value, diffrax.AbstractSolver):
            raise InvalidInput(f"{owner}.{name} = {value!r}: must be a diffrax solver or None")
    elif field == "max_steps":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidInput(f"{owner}.{name} = {value!r}: must be an integer >= 1")
    elif field in _POSITIVE:
        check(owner, name, value, _POSITIVE[field], lambda v: v > 0)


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
    param: str = "options",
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
      `max_ode_steps` for `max_steps`); `param`: the name of the function's options
      argument (`fitting.close_loop`'s `solve`).
    - `given`: the keyword shortcuts, by field name.

    **Raises:** `TypeError` for a keyword that is no field (as Python's own);
    `InvalidInput` (one line) for a keyword that breaks its rule (`check_option`,
    naming the keyword), or when a keyword and a field of `options` are both given and
    disagree (naming both).
    """
    names = names or {}
    for f in given:
        if f not in FIELDS:
            raise TypeError(f"{owner}() got an unexpected keyword argument {f!r}")
    if options is not None and not isinstance(options, SolveOptions):
        raise InvalidInput(f"{owner}.{param} = {options!r}: must be a jslew.SolveOptions")
    for f, value in given.items():
        check_option(owner, names.get(f, f), f, value)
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
                    f"{owner}: {names.get(f, f)} = {value!r} and {param}.{f} = "
                    f"{getattr(options, f)!r} disagree; give one of them"
                )
        out[f] = value
    return SolveOptions(**out)

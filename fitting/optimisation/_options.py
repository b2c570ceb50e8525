"""How a fit searches, as one object (`FitOptions`, beside `jslew.SolveOptions`,
which says how each simulation is solved), accepted as `options=` by `fitting.fit`,
`Composite.fit` and `fitting.fit_modal`, and as `fit=` by `fitting.close_loop`; their
keywords of the same names stay as shortcuts (`FitShortcuts`), turned into the object
in one place, `fit_options`.

Every option is checked where it enters, by one rule table (`RULES`,
`check_fit_options`). A tolerance that is negative or zero turns optimistix's stopping
tests into nonsense without an error: with `rtol = -1` a fit reported "converged" at a
non-minimum (C1 3.906 against 4.514), and `max_steps = 0` returns the start as the
estimate ("error 0 (before 0)"). So each is refused, before any work, in one line
naming the option, its value and the rule.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, TypedDict

import numpy as np

from jslew import InvalidInput


def _number(value) -> bool:
    """A real scalar (Python, numpy or a 0-d array), not a bool."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return False
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # what numpy cannot read is no number
        return False
    return a.ndim == 0 and a.dtype.kind in "iuf"


def _positive(value) -> str | None:
    if not _number(value):
        return "must be a number > 0"
    if not math.isfinite(float(value)):
        return "must be finite"
    return None if float(value) > 0 else "must be > 0"


def _count(value) -> str | None:
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1
    return None if ok else "must be an integer >= 1"


def _starts(value) -> str | None:
    if isinstance(value, (int, np.integer, float, np.floating, bool)):
        return _count(value) and "must be an integer >= 1 (a count) or a list of starts"
    try:
        empty = len(value) == 0
    except TypeError:
        return "must be an integer >= 1 (a count) or a list of starts"
    # explicit starts: each row is checked as it is read (`Problem.coordinates`)
    return "needs at least one start" if empty else None


#: Each option's rule: a function of the value giving the rule it breaks, or `None`.
RULES = {
    "rtol": _positive,
    "atol": _positive,
    "lr_tol": lambda v: None if v is None else _positive(v) and f"{_positive(v)}, or None",
    "max_steps": _count,
    "starts": _starts,
    "spread": _positive,
}


def check_fit_options(owner: str, names: Mapping[str, str] | None = None, **values) -> None:
    """Refuse (`InvalidInput`, one line: `owner.name = value: rule`) the first of
    `values` (option -> value, options of `RULES`) that breaks its rule: `rtol`,
    `atol`, `spread` finite numbers > 0; `lr_tol` one too, or `None`; `max_steps` an
    integer >= 1; `starts` an integer >= 1 or explicit starts. `names` gives an
    option's name where its caller's differs (`close_loop`'s `fit_rtol` for `rtol`)."""
    names = dict(names or {})
    for option, value in values.items():
        broken = RULES[option](value)
        if broken:
            raise InvalidInput(f"{owner}.{names.get(option, option)} = {value!r}: {broken}")


#: The fields of `FitOptions`, in order.
FIELDS = ("solver", "starts", "spread", "max_steps", "rtol", "atol", "lr_tol")


@dataclasses.dataclass(frozen=True)
class FitOptions:
    """The search settings of a fit. A frozen dataclass, not an `eqx.Module` as
    `jslew.SolveOptions` is: the fit reads it on the host and gives the compiled solver
    what it needs (`make_solver`, the starts, `max_steps`). Given to a function, it
    replaces that function's defaults whole; `dataclasses.replace` changes a field.

    **Fields** (the defaults are `fitting.fit`'s; `Composite.fit` starts twice,
    `fit_modal` takes 200 steps, `close_loop` has its own, `fitting.loop._loop.FIT_OPTIONS`):

    - `solver`: `"levenberg_marquardt"`, `"gauss_newton"`, `"dogleg"`, `"bfgs"`, or an
      optimistix solver; checked where the solver is made (`make_solver`), before any
      work.
    - `starts`: the number of starts, an integer >= 1 (the initial values, then a
      Halton design within `spread`), or explicit starts (rows of values in the
      problem's `names` order, or mappings name -> value; kept as a tuple). All run at
      once, vmapped; the best converged one is kept.
    - `spread`: the design's width, > 0: decades for log coordinates, `spread * 50 %`
      for identity ones (`fitting.optimisation._optimise.spread_starts`).
    - `max_steps`: optimistix's step limit per start, an integer >= 1.
    - `rtol`, `atol`: optimistix's convergence tolerances on the fit coordinates and
      the cost, finite and > 0.
    - `lr_tol`: also stop where the cost is within this of its linearised minimum in
      likelihood-ratio units (the Gauss-Newton decrement,
      `fitting.optimisation._optimise.StepStopped`), > 0; `None`: off.

    Every field but `solver` is checked here by `check_fit_options`: one line naming
    `FitOptions.<field>`, the value and the rule.
    """

    solver: Any = "levenberg_marquardt"
    starts: int | Sequence = 4
    spread: float = 1.0
    max_steps: int = 100
    rtol: float = 1e-8
    atol: float = 1e-10
    lr_tol: float | None = None

    def __post_init__(self):
        check_fit_options("FitOptions", **{f: getattr(self, f) for f in RULES})
        if not isinstance(self.starts, (int, np.integer)):
            object.__setattr__(self, "starts", tuple(self.starts))


class FitShortcuts(TypedDict, total=False):
    """The keyword shortcuts for `FitOptions`' fields that `fitting.fit`,
    `Composite.fit` and `fitting.fit_modal` take (`**shortcuts`); one left out is not
    given (`lr_tol=None` given turns that test off)."""

    solver: Any
    starts: int | Sequence
    spread: float
    max_steps: int
    rtol: float
    atol: float
    lr_tol: float | None


class _Unset:
    """The default of a keyword shortcut not given, where `None` is a value
    (`close_loop`'s `fit_lr_tol=None` turns the decrement test off)."""

    def __repr__(self) -> str:
        return "UNSET"


UNSET = _Unset()


def _agree(a, b) -> bool:
    """Whether a keyword and a field of the options say the same (explicit starts
    compared row by row)."""
    if a is b:
        return True
    try:
        return bool(np.array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object)))
    except (TypeError, ValueError):  # rows of different lengths: not the same starts
        return False


def fit_options(
    owner: str,
    options: FitOptions | None,
    defaults: FitOptions,
    *,
    names: Mapping[str, str] | None = None,
    param: str = "options",
    **given,
) -> FitOptions:
    """The options a fit runs with: `options`, else `defaults` with the keyword
    shortcuts `given` (field -> value; `UNSET` values are not given) applied. The one
    place where a fit's keywords become a `FitOptions`.

    **Arguments:**

    - `owner`: the function, named in the error (e.g. `"fit"`).
    - `options`: the caller's `FitOptions`, or `None`.
    - `defaults`: the function's own defaults.
    - `names`: a keyword's name where it is not the field's (`close_loop`'s `fit_rtol`
      for `rtol`); `param`: the name of the function's options argument.
    - `given`: the keyword shortcuts, by field name.

    **Raises:** `TypeError` for a keyword that is no field (as Python's own);
    `InvalidInput` (one line) for `options` that is no `FitOptions`, a keyword that
    breaks its rule (`check_fit_options`, naming the keyword), or a keyword and a field
    of `options` that disagree (naming both).
    """
    names = dict(names or {})
    for f in given:
        if f not in FIELDS:
            raise TypeError(f"{owner}() got an unexpected keyword argument {f!r}")
    given = {f: v for f, v in given.items() if v is not UNSET}
    if options is not None and not isinstance(options, FitOptions):
        raise InvalidInput(f"{owner}.{param} = {options!r}: must be a fitting.FitOptions")
    check_fit_options(owner, names, **{f: given[f] for f in RULES if f in given})
    if options is None:
        return dataclasses.replace(defaults, **given)
    for f, value in given.items():
        if not _agree(value, getattr(options, f)):
            raise InvalidInput(
                f"{owner}: {names.get(f, f)} = {value!r} and {param}.{f} = "
                f"{getattr(options, f)!r} disagree; give one of them"
            )
    return options

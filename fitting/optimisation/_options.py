"""The one check of a fit's search options, where they enter: `fitting.fit`,
`Composite.fit`, `fitting.fit_modal`, and `fitting.close_loop` (its `fit_rtol`,
`fit_atol`, `fit_lr_tol`, `max_steps`, `starts`, `refit_starts`).

A tolerance that is negative or zero turns optimistix's stopping tests into nonsense
without an error: with `rtol = -1` a fit reported "converged" at a non-minimum (C1
3.906 against 4.514), and `max_steps = 0` returns the start as the estimate ("error 0
(before 0)"). So each is refused, before any work, in one line naming the option,
its value and the rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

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

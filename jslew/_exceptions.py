"""jslew's refusals: one root class, as python-control's `control/exception.py`.

Every error that a user can cause (a bad argument, file, option or setting; a solve
that failed; a file that cannot be written) is a `JslewError`, so that a caller (the
`jslew` command line first) catches what jslew means to refuse and nothing else: a
bug stays a traceback. Each subclass keeps the built-in class it has always been, so
`except ValueError` and `except OSError` still catch what they did.

A failed solve is `jslew.SolveError`, a `JslewError` defined beside the statuses it
reports (`jslew/solve/_status.py`): it is also an `equinox.EquinoxRuntimeError`, and
this module imports nothing but the standard library, so that the command line's
`--help` loads no JAX.
"""

from __future__ import annotations


class JslewError(Exception):
    """The root of jslew's (and fitting's) refusals. Its message is one line naming
    what was refused and the rule it breaks."""


class InvalidInput(JslewError, ValueError):
    """An argument, a file's field, an option or a setting breaks its rule."""

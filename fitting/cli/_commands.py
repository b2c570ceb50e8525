"""The sub-commands fitting adds to the `jslew` command, `fit` then `closeloop`:
`register` is the entry point `fitting` of the group `jslew.commands`
(pyproject.toml), through which jslew finds them without importing fitting."""

from __future__ import annotations

from . import _closeloop, _fit


def register(sub) -> None:
    """Add fitting's sub-commands to `sub` (the `jslew` parser's subparsers)."""
    _fit.register(sub)
    _closeloop.register(sub)

"""The `jslew` command line: one sub-command per module, registered below.

Each command module defines `register(subparsers)`, which adds its parser and sets
`func` (a callable taking the parsed args and returning an exit code). Packages built
on jslew add their sub-commands (fitting's `fit` and `closeloop`) through an entry
point of the group `jslew.commands` whose object is a `register(subparsers)` function
adding them; jslew never imports them by name. Errors that users can cause (bad
files, bad options, failed solves: `jslew.JslewError`, the root of jslew's and
fitting's refusals) and the operating system's refusals (`OSError`: a file that
cannot be read or written) end the command with one clear line on stderr and exit
code 2, as do malformed options (`OneLineParser`); Ctrl-C ends it with one line and
exit code 130 (every file is written whole or not at all, `jslew.io._atomic`, so an
interrupted write leaves the old file and no temporary); anything else is a bug, and its
traceback is kept. Every command checks all its output paths (`check_outputs`)
before it starts any work.

Compiled programs are kept between runs in a per-user folder (`jslew.solve._compile.
cache_dir`); `--no-cache`, or `JSLEW_NO_CACHE=1` in the environment, turns that off.
Their runtime checks compile without host callbacks (`host_checks`): the command
imports no JAX or equinox before its work starts, so that equinox, imported in that
block, reads its `EQX_ON_ERROR` variable from there (`jslew.solve._host_checks`).
"""

from __future__ import annotations

import gc
import importlib
import importlib.metadata
import os
import pathlib
import sys
from collections.abc import Callable

from .._exceptions import JslewError
from ..solve._compile import cache_dir, host_checks, set_process_flags, use_persistent_cache
from ._common import OneLineParser

# jslew's sub-command modules, in the order `jslew --help` lists them; the entry
# points of `COMMAND_GROUP` follow, by name (one a package).
COMMAND_MODULES = [
    "jslew.cli._simulate",
    "jslew.cli._import",
    "jslew.cli._sweep",
    "jslew.cli._era",
]
COMMAND_GROUP = "jslew.commands"


def command_registrars() -> list[Callable]:
    """The `register(subparsers)` functions through which other packages add their
    sub-commands: the installed entry points of `COMMAND_GROUP`, by name. For a source
    tree without them (never `pip install`ed, or installed before the group existed),
    the same `[project.entry-points."jslew.commands"]` table read from the tree's
    pyproject.toml, an entry point whose package is not importable left out."""
    points = sorted(importlib.metadata.entry_points(group=COMMAND_GROUP), key=lambda p: p.name)
    if points:
        return [p.load() for p in points]
    pyproject = pathlib.Path(__file__).resolve().parents[2] / "pyproject.toml"
    if not pyproject.is_file():
        return []
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - the `tomli` dependency is declared for 3.10 only
        import tomli as tomllib
    table = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    declared = table.get("project", {}).get("entry-points", {}).get(COMMAND_GROUP, {})
    registrars = []
    for name, value in sorted(declared.items()):
        point = importlib.metadata.EntryPoint(name, value, COMMAND_GROUP)
        try:
            registrars.append(point.load())
        except ModuleNotFoundError as e:
            if e.name != point.module.partition(".")[0]:
                raise
    return registrars


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="jslew",
        description=(
            "Simulate, identify and fit a slewing flexible panel "
            "(hub + cantilevered panel + geared motor + air drag)."
        ),
    )
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="compile every program afresh: do not read or write the compilation cache "
        f"(default folder {cache_dir()}, or $JSLEW_CACHE_DIR; JSLEW_NO_CACHE=1 does the same)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for register in command_registrars():
        register(sub)
    return parser


INTERRUPTED = 130  # the shell's code for a command ended by SIGINT (128 + 2)


def main(argv: list[str] | None = None) -> int:
    set_process_flags()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print("jslew: interrupted (Ctrl-C) before any work; nothing written", file=sys.stderr)
        return INTERRUPTED
    # The objects of the imports (JAX's, equinox's, ...) outlive the command: kept out of
    # the garbage collector's passes, which tracing a program's many objects triggers
    # (a fit's first call pays for them, compiled or loaded from the cache:
    # benchmarks/README.md, fit), and given back to it after the command for a caller
    # that goes on.
    gc.freeze()
    try:
        return _run(args)
    finally:
        gc.unfreeze()


def _run(args) -> int:
    try:
        # The block first: the cache's set-up imports equinox, which reads its check
        # mode when it is imported (`host_checks`).
        with host_checks():
            if not args.no_cache and os.environ.get("JSLEW_NO_CACHE", "") in ("", "0"):
                _start_cache()
            return int(args.func(args) or 0)
    except (JslewError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"jslew {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"jslew {args.command}: interrupted (Ctrl-C): every file is written whole or not "
            "at all, so none is half-written; what was written before the interrupt is kept",
            file=sys.stderr,
        )
        return INTERRUPTED


def _start_cache() -> None:
    """Use the compilation cache; a folder that cannot be made costs only the time."""
    folder = cache_dir()
    try:
        use_persistent_cache(folder)
    except OSError as e:
        print(
            f"jslew: warning: compilation cache off: cannot make {folder} ({e.strerror or e}); "
            "set JSLEW_CACHE_DIR to another folder, or pass --no-cache",
            file=sys.stderr,
        )


if __name__ == "__main__":
    sys.exit(main())

"""The `jslew` command line: one sub-command per module, registered below.

Each command module defines `register(subparsers)`, which adds its parser and sets
`func` (a callable taking the parsed args and returning an exit code). Errors that
users can cause (bad files, bad options, failed solves) are `ValueError`s or
`OSError`s: they end the command with one clear line on stderr and exit code 2, as
do malformed options (`OneLineParser`). Every command checks all its output paths
(`check_outputs`) before it starts any work.
"""

from __future__ import annotations

import importlib
import sys

from ._cli_common import OneLineParser
from ._compile import set_process_flags

# Sub-command modules, in the order `jslew --help` lists them.
COMMAND_MODULES = [
    "jslew._cli_simulate",
    "jslew._cli_import",
    "jslew._cli_sweep",
    "jslew._cli_era",
    "jslew._cli_fit",
    "jslew._cli_closeloop",
]


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="jslew",
        description=(
            "Simulate, identify and fit a slewing flexible panel "
            "(hub + cantilevered panel + geared motor + air drag)."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    set_process_flags()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"jslew {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except Exception as e:  # equinox runtime errors from failed solves
        text = str(e)
        for line in text.splitlines():
            if line.startswith("jslew."):
                print(f"jslew {args.command}: error: {line.strip()}", file=sys.stderr)
                return 2
        raise


if __name__ == "__main__":
    sys.exit(main())

"""Options shared by the sub-commands: which model, which slew."""

from __future__ import annotations

import argparse

from ._memory import DEFAULT_MAX_MEMORY, format_size, parse_size
from ._model import SlewModel
from ._presets import CONTROLLER_NAMES, paper


def add_model_options(p: argparse.ArgumentParser, *, atmosphere=True, controller=True):
    """`--atmosphere --controller --drag --modes` (preset `paper`)."""
    if atmosphere:
        p.add_argument("--atmosphere", choices=("air", "vacuum"), default="air")
    if controller:
        p.add_argument("--controller", choices=CONTROLLER_NAMES, default="output_feedback")
    p.add_argument(
        "--drag",
        choices=("full", "reduced"),
        default="full",
        help="full: eqs. 8-9 (default); reduced: the paper's eqs. 11-12",
    )
    p.add_argument("--modes", type=int, default=3, help="number of panel modes n")


def positive_int(name: str, value: int) -> int:
    if value < 1:
        raise ValueError(f"--{name} = {value}: must be >= 1")
    return value


def model_from_args(args, *, atmosphere=None, controller=None) -> SlewModel:
    return paper(
        atmosphere or args.atmosphere,
        controller or args.controller,
        n_modes=positive_int("modes", args.modes),
        drag=args.drag,
    )


def add_memory_option(p: argparse.ArgumentParser) -> None:
    """`--max-memory SIZE`: the request's memory estimate is checked before any work."""
    p.add_argument(
        "--max-memory",
        metavar="SIZE",
        help="refuse, before any work, a request whose memory estimate exceeds SIZE "
        f"(e.g. 16GB, 512MB; default {format_size(DEFAULT_MAX_MEMORY)}: 4 GB, or half "
        "the physical memory where that is less)",
    )


def max_memory(args) -> int:
    """The `--max-memory` limit in bytes."""
    text = getattr(args, "max_memory", None)
    return DEFAULT_MAX_MEMORY if text is None else parse_size(text)

"""Options shared by the sub-commands: which model, which slew; numbers that must be
finite; and the check of every output path before any work starts."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Mapping

from ._atomic import check_file_target, check_folder_target
from ._model import SlewModel
from ._presets import CONTROLLER_NAMES, paper


def finite_float(text: str) -> float:
    """An `argparse` type: a decimal number, refused at parsing if NaN or infinite."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite; give a finite number")
    return value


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


IMAGE_OPTIONS = ("--plot",)


def check_outputs(
    files: Mapping[str, str | None] | None = None,
    folders: Mapping[str, tuple[str | None, Iterable[str]]] | None = None,
) -> None:
    """Check every output path of a command before it starts any work.

    **Arguments:**

    - `files`: option (as the user writes it, `"--json"`) to the file it names,
      or `None` where not given. A file may be new (missing parent folders are
      made when it is written) or an existing regular file (replaced whole on
      success). An image's suffix must be a format matplotlib writes.
    - `folders`: option to `(folder, owned)`: the folder and the names of the
      files (and `sub/` folders) the command writes into it; everything else in
      the folder is left as it was.

    **Raises:**

    `ValueError`, one line naming the option and the path: a file target that is
    a folder or not a regular file, a folder target that is a file, a folder that
    is not writable or cannot be made, an unknown image format, or two options
    naming the same file.
    """
    seen: dict[str, str] = {}

    def claim(option: str, path: str) -> None:
        key = os.path.realpath(path)
        if key in seen:
            raise ValueError(f"{option} {path}: the same file as {seen[key]}")
        seen[key] = option

    for option, path in (files or {}).items():
        if path is None:
            continue
        try:
            check_file_target(path)
        except ValueError as e:
            raise ValueError(f"{option} {path}: {_tail(e, path)}") from None
        if option.split(" ")[0] in IMAGE_OPTIONS:
            _check_image_format(option, path)
        claim(option, path)
    for option, (path, owned) in (folders or {}).items():
        if path is None:
            continue
        owned = list(owned)
        try:
            check_folder_target(path, owned)
        except ValueError as e:
            raise ValueError(f"{option} {path}: {_tail(e, path)}") from None
        for name in owned:
            if not name.endswith("/"):
                claim(option, os.path.join(path, name))


def _tail(e: ValueError, path: str) -> str:
    """The check's message without a leading repeat of the path."""
    text = str(e)
    for head in (f"{path}: ", f"{path} "):
        if text.startswith(head):
            return text[len(head) :]
    return text


def _check_image_format(option: str, path: str) -> None:
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    if not ext:
        return  # written as PNG
    from matplotlib.backend_bases import FigureCanvasBase

    known = FigureCanvasBase.get_supported_filetypes()
    if ext not in known:
        raise ValueError(
            f"{option} {path}: matplotlib writes no '.{ext}' images "
            f"(known: {', '.join(sorted(known))})"
        )


class OneLineParser(argparse.ArgumentParser):
    """An `ArgumentParser` whose errors are one line on stderr (exit code 2), as
    every other refusal of the command line: `jslew CMD: error: ...`."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

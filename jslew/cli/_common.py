"""Options shared by the sub-commands: which model, which slew; numbers that must be
finite; and the check of every output path before any work starts."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Mapping

from .._exceptions import InvalidInput
from ..io._atomic import check_file_target, check_folder_target
from ..model._model import SlewModel
from ..model._presets import CONTROLLER_NAMES, paper
from ..solve._memory import DEFAULT_MAX_MEMORY, format_size, parse_size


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
        raise InvalidInput(f"--{name} = {value}: must be >= 1")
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
            raise InvalidInput(f"{option} {path}: the same file as {seen[key]}")
        seen[key] = option

    for option, path in (files or {}).items():
        if path is None:
            continue
        try:
            check_file_target(path)
        except ValueError as e:
            raise InvalidInput(f"{option} {path}: {_tail(e, path)}") from None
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
            raise InvalidInput(f"{option} {path}: {_tail(e, path)}") from None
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
        raise InvalidInput(
            f"{option} {path}: matplotlib writes no '.{ext}' images "
            f"(known: {', '.join(sorted(known))})"
        )


class OneLineParser(argparse.ArgumentParser):
    """An `ArgumentParser` whose errors are one line on stderr (exit code 2), as
    every other refusal of the command line: `jslew CMD: error: ...`."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_mapping_options(p: argparse.ArgumentParser, *, required: bool = False) -> None:
    """The lab-file options of `jslew import`, also taken by `fit`, `closeloop` and
    `era` (given any of them, the input files are read as lab files,
    `jslew.TraceMapping`)."""
    g = p.add_argument_group(
        "lab files" + ("" if required else " (any of these reads the inputs as lab files)"),
        "Read a CSV with any header, a .mat, TDMS or HDF5 file: map its columns to the "
        "trace's channels, convert units, find the slew's start, resample (docs/import.md).",
    )
    g.add_argument("--map", action="append", default=[], metavar="CH=COLUMN,...",
                   help='channel to column, e.g. e_p=Pot,e_o1="SG1 [mV]",t=Time '
                   "(repeatable)")  # fmt: skip
    g.add_argument("--unit", action="append", default=[], metavar="CH=UNIT,...",
                   help="channel (or t) to unit, beating the file's: V, mV, ustrain, deg, "
                   "ms, ...")  # fmt: skip
    g.add_argument("--scale", action="append", default=[], metavar="CH=FACTOR,...",
                   help="calibration factor after the unit's conversion")  # fmt: skip
    g.add_argument("--sign", action="append", default=[], metavar="CH=-1,...",
                   help="flip a channel's sign")  # fmt: skip
    g.add_argument("--gauge-factor", type=finite_float, metavar="G",
                   help="strain-gauge factor for strain columns (default 2.115)")  # fmt: skip
    g.add_argument("--excitation", type=finite_float, metavar="V",
                   help="bridge excitation for strain columns, V (default 5)")  # fmt: skip
    g.add_argument("--pot-gain", type=finite_float, metavar="V_PER_RAD",
                   help="potentiometer gain for an angle column, V/rad (default 0.17)")  # fmt: skip
    g.add_argument("--sample-rate", type=finite_float, metavar="HZ",
                   help="the file's sample rate, for a file without a clock")  # fmt: skip
    g.add_argument("--rate", type=finite_float, metavar="HZ",
                   help="resample to this rate with an anti-alias filter")  # fmt: skip
    g.add_argument("--trigger", metavar="auto|none|SECONDS",
                   help="the slew's start: detected (auto, default), none, or a time on "
                   "the file's clock")  # fmt: skip
    g.add_argument("--trigger-channel", choices=("e_a", "e_p"),
                   help="detect the start from the command e_a (default where mapped) or "
                   "the pot e_p")  # fmt: skip
    g.add_argument("--format", choices=("csv", "mat", "tdms", "hdf5"),
                   help="the files' format (default from the suffix)")  # fmt: skip
    g.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE",
                   help="an extra metadata line for the trace (repeatable)")  # fmt: skip


_MAPPING_DESTS = (
    "map",
    "unit",
    "scale",
    "sign",
    "gauge_factor",
    "excitation",
    "pot_gain",
    "sample_rate",
    "rate",
    "trigger",
    "trigger_channel",
    "format",
    "meta",
)


def mapping_from_args(args, *, always: bool = False):
    """The `jslew.TraceMapping` of the options, or `None` when none was given (and
    not `always`): the inputs are then trace files."""
    from ..io.importers import TraceMapping, split_pairs

    given = [d for d in _MAPPING_DESTS if getattr(args, d, None) not in (None, [])]
    if not given and not always:
        return None

    def pairs(dest: str, option: str) -> dict[str, str]:
        out: dict[str, str] = {}
        for text in getattr(args, dest):
            for k, v in split_pairs(text, option).items():
                if k in out:
                    raise InvalidInput(f"--{option}: {k} is given twice")
                out[k] = v
        return out

    def numbers(dest: str, option: str, kind=float) -> dict:
        out = {}
        for k, v in pairs(dest, option).items():
            try:
                out[k] = kind(v)
            except ValueError:
                raise InvalidInput(f"--{option}: {k}={v!r} is not a number") from None
        return out

    kwargs = {}
    for dest in ("gauge_factor", "excitation", "pot_gain", "sample_rate", "rate", "format"):
        if getattr(args, dest) is not None:
            kwargs[dest] = getattr(args, dest)
    if args.trigger is not None:
        kwargs["trigger"] = args.trigger
    if args.trigger_channel is not None:
        kwargs["trigger_channel"] = args.trigger_channel
    meta = {}
    for item in args.meta:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise InvalidInput(f"--meta {item!r}: write KEY=VALUE")
        meta[key.strip()] = value.strip()
    return TraceMapping(
        channels=pairs("map", "map"),
        units=pairs("unit", "unit"),
        scales=numbers("scale", "scale"),
        signs=numbers("sign", "sign", int),
        meta=meta,
        **kwargs,
    )


def read_input(path: str, args, **metadata):
    """A trace from `path`: through the mapping options where any is given, else as
    a trace file (`jslew.read_trace`, `metadata` as its overrides)."""
    from ..io._traces import read_trace

    return read_trace(path, mapping=mapping_from_args(args), **metadata)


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

"""Options shared by the sub-commands: which model, which slew; numbers that must be
finite; the check of every output path (against the others and the command's inputs)
before any work starts; a record read for comparison with the model, on its clock."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

import numpy as np

from .._exceptions import InvalidInput
from ..io._atomic import check_file_target, check_folder_target
from ..io._checksum import file_sha256
from ..io._record_clock import START_TOLERANCE_STEPS, align_start
from ..model._names import ATMOSPHERES, CONTROLLER_NAMES, DRAG_MODELS
from ..solve._memory import DEFAULT_MAX_MEMORY, format_size, parse_size

if TYPE_CHECKING:
    from ..model._model import SlewModel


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
        p.add_argument("--atmosphere", choices=ATMOSPHERES, default="air")
    if controller:
        p.add_argument("--controller", choices=CONTROLLER_NAMES, default="output_feedback")
    p.add_argument(
        "--drag",
        choices=DRAG_MODELS,
        default="full",
        help="full: eqs. 8-9 (default); reduced: the paper's eqs. 11-12",
    )
    p.add_argument("--modes", type=int, default=3, help="number of panel modes n")


def positive_int(name: str, value: int) -> int:
    if value < 1:
        raise InvalidInput(f"--{name} = {value}: must be >= 1")
    return value


def model_from_args(args, *, atmosphere=None, controller=None) -> SlewModel:
    from ..model._presets import paper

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
    inputs: Mapping[str, str | None] | None = None,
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
    - `inputs`: the files the command reads, each under the name the user knows
      it by (its option, `"--air"`, or what a positional argument is, `"the
      trace"`), `None` where not given. No output may be one of them.

    Two paths are one file when they resolve to the same path (through symbolic
    links: `os.path.realpath`) or, existing, are the same file (`os.path.samefile`:
    a hard link, the same device and inode).

    **Raises:**

    `ValueError`, one line naming the option and the path: a file target that is
    a folder or not a regular file, a folder target that is a file, a folder that
    is not writable or cannot be made, an unknown image format, two options
    naming the same file, or an output that is an input (a folder's owned file
    that is one, or an owned sub-folder that holds one), naming that input.
    """
    given = {label: path for label, path in (inputs or {}).items() if path}
    seen: list[tuple[str, str]] = []

    def claim(option: str, shown: str, path: str, name: str = "") -> None:
        """`path` (`shown` as the user gave it; `name`: its name in a folder option's
        folder) is no input and no output claimed before."""
        for label, source in given.items():
            if _same_file(path, source):
                raise InvalidInput(
                    f"{option} {shown}: is the input file {source} ({label}), which it "
                    "would replace; write the output elsewhere"
                )
        for other, before in seen:
            if _same_file(path, before):
                raise InvalidInput(f"{option} {shown}: the same file as {other}")
        seen.append((option + (f" (its {name})" if name else ""), path))

    for option, path in (files or {}).items():
        if path is None:
            continue
        try:
            check_file_target(path)
        except ValueError as e:
            raise InvalidInput(f"{option} {path}: {_tail(e, path)}") from None
        claim(option, path, path)  # first: an input's name fails the image rule too
        if option.split(" ")[0] in IMAGE_OPTIONS:
            _check_image_format(option, path)
    for option, (path, owned) in (folders or {}).items():
        if path is None:
            continue
        owned = list(owned)
        try:
            check_folder_target(path, owned)
        except ValueError as e:
            raise InvalidInput(f"{option} {path}: {_tail(e, path)}") from None
        for name in owned:
            target = os.path.join(path, name)
            if not name.endswith("/"):
                claim(option, f"{path} (its {name})", target, name)
                continue
            for label, source in given.items():
                if _inside(source, target):
                    raise InvalidInput(
                        f"{option} {path}: the input file {source} ({label}) lies in its "
                        f"{name}, which this command writes; move the input or write the "
                        "output elsewhere"
                    )


def _same_file(a: str, b: str) -> bool:
    """`a` and `b` are one file: the same path through links, or the same inode."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # either missing: a new output is no existing file
        return False


def _inside(path: str, folder: str) -> bool:
    """`path` (through links) lies in `folder` (through links), at any depth."""
    inner, outer = os.path.realpath(path), os.path.realpath(folder)
    return os.path.commonpath([inner, outer]) == outer and inner != outer


def check_distinct_records(records: Mapping[str, tuple[str | None, object]]) -> None:
    """Refuse one record given under two options (`--air` and `--vacuum`), before any
    fit: the same file (the same inode or identical bytes) or the same samples (a
    copy whose header was edited).

    **Arguments:**

    - `records`: option to `(path, trace)`, `path` `None` where not given.

    **Raises:** `InvalidInput`, one line naming both options and both paths.
    """
    given = [(opt, path, tr) for opt, (path, tr) in records.items() if path]
    for i, (opt_a, a, tr_a) in enumerate(given):
        for opt_b, b, tr_b in given[i + 1 :]:
            how = _same_record(a, b, tr_a, tr_b)
            if how:
                raise InvalidInput(
                    f"{opt_a} {a} and {opt_b} {b}: one record given twice ({how}); give a "
                    f"record measured for each"
                )


def _same_record(a: str, b: str, tr_a, tr_b) -> str | None:
    if _same_file(a, b):
        return "the same file"
    if os.path.getsize(a) == os.path.getsize(b) and file_sha256(a) == file_sha256(b):
        return "identical bytes"
    if tr_a.t.shape == tr_b.t.shape and np.array_equal(tr_a.t, tr_b.t):
        common = set(tr_a.channels) & set(tr_b.channels)
        if common and all(np.array_equal(tr_a.channels[c], tr_b.channels[c]) for c in common):
            return f"identical samples of {', '.join(sorted(common))}"
    return None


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
    g.add_argument("--cut-to-shortest", action="store_true", default=None,
                   help="where a channel is shorter than the time axis or the others, cut "
                   "every channel to the shortest (the record says so) instead of "
                   "refusing the file")  # fmt: skip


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
    "cut_to_shortest",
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
    if getattr(args, "cut_to_shortest", None):
        kwargs["cut_to_shortest"] = True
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
    from ..io._read import read_trace

    return read_trace(path, mapping=mapping_from_args(args), **metadata)


def add_t_zero_option(p: argparse.ArgumentParser) -> None:
    """`--t-zero auto|first|SECONDS`: put a record on the model's clock
    (`read_record`)."""
    p.add_argument(
        "--t-zero",
        metavar="auto|first|SECONDS",
        help="shift each record's clock so that the slew starts at t = 0, as the model's: "
        "auto (found from the command e_a, else the pot e_p, as import --trigger auto), "
        "first (its first sample), or SECONDS on the record's clock; samples before the "
        f"start are left out. Without it a record must start within "
        f"{START_TOLERANCE_STEPS} sample intervals of t = 0 (or before it)",
    )


def read_record(path: str, args, **metadata):
    """A record to compare with the model: `read_input`, then its clock checked
    against the model's, or shifted onto it by `--t-zero` (`align_start`).

    **Returns:** `(trace, ClockShift)`.
    """
    return align_start(read_input(path, args, **metadata), getattr(args, "t_zero", None))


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

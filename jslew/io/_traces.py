"""Trace files: measured or simulated signals of one slew (MODEL-SPEC section 8).

A trace file is a CSV file: optional metadata lines `# key: value` first, then
one header row `t,<channels>`, then numeric rows.

```
# jslew-trace: 1
# atmosphere: air
# controller: output_feedback
# slew_deg: 30
t,e_p,e_o1,e_o2,e_a
0.00,-0.0890,0.0,0.0,3.870
```

`t` is in s and strictly increasing; the channels are in V, any subset of
[`CHANNELS`][]. A file that breaks a rule is refused with a [`TraceError`][]
naming the file, the line and the rule; nothing half-read is returned.

This module is plain numpy and the standard library: reading and writing traces
needs no jax. It is below the importers of lab files (`jslew.io.importers`), which make
traces; `jslew.read_trace`, which reads either kind of file, is above both
(`jslew.io._read`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._exceptions import InvalidInput
from ..model import _names
from ..model._channels import CHANNELS
from ._atomic import write_bytes

__all__ = [
    "ATMOSPHERES",
    "CHANNELS",
    "CONTROLLERS",
    "FORMAT_VERSION",
    "MAX_ABS_VALUE",
    "Trace",
    "TraceError",
    "read_trace_file",
    "write_trace",
]

ATMOSPHERES: tuple[str, ...] = _names.ATMOSPHERES
"""Known values of the `atmosphere` metadata."""

CONTROLLERS: tuple[str, ...] = _names.CONTROLLER_NAMES
"""Known values of the `controller` metadata (MODEL-SPEC section 5)."""

FORMAT_VERSION = "1"
"""The one trace-file format version this module reads and writes
(`# jslew-trace: 1`)."""

MAX_ABS_VALUE = 1e100
"""Every number of a trace (times and channels) is finite and below this in
magnitude: a larger one is no measurement (a corrupted cell, a wrong unit), and
its square, which the error figure and ERA take, would overflow a float64."""

_VERSION_KEY = "jslew-trace"
_RESERVED_KEYS = (_VERSION_KEY, "atmosphere", "controller", "slew_deg")

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\Z")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)\Z", re.IGNORECASE)


class TraceError(InvalidInput):
    """A trace (or trace file) that breaks a rule of MODEL-SPEC section 8.

    Raised by `jslew.read_trace` for a refused file, with a message of the form
    `"<file>, line <n>: <rule>"`, and by [`Trace`][] / [`write_trace`][] for an
    invalid trace.
    """


# --------------------------------------------------------------------------- #
# Trace
# --------------------------------------------------------------------------- #


def _check_choice(value: Any, name: str, known: tuple[str, ...], where: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or value not in known:
        raise TraceError(f"{where}unknown {name} {value!r} (known: {', '.join(known)})")
    return value


def _check_slew(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool):
        raise TraceError(f"{where}slew_deg must be a number, got {value!r}")
    if isinstance(value, str):
        return _parse_slew(value, where)
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise TraceError(f"{where}slew_deg must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise TraceError(f"{where}slew_deg must be finite, got {value!r}")
    return out


def _parse_slew(text: str, where: str) -> float:
    text = text.strip()
    if _NONFINITE.match(text):
        raise TraceError(f"{where}slew_deg must be finite, got {text!r}")
    if not _NUMBER.match(text):
        raise TraceError(f"{where}slew_deg must be a number, got {text!r}")
    out = float(text)
    if not math.isfinite(out):
        raise TraceError(f"{where}slew_deg must be finite, got {text!r}")
    return out


def _check_meta(meta: Any, where: str) -> dict[str, str]:
    if not isinstance(meta, Mapping):
        raise TraceError(f"{where}meta must be a mapping of str to str")
    out: dict[str, str] = {}
    for key, value in meta.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TraceError(f"{where}meta must map str to str, got {key!r}: {value!r}")
        if not key or key != key.strip() or ":" in key or _has_newline(key):
            raise TraceError(
                f"{where}meta key {key!r} must be non-empty, without ':', line "
                "breaks or surrounding whitespace"
            )
        if key in _RESERVED_KEYS:
            raise TraceError(
                f"{where}meta key {key!r} is reserved; use the Trace field of that name"
            )
        if value != value.strip() or _has_newline(value):
            raise TraceError(
                f"{where}meta value {value!r} (key {key!r}) must have no line "
                "breaks or surrounding whitespace"
            )
        out[key] = value
    return out


def _has_newline(text: str) -> bool:
    return "\n" in text or "\r" in text


def _as_vector(value: Any, name: str, where: str) -> np.ndarray:
    try:
        out = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TraceError(f"{where}{name} must be an array of numbers") from None
    if out.ndim != 1:
        raise TraceError(f"{where}{name} must be one-dimensional, got shape {out.shape}")
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        raise TraceError(
            f"{where}{name} must be finite, got {float(out[bad[0]])!r} at sample {bad[0]}"
        )
    big = np.flatnonzero(np.abs(out) >= MAX_ABS_VALUE)
    if big.size:
        raise TraceError(
            f"{where}{name} must be finite and below {MAX_ABS_VALUE:g} in magnitude, got "
            f"{float(out[big[0]])!r} at sample {big[0]}"
        )
    out.flags.writeable = False
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Trace:
    """The signals of one slew, sampled at common times (MODEL-SPEC section 8).

    Plain numpy: a trace is data exchanged between tools, not something to
    differentiate. The arrays are float64 copies, made read-only.

    **Arguments:**

    - `t`: sample times, s, shape `(T,)`, finite and strictly increasing, with
        `T >= 2`.
    - `channels`: channel name to samples, V, each of shape `(T,)`.
        Every number of `t` and the channels is finite and below
        [`MAX_ABS_VALUE`][] (1e100) in magnitude.
        The names are a non-empty subset of [`CHANNELS`][]; they are stored in
        [`CHANNELS`][] order whatever order they are given in.
    - `atmosphere`: `"air"`, `"vacuum"` or `None` (unknown).
    - `controller`: `"output_feedback"`, `"torque_shaping"` or `None`.
    - `slew_deg`: the commanded slew, degrees, or `None`.
    - `meta`: every other metadata line, key to value, kept verbatim (keys
        without `:`, values without line breaks or surrounding whitespace).
    - `source`: the file the trace was read from, or `None`. Provenance only:
        it takes no part in `==`.

    **Raises:**

    [`TraceError`][] naming the field, its value and the rule broken.
    """

    t: np.ndarray
    channels: dict[str, np.ndarray]
    atmosphere: str | None = None
    controller: str | None = None
    slew_deg: float | None = None
    meta: dict[str, str] = dataclasses.field(default_factory=dict)
    source: str | None = None

    def __post_init__(self) -> None:
        where = "Trace: " if self.source is None else f"Trace ({self.source}): "
        t = _as_vector(self.t, "t", where)
        if t.size < 2:
            raise TraceError(f"{where}a trace needs at least 2 samples, got {t.size}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise TraceError(
                f"{where}t must be strictly increasing, got t[{i + 1}] = "
                f"{float(t[i + 1])!r} after t[{i}] = {float(t[i])!r}"
            )
        if not isinstance(self.channels, Mapping):
            raise TraceError(f"{where}channels must be a mapping name -> array")
        if not self.channels:
            raise TraceError(f"{where}a trace needs at least one channel")
        for name in self.channels:
            if name not in CHANNELS:
                raise TraceError(f"{where}unknown channel {name!r} (known: {', '.join(CHANNELS)})")
        channels: dict[str, np.ndarray] = {}
        for name in CHANNELS:
            if name in self.channels:
                y = _as_vector(self.channels[name], f"channel {name!r}", where)
                if y.shape != t.shape:
                    raise TraceError(
                        f"{where}channel {name!r} has {y.size} samples but t has {t.size}"
                    )
                channels[name] = y
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(
            self,
            "atmosphere",
            _check_choice(self.atmosphere, "atmosphere", ATMOSPHERES, where),
        )
        object.__setattr__(
            self,
            "controller",
            _check_choice(self.controller, "controller", CONTROLLERS, where),
        )
        object.__setattr__(self, "slew_deg", _check_slew(self.slew_deg, where))
        object.__setattr__(self, "meta", _check_meta(self.meta, where))
        if self.source is not None:
            object.__setattr__(self, "source", str(self.source))

    @classmethod
    def from_simulation(
        cls,
        sim: Any,
        model: Any,
        *,
        slew_deg: float,
        channels: Sequence[str] | None = None,
        meta: dict[str, str] | None = None,
    ) -> Trace:
        """An (eager, successful) `jslew.Simulation` of `model` as a trace.

        **Arguments:**

        - `sim`: what `jslew.simulate` returned.
        - `model`: the `jslew.SlewModel` simulated (its atmosphere and controller are
            recorded).
        - `slew_deg`: the slew simulated, degrees.
        - `channels`: which channels to keep; default all.
        - `meta`: extra metadata lines.

        **Raises:** `jslew.SolveError` where the simulation failed (its status named).
        """
        # The model and the solve are layers below this one, imported where they are
        # used: reading and writing traces needs no JAX.
        from ..model._controllers import controller_name
        from ..solve._status import OK, STATUS, SolveError

        if int(sim.status) != OK:
            raise SolveError(f"simulation failed ({STATUS[int(sim.status)]}): no trace")
        names = tuple(sim.outputs) if channels is None else tuple(channels)
        return cls(
            t=np.asarray(sim.ts),
            channels={k: np.asarray(sim.outputs[k]) for k in names},
            atmosphere=model.atmosphere.name,
            controller=controller_name(model.controller),
            slew_deg=float(slew_deg),
            meta=dict(meta or {}),
        )

    @property
    def channel_names(self) -> tuple[str, ...]:
        """The channels present, in [`CHANNELS`][] order."""
        return tuple(self.channels)

    def as_array(self, names: Sequence[str] | None = None) -> np.ndarray:
        """The channels as one array.

        **Arguments:**

        - `names`: the channels to take, in the order wanted; `None` for all
            of [`Trace.channel_names`][].

        **Returns:**

        A new float64 array of shape `(T, len(names))`.

        **Raises:**

        `ValueError` if a name is not a channel of this trace.
        """
        if names is None:
            names = self.channel_names
        elif isinstance(names, str):
            raise InvalidInput(
                f"names must be a sequence of channel names, got the string "
                f"{names!r}; write [{names!r}]"
            )
        missing = [name for name in names if name not in self.channels]
        if missing:
            raise InvalidInput(
                f"channel(s) {', '.join(map(repr, missing))} not in this trace "
                f"(it has {', '.join(self.channel_names)})"
            )
        if len(names) == 0:
            return np.empty((self.t.size, 0), dtype=np.float64)
        return np.stack([self.channels[name] for name in names], axis=1)

    def window(self, t_start: float, t_end: float) -> Trace:
        """The samples with `t_start <= t <= t_end`, metadata unchanged.

        **Arguments:**

        - `t_start`: start of the window, s.
        - `t_end`: end of the window, s; `t_end >= t_start`.

        **Returns:**

        A new [`Trace`][].

        **Raises:**

        [`TraceError`][] if the bounds are not finite or out of order, or if
        fewer than 2 samples fall in the window.
        """
        t_start, t_end = float(t_start), float(t_end)
        if not (math.isfinite(t_start) and math.isfinite(t_end)):
            raise TraceError(f"window bounds must be finite, got [{t_start!r}, {t_end!r}]")
        if t_end < t_start:
            raise TraceError(f"window needs t_start <= t_end, got [{t_start!r}, {t_end!r}]")
        keep = (self.t >= t_start) & (self.t <= t_end)
        n = int(np.count_nonzero(keep))
        if n < 2:
            raise TraceError(
                f"window [{t_start!r}, {t_end!r}] holds {n} sample(s); a trace needs at least 2"
            )
        return Trace(
            t=self.t[keep],
            channels={name: y[keep] for name, y in self.channels.items()},
            atmosphere=self.atmosphere,
            controller=self.controller,
            slew_deg=self.slew_deg,
            meta=dict(self.meta),
            source=self.source,
        )

    def __eq__(self, other: object) -> bool:
        """Exact equality of samples and metadata; `source` is ignored."""
        if not isinstance(other, Trace):
            return NotImplemented
        return (
            self.channel_names == other.channel_names
            and np.array_equal(self.t, other.t)
            and all(np.array_equal(y, other.channels[name]) for name, y in self.channels.items())
            and self.atmosphere == other.atmosphere
            and self.controller == other.controller
            and self.slew_deg == other.slew_deg
            and self.meta == other.meta
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Trace(T={self.t.size}, t=[{self.t[0]:g}, {self.t[-1]:g}] s, "
            f"channels={self.channel_names}, atmosphere={self.atmosphere!r}, "
            f"controller={self.controller!r}, slew_deg={self.slew_deg!r}, "
            f"meta={self.meta!r}, source={self.source!r})"
        )


# --------------------------------------------------------------------------- #
# Reading
# --------------------------------------------------------------------------- #


def _parse_number(text: str, refuse: Any, what: str) -> float:
    field = text.strip()
    if _NONFINITE.match(field):
        refuse(f"{what} is not finite ({field!r}); NaN and inf are refused")
    if not _NUMBER.match(field):
        refuse(f"{what} is not a number ({field!r})")
    value = float(field)
    if not math.isfinite(value):
        refuse(f"{what} is not finite ({field!r} overflows a float64)")
    if abs(value) >= MAX_ABS_VALUE:
        refuse(f"{what} = {field}: must be finite and below {MAX_ABS_VALUE:g} in magnitude")
    return value


def read_text(name: str, error: type[Exception], what: str) -> str:
    """The UTF-8 text of file `name` (a BOM dropped), or `error("<name>: <what>: <why>")`
    in one line: no such file, not UTF-8 text, or the system's reason."""
    try:
        return Path(name).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(f"{name}: {what}: no such file") from None
    except UnicodeDecodeError as e:
        raise error(f"{name}: {what}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise error(f"{name}: {what}: {e.strerror or e}") from None


def read_trace_file(
    path: str | os.PathLike[str],
    *,
    atmosphere: str | None = None,
    controller: str | None = None,
    slew_deg: float | str | None = None,
) -> Trace:
    """The trace file `path` (MODEL-SPEC section 8), parsed and checked whole: the
    reading of a trace file behind `jslew.read_trace` (`jslew.io._read`), whose
    docstring states the format, the overrides and every refusal (a `TraceError`). A
    lab file is `jslew.read_trace`'s to refuse or import before this is called."""
    name = os.fspath(path)
    text = read_text(name, TraceError, "cannot read trace file")

    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the final newline ends the last line, it opens none
    if not any(line.strip() for line in lines):
        raise TraceError(f"{name}, line 1: file is empty")

    lineno = 0

    def refuse(rule: str) -> Any:
        raise TraceError(f"{name}, line {lineno}: {rule}")

    # Metadata, up to the header.
    meta: dict[str, str] = {}
    meta_lines: dict[str, int] = {}
    header: list[str] | None = None
    header_lineno = 0
    body_start = len(lines)
    for index, line in enumerate(lines):
        lineno = index + 1
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, colon, value = stripped[1:].partition(":")
            key, value = key.strip(), value.strip()
            if not colon or not key:
                refuse(f"malformed metadata line {stripped!r}: expected '# key: value'")
            if key in meta:
                refuse(f"metadata key {key!r} repeated (first on line {meta_lines[key]})")
            if key == _VERSION_KEY and value != FORMAT_VERSION:
                # Checked at once: what follows may be in a format unknown here.
                refuse(
                    f"unknown format version {value!r} (this reader knows "
                    f"'{_VERSION_KEY}: {FORMAT_VERSION}')"
                )
            meta[key] = value
            meta_lines[key] = lineno
            continue
        header = [field.strip() for field in stripped.split(",")]
        header_lineno = lineno
        body_start = index + 1
        break

    # Metadata values, checked at their own lines.
    def at(key: str) -> str:
        return f"{name}, line {meta_lines[key]}: "

    file_atmosphere = file_controller = file_slew = None
    if "atmosphere" in meta:
        file_atmosphere = _check_choice(
            meta["atmosphere"], "atmosphere", ATMOSPHERES, at("atmosphere")
        )
    if "controller" in meta:
        file_controller = _check_choice(
            meta["controller"], "controller", CONTROLLERS, at("controller")
        )
    if "slew_deg" in meta:
        file_slew = _parse_slew(meta["slew_deg"], at("slew_deg"))
    extra = {k: v for k, v in meta.items() if k not in _RESERVED_KEYS}

    # Header.
    if header is None:
        lineno = len(lines) + 1
        refuse("no header row (expected 't,<channels>' after the metadata)")
    lineno = header_lineno
    first = header[0]
    if _NUMBER.match(first) or _NONFINITE.match(first):
        refuse(f"no header row: expected 't,<channels>', found data {first!r}")
    if first != "t":
        refuse(f"header must start with column 't', found {first!r}")
    columns = header[1:]
    if not columns:
        refuse("header has no channels (expected 't,<channels>')")
    seen: set[str] = {"t"}
    for column in columns:
        if not column:
            refuse("header has an empty column name")
        if column in seen:
            refuse(f"duplicate column {column!r} in header")
        if column not in CHANNELS:
            refuse(f"unknown channel {column!r} in header (known: {', '.join(CHANNELS)})")
        seen.add(column)

    # Rows.
    n_fields = len(header)
    rows: list[list[float]] = []
    t_prev = -math.inf
    last_lineno = header_lineno
    for index in range(body_start, len(lines)):
        lineno = index + 1
        stripped = lines[index].strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            refuse(
                "metadata or comment line after the header (metadata must "
                "come before the header row)"
            )
        fields = stripped.split(",")
        if len(fields) != n_fields:
            refuse(f"row has {len(fields)} fields, header has {n_fields} ({','.join(header)})")
        row = [
            _parse_number(field, refuse, f"field {j + 1} ({header[j]})")
            for j, field in enumerate(fields)
        ]
        if not row[0] > t_prev:
            refuse(f"t must be strictly increasing, got {row[0]!r} after {t_prev!r}")
        t_prev = row[0]
        rows.append(row)
        last_lineno = lineno
    if len(rows) < 2:
        lineno = last_lineno
        refuse(f"a trace needs at least 2 samples, file has {len(rows)}")

    # Overrides.
    override = f"{name}: command-line override: "
    atmosphere = _check_choice(atmosphere, "atmosphere", ATMOSPHERES, override)
    controller = _check_choice(controller, "controller", CONTROLLERS, override)
    slew = _check_slew(slew_deg, override)

    data = np.array(rows, dtype=np.float64)
    return Trace(
        t=data[:, 0],
        channels={column: data[:, j + 1] for j, column in enumerate(columns)},
        atmosphere=file_atmosphere if atmosphere is None else atmosphere,
        controller=file_controller if controller is None else controller,
        slew_deg=file_slew if slew is None else slew,
        meta=extra,
        source=name,
    )


# --------------------------------------------------------------------------- #
# Writing
# --------------------------------------------------------------------------- #


def _formatter(precision: int | None) -> Any:
    if precision is None:
        return lambda x: repr(float(x))
    spec = f"%.{precision}g"
    return lambda x: spec % x


def write_trace(
    path: str | os.PathLike[str],
    trace: Trace,
    *,
    precision: int | None = 10,
) -> None:
    """Write a trace file that `jslew.read_trace` reads back.

    Writes `# jslew-trace: 1`, then `atmosphere`, `controller` and `slew_deg`
    where known, then `trace.meta` in order, then the header and one row per
    sample, with `\\n` line endings.

    The file is written atomically: to a temporary file in the same directory,
    then moved over `path` with `os.replace`, so a reader sees the old file or
    the whole new one, and a failed write leaves `path` as it was.

    **Arguments:**

    - `path`: the file to write (replaced if it exists; missing parent folders
        are made).
    - `trace`: the [`Trace`][].
    - `precision`: significant digits of the samples, written `%.{precision}g`;
        reading back gives exactly `float("%.{precision}g" % x)`. `None` writes
        `repr(x)`, which reads back bit for bit. `slew_deg` is always written
        with `repr`.

    **Raises:**

    `ValueError` for a bad `precision`; [`TraceError`][] if `trace` is not a
    [`Trace`][], or if `t` rounded to `precision` digits is no longer strictly
    increasing (nothing is written then); `OSError` if the file cannot be
    written.
    """
    if not isinstance(trace, Trace):
        raise TraceError(f"trace must be a Trace, got {type(trace).__name__}")
    if precision is not None and (
        isinstance(precision, bool) or not isinstance(precision, int) or not 1 <= precision <= 17
    ):
        raise InvalidInput(f"precision must be an int in 1..17 or None, got {precision!r}")
    fmt = _formatter(precision)
    t_text = [fmt(x) for x in trace.t]
    t_back = np.array([float(x) for x in t_text])
    if np.any(np.diff(t_back) <= 0):
        i = int(np.flatnonzero(np.diff(t_back) <= 0)[0])
        raise TraceError(
            f"t rounded to precision={precision} is not strictly increasing "
            f"(t[{i}] = {float(trace.t[i])!r} and t[{i + 1}] = {float(trace.t[i + 1])!r} "
            f"both write as {t_text[i]!r} / {t_text[i + 1]!r}); write with a "
            "higher precision"
        )

    out = [f"# {_VERSION_KEY}: {FORMAT_VERSION}"]
    if trace.atmosphere is not None:
        out.append(f"# atmosphere: {trace.atmosphere}")
    if trace.controller is not None:
        out.append(f"# controller: {trace.controller}")
    if trace.slew_deg is not None:
        out.append(f"# slew_deg: {trace.slew_deg!r}")
    for key, value in trace.meta.items():
        out.append(f"# {key}: {value}".rstrip())
    out.append(",".join(("t", *trace.channel_names)))
    columns = [[fmt(x) for x in y] for y in trace.channels.values()]
    for i, t in enumerate(t_text):
        out.append(",".join([t, *(column[i] for column in columns)]))
    content = "\n".join(out) + "\n"

    write_bytes(path, content.encode("utf-8"))

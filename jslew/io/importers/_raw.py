"""What a format reader returns: the columns of a lab file, as found, before any
mapping, unit or time rule is applied."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._traces import _NUMBER, TraceError


class TraceImportError(TraceError):
    """A lab file [`import_trace`][] refuses: one line naming the file, the field and
    the rule (`"<file>: column 'SG1 [mV]': <rule>"`). A [`TraceError`][], so a caller
    that catches trace-file refusals catches these too."""


@dataclasses.dataclass(frozen=True)
class RawColumn:
    """One recorded signal as the file holds it.

    **Fields:**

    - `name`: the column's name in the file (a CSV header cell, a MATLAB variable, a
      TDMS `group/channel`, an HDF5 dataset path without the leading `/`).
    - `values`: the samples, float64, shape `(N,)`.
    - `unit`: the unit the file gives (a `[...]` or `(...)` suffix of a CSV header
      cell, TDMS `unit_string`, an HDF5 `units`/`unit` attribute), or `None`.
    - `t0`, `dt`: the column's own clock where the file gives one (TDMS
      `wf_start_offset` / `wf_increment`, HDF5 attributes of those names), s; else
      `None`.
    - `aliases`: other names the column answers to (a TDMS channel by its bare name,
      an HDF5 dataset by its last path element) when they are unique in the file.
    - `lines`: where the samples are in a text file (CSV): the file's line of each
      sample (1-based), so that a refusal names the line a user can open; `None` for
      binary formats, whose refusals name the sample's index in the file (from 0).
    """

    name: str
    values: np.ndarray
    unit: str | None = None
    t0: float | None = None
    dt: float | None = None
    aliases: tuple[str, ...] = ()
    lines: np.ndarray | None = None

    def where(self, i: int) -> str:
        """Where sample `i` is in the file: `"line 402"` or `"sample 400"` (from 0)."""
        return f"sample {int(i)}" if self.lines is None else f"line {int(self.lines[i])}"

    def sliced(self, keep) -> RawColumn:
        """The samples `values[keep]` (`keep` a slice), their clock moved with them."""
        start = keep.indices(self.values.size)[0]
        t0 = self.t0 + start * self.dt if self.dt is not None and self.t0 is not None else self.t0
        lines = None if self.lines is None else self.lines[keep]
        return dataclasses.replace(self, values=self.values[keep], t0=t0, lines=lines)


@dataclasses.dataclass(frozen=True)
class UnreadColumn:
    """A column of the file that is no signal (text, a cell array, true/false values,
    a single sample): kept only to say why when it is asked for, rather than "no
    column".

    **Fields:** `name` and `aliases` as in [`RawColumn`][]; `why`: what it holds and
    where its first non-number is (`"holds non-numbers (text; the first non-number,
    sample 0, is 'high')"`).
    """

    name: str
    why: str
    aliases: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class RawRecord:
    """The columns of one lab file.

    **Fields:**

    - `path`: the file.
    - `format`: `"csv"`, `"mat"`, `"mat-v7.3"`, `"tdms"` or `"hdf5"`.
    - `columns`: the numeric one-dimensional signals, in file order.
    - `unread`: the columns that are no signal ([`UnreadColumn`][]), so that asking
      for one says why instead of "no column".
    """

    path: str
    format: str
    columns: tuple[RawColumn, ...]
    unread: tuple[UnreadColumn, ...] = ()

    def refuse(self, rule: str, column: str | None = None) -> TraceImportError:
        """The refusal for this file (and column), ready to raise."""
        where = f"{self.path}: column {column!r}: " if column is not None else f"{self.path}: "
        return TraceImportError(where + rule)

    def find(self, name: str) -> RawColumn:
        """The column called `name` (or answering to it as an alias).

        **Raises:** [`TraceImportError`][] naming the columns the file has.
        """
        for col in self.columns:
            if col.name == name:
                return col
        hits = [col for col in self.columns if name in col.aliases]
        if len(hits) == 1:
            return hits[0]
        self.check_read(name)
        listing = ", ".join(repr(c.name) for c in self.columns[:12])
        more = f" and {len(self.columns) - 12} more" if len(self.columns) > 12 else ""
        raise self.refuse(f"no column {name!r} (the file has {listing}{more})")

    def check_read(self, name: str) -> None:
        """Refuse `name` where it is (or answers for) a column that is no signal.

        **Raises:** [`TraceImportError`][] `"<file>: column '<name>': <why>"`.
        """
        hits = [c for c in self.unread if c.name == name] or [
            c for c in self.unread if name in c.aliases
        ]
        if hits:
            raise self.refuse(hits[0].why, hits[0].name)


def non_numbers(values, kind: str | None = None) -> str:
    """Why a column of non-numbers is no signal, for [`UnreadColumn.why`][]: `kind`
    where the reader knows it (`"a MATLAB char array"`), then where the first element
    that is not a number is, or that every element is a number stored as text."""
    arr = np.asarray(values)
    head = f"holds non-numbers ({kind}; " if kind else "holds non-numbers ("
    if arr.dtype.kind == "b":
        return f"{head}true/false values)"
    if arr.dtype.kind == "c":
        return f"{head}complex numbers; a channel is real)"
    if arr.dtype.names:
        return f"{head}a table with fields {', '.join(map(repr, arr.dtype.names[:6]))})"
    flat = arr.astype(object).reshape(-1)
    for i, v in enumerate(flat):
        if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
            continue
        text = v.decode("utf-8", "replace") if isinstance(v, bytes) else v
        if isinstance(text, str) and _NUMBER.match(text.strip()):
            continue
        shown = repr(text) if isinstance(text, str) else f"a {type(v).__name__}"
        shown = shown if len(shown) <= 40 else shown[:36] + "...'"
        return f"{head}text; the first non-number, sample {i}, is {shown})"
    return f"{head}numbers stored as text or in a cell array; store a numeric vector)"


def unique_aliases(names: list[str], short: list[str]) -> list[tuple[str, ...]]:
    """Per column, its short name as an alias where no other column has it."""
    counts: dict[str, int] = {}
    for s in short:
        counts[s] = counts.get(s, 0) + 1
    return [
        (s,) if counts[s] == 1 and s != n and s not in names else ()
        for n, s in zip(names, short, strict=True)
    ]

"""What a format reader returns: the columns of a lab file, as found, before any
mapping, unit or time rule is applied."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._traces import TraceError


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
    """

    name: str
    values: np.ndarray
    unit: str | None = None
    t0: float | None = None
    dt: float | None = None
    aliases: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class RawRecord:
    """The columns of one lab file.

    **Fields:**

    - `path`: the file.
    - `format`: `"csv"`, `"mat"`, `"mat-v7.3"`, `"tdms"` or `"hdf5"`.
    - `columns`: the numeric one-dimensional signals, in file order.
    """

    path: str
    format: str
    columns: tuple[RawColumn, ...]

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
        listing = ", ".join(repr(c.name) for c in self.columns[:12])
        more = f" and {len(self.columns) - 12} more" if len(self.columns) > 12 else ""
        raise self.refuse(f"no column {name!r} (the file has {listing}{more})")


def unique_aliases(names: list[str], short: list[str]) -> list[tuple[str, ...]]:
    """Per column, its short name as an alias where no other column has it."""
    counts: dict[str, int] = {}
    for s in short:
        counts[s] = counts.get(s, 0) + 1
    return [
        (s,) if counts[s] == 1 and s != n and s not in names else ()
        for n, s in zip(names, short, strict=True)
    ]

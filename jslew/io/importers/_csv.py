"""Lab CSV files: any header, any of `,` `;` or tab between fields, `#` comment
lines before the header, units as a `[unit]` or `(unit)` suffix of a header cell."""

from __future__ import annotations

import csv
import math
import os
import re

import numpy as np

from .._traces import MAX_ABS_VALUE, read_text
from ._raw import RawColumn, RawRecord, TraceImportError, unique_aliases
from ._units import split_header_unit

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\Z")
_DELIMITERS = (",", ";", "\t")


def read_csv_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read a lab CSV file's columns.

    Blank lines and, before the header, lines starting with `#` are skipped. The
    first other line is the header; its delimiter is the one of `,`, `;`, tab that it
    holds most often. Every later line is a row of decimal numbers, one per header
    cell. A cell `"SG1 [mV]"` names the column `SG1 [mV]`, which also answers to `SG1`
    where no other column is so called, and gives the unit `mV`.

    **Raises:** [`TraceImportError`][] `"<file>, line <n>: column '<name>': <rule>"`
    for an unreadable or empty file, an empty or repeated header cell, a row with the
    wrong number of fields (a last line with fewer is said to look cut short), a field
    that is not a number, NaN, inf, or of magnitude 1e100 or more (as
    `jslew.read_trace` refuses).
    """
    name = os.fspath(path)
    text = read_text(name, TraceImportError, "cannot read")
    lines = text.splitlines()
    header_at = next(
        (i for i, line in enumerate(lines) if line.strip() and not line.lstrip().startswith("#")),
        None,
    )
    if header_at is None:
        raise TraceImportError(f"{name}: no header row (the file has no data lines)")
    head = lines[header_at]
    delimiter = max(_DELIMITERS, key=head.count)
    cells = [c.strip() for c in next(csv.reader([head], delimiter=delimiter))]
    where = f"{name}, line {header_at + 1}: "
    if any(not c for c in cells):
        raise TraceImportError(f"{where}header has an empty column name ({head.strip()!r})")
    seen: set[str] = set()
    for c in cells:
        if c in seen:
            raise TraceImportError(f"{where}column {c!r} appears twice in the header")
        seen.add(c)
    last = max((i for i, line in enumerate(lines) if line.strip()), default=header_at)
    rows: list[list[float]] = []
    at: list[int] = []
    for index in range(header_at + 1, len(lines)):
        line = lines[index]
        if not line.strip():
            continue
        where = f"{name}, line {index + 1}: "
        fields = next(csv.reader([line], delimiter=delimiter))
        if len(fields) != len(cells):
            cut = (
                " (the last line: the file looks cut short; an export that was interrupted?)"
                if index == last and len(fields) < len(cells)
                else ""
            )
            raise TraceImportError(
                f"{where}row has {len(fields)} fields, the header has {len(cells)}{cut}"
            )
        row = []
        for cell, field in zip(cells, fields, strict=True):
            field = field.strip()
            if not _NUMBER.match(field):
                what = "is empty" if not field else f"is not a number ({field!r})"
                if field.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                    what = f"is {field!r}; NaN and inf are refused (cut or fill the gap)"
                raise TraceImportError(f"{where}column {cell!r}: the field {what}")
            value = float(field)
            if not math.isfinite(value):
                raise TraceImportError(f"{where}column {cell!r}: {field!r} overflows a float64")
            if abs(value) >= MAX_ABS_VALUE:
                raise TraceImportError(
                    f"{where}column {cell!r}: {field} is not below {MAX_ABS_VALUE:g} in "
                    "magnitude (no measurement: a corrupted cell or a wrong unit?)"
                )
            row.append(value)
        rows.append(row)
        at.append(index + 1)
    if len(rows) < 2:
        raise TraceImportError(f"{name}: {len(rows)} data row(s); a trace needs at least 2")
    data = np.array(rows, dtype=np.float64)
    lines_at = np.array(at, dtype=np.int64)
    lines_at.flags.writeable = False
    short, units = zip(*(split_header_unit(c) for c in cells), strict=True)
    aliases = unique_aliases(cells, list(short))
    columns = tuple(
        RawColumn(name=c, values=data[:, j], unit=units[j], aliases=aliases[j], lines=lines_at)
        for j, c in enumerate(cells)
    )
    return RawRecord(path=name, format="csv", columns=columns)

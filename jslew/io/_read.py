"""`read_trace`: a trace from a trace file, or from a lab file through a mapping.

Above both kinds of reader: the trace-file format (`jslew.io._traces`) and the lab
files' importers (`jslew.io.importers`), which make their traces with it.
"""

from __future__ import annotations

import os
from typing import Any

from ._traces import Trace, TraceError, read_trace_file
from .importers._formats import _SUFFIXES, read_columns

__all__ = ["read_trace"]


def read_trace(
    path: str | os.PathLike[str],
    *,
    atmosphere: str | None = None,
    controller: str | None = None,
    slew_deg: float | str | None = None,
    mapping: Any = None,
) -> Trace:
    """Read a trace file (MODEL-SPEC section 8), or a lab file through a mapping.

    The file is UTF-8 (a byte-order mark is allowed), with any line endings.
    Blank lines are skipped. Before the header, every line starting with `#`
    must be metadata `# key: value` (key and value stripped of surrounding
    whitespace, each key once); the keys `jslew-trace` (format version, must
    be `1`), `atmosphere`, `controller` and `slew_deg` fill the fields of the
    same name, every other key goes verbatim into `Trace.meta`. Then one
    header row `t,<channels>`, then rows of decimal numbers, one per sample.

    The whole file is parsed and checked before the trace is made: nothing
    half-read is returned.

    **Arguments:**

    - `path`: the file.
    - `atmosphere`, `controller`, `slew_deg`: command-line overrides; where not
        `None` they beat the file's metadata. They are checked like metadata.
        A file whose own metadata breaks a rule is refused even where an
        override would replace that value.
    - `mapping`: a `jslew.TraceMapping`: read `path` as a lab file (CSV with any
        header, `.mat`, TDMS, HDF5) through `jslew.import_trace` with it, and
        return its trace (`docs/import.md`). `None` (default): `path` is a trace
        file.

    **Returns:**

    A `jslew.Trace` with `source=str(path)`.

    **Raises:**

    `jslew.TraceError` with a message `"<file>, line <n>: <rule>"` for: a `.mat`, TDMS or
    HDF5 file without a `mapping` (`"<file>: ..."`, what its reader finds wrong with it,
    else that it needs one); a missing, unreadable or empty file; a malformed metadata
    line, a repeated metadata key, an unknown format version, an unknown atmosphere or
    controller, a non-numeric or non-finite `slew_deg`; no header row, a header whose
    first column is not `t`, an empty, unknown or repeated column name, no channels; a
    `#` line after the header, a row with the wrong number of fields, a non-numeric
    field, NaN or inf, a number of magnitude `MAX_ABS_VALUE` (1e100) or more (the
    message names the field: its column number and name), `t` not strictly increasing;
    fewer than 2 samples.
    """
    if mapping is not None:
        from .importers import import_trace

        return import_trace(
            path, mapping, atmosphere=atmosphere, controller=controller, slew_deg=slew_deg
        ).trace
    name = os.fspath(path)
    _refuse_lab_file(name)
    return read_trace_file(name, atmosphere=atmosphere, controller=controller, slew_deg=slew_deg)


def _refuse_lab_file(name: str) -> None:
    """A `.mat`, TDMS or HDF5 file given as a trace file: refused with one line that
    says what is wrong with the file itself where its reader finds something (empty,
    cut short), else how to read it (the mapping, or `jslew import`)."""
    fmt = _SUFFIXES.get(os.path.splitext(name)[1].lower())
    if fmt in (None, "csv") or not os.path.isfile(name):
        return
    read_columns(name, fmt)
    label = {"mat": "a MATLAB", "tdms": "a TDMS", "hdf5": "an HDF5"}[fmt]
    raise TraceError(
        f"{name}: {label} lab file, not a trace file (MODEL-SPEC section 8): map its "
        "columns (the options --map CH=COLUMN,... of jslew import, or "
        "mapping=jslew.TraceMapping(...)), or convert it with jslew import"
    )

"""Which reader reads a file: by `format`, else by the file's suffix."""

from __future__ import annotations

import os

from ._csv import read_csv_columns
from ._hdf5 import read_hdf5_columns
from ._mat import read_mat_columns
from ._raw import RawRecord, TraceImportError
from ._tdms import read_tdms_columns

FORMATS = ("csv", "mat", "tdms", "hdf5")
"""The formats [`import_trace`][] reads."""

_READERS = {
    "csv": read_csv_columns,
    "mat": read_mat_columns,
    "tdms": read_tdms_columns,
    "hdf5": read_hdf5_columns,
}
_SUFFIXES = {
    ".csv": "csv",
    ".txt": "csv",
    ".tsv": "csv",
    ".mat": "mat",
    ".tdms": "tdms",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".hdf": "hdf5",
    ".he5": "hdf5",
}


def format_of(path: str | os.PathLike[str], format: str | None = None) -> str:
    """The format of `path`: `format` where given, else from the suffix
    (`.csv .txt .tsv`, `.mat`, `.tdms`, `.h5 .hdf5 .hdf .he5`).

    **Raises:** [`TraceImportError`][] for an unknown format or suffix.
    """
    name = os.fspath(path)
    if format is not None:
        if format not in FORMATS:
            raise TraceImportError(
                f"{name}: format {format!r} unknown (known: {', '.join(FORMATS)})"
            )
        return format
    suffix = os.path.splitext(name)[1].lower()
    if suffix not in _SUFFIXES:
        raise TraceImportError(
            f"{name}: cannot tell the format from the suffix {suffix or '(none)'!r} "
            f"(known: {', '.join(sorted(_SUFFIXES))}); name it with format= / --format"
        )
    return _SUFFIXES[suffix]


def read_columns(path: str | os.PathLike[str], format: str | None = None) -> RawRecord:
    """The columns of a lab file, read by the reader of its format (h5py and npTDMS
    are imported only when a file needs them)."""
    return _READERS[format_of(path, format)](path)

"""MATLAB `.mat` files: v4-v7 through `scipy.io.loadmat`, v7.3 (HDF5 inside)
through `h5py`."""

from __future__ import annotations

import os

import numpy as np

from ._raw import (
    RawColumn,
    RawRecord,
    TraceImportError,
    UnreadColumn,
    non_numbers,
    unique_aliases,
)

# What scipy.io.loadmat raises on a file cut short, by exception type and a part of
# its message ("" for any): a header cut (IndexError), a variable cut (OSError,
# TypeError), a compressed variable cut (ValueError), fewer than the header's bytes,
# a v7.3 file shorter than its HDF5 superblock declares.
_CUT_SHORT = (
    ("MatReadError", "truncated"),
    ("IndexError", ""),
    ("OSError", "could not read bytes"),
    ("OSError", "truncated file"),  # h5py, a v7.3 file
    ("TypeError", "buffer is too small"),
    ("ValueError", "did not fully consume"),
)


def _columns_of(name: str, value, out: list, other: list) -> None:
    """Numeric vectors as columns; an `N x k` matrix (N > k) as `name(:,j)`; struct
    fields as `name.field`. Text, cells and logical arrays go to `other` (asked for,
    they are refused as non-numbers); scalars and struct arrays are skipped."""
    if hasattr(value, "_fieldnames"):  # scipy's mat_struct
        for field in value._fieldnames:
            _columns_of(f"{name}.{field}", getattr(value, field), out, other)
        return
    arr = np.asarray(value)
    if arr.dtype.names:
        if arr.size == 1:
            for field in arr.dtype.names:
                _columns_of(f"{name}.{field}", arr[field].reshape(-1)[0], out, other)
        return
    if arr.dtype.kind not in "fiu":
        kind = {"U": "a MATLAB char array", "S": "a MATLAB char array", "O": "a cell array",
                "b": "a logical array"}.get(arr.dtype.kind)  # fmt: skip
        other.append((name, non_numbers(arr, kind)))
        return
    arr = np.squeeze(arr)
    if arr.ndim == 1 and arr.size >= 2:
        out.append((name, arr.astype(np.float64)))
    elif arr.ndim == 2:
        if arr.shape[0] < arr.shape[1]:
            for j in range(arr.shape[0]):
                out.append((f"{name}({j + 1},:)", arr[j].astype(np.float64)))
        else:
            for j in range(arr.shape[1]):
                out.append((f"{name}(:,{j + 1})", arr[:, j].astype(np.float64)))


def _refusal(name: str, size: int, e: Exception) -> TraceImportError:
    """One line for what `loadmat` (or h5py) raised: a file cut short said so."""
    kind, text = type(e).__name__, str(e).splitlines()[0] if str(e) else ""
    if any(kind == k and part in text.lower() for k, part in _CUT_SHORT):
        return TraceImportError(
            f"{name}: not a readable MATLAB file: cut short or damaged ({size} bytes; "
            f"{text or kind})"
        )
    return TraceImportError(f"{name}: not a readable MATLAB file ({kind}: {text})")


def read_mat_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric vectors of a MATLAB file.

    Each numeric vector variable is a column of its name; a matrix with more rows than
    columns gives one column per matrix column, `data(:,1)`, `data(:,2)`, ... (the
    transposed layout `data(1,:)` for the other way round); struct fields are
    `s.field`. MATLAB files hold no units. v7.3 files are HDF5 files and are read with
    `h5py` (the same naming).

    **Raises:** [`TraceImportError`][], one line naming the file: a missing or empty
    file, a file that is not a MATLAB file or is cut short (what scipy or h5py found,
    in one line), or one without a numeric vector.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    size = os.path.getsize(name)
    if size == 0:
        raise TraceImportError(f"{name}: not a readable MATLAB file: the file is empty (0 bytes)")
    import scipy.io

    found: list[tuple[str, np.ndarray]] = []
    other: list[tuple[str, str]] = []
    try:
        try:
            data = scipy.io.loadmat(name, squeeze_me=True, struct_as_record=False)
        except NotImplementedError:  # v7.3: an HDF5 file
            fmt = "mat-v7.3"
            _read_v73(name, found, other)
        else:
            fmt = "mat"
            for key, value in data.items():
                if not key.startswith("__"):
                    _columns_of(key, value, found, other)
    except Exception as e:  # scipy raises MatReadError, IndexError, OSError, ...
        raise _refusal(name, size, e) from None
    if not found:
        what = f" (only non-numbers: {', '.join(repr(n) for n, _ in other[:6])})" if other else ""
        raise TraceImportError(f"{name}: the MATLAB file holds no numeric vector{what}")
    names = [n for n, _ in found] + [n for n, _ in other]  # aliases unique over both
    aliases = unique_aliases(names, [n.rsplit(".", 1)[-1] for n in names])
    columns = tuple(
        RawColumn(name=n, values=v, aliases=a) for (n, v), a in zip(found, aliases, strict=False)
    )
    unread = tuple(
        UnreadColumn(name=n, why=w, aliases=a)
        for (n, w), a in zip(other, aliases[len(found) :], strict=True)
    )
    return RawRecord(path=name, format=fmt, columns=columns, unread=unread)


def _read_v73(name: str, out: list, other: list) -> None:
    import h5py

    def visit(prefix: str, group) -> None:
        for key in group:
            if key.startswith("#"):
                continue  # '#refs#', '#subsystem#': MATLAB's internals
            item = group[key]
            full = f"{prefix}.{key}" if prefix else key
            if isinstance(item, h5py.Group):
                visit(full, item)
                continue
            cls = item.attrs.get("MATLAB_class")
            cls = cls.decode() if isinstance(cls, bytes) else cls
            if cls in ("char", "cell", "logical"):
                other.append((full, f"holds non-numbers (a MATLAB {cls} array)"))
                continue
            if item.dtype.kind not in "fiu":
                other.append((full, non_numbers(item[()])))
                continue
            # h5py sees MATLAB's column-major arrays transposed.
            _columns_of(full, np.asarray(item[()]).T, out, other)

    with h5py.File(name, "r") as f:
        visit("", f)

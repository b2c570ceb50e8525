"""MATLAB `.mat` files: v4-v7 through `scipy.io.loadmat`, v7.3 (HDF5 inside)
through `h5py`."""

from __future__ import annotations

import os

import numpy as np

from ._raw import RawColumn, RawRecord, TraceImportError, unique_aliases


def _columns_of(name: str, value, out: list[tuple[str, np.ndarray]]) -> None:
    """Numeric vectors as columns; an `N x k` matrix (N > k) as `name(:,j)`; struct
    fields as `name.field`. Anything else (strings, cells, scalars) is skipped."""
    if hasattr(value, "_fieldnames"):  # scipy's mat_struct
        for field in value._fieldnames:
            _columns_of(f"{name}.{field}", getattr(value, field), out)
        return
    arr = np.asarray(value)
    if arr.dtype.names:
        if arr.size == 1:
            for field in arr.dtype.names:
                _columns_of(f"{name}.{field}", arr[field].reshape(-1)[0], out)
        return
    if arr.dtype.kind not in "fiu":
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


def read_mat_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric vectors of a MATLAB file.

    Each numeric vector variable is a column of its name; a matrix with more rows than
    columns gives one column per matrix column, `data(:,1)`, `data(:,2)`, ... (the
    transposed layout `data(1,:)` for the other way round); struct fields are
    `s.field`. MATLAB files hold no units. v7.3 files are HDF5 files and are read with
    `h5py` (the same naming).

    **Raises:** [`TraceImportError`][] for a missing file, a file that is not a
    MATLAB file, or one without a numeric vector.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    import scipy.io

    try:
        data = scipy.io.loadmat(name, squeeze_me=True, struct_as_record=False)
        fmt = "mat"
        found: list[tuple[str, np.ndarray]] = []
        for key, value in data.items():
            if not key.startswith("__"):
                _columns_of(key, value, found)
    except NotImplementedError:  # v7.3: an HDF5 file
        fmt = "mat-v7.3"
        found = _read_v73(name)
    except (ValueError, TypeError, OSError) as e:
        raise TraceImportError(f"{name}: not a readable MATLAB file ({e})") from None
    if not found:
        raise TraceImportError(f"{name}: the MATLAB file holds no numeric vector")
    names = [n for n, _ in found]
    short = [n.rsplit(".", 1)[-1] for n in names]
    aliases = unique_aliases(names, short)
    columns = tuple(
        RawColumn(name=n, values=v, aliases=a) for (n, v), a in zip(found, aliases, strict=True)
    )
    return RawRecord(path=name, format=fmt, columns=columns)


def _read_v73(name: str) -> list[tuple[str, np.ndarray]]:
    import h5py

    out: list[tuple[str, np.ndarray]] = []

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
            if cls in ("char", "cell", "logical") or item.dtype.kind not in "fiu":
                continue
            # h5py sees MATLAB's column-major arrays transposed.
            _columns_of(full, np.asarray(item[()]).T, out)

    with h5py.File(name, "r") as f:
        visit("", f)
    return out

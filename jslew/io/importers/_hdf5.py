"""HDF5 files through `h5py`."""

from __future__ import annotations

import os

import numpy as np

from ._raw import RawColumn, RawRecord, TraceImportError, unique_aliases

_UNIT_KEYS = ("units", "unit", "unit_string")
_DT_KEYS = ("wf_increment", "dt", "sampling_interval")
_RATE_KEYS = ("sample_rate", "sampling_rate", "rate")
_T0_KEYS = ("wf_start_offset", "t0")


def _attr(attrs, keys):
    for key in keys:
        if key in attrs:
            value = attrs[key]
            if isinstance(value, bytes):
                value = value.decode("utf-8", "replace")
            value = np.asarray(value)
            return value.item() if value.size == 1 else None
    return None


def _number(value) -> float | None:
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if np.isfinite(out) else None


def read_hdf5_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric one-dimensional datasets of an HDF5 file.

    Each dataset of shape `(N,)`, `(N, 1)` or `(1, N)` is a column named by its path
    without the leading `/` (`run1/Pot`), which also answers to its last element
    (`Pot`) where that is unique; an `(N, k)` dataset gives `path[:,j]`, j from 0.
    Attributes give the unit (`units`, `unit`) and the clock (`wf_increment`, `dt` or
    `sampling_interval` in s, or `sample_rate` / `sampling_rate` in Hz; `t0` or
    `wf_start_offset`, s).

    **Raises:** [`TraceImportError`][] for a missing file, one that is not HDF5, or one
    without a numeric dataset.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    import h5py

    found = []

    def visit(key, item):
        if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "fiu":
            return
        arr = np.asarray(item[()])
        unit = _attr(item.attrs, _UNIT_KEYS)
        dt = _number(_attr(item.attrs, _DT_KEYS))
        if dt is None:
            rate = _number(_attr(item.attrs, _RATE_KEYS))
            dt = 1.0 / rate if rate and rate > 0 else None
        if dt is not None and not dt > 0:
            dt = None
        t0 = _number(_attr(item.attrs, _T0_KEYS)) if dt is not None else None
        t0 = 0.0 if dt is not None and t0 is None else t0
        unit = None if unit is None else str(unit)
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.reshape(-1)
        if arr.ndim == 1 and arr.size >= 2:
            found.append((key, arr.astype(np.float64), unit, t0, dt))
        elif arr.ndim == 2:
            for j in range(arr.shape[1]):
                found.append((f"{key}[:,{j}]", arr[:, j].astype(np.float64), unit, t0, dt))

    try:
        with h5py.File(name, "r") as f:
            f.visititems(visit)
    except OSError as e:
        raise TraceImportError(f"{name}: not a readable HDF5 file ({e})") from None
    if not found:
        raise TraceImportError(f"{name}: the HDF5 file holds no numeric dataset")
    names = [f[0] for f in found]
    aliases = unique_aliases(names, [n.rsplit("/", 1)[-1] for n in names])
    columns = tuple(
        RawColumn(name=n, values=v, unit=u, t0=t0, dt=dt, aliases=a)
        for (n, v, u, t0, dt), a in zip(found, aliases, strict=True)
    )
    return RawRecord(path=name, format="hdf5", columns=columns)

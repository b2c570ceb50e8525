"""HDF5 files through `h5py`."""

from __future__ import annotations

import os
import re

import numpy as np

from ._raw import (
    RawColumn,
    RawRecord,
    TraceImportError,
    UnreadColumn,
    non_numbers,
    unique_aliases,
)

_UNIT_KEYS = ("units", "unit", "unit_string")
_DT_KEYS = ("wf_increment", "dt", "sampling_interval")
_RATE_KEYS = ("sample_rate", "sampling_rate", "rate")
_T0_KEYS = ("wf_start_offset", "t0")
# A length the file declares for a dataset (its own attributes), in samples ...
_LENGTH_KEYS = ("n_samples", "num_samples", "samples", "length", "wf_samples")
# ... or in seconds (its own attributes, else its group's).
_DURATION_KEYS = ("duration", "duration_s", "record_length_s")
# h5py's message on a file shorter than its superblock says.
_TRUNCATED = re.compile(r"truncated file: eof = (\d+).*stored_eof = (\d+)")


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


def _check_declared(name: str, key: str, item, n: int, dt: float | None) -> None:
    """Refuse a dataset of `n` samples shorter or longer than its attributes say: a
    length in samples, or a duration (s) at its sample interval `dt` (to one sample:
    a duration may be counted as `n dt` or `(n - 1) dt`)."""
    where = f"{name}: column {key!r}: "
    length = _number(_attr(item.attrs, _LENGTH_KEYS))
    if length is not None and length != n:
        raise TraceImportError(
            f"{where}{n} samples, its attribute says {length:g}: the file is not whole "
            "(a recording cut short?)"
        )
    if dt is None:
        return
    duration = _number(_attr(item.attrs, _DURATION_KEYS))
    if duration is None:
        duration = _number(_attr(item.parent.attrs, _DURATION_KEYS))
    if duration is not None and not (n - 1) * dt - dt * 1e-6 <= duration <= (n + 1) * dt:
        raise TraceImportError(
            f"{where}{n} samples at {1 / dt:g} Hz span {n * dt:g} s, the file's duration "
            f"attribute says {duration:g} s: the file is not whole (a recording cut short?)"
        )


def read_hdf5_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric one-dimensional datasets of an HDF5 file.

    Each dataset of shape `(N,)`, `(N, 1)` or `(1, N)` is a column named by its path
    without the leading `/` (`run1/Pot`), which also answers to its last element
    (`Pot`) where that is unique; an `(N, k)` dataset gives `path[:,j]`, j from 0.
    Attributes give the unit (`units`, `unit`) and the clock (`wf_increment`, `dt` or
    `sampling_interval` in s, or `sample_rate` / `sampling_rate` in Hz; `t0` or
    `wf_start_offset`, s). A dataset of text (or another non-numeric type) is no
    column; asked for, it is refused as such.

    The file must be whole: h5py's refusal of a file shorter than its superblock
    declares, and a dataset whose length differs from the length (`n_samples`,
    `samples`, `length`, `wf_samples`) or the duration (`duration`, `duration_s`, its
    own or its group's, s) its attributes declare, are refused.

    **Raises:** [`TraceImportError`][] for a missing file, one that is not HDF5, cut
    short or unreadable, a dataset against its declared length, or a file without a
    numeric dataset.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    import h5py

    found = []
    other: list[tuple[str, str]] = []

    def visit(key, item):
        if not isinstance(item, h5py.Dataset):
            return
        if item.dtype.kind not in "fiu":
            other.append((key, non_numbers(item[()] if item.ndim == 0 else item[: 1 << 16])))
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
            _check_declared(name, key, item, arr.size, dt)
            found.append((key, arr.astype(np.float64), unit, t0, dt))
        elif arr.ndim == 2:
            _check_declared(name, key, item, arr.shape[0], dt)
            for j in range(arr.shape[1]):
                found.append((f"{key}[:,{j}]", arr[:, j].astype(np.float64), unit, t0, dt))
        else:
            other.append((key, f"is of shape {arr.shape}; a channel is a vector of >= 2 samples"))

    try:
        with h5py.File(name, "r") as f:
            f.visititems(visit)
    except TraceImportError:
        raise
    except Exception as e:  # h5py raises OSError, KeyError, RuntimeError, ...
        text = str(e).splitlines()[0] if str(e) else type(e).__name__
        cut = _TRUNCATED.search(text)
        if cut:
            raise TraceImportError(
                f"{name}: not a readable HDF5 file: cut short ({cut[1]} bytes, its superblock "
                f"declares {cut[2]})"
            ) from None
        raise TraceImportError(f"{name}: not a readable HDF5 file ({text})") from None
    if not found:
        raise TraceImportError(f"{name}: the HDF5 file holds no numeric dataset")
    names = [f[0] for f in found] + [n for n, _ in other]  # aliases unique over both
    aliases = unique_aliases(names, [n.rsplit("/", 1)[-1] for n in names])
    columns = tuple(
        RawColumn(name=n, values=v, unit=u, t0=t0, dt=dt, aliases=a)
        for (n, v, u, t0, dt), a in zip(found, aliases, strict=False)
    )
    unread = tuple(
        UnreadColumn(name=n, why=w, aliases=a)
        for (n, w), a in zip(other, aliases[len(found) :], strict=True)
    )
    return RawRecord(path=name, format="hdf5", columns=columns, unread=unread)

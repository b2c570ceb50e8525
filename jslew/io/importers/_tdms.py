"""National Instruments TDMS files (LabVIEW) through `npTDMS`."""

from __future__ import annotations

import os

import numpy as np

from ._raw import RawColumn, RawRecord, TraceImportError, unique_aliases

_UNIT_KEYS = ("unit_string", "NI_UnitDescription", "unit")


def _float(props, key: str) -> float | None:
    value = props.get(key)
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def read_tdms_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric channels of a TDMS file.

    Each channel is a column `group/channel`, which also answers to `channel` where no
    other group has a channel so called. Its unit is the channel property
    `unit_string` (or `NI_UnitDescription`), its clock the waveform properties
    `wf_start_offset` and `wf_increment` (s) where they are set. A timestamp channel
    becomes seconds since its first sample, unit `s`.

    **Raises:** [`TraceImportError`][] for a missing file, one npTDMS cannot read, or
    one without a numeric channel.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    from nptdms import TdmsFile

    try:
        tdms = TdmsFile.read(name)
    except Exception as e:  # npTDMS raises ValueError, struct.error, KeyError, ...
        raise TraceImportError(
            f"{name}: not a readable TDMS file ({type(e).__name__}: {e})"
        ) from None
    found = []
    for group in tdms.groups():
        for channel in group.channels():
            data = channel[:]
            props = channel.properties
            unit = next((str(props[k]) for k in _UNIT_KEYS if props.get(k)), None)
            if np.issubdtype(data.dtype, np.datetime64):
                if data.size < 2:
                    continue
                data = (data - data[0]) / np.timedelta64(1, "ns") * 1e-9
                unit = "s"
            elif data.dtype.kind not in "fiu" or data.ndim != 1 or data.size < 2:
                continue
            t0, dt = _float(props, "wf_start_offset"), _float(props, "wf_increment")
            if dt is not None and not dt > 0:
                t0 = dt = None
            found.append(
                (
                    f"{group.name}/{channel.name}",
                    channel.name,
                    np.asarray(data, np.float64),
                    unit,
                    t0 if dt is not None else None,
                    dt,
                )
            )
    if not found:
        raise TraceImportError(f"{name}: the TDMS file holds no numeric channel")
    aliases = unique_aliases([f[0] for f in found], [f[1] for f in found])
    columns = tuple(
        RawColumn(
            name=n,
            values=v,
            unit=u,
            t0=(0.0 if t0 is None else t0) if dt else None,
            dt=dt,
            aliases=a,
        )
        for (n, _, v, u, t0, dt), a in zip(found, aliases, strict=True)
    )
    return RawRecord(path=name, format="tdms", columns=columns)

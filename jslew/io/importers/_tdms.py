"""National Instruments TDMS files (LabVIEW) through `npTDMS`."""

from __future__ import annotations

import os
import struct

import numpy as np

from ._raw import (
    RawColumn,
    RawRecord,
    TraceImportError,
    UnreadColumn,
    non_numbers,
    unique_aliases,
)

_UNIT_KEYS = ("unit_string", "NI_UnitDescription", "unit")

# The lead-in of every TDMS segment (NI, "TDMS file format internal structure"): the
# tag, the table-of-contents mask (little-endian), the version, then the length of
# the rest of the segment and of its metadata, 8 bytes each, in the segment's byte
# order (big-endian where the mask's kTocBigEndian bit is set).
_LEAD_IN = 28
_TAG = b"TDSm"
_BIG_ENDIAN = 1 << 6
_UNCLOSED = 0xFFFFFFFFFFFFFFFF  # the length a writer leaves until it closes the segment


def _float(props, key: str) -> float | None:
    value = props.get(key)
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def check_segments(name: str) -> int:
    """Walk the segments' lead-ins and check that the file holds every byte they
    declare: npTDMS reads a file cut short leniently (a warning and the data to the
    end), which would import part of a record as if it were whole.

    **Returns:** the number of segments.

    **Raises:** [`TraceImportError`][] naming the segment (from 0), its byte offset
    and what is wrong: a lead-in cut short, one without the `TDSm` tag, a segment
    never closed by its writer, a segment longer than what is left of the file.
    """
    size = os.path.getsize(name)
    if size == 0:
        raise TraceImportError(f"{name}: not a readable TDMS file: the file is empty (0 bytes)")
    pos = count = 0
    with open(name, "rb") as f:
        while pos < size:
            f.seek(pos)
            lead = f.read(_LEAD_IN)
            where = f"{name}: not a readable TDMS file: segment {count} at byte {pos}"
            if count == 0 and lead[:4] != _TAG:
                raise TraceImportError(
                    f"{name}: not a readable TDMS file (it does not start with the tag 'TDSm')"
                )
            if not _TAG.startswith(lead[:4]):
                raise TraceImportError(f"{where}: it does not start with the tag 'TDSm' (damaged)")
            if len(lead) < _LEAD_IN:
                raise TraceImportError(
                    f"{where}: its lead-in is cut short ({len(lead)} of {_LEAD_IN} bytes): "
                    "the file is not whole"
                )
            mask = struct.unpack("<I", lead[4:8])[0]
            order = ">" if mask & _BIG_ENDIAN else "<"
            rest, meta = struct.unpack(order + "QQ", lead[12:28])
            if rest == _UNCLOSED:
                raise TraceImportError(
                    f"{where}: the segment was never closed (its writer stopped while "
                    "writing it): the file is not whole"
                )
            end = pos + _LEAD_IN + rest
            if meta > rest or end > size:
                raise TraceImportError(
                    f"{where}: the segment declares {_LEAD_IN + rest} bytes, the file holds "
                    f"{size - pos} from there ({end - size} bytes missing): the file is cut "
                    "short"
                )
            pos, count = end, count + 1
    return count


def read_tdms_columns(path: str | os.PathLike[str]) -> RawRecord:
    """Read the numeric channels of a TDMS file.

    Each channel is a column `group/channel`, which also answers to `channel` where no
    other group has a channel so called. Its unit is the channel property
    `unit_string` (or `NI_UnitDescription`), its clock the waveform properties
    `wf_start_offset` and `wf_increment` (s) where they are set. A timestamp channel
    becomes seconds since its first sample, unit `s`. A channel of text (or another
    non-numeric type) is no column; asked for, it is refused as such.

    The file must be whole: every segment's lead-in declares its length, and a file
    shorter than they add up to, or with a segment never closed, is refused
    ([`check_segments`][]) before npTDMS reads it.

    **Raises:** [`TraceImportError`][] for a missing file, one that is not TDMS, cut
    short or npTDMS cannot read, or one without a numeric channel.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise TraceImportError(f"{name}: cannot read: no such file")
    check_segments(name)
    from nptdms import TdmsFile

    try:
        tdms = TdmsFile.read(name)
    except Exception as e:  # npTDMS raises ValueError, struct.error, KeyError, ...
        raise TraceImportError(
            f"{name}: not a readable TDMS file ({type(e).__name__}: {e})"
        ) from None
    found = []
    other: list[tuple[str, str]] = []
    for group in tdms.groups():
        for channel in group.channels():
            data = channel[:]
            props = channel.properties
            key = f"{group.name}/{channel.name}"
            unit = next((str(props[k]) for k in _UNIT_KEYS if props.get(k)), None)
            if np.issubdtype(data.dtype, np.datetime64):
                if data.size < 2:
                    other.append((key, channel.name, f"holds {data.size} timestamp(s)"))
                    continue
                data = (data - data[0]) / np.timedelta64(1, "ns") * 1e-9
                unit = "s"
            elif data.dtype.kind not in "fiu":
                other.append((key, channel.name, non_numbers(data)))
                continue
            elif data.ndim != 1 or data.size < 2:
                other.append((key, channel.name, f"holds {data.size} sample(s); a channel "
                              "needs at least 2"))  # fmt: skip
                continue
            t0, dt = _float(props, "wf_start_offset"), _float(props, "wf_increment")
            if dt is not None and not dt > 0:
                t0 = dt = None
            found.append(
                (key, channel.name, np.asarray(data, np.float64), unit,
                 t0 if dt is not None else None, dt)
            )  # fmt: skip
    if not found:
        raise TraceImportError(f"{name}: the TDMS file holds no numeric channel")
    # Aliases unique over the signals and the unread channels both.
    aliases = unique_aliases(
        [f[0] for f in found] + [o[0] for o in other], [f[1] for f in found] + [o[1] for o in other]
    )
    columns = tuple(
        RawColumn(
            name=n,
            values=v,
            unit=u,
            t0=(0.0 if t0 is None else t0) if dt else None,
            dt=dt,
            aliases=a,
        )
        for (n, _, v, u, t0, dt), a in zip(found, aliases, strict=False)
    )
    unread = tuple(
        UnreadColumn(name=n, why=w, aliases=a)
        for (n, _, w), a in zip(other, aliases[len(found) :], strict=True)
    )
    return RawRecord(path=name, format="tdms", columns=columns, unread=unread)

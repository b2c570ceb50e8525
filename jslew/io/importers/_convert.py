"""A lab file to a trace: columns, clock, units, the slew's start, the rate."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re

import numpy as np

from .._atomic import atomic_path
from .._checksum import file_sha256
from .._traces import CHANNELS, MAX_ABS_VALUE, Trace, TraceError, write_trace
from ._formats import format_of, read_columns
from ._mapping import TraceMapping
from ._raw import RawColumn, RawRecord
from ._resample import rate_change, resample, uniform_step
from ._trigger import Onset, command_onset, pot_onset
from ._units import Unit, known_units, parse_unit, split_header_unit

RECORD_VERSION = 1
"""Version of the import record (`"jslew-import": 1`)."""

_TIME_NAMES = re.compile(r"^(t|time|times|zeit|temps|timestamp|time_s|t_s|seconds?)$", re.I)
_KINDS = {"e_p": ("voltage", "angle"), "e_a": ("voltage",)}
_VOLT = Unit("V", "voltage", 1.0)


@dataclasses.dataclass(frozen=True)
class ImportedTrace:
    """The result of [`import_trace`][].

    **Fields:**

    - `trace`: the [`Trace`][] (V, s from the slew's start), its `meta` holding
      `import_*` lines that say where each channel came from.
    - `record`: what was done, JSON-ready (`"jslew-import": 1`): the source file and
      its SHA-256, the clock, per channel the column, unit, factor and sign, the cut
      (`"cut"`: `null`, or with `TraceMapping.cut_to_shortest` the channels cut, each
      `{"column", "from", "to"}` in samples, `"t"` for the clock column, and the span
      kept on the file's clock), the slew's start and the rule that found it, the
      rate change and its filter.
    """

    trace: Trace
    record: dict


def _looks_like_time(col: RawColumn) -> bool:
    short = split_header_unit(col.name)[0].rsplit("/", 1)[-1]
    unit = parse_unit(col.unit) if col.unit else None
    return bool(_TIME_NAMES.match(short)) or (unit is not None and unit.kind == "time")


def _check_clock(raw: RawRecord, t: np.ndarray, col: RawColumn) -> None:
    bad = np.flatnonzero(~np.isfinite(t) | (np.abs(t) >= MAX_ABS_VALUE))
    if bad.size:
        i = int(bad[0])
        raise raw.refuse(
            f"the clock at {col.where(i)} is {float(t[i])!r} s; it must be finite and "
            f"below {MAX_ABS_VALUE:g} in magnitude",
            col.name,
        )
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        line = f" ({col.where(i + 1)})" if col.lines is not None else ""
        raise raw.refuse(
            f"the clock is not strictly increasing: sample {i + 1} is at {float(t[i + 1])!r} s, "
            f"sample {i} at {float(t[i])!r} s{line}",
            col.name,
        )


def _clock_column(raw: RawRecord, mapping: TraceMapping, col: RawColumn) -> tuple[np.ndarray, dict]:
    text = mapping.units.get("t", col.unit)
    unit = parse_unit(text) if text is not None else Unit("s", "time", 1.0)
    if unit is None:
        raise raw.refuse(f"unit {text!r} not understood (known: {known_units()})", col.name)
    if unit.kind != "time":
        raise raw.refuse(f"unit {text!r} of the clock is not a unit of time (s, ms, us)", col.name)
    t = col.values * unit.factor
    _check_clock(raw, t, col)
    return t, {"column": col.name, "unit": unit.text}


def _clocks(
    raw, mapping, chosen: dict[str, RawColumn]
) -> tuple[dict[str, np.ndarray], dict, RawColumn | None]:
    """Per channel, its sample times on the file's clock, s; the clock's record; the
    clock's column where one is (its length is not yet checked against the
    channels': [`_whole`][] does that)."""
    taken = {c.name for c in chosen.values()}
    if mapping.sample_rate is not None:
        rule = f"sample k at k / {mapping.sample_rate:g} Hz (given sample rate)"
        return (
            {ch: np.arange(c.values.size) / mapping.sample_rate for ch, c in chosen.items()},
            {"column": None, "rule": rule},
            None,
        )
    if "t" in mapping.channels:
        col = raw.find(mapping.channels["t"])
        t, info = _clock_column(raw, mapping, col)
        info["rule"] = "the mapped clock column"
        return {ch: t for ch in chosen}, info, col
    candidates = [c for c in raw.columns if c.name not in taken and _looks_like_time(c)]
    if len(candidates) > 1:
        names = " and ".join(repr(c.name) for c in candidates[:3])
        raise raw.refuse(
            f"{len(candidates)} columns could be the time ({names}): name the clock "
            "with --map t=COLUMN (mapping channels['t'])"
        )
    if not candidates:
        if all(c.dt is not None for c in chosen.values()):
            times = {ch: c.t0 + np.arange(c.values.size) * c.dt for ch, c in chosen.items()}
            return times, {"column": None, "rule": "each channel's own clock in the file "
                           "(start offset + k x increment)"}, None  # fmt: skip
        for c in raw.unread:
            if _TIME_NAMES.match(split_header_unit(c.name)[0].rsplit("/", 1)[-1]):
                raise raw.refuse(
                    f"{c.why}, and it looks like the clock: store it as numbers, or name "
                    "the clock with --map t=COLUMN or give --sample-rate HZ",
                    c.name,
                )
        raise raw.refuse(
            "no clock: no column looks like the time (t, time, a unit of s or ms) and "
            "the file gives no sample interval; name it with --map t=COLUMN or give "
            "--sample-rate HZ"
        )
    t, info = _clock_column(raw, mapping, candidates[0])
    info["rule"] = "the one column that looks like the time"
    return {ch: t for ch in chosen}, info, candidates[0]


_CUT_HINT = (
    "the file is not whole, or give --cut-to-shortest (mapping cut_to_shortest) to cut "
    "every channel to the shortest"
)


def _whole(raw, mapping, chosen, times, clock_col):
    """Check that every channel spans the time axis, else cut them all to the
    shortest where `mapping.cut_to_shortest` asks; returns `(chosen, times, cut)`,
    `cut` the record of what was cut (`None` where nothing was).

    On a clock column every channel has its length, exactly. On the channels' own
    clocks (or a given sample rate) every channel starts and ends within one sample
    of the others (of the slower of two channels: a channel at half the rate ends up
    to one of its samples from the others).

    **Raises:** [`TraceImportError`][] naming the file, the channel's column and both
    lengths (or spans), unless the cut is asked for.
    """
    keep: dict[str, slice] = {}
    if clock_col is not None:
        size = clock_col.values.size
        sizes = {ch: c.values.size for ch, c in chosen.items()}
        if all(n == size for n in sizes.values()):
            return chosen, times, None
        if not mapping.cut_to_shortest:
            ch = min(sizes, key=sizes.get)
            if sizes[ch] > size:
                ch = max(sizes, key=sizes.get)
            n, c = sizes[ch], chosen[ch]
            what = "a channel shorter than the time axis" if n < size else "the clock is shorter"
            raise raw.refuse(
                f"{n} samples, the clock {clock_col.name!r} has {size} ({what}): {_CUT_HINT}",
                c.name,
            )
        n = min(size, *sizes.values())
        keep = dict.fromkeys(chosen, slice(0, n))
        t = times[next(iter(chosen))][:n]
        cut = {ch: {"column": c.name, "from": c.values.size, "to": n}
               for ch, c in chosen.items() if c.values.size != n}  # fmt: skip
        if size != n:
            cut["t"] = {"column": clock_col.name, "from": size, "to": n}
        span = [float(t[0]), float(t[-1])]
        chosen = {ch: c.sliced(keep[ch]) for ch, c in chosen.items()}
        return chosen, dict.fromkeys(chosen, t), _cut_record(cut, span)
    step = {ch: float(t[1] - t[0]) for ch, t in times.items()}
    start = {ch: float(t[0]) for ch, t in times.items()}
    end = {ch: float(t[-1]) + step[ch] for ch, t in times.items()}

    def apart(a: str, b: str, of: dict) -> bool:  # b past a by one sample or more
        return of[b] - of[a] >= max(step[a], step[b]) * (1 - 1e-6)

    first, last = min(end, key=end.get), max(end, key=end.get)
    early, late = min(start, key=start.get), max(start, key=start.get)
    short = apart(first, last, end)
    delayed = apart(early, late, start)
    if not (short or delayed):
        return chosen, times, None
    if not mapping.cut_to_shortest:
        a, b = (first, last) if short else (late, early)
        ca, cb = chosen[a], chosen[b]
        raise raw.refuse(
            f"{ca.values.size} samples at {1 / step[a]:g} Hz, t = {start[a]:g} .. "
            f"{end[a] - step[a]:g} s; column {cb.name!r} has {cb.values.size} at "
            f"{1 / step[b]:g} Hz, t = {start[b]:g} .. {end[b] - step[b]:g} s "
            f"(a channel {'shorter than' if short else 'starting after'} the others): "
            f"{_CUT_HINT}",
            ca.name,
        )
    lo = max(start.values())
    hi = min(t[-1] for t in times.values())
    if not hi > lo:
        raise raw.refuse("the channels' clocks do not overlap: there is nothing to cut to")
    cut = {}
    for ch, t in times.items():
        eps = 1e-9 * max(1.0, abs(hi))
        idx = np.flatnonzero((t >= lo - eps) & (t <= hi + eps))
        keep[ch] = slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)
        if idx.size < 2:
            raise raw.refuse(
                f"cut to t = {lo:g} .. {hi:g} s, the channel keeps {idx.size} sample(s); a "
                "trace needs at least 2",
                chosen[ch].name,
            )
        if idx.size != t.size:
            cut[ch] = {"column": chosen[ch].name, "from": t.size, "to": int(idx.size)}
    chosen = {ch: c.sliced(keep[ch]) for ch, c in chosen.items()}
    times = {ch: t[keep[ch]] for ch, t in times.items()}
    return chosen, times, _cut_record(cut, [float(lo), float(hi)])


def _cut_record(cut: dict, span: list[float]) -> dict:
    return {
        "rule": "cut to the shortest channel (--cut-to-shortest)",
        "t_file_s": span,
        "channels": cut,
    }


def _volts(raw, mapping, ch: str, col: RawColumn) -> tuple[np.ndarray, dict]:
    text = mapping.units.get(ch, col.unit)
    origin = "given" if ch in mapping.units else ("file" if col.unit is not None else "assumed")
    unit = _VOLT if text is None else parse_unit(text)
    if unit is None:
        raise raw.refuse(f"unit {text!r} not understood (known: {known_units()})", col.name)
    allowed = _KINDS.get(ch, ("voltage", "strain"))
    if unit.kind not in allowed:
        raise raw.refuse(
            f"unit {text!r} is a unit of {unit.kind}; channel {ch} takes {' or '.join(allowed)}",
            col.name,
        )
    per_unit = {"voltage": 1.0, "strain": mapping.volts_per_strain(), "angle": mapping.pot_gain}
    to_volts = unit.factor * per_unit[unit.kind]
    scale, sign = mapping.scales.get(ch, 1.0), mapping.signs.get(ch, 1)
    factor = to_volts * scale * sign
    bad = np.flatnonzero(~np.isfinite(col.values))
    if bad.size:
        raise raw.refuse(f"NaN or inf at {col.where(bad[0])}; cut or fill the gap", col.name)
    with np.errstate(over="ignore"):
        y = col.values * factor
    bad = np.flatnonzero(~(np.abs(y) < MAX_ABS_VALUE))
    if bad.size:
        i = int(bad[0])
        volts = f" ({float(y[i]):g} V after the factor {factor:g})" if factor != 1.0 else ""
        raise raw.refuse(
            f"{col.where(i)} is {float(col.values[i]):g} {unit.text}{volts}: not below "
            f"{MAX_ABS_VALUE:g} V in magnitude (no measurement: a corrupted sample or a "
            "wrong unit?)",
            col.name,
        )
    info = {
        "column": col.name,
        "unit": unit.text,
        "unit_from": origin,
        "kind": unit.kind,
        "to_volts": to_volts,
        "scale": scale,
        "sign": sign,
        "factor": factor,
    }
    if unit.kind == "strain":
        info["bridge"] = (
            f"quarter bridge: V = strain x G x V_x / 4, G = {mapping.gauge_factor:g}, "
            f"V_x = {mapping.excitation:g} V"
        )
    if unit.kind == "angle":
        info["pot_gain"] = mapping.pot_gain
    return y, info


def _onset(raw, mapping, times, volts, controller) -> Onset | None:
    if mapping.trigger == "none":
        return None
    if not isinstance(mapping.trigger, str):
        t0 = float(mapping.trigger)
        lo = min(t[0] for t in times.values())
        hi = max(t[-1] for t in times.values())
        if not lo <= t0 < hi:
            raise raw.refuse(
                f"trigger {t0:g} s is outside the record ({lo:g} .. {hi:g} s on the file's clock)"
            )
        return Onset(t0, None, f"given: the slew starts at t = {t0:.6g} s on the file's clock")
    ch = mapping.trigger_channel
    if ch is None:
        ch = "e_a" if "e_a" in volts else "e_p" if "e_p" in volts else None
    if ch is None or ch not in volts:
        raise raw.refuse(
            "cannot find the slew's start: "
            + ("map e_a (the command) or e_p (the pot)" if ch is None else f"{ch} is not mapped")
            + ", or give --trigger SECONDS or --trigger none"
        )
    try:
        if ch == "e_a":
            return command_onset(times[ch], volts[ch], controller)
        return pot_onset(times[ch], volts[ch])
    except ValueError as e:
        raise raw.refuse(str(e)) from None


def import_trace(
    path: str | os.PathLike[str],
    mapping: TraceMapping | None = None,
    *,
    atmosphere: str | None = None,
    controller: str | None = None,
    slew_deg: float | str | None = None,
) -> ImportedTrace:
    r"""Read a lab file (CSV with any header, MATLAB `.mat`, TDMS, HDF5) as a trace.

    In order: the columns (`mapping.channels`, else those named as trace channels),
    the clock (module `_mapping`: the mapped or the one time-like column, the
    channels' own clocks, or a sample rate), the lengths (every channel spans the
    time axis, else all are cut to the shortest where `mapping.cut_to_shortest`
    asks, and the record says so), each channel to volts (unit, then
    `scales`, then `signs`), the slew's start (`_trigger`: from the command or the
    pot; the samples before it are dropped and the clock starts there), then the rate
    (`_resample`: to `mapping.rate`, or the lowest channel's where they differ;
    channels on other clocks are then put on the first channel's by a cubic spline).
    Every step is written into the record.

    **Arguments:**

    - `path`: the file.
    - `mapping`: a [`TraceMapping`][]; default: channels named as the trace's, the
      time-like column, the start detected.
    - `atmosphere`, `controller`, `slew_deg`: the trace's metadata (the lab files
      carry none); `controller` also tells the command rule a step from a ramp.

    **Returns:** an [`ImportedTrace`][].

    **Raises:** [`TraceImportError`][] (a [`TraceError`][]) naming the file, the field
    and the rule: an unreadable file or one cut short (the format's reader), an
    unknown column or one holding no numbers, no channel, no clock or two columns
    that could be it, a clock that is not strictly increasing, a channel shorter than
    the time axis or starting after the others (both lengths named; unless
    `mapping.cut_to_shortest`), a unit not understood or of the wrong kind, NaN, inf
    or a value of 1e100 V or more (at the file's line, or sample index from 0), a
    start that cannot be found or is
    outside the record, a rate that is no ratio of small integers or a clock too
    irregular to filter. Nothing half-made is returned.
    """
    mapping = TraceMapping() if mapping is None else mapping
    name = os.fspath(path)
    fmt = format_of(name, mapping.format)
    raw = read_columns(name, fmt)

    chosen: dict[str, RawColumn] = {}
    for ch in CHANNELS:
        if ch in mapping.channels:
            chosen[ch] = raw.find(mapping.channels[ch])
    mapped = set(mapping.channels.values())
    for ch in CHANNELS:
        if ch in chosen:
            continue
        hit = [c for c in raw.columns if ch in (c.name, *c.aliases) and c.name not in mapped]
        if len(hit) == 1 and all(hit[0] is not c for c in chosen.values()):
            chosen[ch] = hit[0]
        elif not hit:
            raw.check_read(ch)  # a column called so that holds no numbers: said, not skipped
    if not chosen:
        listing = ", ".join(repr(c.name) for c in raw.columns[:12])
        raise raw.refuse(
            f"no trace channel: name the columns with --map e_p=COLUMN,e_o1=COLUMN,... "
            f"(the file has {listing})"
        )
    times, clock, clock_col = _clocks(raw, mapping, chosen)
    chosen, times, cut = _whole(raw, mapping, chosen, times, clock_col)
    volts, channel_info = {}, {}
    for ch, col in chosen.items():
        volts[ch], channel_info[ch] = _volts(raw, mapping, ch, col)

    onset = _onset(raw, mapping, times, volts, controller)
    first = next(iter(chosen))
    ref = (onset.channel if onset is not None and onset.channel else None) or first
    shift = onset.t0 if onset is not None else 0.0
    dropped = {}
    for ch in chosen:
        t = times[ch]
        keep = t >= shift - 1e-9 * max(abs(shift), 1.0)
        dropped[ch] = int(np.count_nonzero(~keep))
        if np.count_nonzero(keep) < 2:
            raise raw.refuse(
                f"the slew's start at {shift:.6g} s leaves {np.count_nonzero(keep)} sample(s) "
                f"of {ch}; a trace needs at least 2",
                chosen[ch].name,
            )
        times[ch], volts[ch] = t[keep] - shift, volts[ch][keep]

    same_clock = all(
        times[ch].size == times[ref].size and np.array_equal(times[ch], times[ref]) for ch in chosen
    )
    steps = {ch: uniform_step(times[ch]) for ch in chosen}
    rates = {ch: (1.0 / s if s else None) for ch, s in steps.items()}
    target = mapping.rate
    if target is None and not same_clock:
        if any(r is None for r in rates.values()):
            bad = next(ch for ch, r in rates.items() if r is None)
            raise raw.refuse(
                "the channels are on different clocks and this one is not uniform: "
                "they cannot be put on one clock",
                chosen[bad].name,
            )
        target = min(rates.values())
    changes = {}
    if target is not None:
        for ch in chosen:
            if rates[ch] is None:
                s = np.diff(times[ch])
                raise raw.refuse(
                    f"the clock is not uniform (steps from {s.min():.6g} to {s.max():.6g} s): "
                    "it cannot be filtered to another rate; give no --rate",
                    chosen[ch].name,
                )
            try:
                changes[ch] = rate_change(rates[ch], target)
            except ValueError as e:
                raise raw.refuse(str(e), chosen[ch].name) from None
            if changes[ch] is not None:
                t, y = times[ch], volts[ch]
                y = resample(y, changes[ch])
                tr = t[0] + np.arange(y.size) / target
                keep = tr <= t[-1] + 1e-9 * abs(t[-1])
                times[ch], volts[ch] = tr[keep], y[keep]
    grid = times[ref]
    if not all(
        times[ch].size >= 2 and np.allclose(times[ch][: grid.size], grid[: times[ch].size],
                                            rtol=0, atol=1e-9 * max(1.0, abs(grid[-1])))
        for ch in chosen
    ):  # fmt: skip
        from scipy.interpolate import make_interp_spline

        lo = max(times[ch][0] for ch in chosen)
        hi = min(times[ch][-1] for ch in chosen)
        grid = grid[(grid >= lo - 1e-12) & (grid <= hi + 1e-12)]
        if grid.size < 2:
            raise raw.refuse("the channels' clocks overlap in fewer than 2 samples")
        for ch in chosen:
            if times[ch] is not grid:
                spline = make_interp_spline(times[ch], volts[ch], k=min(3, times[ch].size - 1))
                volts[ch] = spline(grid)
    n = min(min(v.size for v in volts.values()), grid.size)
    grid = grid[:n]
    volts = {ch: v[:n] for ch, v in volts.items()}

    change = next((c for c in changes.values() if c is not None), None)
    rate_out = 1.0 / uniform_step(grid) if uniform_step(grid) else None
    trigger = (
        {"rule": "none: the file's clock is kept", "t_file_s": None, "channel": None}
        if onset is None
        else {"rule": onset.rule, "t_file_s": onset.t0, "channel": onset.channel}
    )
    trigger["samples_dropped"] = dropped
    record = {
        "jslew-import": RECORD_VERSION,
        "source": name,
        "format": raw.format,
        "sha256": file_sha256(name),
        "clock": clock,
        "channels": channel_info,
        "trigger": trigger,
        "cut": cut,
        "resample": None if change is None else change.to_dict(),
        "rate_hz": rate_out,
        "samples": int(n),
        "t_span_s": [float(grid[0]), float(grid[-1])],
        "metadata": {"atmosphere": atmosphere, "controller": controller, "slew_deg": slew_deg},
    }
    meta = {
        "import_source": name,
        "import_format": raw.format,
        "import_clock": clock["rule"]
        + (f": column {clock['column']!r} ({clock['unit']})" if clock.get("column") else ""),
    }
    for ch, info in channel_info.items():
        meta[f"import_{ch}"] = (
            f"column {info['column']!r}, unit {info['unit']} ({info['unit_from']}), "
            f"x {info['factor']:.6g} to V"
        )
    if cut is not None:
        lo, hi = cut["t_file_s"]
        meta["import_cut"] = (
            "; ".join(
                f"{ch} ({info['column']!r}) {info['from']} -> {info['to']} samples"
                for ch, info in cut["channels"].items()
            )
            + f" ({cut['rule']}; t = {lo:g} .. {hi:g} s on the file's clock)"
        )
    meta["import_trigger"] = trigger["rule"]
    meta["import_rate"] = (
        "as recorded" if change is None
        else f"{change.file_rate:g} Hz -> {change.rate:g} Hz (resample_poly, up {change.up}, "
        f"down {change.down})"
    )  # fmt: skip
    meta.update(mapping.meta)
    try:
        trace = Trace(
            t=grid,
            channels=volts,
            atmosphere=atmosphere,
            controller=controller,
            slew_deg=slew_deg,
            meta=meta,
            source=name,
        )
    except TraceError as e:
        raise raw.refuse(str(e)) from None
    return ImportedTrace(trace=trace, record=record)


def sidecar_path(out: str | os.PathLike[str]) -> str:
    """The import record's file beside a trace: `run.csv` -> `run.import.json`."""
    stem, _ = os.path.splitext(os.fspath(out))
    return f"{stem}.import.json"


def write_imported(
    out: str | os.PathLike[str], imported: ImportedTrace, *, precision: int | None = 10
) -> tuple[str, str]:
    """Write the trace to `out` and the record beside it ([`sidecar_path`][]), both
    or neither (temporary files, then renamed; the record first, removed again if the
    trace cannot be put in place).

    **Returns:** `(trace path, record path)`.
    """
    out = os.fspath(out)
    side = sidecar_path(out)
    trace = dataclasses.replace(
        imported.trace, meta={**imported.trace.meta, "import_record": os.path.basename(side)}
    )
    record = dict(imported.record, trace=os.path.basename(out))
    text = json.dumps(record, indent=2, allow_nan=False) + "\n"
    existed = os.path.exists(side)
    try:
        with atomic_path(out) as tmp_trace:
            write_trace(tmp_trace, trace, precision=precision)
            with atomic_path(side, ".json") as tmp_side:
                with open(tmp_side, "w", encoding="utf-8") as f:
                    f.write(text)
    except BaseException:
        if not existed:  # the record went in place, the trace did not
            with contextlib.suppress(OSError):
                os.remove(side)
        raise
    return out, side

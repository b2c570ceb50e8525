"""How a lab file's columns become a trace's channels: the options of an import."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._traces import CHANNELS
from ._raw import TraceImportError
from ._units import (
    PAPER_EXCITATION_V,
    PAPER_GAUGE_FACTOR,
    PAPER_POT_GAIN,
    known_units,
    parse_unit,
)

TRIGGER_CHANNELS = ("e_a", "e_p")
"""The channels the slew's start can be detected from."""

_TARGETS = ("t", *CHANNELS)
_OPTION = {"channels": "--map", "units": "--unit", "scales": "--scale", "signs": "--sign"}


def _positive(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise TraceImportError(f"{name} = {value!r}: must be a number") from None
    if not (math.isfinite(out) and out > 0):
        raise TraceImportError(f"{name} = {value!r}: must be finite and > 0")
    return out


@dataclasses.dataclass(frozen=True)
class TraceMapping:
    r"""What to take from a lab file and how (see `docs/import.md`).

    **Fields:**

    - `channels`: trace channel to the file's column, e.g. `{"e_p": "Pot", "e_o1":
      "SG1 [mV]"}`; the key `"t"` names the clock's column. Channels not named here
      are taken from columns already called `e_p`, `e_o1`, ... where the file has
      them; with no column named `t`, the clock is the one column that looks like
      one (`t`, `time`, `Time [s]`, a unit of s or ms), else the columns' own clock
      (TDMS, HDF5 attributes), else `sample_rate`.
    - `units`: channel (or `"t"`) to unit, beating the file's (see `_units`); a
      channel without one is taken as V, the clock as s.
    - `scales`: channel to a factor applied after the unit's conversion (a
      calibration), default 1.
    - `signs`: channel to $\pm 1$, default $+1$.
    - `gauge_factor`, `excitation`: the strain gauges' gauge factor $G$ and bridge
      excitation $V_x$ (V) that turn a strain column into volts, $\varepsilon G V_x/4$
      (defaults the paper's, 2.115 and 5 V: $c_s = 2.64$ V per unit strain).
    - `pot_gain`: $c_p$, V/rad, for a potentiometer column given as an angle (default
      0.17).
    - `sample_rate`: the file's sample rate, Hz, for a file without a clock (it then
      wins over any clock the file has).
    - `rate`: resample every channel to this rate, Hz, with an anti-alias filter
      (`scipy.signal.resample_poly`); default the file's rate (the lowest channel's
      when the channels differ).
    - `trigger`: `"auto"` (default: detect the slew's start from `trigger_channel`,
      drop what comes before and start the clock there), `"none"` (keep the clock as
      it is), or a time on the file's clock, s.
    - `trigger_channel`: `"e_a"` or `"e_p"`; default `e_a` where mapped, else `e_p`.
    - `format`: `"csv"`, `"mat"`, `"tdms"` or `"hdf5"`; default from the suffix.
    - `meta`: extra `# key: value` lines for the trace.
    - `cut_to_shortest`: where a channel is shorter than the time axis or the other
      channels (a recording stopped early on one channel), cut every channel and the
      clock to the shortest, and say so in the record (`"cut"`) and the trace's
      `import_cut` line; default `False`: such a file is refused, naming the channel
      and both lengths.

    **Raises:** [`TraceImportError`][] naming the field, its value and the rule.
    """

    channels: Mapping[str, str] = dataclasses.field(default_factory=dict)
    units: Mapping[str, str] = dataclasses.field(default_factory=dict)
    scales: Mapping[str, float] = dataclasses.field(default_factory=dict)
    signs: Mapping[str, int] = dataclasses.field(default_factory=dict)
    gauge_factor: float = PAPER_GAUGE_FACTOR
    excitation: float = PAPER_EXCITATION_V
    pot_gain: float = PAPER_POT_GAIN
    sample_rate: float | None = None
    rate: float | None = None
    trigger: str | float = "auto"
    trigger_channel: str | None = None
    format: str | None = None
    meta: Mapping[str, str] = dataclasses.field(default_factory=dict)
    cut_to_shortest: bool = False

    def __post_init__(self):
        def check_keys(field: str, keys, allowed=_TARGETS) -> None:
            for key in keys:
                if key not in allowed:
                    raise TraceImportError(
                        f"mapping {field} ({_OPTION[field]}): unknown channel {key!r} "
                        f"(known: {', '.join(allowed)})"
                    )

        channels = {str(k): str(v) for k, v in dict(self.channels).items()}
        check_keys("channels", channels)
        by_column: dict[str, str] = {}
        for target, column in channels.items():
            if not column.strip():
                raise TraceImportError(
                    f"mapping channels (--map): {target} is mapped to an empty name"
                )
            if column in by_column:
                raise TraceImportError(
                    f"mapping channels (--map): column {column!r} is mapped to both "
                    f"{by_column[column]} and {target}"
                )
            by_column[column] = target
        units = {str(k): str(v) for k, v in dict(self.units).items()}
        check_keys("units", units)
        for key, text in units.items():
            if parse_unit(text) is None:
                raise TraceImportError(
                    f"mapping units (--unit): {key}={text!r}: unit not understood "
                    f"(known: {known_units()})"
                )
        scales = {}
        for key, value in dict(self.scales).items():
            check_keys("scales", [key], CHANNELS)
            try:
                scales[key] = float(value)
            except (TypeError, ValueError):
                raise TraceImportError(
                    f"mapping scales (--scale): {key}={value!r} is not a number"
                ) from None
            if not (math.isfinite(scales[key]) and scales[key] != 0):
                raise TraceImportError(
                    f"mapping scales (--scale): {key}={value!r} must be finite and non-zero"
                )
        signs = {}
        for key, value in dict(self.signs).items():
            check_keys("signs", [key], CHANNELS)
            if value not in (1, -1) or isinstance(value, bool):
                raise TraceImportError(f"mapping signs (--sign): {key}={value!r} must be +1 or -1")
            signs[key] = int(value)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "scales", scales)
        object.__setattr__(self, "signs", signs)
        for name in ("gauge_factor", "excitation"):
            object.__setattr__(self, name, _positive(f"mapping {name}", getattr(self, name)))
        try:
            pot = float(self.pot_gain)
        except (TypeError, ValueError):
            pot = math.nan
        if not (math.isfinite(pot) and pot != 0):
            raise TraceImportError(
                f"mapping pot_gain = {self.pot_gain!r}: must be finite, non-zero"
            )
        object.__setattr__(self, "pot_gain", pot)
        for name in ("sample_rate", "rate"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _positive(f"mapping {name}", getattr(self, name)))
        trigger = self.trigger
        if isinstance(trigger, str) and trigger not in ("auto", "none"):
            try:
                trigger = float(trigger)
            except ValueError:
                raise TraceImportError(
                    f"mapping trigger (--trigger) = {self.trigger!r}: must be 'auto', 'none' "
                    "or a time in s"
                ) from None
        if not isinstance(trigger, str):
            if isinstance(trigger, bool) or not math.isfinite(float(trigger)):
                raise TraceImportError(
                    f"mapping trigger (--trigger) = {self.trigger!r}: must be a finite time, s"
                )
            trigger = float(trigger)
        object.__setattr__(self, "trigger", trigger)
        if self.trigger_channel not in (None, *TRIGGER_CHANNELS):
            raise TraceImportError(
                f"mapping trigger_channel = {self.trigger_channel!r}: must be one of "
                f"{', '.join(TRIGGER_CHANNELS)}"
            )
        object.__setattr__(self, "meta", {str(k): str(v) for k, v in dict(self.meta).items()})
        if not isinstance(self.cut_to_shortest, (bool, np.bool_)):
            raise TraceImportError(
                f"mapping cut_to_shortest = {self.cut_to_shortest!r}: must be True or False"
            )
        object.__setattr__(self, "cut_to_shortest", bool(self.cut_to_shortest))

    def volts_per_strain(self) -> float:
        """$G V_x / 4$: the volts of one unit of strain (quarter bridge)."""
        return self.gauge_factor * self.excitation / 4.0


def split_pairs(text: str, option: str) -> dict[str, str]:
    """`'e_p=Pot,e_o1="SG1 [mV]"'` -> `{"e_p": "Pot", "e_o1": "SG1 [mV]"}`.

    Commas inside double quotes do not split; the quotes around a value are removed.

    **Raises:** [`TraceImportError`][] `"--<option>: ..."` for an item that is not
    `NAME=VALUE`, a name given twice, or an unclosed quote.
    """
    items, buf, quoted = [], [], False
    for ch in text:
        if ch == '"':
            quoted = not quoted
            buf.append(ch)
        elif ch == "," and not quoted:
            items.append("".join(buf))
            buf = []
        else:
            buf.append(ch)
    if quoted:
        raise TraceImportError(f"--{option} {text!r}: a double quote is not closed")
    items.append("".join(buf))
    out: dict[str, str] = {}
    for item in items:
        if not item.strip():
            continue
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = value[1:-1]
        if not eq or not key or not value:
            raise TraceImportError(f"--{option}: {item.strip()!r} is not NAME=VALUE")
        if key in out:
            raise TraceImportError(f"--{option}: {key} is given twice")
        out[key] = value
    return out

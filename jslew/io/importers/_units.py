r"""Units of lab columns and their conversion to the trace format's (s and V).

A unit is one of four kinds, each with its SI base: **time** (s), **voltage** (V),
**strain** (m/m) and **angle** (rad). Recognised spellings (case-insensitive, `µ`,
`μ` or `u` for micro):

| kind | spellings |
| --- | --- |
| time | `s`, `sec`, `ms`, `us` |
| voltage | `V`, `mV`, `uV`, `kV` |
| strain | `strain`, `m/m`, `mstrain`, `ustrain`, `microstrain`, `ue`, `uε`, `um/m` |
| angle | `rad`, `mrad`, `deg`, `°`, `degree(s)` |

A strain-gauge channel recorded as strain becomes the trace's volts through the
bridge: $e_o = \varepsilon\,G\,V_x/4$ (quarter bridge, gauge factor $G$, excitation
$V_x$), the paper's $c_s = 2.115 \times 5\,\mathrm{V}/4 = 2.64$ V per unit strain
(MODEL-SPEC section 6). A potentiometer recorded as an angle becomes volts through
$e_p = c_p\theta$, $c_p = 0.17$ V/rad.
"""

from __future__ import annotations

import dataclasses
import re

__all__ = [
    "KINDS",
    "PAPER_EXCITATION_V",
    "PAPER_GAUGE_FACTOR",
    "PAPER_POT_GAIN",
    "Unit",
    "parse_unit",
    "split_header_unit",
]

PAPER_GAUGE_FACTOR = 2.115
"""The strain gauges' gauge factor (MODEL-SPEC section 6: $c_s = G V_x / 4$)."""
PAPER_EXCITATION_V = 5.0
"""The bridge excitation, V (MODEL-SPEC section 6)."""
PAPER_POT_GAIN = 0.17
"""The potentiometer gain $c_p$, V/rad (Table 1)."""

KINDS = ("time", "voltage", "strain", "angle")

_DEG = 3.141592653589793 / 180.0
_UNITS: dict[str, tuple[str, float]] = {
    "s": ("time", 1.0),
    "sec": ("time", 1.0),
    "ms": ("time", 1e-3),
    "us": ("time", 1e-6),
    "v": ("voltage", 1.0),
    "mv": ("voltage", 1e-3),
    "uv": ("voltage", 1e-6),
    "kv": ("voltage", 1e3),
    "strain": ("strain", 1.0),
    "m/m": ("strain", 1.0),
    "ε": ("strain", 1.0),
    "mstrain": ("strain", 1e-3),
    "ustrain": ("strain", 1e-6),
    "microstrain": ("strain", 1e-6),
    "ue": ("strain", 1e-6),
    "uε": ("strain", 1e-6),
    "um/m": ("strain", 1e-6),
    "rad": ("angle", 1.0),
    "mrad": ("angle", 1e-3),
    "deg": ("angle", _DEG),
    "°": ("angle", _DEG),
    "degree": ("angle", _DEG),
    "degrees": ("angle", _DEG),
}
_KNOWN = "s, ms, us, V, mV, uV, kV, strain, ustrain, microstrain, ue, um/m, rad, mrad, deg"
_SUFFIX = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<a>[^\[\]]*)\]|\((?P<b>[^()]*)\))\s*$")


@dataclasses.dataclass(frozen=True)
class Unit:
    """A parsed unit.

    **Fields:**

    - `text`: as written.
    - `kind`: one of [`KINDS`][].
    - `factor`: the value of one `text` in the kind's SI base (1e-3 for `mV`).
    """

    text: str
    kind: str
    factor: float


def parse_unit(text: str) -> Unit | None:
    """The [`Unit`][] spelled `text`, or `None` if it is not one of the table's."""
    key = text.strip().replace("µ", "u").replace("μ", "u").lower()
    key = key.replace(" ", "")
    if key not in _UNITS:
        return None
    kind, factor = _UNITS[key]
    return Unit(text=text.strip(), kind=kind, factor=factor)


def known_units() -> str:
    """The recognised spellings, for refusals."""
    return _KNOWN


def split_header_unit(header: str) -> tuple[str, str | None]:
    """`"SG1 [mV]"` -> `("SG1", "mV")`, `"Time (s)"` -> `("Time", "s")`, a cell
    without a bracketed suffix -> `(cell, None)`."""
    m = _SUFFIX.match(header.strip())
    if not m or not m.group("name"):
        return header.strip(), None
    unit = m.group("a") if m.group("a") is not None else m.group("b")
    return m.group("name").strip(), unit.strip()

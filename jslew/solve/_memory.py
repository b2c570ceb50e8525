"""Bounded work: a request's memory is estimated from its sizes before anything is
allocated, and refused beyond a limit, with the estimate and the limit in the message.

The limit is `--max-memory` on the commands that can grow without bound (`jslew
simulate`, `jslew sweep`, `jslew era`); by default `DEFAULT_MAX_MEMORY`: 4 GB, or half
the machine's physical memory where that is less, so that one command never takes the
machine down for the other work on it.
"""

from __future__ import annotations

import math
import os
import re

from .._exceptions import InvalidInput

_UNITS = {
    "": 1,
    "b": 1,
    "k": 10**3,
    "kb": 10**3,
    "m": 10**6,
    "mb": 10**6,
    "g": 10**9,
    "gb": 10**9,
    "t": 10**12,
    "tb": 10**12,
    "kib": 2**10,
    "mib": 2**20,
    "gib": 2**30,
    "tib": 2**40,
}


def physical_memory() -> int | None:
    """The machine's physical memory in bytes, or `None` where it cannot be read."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def default_max_memory() -> int:
    """4 GB, or half the physical memory where that is less."""
    phys = physical_memory()
    return 4 * 10**9 if phys is None else min(4 * 10**9, phys // 2)


DEFAULT_MAX_MEMORY = default_max_memory()


def parse_size(text: str, option: str = "--max-memory") -> int:
    """Bytes from `"4GB"`, `"512MB"`, `"1.5GiB"`, `"4e9"` (decimal units: kB, MB, GB,
    TB; binary: KiB, MiB, GiB, TiB)."""
    m = re.fullmatch(r"\s*([0-9.]+(?:e[+-]?[0-9]+)?)\s*([a-z]*)\s*", str(text).lower())
    unit = m.group(2) if m else None
    if m is None or unit not in _UNITS:
        raise InvalidInput(f"{option} = {text!r}: write a size such as 4GB, 512MB or 1.5GiB")
    try:
        value = float(m.group(1)) * _UNITS[unit]
    except ValueError:
        raise InvalidInput(f"{option} = {text!r}: {m.group(1)!r} is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise InvalidInput(f"{option} = {text!r}: must be > 0")
    return int(value)


def format_size(n: float) -> str:
    """`"4.0 GB"`: decimal units, two or three significant digits."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def check_memory(what: str, estimate: float, limit: int | None, hint: str) -> None:
    """Refuse `what` (a `ValueError`, one line) when its `estimate` (bytes) exceeds
    `limit` (`None`: no limit); `hint` says how to make it smaller."""
    if limit is not None and estimate > limit:
        raise InvalidInput(
            f"{what} needs about {format_size(estimate)} of memory, above the limit of "
            f"{format_size(limit)}; {hint}, or raise --max-memory"
        )

"""The recordable channels (MODEL-SPEC section 8): one list for the trace files, the
virtual lab and the sensor-offset effect."""

from __future__ import annotations

CHANNELS: tuple[str, ...] = ("e_p", "e_o1", "e_o2", "e_o3", "e_a")
"""The recordable channels, in their canonical order (V): `e_p` the
potentiometer (hub angle), `e_o1`, `e_o2`, `e_o3` the strain gauges, `e_a` the
amplifier command."""

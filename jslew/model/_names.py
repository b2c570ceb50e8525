"""The model's named choices, for everything that offers them (the command line's
options, the trace files' headers, the presets): the standard library only, so that
a parser can list them without loading the model."""

from __future__ import annotations

ATMOSPHERES: tuple[str, ...] = ("air", "vacuum")
"""The atmospheres of `jslew.paper` (MODEL-SPEC section 2): air, or none."""

CONTROLLER_NAMES: tuple[str, ...] = ("output_feedback", "torque_shaping")
"""The controllers (MODEL-SPEC section 5): eq. 17, or eqs. 19-22."""

DRAG_MODELS: tuple[str, ...] = ("full", "reduced")
"""The drag models (MODEL-SPEC section 2): eqs. 8-9 (the default), or eqs. 11-12."""

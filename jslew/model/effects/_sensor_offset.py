r"""`sensor_offset`: a constant the recorder adds to each channel (MODEL-SPEC
section 7).

The recorded channel $c$ is the true signal plus $o_c$, V. The controller sees the
true signals: the offset is the recorder's (a zero error of its amplifier or ADC),
not the sensor's, so it changes nothing but the record.

One parameter per recordable channel, named `offset_<channel>`: `offset_e_p`,
`offset_e_o1`, `offset_e_o2`, `offset_e_o3`, `offset_e_a` (fields `e_p`, ..., `e_a`).
A channel the model does not record (e.g. `e_o3` with two gauges) ignores its
offset.

**Null.** All offsets 0: each channel plus 0, exactly the canonical record.
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from .. import _validation as v
from .._channels import CHANNELS
from .._validation import as_float
from ._base import AbstractRecorderEffect


class SensorOffset(AbstractRecorderEffect):
    """Recorder offsets, one per channel.

    **Fields:**

    - `e_p`, `e_o1`, `e_o2`, `e_o3`, `e_a`: the offset added to that recorded
      channel, V (null 0; parameters `offset_e_p`, ...).
    """

    e_p: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    e_o1: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    e_o2: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    e_o3: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)
    e_a: Float[Array, ""] = eqx.field(default=0.0, converter=as_float)

    name: ClassVar[str] = "sensor_offset"
    parameters: ClassVar[dict[str, str]] = {f"offset_{c}": c for c in CHANNELS}
    settings: ClassVar[tuple[str, ...]] = ()

    rules: ClassVar[tuple[v.Rule, ...]] = v.finite(*CHANNELS)

    def recorded(self, outputs: dict[str, Array], model):
        return {k: y + getattr(self, k) if k in CHANNELS else y for k, y in outputs.items()}

"""One channel of a residual as the diagnostics take it: a finite, one-dimensional
float array (one channel of one trace, sampled uniformly)."""

from __future__ import annotations

import numpy as np

from jslew import InvalidInput


def _as_signal(name: str, x, min_len: int = 3) -> np.ndarray:
    """`x` as a float array; refused, naming it `name`, unless it is one-dimensional,
    finite and at least `min_len` samples long."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise InvalidInput(f"{name} must be one-dimensional (one channel), got shape {x.shape}")
    if x.size < min_len:
        raise InvalidInput(f"{name} has {x.size} samples; at least {min_len} are needed")
    if not np.all(np.isfinite(x)):
        raise InvalidInput(f"{name} has NaN or inf entries")
    return x

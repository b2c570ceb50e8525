r"""The modal assurance criterion (Allemang & Brown 1982): how alike two mode shapes
are, $\mathrm{MAC}(a, b) = |a^H b|^2 / ((a^H a)(b^H b))$, in $[0, 1]$ (1: the same
shape up to a complex factor)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._exceptions import InvalidInput

__all__ = ["mac", "mac_matrix"]


def mac(a, b) -> float:
    """MAC of two shapes (complex or real vectors of the same length); 0 where either
    is zero.

    **Raises:** `ValueError` for shapes of different lengths or not one-dimensional.
    """
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    if a.ndim != 1 or a.shape != b.shape:
        raise InvalidInput(f"mac: shapes must be 1-d of one length, got {a.shape} and {b.shape}")
    aa, bb = float(np.vdot(a, a).real), float(np.vdot(b, b).real)
    if not (aa > 0 and bb > 0):
        return 0.0
    return float(min(1.0, abs(np.vdot(a, b)) ** 2 / (aa * bb)))


def mac_matrix(first: Sequence, second: Sequence | None = None) -> np.ndarray:
    """`out[i, j] = mac(first[i], second[j])`; `second` defaults to `first` (the
    auto-MAC, 1 on the diagonal)."""
    second = first if second is None else second
    return np.array([[mac(a, b) for b in second] for a in first], dtype=float).reshape(
        len(first), len(second)
    )

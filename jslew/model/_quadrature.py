"""Composite Gauss-Legendre quadrature on the normalised span $\\xi \\in [0, 1]$.

The drag integrand $v|v|$ has a kink where $v$ changes sign along the span, so one
high-order rule converges slowly; a composite rule of `panels` equal panels of
`points` Gauss points each converges like $h^3$ across the kink and spectrally
elsewhere (MODEL-SPEC section 2). The mass and stiffness integrals are smooth and
use the same nodes. `drag_rule` is the rule with the modal basis at its nodes, which
the drag integrals (`jslew.model._drag`, the bending-drag effect, Table 3's linearisation)
share.
"""

from __future__ import annotations

import functools

import numpy as np

from .._exceptions import InvalidInput
from ._modes import mode_shapes


@functools.cache
def _rule(panels: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    g, w = np.polynomial.legendre.leggauss(points)
    edges = np.linspace(0.0, 1.0, panels + 1)
    h = np.diff(edges)
    nodes = (edges[:-1, None] + 0.5 * h[:, None] * (g[None, :] + 1.0)).ravel()
    weights = (0.5 * h[:, None] * w[None, :]).ravel()
    nodes.setflags(write=False)
    weights.setflags(write=False)
    return nodes, weights


def composite_gauss_legendre(panels: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights on [0, 1] of the composite rule (weights sum to 1)."""
    if int(panels) != panels or panels < 1:
        raise InvalidInput(f"panels = {panels!r}: must be an integer >= 1")
    if int(points) != points or points < 1:
        raise InvalidInput(f"points = {points!r}: must be an integer >= 1")
    return _rule(int(panels), int(points))


@functools.cache
def drag_rule(n: int, panels: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The composite rule for the `full` drag integrals as numpy constants: the basis
    $[\\xi; \\phi_1(\\xi l); ..; \\phi_n(\\xi l)]$ at the nodes, `(n+1, Q)`, and the
    weights on [0, 1] (sum 1), `(Q,)`."""
    xi, w = composite_gauss_legendre(panels, points)
    basis = np.concatenate([xi[None, :], np.asarray(mode_shapes(n, xi))], axis=0)
    basis.setflags(write=False)
    return basis, w

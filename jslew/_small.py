r"""Products of the model's small matrices and vectors, written for XLA on CPU.

The vector field works with matrices of a few rows ($n + 1 \le 9$) and the drag rule's
$n + 1$ by $Q$ tables. At these sizes `jnp.dot` costs a kernel launch of its own
(about 0.2 us on CPU, more than its arithmetic), and it separates the elementwise work
on either side into further kernels. A broadcast product and a sum fuse with that work
instead: the right-hand side then costs about 1.6x less, and a solve likewise
(`benchmarks/README.md`). The results agree with `jnp.dot` to rounding.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def matvec(a: Float[Array, "m n"], x: Float[Array, " n"]) -> Float[Array, " m"]:
    """$a x$."""
    return jnp.sum(a * x[None, :], axis=-1)


def vecmat(x: Float[Array, " m"], a: Float[Array, "m n"]) -> Float[Array, " n"]:
    """$x^T a$."""
    return jnp.sum(x[:, None] * a, axis=0)


def dot(x: Float[Array, " n"], y: Float[Array, " n"]) -> Float[Array, ""]:
    """$x \\cdot y$."""
    return jnp.sum(x * y)

r"""Products of the model's small matrices and vectors, in the form that suits the batch.

The vector field works with matrices of a few rows ($n + 1 \le 9$) and the drag rule's
$n + 1$ by $Q$ tables. How XLA:CPU runs them depends on the batch around them
(`SlewModel.small_products`, static):

- `"dot"`: `jnp.dot`. Under a large `jax.vmap` (a sweep) it is one batched GEMM, the
  faster form there; `simulate_batch` and the sweeps use it.
- `"fused"` (default): a broadcast product and a sum, always fused with the
  elementwise work around it (unbatched, XLA rewrites a matrix-vector dot this way
  itself). For a few members with tangents (the fits' lockstep solves with their
  sensitivities) each batched `jnp.dot` is a kernel launch of its own, which costs
  more than its arithmetic, so the fits use this form.

`benchmarks/README.md` (simulate; fit, "per-kernel cost") has the timings of both.

Both agree to rounding.
"""

from __future__ import annotations

from typing import Literal

import jax.numpy as jnp
from jaxtyping import Array, Float

SmallProducts = Literal["dot", "fused"]


def matvec(a: Float[Array, "m n"], x: Float[Array, " n"], how: SmallProducts) -> Float[Array, " m"]:
    """$a x$."""
    return a @ x if how == "dot" else jnp.sum(a * x[None, :], axis=-1)


def vecmat(x: Float[Array, " m"], a: Float[Array, "m n"], how: SmallProducts) -> Float[Array, " n"]:
    """$x^T a$."""
    return x @ a if how == "dot" else jnp.sum(x[:, None] * a, axis=0)

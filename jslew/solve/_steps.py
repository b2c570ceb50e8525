r"""Bounded work in steps: the fewest steps an explicit solve of a model can finish in,
so that a request no solve can finish (`jslew simulate --modes 1000`: minutes, then
`max_steps_reached`) is answered at once.

**The rule.** An explicit Runge-Kutta step of size $h$ multiplies the error of a mode
with eigenvalue $\lambda$ by its stability function $R(h\lambda)$. Dopri8's region
$|R| \le 1$ reaches at most 5.51 from the origin, and at $|h\lambda| = 8$ every
direction into the left half-plane gives $|R| \ge 100$ (both computed from diffrax's
tableau): no error control accepts such steps, so a record of $T$ seconds takes at
least $T\,|\lambda|_{max} / 8$ steps (`STEP_LIMIT`). The panel's highest clamped-free
mode dominates $|\lambda|_{max}$ and grows as $\beta_n^2$; each diagonal Rayleigh
quotient $\sqrt{k_{ii}/\bar m_{ii}}$ of the assembled structure is a lower bound on
the undamped $\omega_{max}$ (and the closed loop's light damping keeps
$|\lambda| = \omega$), so the bound is never above the steps a solve needs: it
refuses only what cannot finish (a 40-mode, 1 s solve took 4210 steps against a
bound of 1307).
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model._model import SlewModel, assemble
from ._options import SolveOptions

#: $|h\lambda|$ beyond which a Dopri8 step amplifies every stable mode's error 100-fold
#: (module docstring).
STEP_LIMIT = 8.0


@dataclasses.dataclass(frozen=True)
class FewestSteps:
    """The fewest steps a solve of `t_end` seconds needs: `steps`, from the highest
    mode's angular frequency `omega` (rad/s, a lower bound); `solvable` the modes
    whose own bound fits in the `max_steps` it was computed for."""

    steps: int
    omega: float
    t_end: float
    solvable: int

    def message(self, status_message: str, n_modes: int, max_steps: int) -> str:
        """`status_message` (`max_steps_reached`'s), and why no solve was started."""
        hz = self.omega / (2 * math.pi)
        return (
            f"{status_message}; not started, as no solve can finish: with n_modes = "
            f"{n_modes} the panel's highest mode (at least {hz:.3g} Hz) needs at least "
            f"{self.steps:.3g} Dopri8 steps over {self.t_end:g} s (a step beyond "
            f"{STEP_LIMIT:g} / omega amplifies its error 100-fold), above max_steps = "
            f"{max_steps}; the first {self.solvable} mode(s) fit: use fewer modes, a "
            "shorter record or a larger max_steps"
        )


@eqx.filter_jit
def _diagonals(model: SlewModel):
    """The assembled structure's stiffness and mass diagonals, compiled: assembling
    eagerly dispatches each quadrature operation on its own (1.7 s in a `jslew fit`
    process against 0.14 s compiled, benchmarks/README.md "startup")."""
    structure = assemble(model).structure
    return jnp.diag(structure.stiffness), jnp.diag(structure.mass)


def fewest_steps(model: SlewModel, t_end: float, options: SolveOptions) -> FewestSteps | None:
    """The `FewestSteps` of solving `model` (one model, concrete) to `t_end` with
    `options`; `None` where the bound does not apply: a traced model, a solver other
    than Dopri8 (the default), parameters that give no finite positive quotient."""
    if options.solver is not None and type(options.solver) is not diffrax.Dopri8:
        return None
    leaves = jax.tree_util.tree_leaves(model)
    if any(isinstance(x, jax.core.Tracer) for x in leaves + [t_end, options.max_steps]):
        return None
    k, m = (np.asarray(d)[1:] for d in _diagonals(model))
    with np.errstate(all="ignore"):
        omega = np.sqrt(k / m)
    if not np.all(np.isfinite(omega) & (omega > 0)):
        return None
    per_mode = float(t_end) * np.maximum.accumulate(omega) / STEP_LIMIT
    return FewestSteps(
        steps=math.ceil(per_mode[-1]),
        omega=float(np.max(omega)),
        t_end=float(t_end),
        solvable=int(np.count_nonzero(per_mode <= options.max_steps)),
    )

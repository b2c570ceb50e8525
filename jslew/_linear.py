r"""Linear analysis of the closed loop: eigenvalues to modal frequency, damping and
the share of each mode in the hub vs bending states (MODEL-SPEC section 6).

The state matrix is the Jacobian of the vector field at rest, taken by `jax.jacfwd`,
so it is exactly eq. 18 / eqs. 21-22 for the canonical model and holds every
effect's linear terms. The quadratic drag $C_1 v|v|$ has zero slope at rest, so no
eigenvalue holds it (its equivalent linearisation is another matter, see ERA).

Frequency is the undamped natural frequency $|\lambda|/2\pi$, damping
$-\mathrm{Re}\,\lambda/|\lambda|$.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ._model import SlewModel, assemble
from ._vector_field import initial_state, vector_field


def _rest(model: SlewModel):
    y0 = jax.tree_util.tree_map(jnp.zeros_like, initial_state(model, 0.0))
    return ravel_pytree(y0)


@eqx.filter_jit
def _linearise(model: SlewModel):
    sys = assemble(model)
    flat, unravel = _rest(model)

    def f(x):
        return ravel_pytree(vector_field(0.0, unravel(x), sys))[0]

    return jax.jacfwd(f)(flat), jnp.linalg.inv(sys.mass_inv)


def state_matrix(model: SlewModel):
    """The closed loop's state matrix $A$ at rest (differentiable, jit-compiled once
    per model structure) and a function that unflattens a state vector into the
    state pytree."""
    return _linearise(model)[0], _rest(model)[1]


@dataclasses.dataclass(frozen=True)
class Mode:
    """One closed-loop mode (a complex pair).

    - `mode`: 1-based index in order of frequency.
    - `frequency_hz`: $|\\lambda|/2\\pi$, Hz.
    - `damping_pct`: $-100\\,\\mathrm{Re}\\lambda/|\\lambda|$, %.
    - `eigenvalue`: $\\lambda$ (upper half plane), 1/s.
    - `hub_share`: the share of the mode's kinetic energy in the hub rotation
      $\\tfrac12\\bar m_{00}|\\dot\\theta|^2$ against the bending
      $\\tfrac12\\dot q^H m_{qq}\\dot q$, in [0, 1].
    """

    mode: int
    frequency_hz: float
    damping_pct: float
    eigenvalue: complex
    hub_share: float


@dataclasses.dataclass(frozen=True)
class ModalTable:
    """Closed-loop modes and real poles of a linearised model.

    - `modes`: the complex pairs, by frequency.
    - `real_poles`: real eigenvalues, 1/s, ascending.
    """

    modes: list[Mode]
    real_poles: list[float]

    def rows(self) -> list[dict]:
        """JSON rows: `mode`, `frequency_hz`, `damping_pct`, `hub_share`."""
        return [
            {
                "mode": m.mode,
                "frequency_hz": m.frequency_hz,
                "damping_pct": m.damping_pct,
                "hub_share": m.hub_share,
            }
            for m in self.modes
        ]


def modal_table(model: SlewModel, *, imag_tol: float = 1e-9) -> ModalTable:
    """Closed-loop eigen-analysis of `model` linearised at rest (eager; numpy)."""
    a, m_bar = _linearise(model)
    unravel = _rest(model)[1]
    lam, vec = np.linalg.eig(np.asarray(a))
    m_bar = np.asarray(m_bar)
    modes, real = [], []
    for k in range(lam.size):
        z = lam[k]
        if abs(z.imag) <= imag_tol * max(1.0, abs(z)):
            real.append(float(z.real))
            continue
        if z.imag < 0:
            continue
        y = unravel(jnp.asarray(vec[:, k].real)), unravel(jnp.asarray(vec[:, k].imag))
        wd = np.asarray(y[0]["w_dot"]) + 1j * np.asarray(y[1]["w_dot"])
        e_hub = m_bar[0, 0] * abs(wd[0]) ** 2
        e_bend = float(np.real(np.conj(wd[1:]) @ m_bar[1:, 1:] @ wd[1:]))
        share = float(e_hub / (e_hub + e_bend)) if e_hub + e_bend > 0 else 0.0
        modes.append((abs(z) / (2 * np.pi), -100 * z.real / abs(z), complex(z), share))
    modes.sort(key=lambda m: m[0])
    return ModalTable(
        modes=[Mode(i + 1, float(f), float(d), z, s) for i, (f, d, z, s) in enumerate(modes)],
        real_poles=sorted(real),
    )

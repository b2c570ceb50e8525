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

from .._exceptions import InvalidInput
from ..model._model import SlewModel, assemble
from ..model._vector_field import initial_state, recorded_outputs, vector_field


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


@eqx.filter_jit
def _output_matrix(model: SlewModel):
    """The recorded channels' Jacobian in the state at rest, rows in the order of
    `recorded_outputs`."""
    sys = assemble(model)
    flat, unravel = _rest(model)

    def g(x):
        out = recorded_outputs(sys, unravel(x))
        return jnp.stack([out[k] for k in out])

    names = list(recorded_outputs(sys, unravel(flat)))
    return jax.jacfwd(g)(flat), names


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
    - `shape`: channel to the mode's complex amplitude in that recorded channel
      ($C\\psi$, $\\psi$ the eigenvector, $C$ the channels' linearisation), divided by
      the largest-magnitude one; only the channels asked of `modal_table`.
    """

    mode: int
    frequency_hz: float
    damping_pct: float
    eigenvalue: complex
    hub_share: float
    shape: dict = dataclasses.field(default_factory=dict)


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


def modal_table(
    model: SlewModel, *, imag_tol: float = 1e-9, channels: tuple[str, ...] = ()
) -> ModalTable:
    """Closed-loop eigen-analysis of `model` linearised at rest (eager; numpy).

    `channels`: recorded channels (`e_p`, `e_o1`, ...) at which to give each mode's
    `shape` (the mode shapes at the gauges; one more compilation); default none.
    """
    a, m_bar = _linearise(model)
    c_out = None
    if channels:
        c_mat, names = _output_matrix(model)
        missing = [c for c in channels if c not in names]
        if missing:
            raise InvalidInput(f"channels {missing}: the model records {', '.join(names)}")
        c_out = np.asarray(c_mat)[[names.index(c) for c in channels]]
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
        shape = {}
        if c_out is not None:
            phi = c_out @ vec[:, k]
            ref = phi[int(np.argmax(np.abs(phi)))]
            phi = phi / ref if abs(ref) > 0 else phi
            shape = {c: complex(v) for c, v in zip(channels, phi, strict=True)}
        modes.append((abs(z) / (2 * np.pi), -100 * z.real / abs(z), complex(z), share, shape))
    modes.sort(key=lambda m: m[0])
    return ModalTable(
        modes=[
            Mode(i + 1, float(f), float(d), z, s, shape)
            for i, (f, d, z, s, shape) in enumerate(modes)
        ],
        real_poles=sorted(real),
    )

r"""The paper's Table 3 on the model: first three closed-loop modes in air and vacuum,
with both controllers, against the paper's analysis and experiment rows.

Three ways to get a mode's frequency $|\lambda|/2\pi$ and damping
$-\mathrm{Re}\,\lambda/|\lambda|$ (MODEL-SPEC section 6):

- `linear_eigenvalues` (vacuum): the eigenvalues of the closed loop linearised at
  rest ([`modal_table`][]). In air they are the same numbers: the quadratic drag
  $C_1 v|v|$ has zero slope at rest and $C_2 = 0$, so no eigenvalue holds it.
- `era_simulated` (air and vacuum): the Eigensystem Realization Algorithm
  ([`era`][]) on the simulated, noise-free 30 deg slew, on the channels the paper
  used for identification (`e_o1`, `e_o2`: "only two strain signals ... are
  recorded ... for transient analysis and modal parameter identification"), in
  the window [`slew_window`][] finds, at the order of the linear closed loop's
  state (8 with `output_feedback`, 9 with `torque_shaping`, for $n = 3$).
- `equivalent_linearisation` (air): [`equivalent_linearisation`][], a linear drag
  $c_k(x)\,v$ per span station, equivalent to $C_1 v|v|$ for the motion of the
  simulated slew (describing function, below), one linear model per mode.

**Equivalent linearisation.** On a span station the air sees the velocity
$v(x, t) = U(x, t) + V_k(x, t)\cos\varphi_k + \dots$: a slowly varying part $U$ (the
hub's creep towards the target: the closed loop's real poles) and the modal
oscillations, whose velocity amplitudes $V_k = 2|z_k(t)|\,|\psi_k(x)|$ come from
projecting the simulated state onto the linear modes ($z_k$ by the left
eigenvectors, $\psi_k(x)$ the mode's drag-velocity shape). The describing function
of $F(v) = C_1 v|v|$ for mode 1 is the fundamental of $F$ over one cycle,

$$N_1 = \frac{C_1}{\pi V_1}\int_0^{2\pi} F(U + V_1\cos\varphi)\cos\varphi\,d\varphi
= C_1 V_1\,g(U/V_1),$$

with $g(0) = 8/(3\pi)$ (the classical $\tfrac{8}{3\pi}C_1 V$ for harmonic motion)
and $g(u) = 2|u|$ for $|u| \ge 1$ (the slope $2C_1|U|$ of the drag of the mean
flow). Modes 2 and 3 are barely excited: they see the slope of the drag about the
motion mode 1 and the hub impose, $N_k = 2C_1\langle|U + V_1\cos\varphi|\rangle$.
Each $N_k(x, t)$ is averaged over the identification window with the weight
$|z_k(t)|^2$ (the mode's energy), which makes the linear damper $c_k(x)$ dissipate
from mode $k$ the energy the describing function does over the window
(energy-equivalent). $c_1$ and the mode shapes are iterated to a fixed point (the
projection uses the linearised model's own eigenvectors); mode $k$'s figures are
the eigenvalues of the model with the linear drag $c_k(x)$ added.

The slow hub motion matters: with `output_feedback` the hub's creep still moves
the tip at about 0.5 m/s when the strain peaks, as fast as mode 1's vibration, and
the harmonic-only describing function ($U = 0$, returned as `harmonic_only`) gives
the first mode 11.5 % damping where the full one gives 18.0 % (vacuum: 7.2 %):
more than half of the raise comes from the mean flow. See `docs/table3.md`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ._era import EraResult, era, free_decay_window, uniform_dt
from ._exceptions import InvalidInput
from ._linear import modal_table, state_matrix
from ._model import SlewModel, assemble
from ._modes import mode_shapes
from ._parameters import set_parameters
from ._presets import CONTROLLER_NAMES, paper
from ._quadrature import drag_rule
from ._solve import simulate
from ._status import OK, STATUS

__all__ = [
    "PAPER_TABLE3",
    "EquivalentLinearisation",
    "SlewIdentification",
    "Table3",
    "Table3Row",
    "equivalent_linearisation",
    "identify_slew",
    "parameter_readings",
    "slew_window",
    "table3",
]

#: The three ways a figure of [`table3`][] is obtained (module docstring).
METHODS = ("linear_eigenvalues", "era_simulated", "equivalent_linearisation")

#: The paper's Table 3: per (atmosphere, controller), the analysis and experiment
#: rows as (frequency Hz, damping %) for modes 1-3; `None` where the paper has none.
PAPER_TABLE3: dict[tuple[str, str], dict[str, tuple]] = {
    ("air", "output_feedback"): {
        "analysis": ((0.28, 8.4), (2.03, 6.6), (5.99, 2.0)),
        "experiment": ((0.25, 13.9), (2.21, 0.5), None),
    },
    ("vacuum", "output_feedback"): {
        "analysis": ((0.28, 3.7), (2.04, 6.6), (5.99, 2.0)),
        "experiment": ((0.27, 8.6), (2.45, 0.4), None),
    },
    ("air", "torque_shaping"): {
        "analysis": ((0.22, 36.6), (2.13, 6.9), (6.00, 1.4)),
        "experiment": ((0.24, 28.9), (2.14, 1.5), None),
    },
    ("vacuum", "torque_shaping"): {
        "analysis": ((0.22, 33.6), (2.14, 6.4), (6.00, 1.6)),
        "experiment": ((0.23, 32.4), (2.49, 1.6), None),
    },
}
#: The channels the paper identified from (root and 22 % strain).
DEFAULT_CHANNELS = ("e_o1", "e_o2")
#: An ERA mode is taken for linear mode k when its frequency is within this
#: fraction of mode k's linear frequency (and its CMI marks it structural).
MATCH_TOL = 0.15


# --------------------------------------------------------------------------- #
# The free-decay window of a slew
# --------------------------------------------------------------------------- #


def slew_window(
    t, signals, command=None, *, t_start: float | None = None, t_end: float | None = None
) -> tuple[float, float, str]:
    """The window to identify from in a slew record, and a sentence saying why.

    The closed loop has no input after $t = 0$: the command $e_a$ is feedback (a
    filter state with `torque_shaping`), so every later stretch of the record is a
    free response, and the question is only where the slew's transient ends. The
    rule: the window starts at the peak of the strain envelope (the sample where
    the largest of the scaled deviations $|s - s_\\infty|$ peaks, see
    [`free_decay_window`][] without a command), when the panel's bending is
    largest and from which it decays, and ends at the end of the record. The
    command rule of [`free_decay_window`][] (command below 2 % of its peak) is
    reported for comparison: it never holds in a canonical `torque_shaping`
    record (the command creeps home with the real pole $-0.042$ 1/s), and with
    `output_feedback` it holds only after the first mode has decayed to a few
    percent.

    **Arguments:**

    - `t`: sample times, s.
    - `signals`: the strain channels, `(T,)` or `(T, k)`.
    - `command`: optional $e_a$, only for the comparison sentence.
    - `t_start`, `t_end`: given bounds, s (override the rule).

    **Returns:** `(t_start, t_end, reason)`.
    """
    tt = np.asarray(t, dtype=float)
    given_start = t_start is not None
    if t_start is None:
        t0, _, _ = free_decay_window(tt, signals)
        reason = f"start: the peak of the strain envelope, t={t0:g}"
    else:
        t0 = float(t_start)
        reason = f"start: given, t={t0:g}"
    t1 = float(tt[-1]) if t_end is None else float(t_end)
    reason += "; end: " + ("end of the record" if t_end is None else "given") + f", t={t1:g}"
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise InvalidInput(f"window [{t0!r}, {t1!r}] s: bounds must be finite")
    if not t0 < t1:
        raise InvalidInput(f"window [{t0:g}, {t1:g}] s: need t_start < t_end")
    if t1 <= tt[0] or t0 >= tt[-1]:
        raise InvalidInput(
            f"window [{t0:g}, {t1:g}] s lies outside the record [{tt[0]:g}, {tt[-1]:g}] s"
        )
    if command is not None and not given_start:
        try:
            c0, _, _ = free_decay_window(tt, signals, command)
            reason += f" (the command rule, e_a below 2 % of its peak, would start at t={c0:g})"
        except ValueError:
            reason += " (the command rule, e_a below 2 % of its peak, never holds in this record)"
    return t0, t1, reason


# --------------------------------------------------------------------------- #
# ERA on a simulated slew
# --------------------------------------------------------------------------- #


@dataclasses.dataclass(frozen=True)
class SlewIdentification:
    """ERA on one slew record, its modes matched to the linear analysis.

    **Fields:**

    - `modes`: per linear mode $k$, `(frequency_hz, damping_pct)` of the matched
      ERA mode, or `None`.
    - `notes`: per linear mode, how it was matched or why not.
    - `result`: the [`EraResult`][].
    - `window`: `(t_start, t_end, reason)`.
    - `channels`: the channels identified from.
    """

    modes: list[tuple[float, float] | None]
    notes: list[str]
    result: EraResult
    window: tuple[float, float, str]
    channels: tuple[str, ...]


def identify_slew(
    t,
    outputs: Mapping[str, np.ndarray],
    reference_hz: Sequence[float],
    *,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    t_start: float | None = None,
    t_end: float | None = None,
    order: int | None = None,
) -> SlewIdentification:
    """ERA on a slew record, with each identified mode assigned to a reference mode.

    ERA mode $j$ is taken for reference mode $k$ when its CMI marks it structural
    and $|f_j/f_k - 1| <$ 15 %; among several, the one with the largest modal
    amplitude. A reference mode without one is `None`, with the reason.

    **Arguments:**

    - `t`: uniformly spaced sample times, s.
    - `outputs`: channel name -> samples.
    - `reference_hz`: the frequencies to match (e.g. the linear analysis).
    - `channels`: the channels to identify from (default `e_o1`, `e_o2`).
    - `t_start`, `t_end`: window bounds, s; default [`slew_window`][].
    - `order`: ERA order; default ERA's own rule ([`choose_order`][]).
    """
    t = np.asarray(t, dtype=float)
    missing = [c for c in channels if c not in outputs]
    if missing:
        raise InvalidInput(f"channels {missing} not in the record (it has {sorted(outputs)})")
    if not channels:
        raise InvalidInput("channels: need at least one channel to identify from")
    y = np.stack([np.asarray(outputs[c], dtype=float) for c in channels], axis=1)
    strain = [c for c in channels if c.startswith("e_o")] or list(channels)
    sig = np.stack([np.asarray(outputs[c], dtype=float) for c in strain], axis=1)
    window = slew_window(t, sig, outputs.get("e_a"), t_start=t_start, t_end=t_end)
    keep = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    dt = uniform_dt(t[keep], "identify_slew")
    res = era(y[keep], dt, order=order)
    modes, notes = [], []
    for k, f_ref in enumerate(reference_hz):
        cands = [
            md
            for md in res.modes
            if md.is_structural and abs(md.frequency_hz / f_ref - 1) < MATCH_TOL
        ]
        if cands:
            md = max(cands, key=lambda md: md.amplitude * float(np.linalg.norm(md.shape)))
            modes.append((md.frequency_hz, md.damping_pct))
            notes.append(f"ERA mode at {md.frequency_hz:.4g} Hz, CMI {md.cmi:.0f} %")
        else:
            found = ", ".join(
                f"{md.frequency_hz:.3g} Hz (CMI {md.cmi:.0f} %)" for md in res.modes if md.cmi >= 10
            )
            modes.append(None)
            notes.append(
                f"ERA (order {res.order}) found no structural mode within "
                f"{100 * MATCH_TOL:.0f} % of {f_ref:.4g} Hz, so mode {k + 1} is not "
                f"identified in this window (modes with CMI >= 10 %: {found or 'none'})"
            )
    return SlewIdentification(modes, notes, res, window, tuple(channels))


# --------------------------------------------------------------------------- #
# Equivalent linearisation of the quadratic drag
# --------------------------------------------------------------------------- #


def _g_harmonic(u: np.ndarray) -> np.ndarray:
    r"""$g(u) = \frac1\pi\int_0^{2\pi}(u + \cos\varphi)|u + \cos\varphi|\cos\varphi\,d\varphi$.

    With $\varphi_0 = \arccos(-u)$ and $F(\varphi) = u^2\sin\varphi + u(\varphi +
    \sin\varphi\cos\varphi) + \sin\varphi - \sin^3\varphi/3$:
    $g = \frac2\pi(2F(\varphi_0) - u\pi)$ for $|u| < 1$, $2|u|$ otherwise.
    """
    a = np.abs(np.asarray(u, dtype=float))
    inside = a < 1
    ai = np.where(inside, a, 0.0)
    p0 = np.arccos(-ai)
    s, c = np.sin(p0), np.cos(p0)
    f = ai**2 * s + ai * (p0 + s * c) + s - s**3 / 3
    return np.where(inside, (2 / np.pi) * (2 * f - ai * np.pi), 2 * a)


def _h_slope(u: np.ndarray) -> np.ndarray:
    r"""$h(u) = \frac1\pi\int_0^{2\pi}|u + \cos\varphi|\,d\varphi$: the mean slope
    $2\langle|u + \cos\varphi|\rangle$ of $v|v|$ over a cycle ($4/\pi$ at 0)."""
    a = np.abs(np.asarray(u, dtype=float))
    inside = a < 1
    ai = np.where(inside, a, 0.0)
    p0 = np.arccos(-ai)
    return np.where(inside, (2 / np.pi) * (2 * (ai * p0 + np.sin(p0)) - ai * np.pi), 2 * a)


def _scaled(fn, U: np.ndarray, V: np.ndarray) -> np.ndarray:
    """$V\\,fn(U/V)$, with its limit $2|U|$ at $V = 0$."""
    pos = V > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        out = V * fn(np.where(pos, U / np.where(pos, V, 1.0), 0.0))
    return np.where(pos, out, 2 * np.abs(U))


@dataclasses.dataclass(frozen=True)
class EquivalentLinearisation:
    r"""The result of [`equivalent_linearisation`][].

    **Fields:**

    - `modes`: per mode $k$, `(frequency_hz, damping_pct)` of the linear model with
      the drag $c_k(x)$.
    - `harmonic_only`: the same with mode 1's describing function at $U = 0$
      (the oscillation alone, $\tfrac{8}{3\pi}C_1 V_1$; modes 2-3 then use the
      slope $\tfrac{4}{\pi}C_1 V_1$).
    - `x`: the span stations, m.
    - `c`: $c_k(x)$, N s/m^2 per metre of span, shape `(n, Q)`.
    - `tip_amplitude`: mode 1's velocity amplitude $V_1(l)$ at the window start, m/s.
    - `tip_bias`: the slow velocity $U(l)$ at the window start, m/s.
    - `amplitude_ratio`: per mode, $\max_x V_k / \max_x V_1$ at the window start.
    - `iterations`: fixed-point iterations of $c_1$ and the mode shapes.
    - `converged`: whether the fixed point met `tol` within `max_iter`.
    - `window`: `(t_start, t_end)`, s.
    """

    modes: list[tuple[float, float]]
    harmonic_only: list[tuple[float, float]]
    x: np.ndarray
    c: np.ndarray
    tip_amplitude: float
    tip_bias: float
    amplitude_ratio: list[float]
    iterations: int
    converged: bool
    window: tuple[float, float]


def _flat_states(states) -> np.ndarray:
    return np.asarray(jax.vmap(lambda y: ravel_pytree(y)[0])(states))


def _oscillatory(lam: np.ndarray) -> list[int]:
    idx = [k for k in range(lam.size) if lam[k].imag > 1e-9 * max(1.0, abs(lam[k]))]
    return sorted(idx, key=lambda k: abs(lam[k]))


def _freq_damp(z: complex) -> tuple[float, float]:
    return float(abs(z) / (2 * np.pi)), float(-100 * z.real / abs(z))


def equivalent_linearisation(
    model: SlewModel,
    sim,
    *,
    t_start: float,
    t_end: float | None = None,
    tol: float = 1e-10,
    max_iter: int = 100,
) -> EquivalentLinearisation:
    """Linear models equivalent to the quadratic air drag for the motion of a
    simulated slew (module docstring): the describing function of $C_1 v|v|$ with
    the slow hub motion $U$ and mode 1's amplitude $V_1$, averaged over the window
    with each mode's energy as the weight.

    **Arguments:**

    - `model`: the (air) model simulated, without effects; `full` drag uses the
      true $v = x\\dot\\theta + \\dot y$, `reduced` the paper's $v = x\\dot\\theta$.
    - `sim`: its `Simulation` (uniformly sampled), from the slew's start.
    - `t_start`, `t_end`: the window, s (default end: the last sample).
    - `tol`, `max_iter`: the fixed point on $c_1$ (relative, max norm).

    **Returns:** an [`EquivalentLinearisation`][].
    """
    if model.effects:
        raise InvalidInput(
            "equivalent_linearisation: the model has effects "
            f"({', '.join(e.name for e in model.effects)}); it handles the canonical model"
        )
    if int(sim.status) != 0:
        raise InvalidInput(
            f"equivalent_linearisation: the simulation failed ({STATUS[int(sim.status)]})"
        )
    ts = np.asarray(sim.ts)
    t_end = float(ts[-1]) if t_end is None else float(t_end)
    sel = (ts >= t_start - 1e-9) & (ts <= t_end + 1e-9)
    if sel.sum() < 4:
        raise InvalidInput(
            f"equivalent_linearisation: window [{t_start:g}, {t_end:g}] s "
            f"holds {int(sel.sum())} samples; need at least 4"
        )
    a, unravel = state_matrix(model)
    a = np.asarray(a)
    n_state = a.shape[0]
    iwd = np.asarray(unravel(jnp.arange(n_state, dtype=float))["w_dot"]).astype(int)
    m_inv = np.asarray(assemble(model).mass_inv)
    X = _flat_states(sim.states)[sel]
    n = model.n_modes
    length = float(model.panel.length)
    c1 = float(model.atmosphere.C1)
    basis, wq = drag_rule(n, *model.drag_quadrature)
    B = np.array(basis)
    B[0] *= length  # rows: x, phi_1(x), .., phi_n(x)
    w = length * wq
    G = B.copy()  # the velocity the quadratic drag sees: v = G^T w_dot
    g_tip = np.concatenate([[length], np.asarray(mode_shapes(n, np.array([1.0])))[:, 0]])
    if model.drag == "reduced":
        G[1:] = 0.0
        g_tip[1:] = 0.0
    v_drag = X[:, iwd] @ G  # (T, Q)

    def linear(c):
        d = (B * (w * c)) @ G.T
        out = a.copy()
        out[np.ix_(iwd, iwd)] -= m_inv @ d
        return out

    def decompose(a_eq):
        lam, r = np.linalg.eig(a_eq)
        osc = _oscillatory(lam)
        if len(osc) < n:
            raise InvalidInput(
                f"equivalent_linearisation: the linearised model has {len(osc)} "
                f"oscillatory modes, fewer than n = {n}"
            )
        z = X @ np.linalg.inv(r).T  # modal coordinates, (T, N)
        psi = {k: r[iwd, k] @ G for k in osc}  # drag-velocity shapes, (Q,)
        v_osc = sum(2 * np.real(z[:, k, None] * psi[k][None, :]) for k in osc)
        return lam, r, osc, z, psi, v_drag - v_osc

    def mode1_coefficient(z, psi, k1, U, harmonic):
        V1 = 2 * np.abs(z[:, k1, None]) * np.abs(psi[k1])[None, :]
        wt = np.abs(z[:, k1]) ** 2
        N = c1 * _scaled(_g_harmonic, np.zeros_like(U) if harmonic else U, V1)
        return (wt @ N) / max(wt.sum(), np.finfo(float).tiny), V1

    results = {}
    for harmonic in (False, True):
        c = np.zeros(w.size)
        it, done = 0, False
        while it < max_iter:
            it += 1
            lam, r, osc, z, psi, U = decompose(linear(c))
            c_new, V1 = mode1_coefficient(z, psi, osc[0], U, harmonic)
            scale = max(float(np.max(np.abs(c_new))), np.finfo(float).tiny)
            done = float(np.max(np.abs(c_new - c))) <= tol * scale
            c = c_new
            if done:
                break
        converged = done
        lam, r, osc, z, psi, U = decompose(linear(c))
        V1 = mode1_coefficient(z, psi, osc[0], U, harmonic)[1]
        coeffs = [c]
        modes = [_freq_damp(lam[osc[0]])]
        for k in range(1, n):
            wt = np.abs(z[:, osc[k]]) ** 2
            U_k = np.zeros_like(U) if harmonic else U
            N = c1 * _scaled(_h_slope, U_k, V1)
            ck = (wt @ N) / max(wt.sum(), np.finfo(float).tiny)
            lam_k = np.linalg.eigvals(linear(ck))
            modes.append(_freq_damp(lam_k[_oscillatory(lam_k)[k]]))
            coeffs.append(ck)
        ratio = [
            float(np.max(np.abs(psi[osc[k]])) * abs(z[0, osc[k]]))
            / max(float(np.max(np.abs(psi[osc[0]])) * abs(z[0, osc[0]])), np.finfo(float).tiny)
            for k in range(n)
        ]
        # mode 1's velocity amplitude and the slow velocity at the tip, window start
        tip_psi = {k: r[iwd, k] @ g_tip for k in osc}
        slow = X[0, iwd] @ g_tip - sum(2 * np.real(z[0, k] * tip_psi[k]) for k in osc)
        tip = (2 * abs(z[0, osc[0]]) * abs(tip_psi[osc[0]]), float(slow))
        results[harmonic] = (modes, np.stack(coeffs), tip, it, ratio, converged)
    modes, coeffs, tip, it, ratio, converged = results[False]
    return EquivalentLinearisation(
        modes=modes,
        harmonic_only=results[True][0],
        x=B[0].copy(),
        c=coeffs,
        tip_amplitude=float(tip[0]),
        tip_bias=float(tip[1]),
        amplitude_ratio=ratio,
        iterations=it,
        converged=converged,
        window=(float(t_start), t_end),
    )


# --------------------------------------------------------------------------- #
# The table
# --------------------------------------------------------------------------- #


@dataclasses.dataclass(frozen=True)
class Table3Row:
    """One row of [`Table3`][]: one mode of one case by one method, beside the
    paper's analysis and experiment figures (`None` where the paper has none, or
    where the method could not give a figure: `note` says why)."""

    atmosphere: str
    controller: str
    mode: int
    method: str
    frequency_hz: float | None
    damping_pct: float | None
    paper_analysis_frequency_hz: float | None
    paper_analysis_damping_pct: float | None
    paper_experiment_frequency_hz: float | None
    paper_experiment_damping_pct: float | None
    note: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _pct(a, b):
    return None if a is None or b is None else 100.0 * (a / b - 1.0)


def _diff(a, b):
    return None if a is None or b is None else a - b


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


@dataclasses.dataclass(frozen=True)
class Table3:
    """The result of [`table3`][].

    **Fields:**

    - `rows`: the [`Table3Row`][]s, by controller, atmosphere, method, mode.
    - `settings`: what was simulated and identified (drag, sampling, channels,
      parameters).
    - `cases`: per `"atmosphere/controller"`: the ERA window, its reason, the ERA
      order and the equivalent linearisation's amplitudes.
    """

    rows: list[Table3Row]
    settings: dict
    cases: dict

    def json_rows(self) -> list[dict]:
        """The rows as JSON-ready dicts."""
        return [r.as_dict() for r in self.rows]

    def _cells(self, r: Table3Row) -> list[str]:
        return [
            r.atmosphere,
            r.controller,
            str(r.mode),
            r.method,
            _fmt(r.frequency_hz, ".3f"),
            _fmt(r.damping_pct, ".1f"),
            _fmt(r.paper_analysis_frequency_hz, ".2f"),
            _fmt(r.paper_analysis_damping_pct, ".1f"),
            _fmt(_pct(r.frequency_hz, r.paper_analysis_frequency_hz), "+.0f"),
            _fmt(_diff(r.damping_pct, r.paper_analysis_damping_pct), "+.1f"),
            _fmt(r.paper_experiment_frequency_hz, ".2f"),
            _fmt(r.paper_experiment_damping_pct, ".1f"),
            _fmt(_pct(r.frequency_hz, r.paper_experiment_frequency_hz), "+.0f"),
            _fmt(_diff(r.damping_pct, r.paper_experiment_damping_pct), "+.1f"),
        ]

    _HEAD = [
        "atmosphere",
        "controller",
        "mode",
        "method",
        "f Hz",
        "zeta %",
        "an. f",
        "an. zeta",
        "df vs an. %",
        "dzeta vs an.",
        "exp. f",
        "exp. zeta",
        "df vs exp. %",
        "dzeta vs exp.",
    ]

    def text(self) -> str:
        """A plain-text table (differences: frequency in % of the paper's,
        damping in percentage points), then the window, order and notes."""
        cells = [self._HEAD] + [self._cells(r) for r in self.rows]
        widths = [max(len(c[i]) for c in cells) for i in range(len(self._HEAD))]
        lines = ["  ".join(c[i].rjust(widths[i]) for i in range(len(c))) for c in cells]
        lines.insert(1, "  ".join("-" * wd for wd in widths))
        lines.append("")
        lines.extend(self._notes())
        return "\n".join(lines)

    def markdown(self) -> str:
        """The table as GitHub markdown, then the window, order and notes."""
        head = "| " + " | ".join(self._HEAD) + " |"
        sep = "|" + "|".join(["---"] * 4 + ["---:"] * 10) + "|"
        body = ["| " + " | ".join(self._cells(r)) + " |" for r in self.rows]
        notes = [f"- {line}" for line in self._notes()]
        return "\n".join([head, sep, *body, "", *notes]) + "\n"

    def _notes(self) -> list[str]:
        s = self.settings
        out = [
            f"model: preset paper, drag={s['drag']}, n_modes={s['n_modes']}, "
            f"{s['slew_deg']:g} deg slew simulated for {s['t_end']:g} s at {s['rate']:g} Hz"
            + (f", parameters {s['parameters']}" if s["parameters"] else ""),
            f"ERA channels: {', '.join(s['channels'])}; differences: frequency in % of the "
            "paper's, damping in percentage points",
        ]
        for key, case in self.cases.items():
            out.append(
                f"{key}: window [{case['t_start']:g}, {case['t_end']:g}] s "
                f"({case['window_reason']}); ERA order {case['order']} ({case['order_reason']})"
            )
            if "tip_amplitude" in case:
                out.append(
                    f"{key}: equivalent linearisation at mode 1's velocity amplitude at the "
                    "tip (as the drag sees it) "
                    f"{case['tip_amplitude']:.3g} m/s on a slow tip velocity "
                    f"{case['tip_bias']:.3g} m/s at the window start; harmonic-only "
                    "describing function (no slow part) gives mode 1 "
                    f"{case['harmonic_only'][0][0]:.3f} Hz / {case['harmonic_only'][0][1]:.1f} %"
                    + ("" if case["converged"] else " (WARNING: the fixed point did not converge)")
                )
        out.append(
            "paper experiment, mode 3: 'unable to identify' (Table 3, footnote a) in air "
            "with output feedback, blank in the other three cases"
        )
        for r in self.rows:
            if r.frequency_hz is None and r.note:
                out.append(f"{r.atmosphere}/{r.controller} mode {r.mode} {r.method}: {r.note}")
        return out


def simulate_slew(model: SlewModel, ts, slew_deg: float = 30.0, rtol=1e-8, atol=1e-10):
    """`simulate` (compiled once per model structure and trace length: tolerances and
    slew are traced); a failed solve is an `InvalidInput` naming its status."""
    sim = simulate(model, ts, slew_deg=slew_deg, rtol=rtol, atol=atol, throw=False)
    if int(sim.status) != OK:
        raise InvalidInput(f"simulation failed: {STATUS[int(sim.status)]}")
    return sim


def _paper(atmosphere, controller, mode):
    ref = PAPER_TABLE3[(atmosphere, controller)]
    an = ref["analysis"][mode - 1]
    ex = ref["experiment"][mode - 1]
    return {
        "paper_analysis_frequency_hz": an[0] if an else None,
        "paper_analysis_damping_pct": an[1] if an else None,
        "paper_experiment_frequency_hz": ex[0] if ex else None,
        "paper_experiment_damping_pct": ex[1] if ex else None,
    }


def table3(
    *,
    drag: str = "full",
    n_modes: int = 3,
    slew_deg: float = 30.0,
    t_end: float = 30.0,
    rate: float = 50.0,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    parameters: Mapping[str, float] | None = None,
    t_start: float | None = None,
    order: int | None = None,
) -> Table3:
    """The paper's Table 3 on the model (module docstring), side by side with the
    paper's analysis and experiment rows.

    For each controller: the vacuum model's linear eigenvalues; ERA on the
    simulated slew in vacuum and in air; the equivalent linearisation of the
    air drag for the simulated air slew. Modes beyond the third are left out (the
    paper lists three).

    **Arguments:**

    - `drag`: `"full"` (default) or `"reduced"` (the paper's eqs. 11-12).
    - `n_modes`: panel modes in the model ($\\ge 3$).
    - `slew_deg`: the slew, degrees (the paper: about 30).
    - `t_end`, `rate`: simulated duration (s) and sample rate (Hz) of the record
      ERA sees.
    - `channels`: the channels identified from (default `e_o1`, `e_o2`).
    - `parameters`: parameter readings to apply to every model
      ([`set_parameters`][] names, e.g. `{"c_s": 0.00858}`).
    - `t_start`: ERA window start, s; default [`slew_window`][].
    - `order`: ERA order; default the linear closed loop's state dimension.

    **Returns:** a [`Table3`][].
    """
    if int(n_modes) != n_modes or n_modes < 3:
        raise InvalidInput(f"n_modes = {n_modes!r}: Table 3 needs at least 3 modes")
    if not (t_end > 0 and rate > 0):
        raise InvalidInput(f"t_end = {t_end!r}, rate = {rate!r}: both must be > 0")
    ts = np.arange(int(round(t_end * rate)) + 1) / rate
    parameters = dict(parameters or {})
    rows: list[Table3Row] = []
    cases: dict = {}
    for controller in CONTROLLER_NAMES:
        for atmosphere in ("vacuum", "air"):
            model = paper(atmosphere, controller, n_modes=n_modes, drag=drag)
            if parameters:
                model = set_parameters(model, parameters)
            lin = modal_table(model)
            f_ref = [md.frequency_hz for md in lin.modes[:3]]
            if len(f_ref) < 3:
                raise InvalidInput(
                    f"{atmosphere}/{controller}: the linear closed loop has "
                    f"{len(lin.modes)} oscillatory modes; Table 3 needs 3"
                )
            n_state = int(np.asarray(state_matrix(model)[0]).shape[0])
            sim = simulate_slew(model, ts, slew_deg)
            outputs = {k: np.asarray(v) for k, v in sim.outputs.items()}
            ident = identify_slew(
                ts,
                outputs,
                f_ref,
                channels=channels,
                t_start=t_start,
                order=n_state if order is None else order,
            )
            key = f"{atmosphere}/{controller}"
            cases[key] = {
                "t_start": ident.window[0],
                "t_end": ident.window[1],
                "window_reason": ident.window[2],
                "order": ident.result.order,
                "order_reason": (
                    f"the linear closed loop's state dimension 2(n+1) + "
                    f"{n_state - 2 * (n_modes + 1)} controller state(s)"
                    if order is None
                    else "given"
                ),
            }
            results: list[tuple[str, list, list[str]]] = []
            if atmosphere == "vacuum":
                results.append(
                    (
                        "linear_eigenvalues",
                        [(md.frequency_hz, md.damping_pct) for md in lin.modes[:3]],
                        [""] * 3,
                    )
                )
            results.append(("era_simulated", ident.modes, ident.notes))
            if atmosphere == "air":
                eq = equivalent_linearisation(model, sim, t_start=ident.window[0])
                results.append(("equivalent_linearisation", eq.modes[:3], [""] * 3))
                cases[key].update(
                    tip_amplitude=eq.tip_amplitude,
                    tip_bias=eq.tip_bias,
                    harmonic_only=eq.harmonic_only[:3],
                    amplitude_ratio=eq.amplitude_ratio[:3],
                    converged=eq.converged,
                )
            for method, modes, notes in results:
                for k in range(3):
                    fd = modes[k]
                    note = notes[k] if fd is None else ""
                    if fd is None and not note:
                        note = "no figure"
                    rows.append(
                        Table3Row(
                            atmosphere=atmosphere,
                            controller=controller,
                            mode=k + 1,
                            method=method,
                            frequency_hz=None if fd is None else float(fd[0]),
                            damping_pct=None if fd is None else float(fd[1]),
                            note=note,
                            **_paper(atmosphere, controller, k + 1),
                        )
                    )
    settings = {
        "drag": drag,
        "n_modes": n_modes,
        "slew_deg": float(slew_deg),
        "t_end": float(t_end),
        "rate": float(rate),
        "channels": list(channels),
        "parameters": parameters,
    }
    return Table3(rows=rows, settings=settings, cases=cases)


# --------------------------------------------------------------------------- #
# Parameter readings
# --------------------------------------------------------------------------- #

#: Readings of Tables 1-2 tried against the paper's analysis rows.
READINGS: tuple[tuple[str, dict[str, float]], ...] = (
    ("canonical (MODEL-SPEC)", {}),
    ("c_s times h/2 (strain, not curvature)", {"c_s": 2.64 * 0.0065 / 2}),
    ("plus sign on the strain rows", {"c_s": -2.64}),
    ("plus sign and h/2", {"c_s": -2.64 * 0.0065 / 2}),
    ("I_m = 4.02e6 as printed", {"I_m": 4.02e6}),
)


def _vacuum_modes(controller, values, n_modes=3):
    model = paper("vacuum", controller, n_modes=n_modes)
    if values:
        model = set_parameters(model, values)
    table = modal_table(model)
    return [(md.frequency_hz, md.damping_pct) for md in table.modes if md.frequency_hz > 1e-3]


def _scale_for(controller, name, base, mode, target_hz, lo=0.05, hi=20.0):
    """The factor s on parameter `name` at which vacuum mode `mode` has
    `target_hz`, by bisection in log s; `None` when not bracketed in [lo, hi]."""

    def f(s):
        modes = _vacuum_modes(controller, {name: base * s})
        return modes[mode - 1][0] - target_hz if len(modes) >= mode else math.nan

    grid = np.geomspace(lo, hi, 25)
    vals = [f(s) for s in grid]
    for i in range(grid.size - 1):
        (s0, v0), (s1, v1) = (grid[i], vals[i]), (grid[i + 1], vals[i + 1])
        if np.isfinite(v0) and np.isfinite(v1) and v0 * v1 <= 0:
            a, b, fa = math.log(s0), math.log(s1), v0
            for _ in range(60):
                mid = 0.5 * (a + b)
                fm = f(math.exp(mid))
                if not np.isfinite(fm):
                    return None
                if fa * fm <= 0:
                    b = mid
                else:
                    a, fa = mid, fm
            return math.exp(0.5 * (a + b))
    return None


def parameter_readings() -> list[dict]:
    """The vacuum linear modes of each reading in [`READINGS`][] and of the EI or
    rho that matches each of the paper's analysis frequencies (0.28, 2.03, 5.99 Hz
    with `output_feedback`; 0.22, 2.14, 6.00 Hz with `torque_shaping`).

    **Returns:** rows with `reading`, `controller`, `parameters` and `modes` (a
    list of `(frequency_hz, damping_pct)`).
    """
    rows = []
    for controller in CONTROLLER_NAMES:
        for name, values in READINGS:
            rows.append(
                {
                    "reading": name,
                    "controller": controller,
                    "parameters": dict(values),
                    "modes": _vacuum_modes(controller, values),
                }
            )
        targets = PAPER_TABLE3[("vacuum", controller)]["analysis"]
        for pname, base in (("EI", 328.3), ("rho", 3.08)):
            for k, (f_target, _) in enumerate(targets, start=1):
                s = _scale_for(controller, pname, base, k, f_target)
                rows.append(
                    {
                        "reading": f"{pname} matching mode {k} = {f_target:g} Hz",
                        "controller": controller,
                        "parameters": {} if s is None else {pname: base * s},
                        "modes": [] if s is None else _vacuum_modes(controller, {pname: base * s}),
                    }
                )
    return rows

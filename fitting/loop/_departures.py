r"""The close-the-loop candidates beside the section 7 effects: departures of the
model's own parameters and what the library lacks (MODEL-SPEC section 7a).

Each is a `fitting.loop._candidate.CandidateSpec`, tested and refitted by the same score
test and refit machinery as the effects, inside the same composite model, with its null at the
preset (the value the baseline fit holds it at) and its physical unit:

- `EI`, `rho`, `I_m`: the panel's bending rigidity, mass per length; the rotor's
  inertia. N m^2, kg/m, kg m^2; null: Table 1; shared.
- `c_s_e_oj`: gauge $j$'s constant over Table 1's $c_s$ (`gauge_calibration`), in
  the record and in the controller. 1; null 1; shared.
- `c_p`: the pot's constant, in the record and in the controller. V/rad; null:
  Table 1; shared.
- `k_p`, `k_1`, `k_2`, `k_3`, `a`: the controller as built (`a`: the shaping
  filter's pole, with torque shaping). V/V, 1/s; null: Table 2; shared.
- `delay`: each record's trigger delay `delay@<record>`. s; null 0; its record.
- `slew_deg`: the slew each record's panel made, `slew_deg@<record>`. Degrees; null:
  the logged one; its record.
- `point_mass`: a mass `m_p` at span fraction `xi_p`. kg, 1; null 0 (tested at the
  tip); shared.
- `point_spring`: a rotational spring `k_r` at span fraction `xi_r`. N m/rad, 1; null
  0 (tested at the tip); shared.

A departure can go either way, so every test of a parameter departure is two-sided;
the point mass and the point spring cannot be negative (one-sided, chi-bar-square).
Structure, calibration and controller are one panel and one rig in both atmospheres
(shared); the timing and the slew are each record's own (one parameter per record,
`fitting.problem._problem`'s record parameters). The location of a point mass or spring is not
determined at its null (0 kg anywhere is the canonical model): its score is taken at the
tip, where a target or a sensor mount sits and the modes' shapes and slopes are
largest, and its refit frees the location along the span (`STATION`).

**Model order** (`n + 1` modes) has no parameter and a different compiled structure:
`model_order_indicated` says when the residual's spectrum asks for it (a peak near or
above the highest modelled mode), and `refit_model_order` refits the current model with
one mode more (one extra compilation).
"""

from __future__ import annotations

import math

import numpy as np

import jslew
from jslew.internal import PAST_TIP

from ..optimisation._composite import Composite
from ..optimisation._result import FitResult
from ..problem._problem import Problem, record_parameter
from ._candidate import CandidateSpec, DepartureCandidate, EffectCandidate
from ._policy import DEFAULT_POLICY, RefitPolicy

#: Structure departures, shared by air and vacuum.
STRUCTURE = ("EI", "rho", "I_m")
#: The controller as built (Table 2), shared; `a` with torque shaping only.
CONTROLLER = ("k_p", "k_1", "k_2", "k_3")
#: Default starts of the point mass and spring (a tenth of what would matter: 0.1 kg
#: at the tip is 1 % of the panel's 12 kg; 10 N m/rad against the first mode's
#: modal stiffness EI beta_1^4 / l^3 ~ 70 N m).
POINT_MASS_START = 0.1
#: The bounded coordinate of a point mass's or spring's station x/l: the effect's
#: range, on the panel or a rigid bracket past the tip (`jslew.internal.PAST_TIP`), so
#: that a mass at the tip itself (a target) is an interior point of the coordinate
#: and of the model (bounded at 1, the coordinate runs off and the refit stops at its
#: step limit; with the effect's rule ending at 1 inside the coordinate, trials past
#: the tip are rejected steps and a refit walking into it stops short).
STATION = (0.0, PAST_TIP)
POINT_SPRING_START = 10.0


def departure_specs(problem: Problem, exclude: tuple[str, ...] = ()) -> list[CandidateSpec]:
    """The section 7a candidates for fits of `problem` (its channels, controllers and
    records); parameters in `exclude` (the baseline's free ones) are left out."""

    def preset(n):
        return problem.preset_value(n)

    def departure(name, params, **kw):
        params = tuple(p for p in params if p not in exclude)
        if not params:
            return None
        nulls = {p: preset(p) for p in params}
        return DepartureCandidate(
            name, params, {}, dict(nulls), null=dict(nulls), two_sided=params, **kw
        )

    specs = [departure(n, (n,)) for n in STRUCTURE]
    gauges = [c for c in problem.channels if c.startswith("e_o")]
    for g in gauges:
        p = f"c_s_{g}"
        specs.append(
            DepartureCandidate(
                p, (p,), {}, {p: 1.0}, null={p: 1.0}, two_sided=(p,), effect="gauge_calibration"
            )
        )
    specs.append(departure("c_p", ("c_p",)))
    known = set(jslew.parameter_names(problem.models[0]))
    specs += [departure(n, (n,)) for n in CONTROLLER if n in known]
    if any(e.controller == "torque_shaping" for e in problem.experiments if not e.held_out):
        specs.append(departure("a", ("a",)))
    fitted = [
        k for k, e in zip(problem.record_keys, problem.experiments, strict=True) if not e.held_out
    ]
    specs.append(departure("delay", tuple(f"delay@{k}" for k in fitted)))
    specs.append(departure("slew_deg", tuple(f"slew_deg@{k}" for k in fitted)))
    specs.append(
        EffectCandidate(
            "point_mass",
            ("m_p",),
            {},
            {"m_p": POINT_MASS_START, "xi_p": 0.95},
            null={"m_p": 0.0, "xi_p": 1.0},
            bounds={"xi_p": STATION},
        )
    )
    specs.append(
        EffectCandidate(
            "point_spring",
            ("k_r",),
            {},
            {"k_r": POINT_SPRING_START, "xi_r": 0.95},
            null={"k_r": 0.0, "xi_r": 1.0},
            bounds={"xi_r": STATION},
        )
    )
    return [s for s in specs if s is not None]


def highest_mode_hz(problem: Problem) -> float:
    """The highest modelled mode of `problem`'s first model, Hz: the closed loop
    linearised at rest (`jslew.modal_table`)."""
    return float(max(m.frequency_hz for m in jslew.modal_table(problem.models[0]).modes))


def residual_peak_hz(result: FitResult) -> tuple[float, float]:
    """`(frequency, prominence)` of the strongest line of the fit's residual spectrum
    above 1 Hz over every fitted channel: the periodogram summed over channels (each
    over its scale), its peak against the median level."""
    total, freqs = None, None
    for ef in result.experiments:
        if ef.model is None or ef.held_out:
            continue
        t = np.asarray(ef.measured.t, float)
        dt = float(np.median(np.diff(t)))
        for c, y in ef.measured.channels.items():
            y = np.asarray(y, float)
            r = np.asarray(ef.model.channels[c], float) - y
            p = np.abs(np.fft.rfft(r - r.mean())) ** 2 / max(np.var(y), 1e-300)
            f = np.fft.rfftfreq(r.size, dt)
            if total is None:
                total, freqs = p, f
            elif p.size == total.size:
                total = total + p
    if total is None:
        return math.nan, 0.0
    sel = freqs > 1.0
    if not np.any(sel):
        return math.nan, 0.0
    k = int(np.argmax(np.where(sel, total, -np.inf)))
    return float(freqs[k]), float(total[k] / max(np.median(total[sel]), 1e-300))


#: The clamped-free beam's first roots of cos(x) cosh(x) = -1, beta_k l; later ones are
#: (2k - 1) pi / 2 to 1e-7.
CANTILEVER_ROOTS = (1.8751041, 4.6940911, 7.8547574, 10.9955407)


def next_mode_hz(problem: Problem) -> float:
    """The frequency the next mode (`n + 1`) of `problem`'s panel has as a clamped-free
    beam, Hz: (beta_k l)^2 / (2 pi l^2) sqrt(EI / rho) at the first model's
    `EI`, `rho`, `l` (within 1 % of `jslew.modal_table`'s modes for Table 1's panel;
    the mesh's and the motor's own modes are not the panel's)."""
    k = problem.n_modes + 1
    root = CANTILEVER_ROOTS[k - 1] if k <= len(CANTILEVER_ROOTS) else (2 * k - 1) * math.pi / 2
    model = problem.models[0]
    ei, rho, length = (float(jslew.get_parameter(model, n)) for n in ("EI", "rho", "l"))
    return root**2 / (2 * math.pi * length**2) * math.sqrt(ei / rho)


def nyquist_hz(result: FitResult) -> float:
    """The lowest Nyquist frequency of `result`'s fitted records, Hz: a mode above it
    is in a record only at an alias."""
    rates = [
        0.5 / float(np.median(np.diff(np.asarray(ef.measured.t, float))))
        for ef in result.experiments
        if ef.model is not None and not ef.held_out
    ]
    return min(rates) if rates else math.inf


def model_order_indicated(
    result: FitResult,
    problem: Problem,
    top: float | None = None,
    policy: RefitPolicy = DEFAULT_POLICY,
) -> tuple[bool, str]:
    """Whether `n + 1` modes is a candidate for `result` (fitted on `problem`): its
    residual's strongest line above 1 Hz stands `policy.peak_prominence` times above the
    spectrum's median level and lies at or above `policy.near_top` times the highest
    modelled mode (`top`, else `highest_mode_hz`). Returns `(indicated, why)` in
    words."""
    f, prom = residual_peak_hz(result)
    top = highest_mode_hz(problem) if top is None else top
    if not math.isfinite(f):
        return False, "no residual spectrum above 1 Hz"
    why = (
        f"the residual's strongest line above 1 Hz is at {f:.3g} Hz, {prom:.3g}x the "
        f"spectrum's median level; the highest modelled mode is at {top:.3g} Hz"
    )
    return bool(prom >= policy.peak_prominence and f >= policy.near_top * top), why


def refit_model_order(
    current: FitResult,
    effects: dict[str, dict[str, float]],
    *,
    starts: int = 1,
    **fit_options,
) -> FitResult:
    """`current`'s problem with one mode more, refitted from `current`'s estimate
    (one extra compiled program: a different structure), with the same free
    parameters and the effects (section 7 or 7a name -> values) switched on. The
    composite's base holds the free parameters that need no effect (the model's own
    and the records'); an effect's (`e_0`, `c_s_e_o1`) exist only with it."""
    prob = current.context.problem
    free = [p.restarted(current.values[p.name]) for p in prob.free]
    n = prob.n_modes + 1
    plain = set()
    for e in prob.experiments:
        plain |= set(jslew.parameter_names(jslew.paper(e.atmosphere, e.controller, n_modes=n)))
    own = tuple(p for p in free if p.name in plain or record_parameter(p.name) is not None)
    base = prob.replace(n_modes=n, free=own, effects=())
    comp = Composite(base, list(prob.effects), free)
    return comp.fit(free, effects, starts=starts, throw=False, **fit_options)

r"""Close the loop: fit, look at the residual, trace it to an effect the model
lacks, add that effect, refit, and report the error before and after.

One round:

1. **Baseline**: fit `C1`, `C2`, `C_v` (signed coordinates for `C2` and `C_v`, so
   that an estimate on or across zero converges and says so) to every trace.
2. **Diagnostics** of the residual (`fitting.statistics._diagnostics`): whiteness (Ljung-Box,
   99 % band), cross-correlation with the command `e_a`, spectrum peaks, correlation
   with $\dot\theta$, $\mathrm{sgn}\,\dot\theta$, `e_a` and a constant, and the
   frequency / damping shifts of ERA on data against ERA on the model, in air and
   vacuum.
3. **Score test** of every candidate at its null (`fitting.statistics._score`): one Jacobian of
   the residuals with respect to every candidate's parameters, by forward mode through
   the model (all candidates in one model at their nulls, one compilation), with the
   baseline parameters projected out. Effects whose null is singular (a rigid mesh,
   $L_a = 0$: the exact null is a `where` with no derivative) are differentiated at a
   small probe value instead, stated in the report.
4. **Refit** every significant candidate (one-sided $p$ below $\alpha$ / candidates)
   with its parameters free, from the score's one-step estimate, most promising first
   (by the score's predicted error); a candidate a kept refit leaves no room for is
   passed over (`fitting.loop.RefitPolicy`: `pass_over`, `alias_share`,
   `explained_share`, `smooth_share`). Every fit runs inside one composite model
   (`fitting.optimisation._composite`: all candidates present, the others pinned at
   their nulls), so the refits share one compiled program. **No dead ends**: a refit
   that does not converge (one that ends at a bound does not) is retried from the
   starts every candidate has (a small law, the score test's probe, the current
   estimate: `_generic_starts`), one rule for all; a nested candidate (backlash holds
   gear compliance, `CandidateSpec.parent`) is refitted once its parent is selected,
   and jointly with it (every parameter of the larger law free) where the parent's
   refit alone does not converge.
5. **Keep** a refit only if significant: likelihood ratio below the
   Bonferroni-corrected $\alpha$ on the effective sample size, and BIC falls; and only
   if it matters (`RefitPolicy.negligible`: it removes a share of the sum of squares
   above the noise floor, and of the floor's, that matters; below either it is
   "significant but negligible", not a finding). Of the kept refits the one with the
   lowest BIC (on one effective sample size) is added (the forward step); every other
   kept refit within BIC 10 of it is an **alias** (`fitting.loop._selection`).
6. **Re-test** every earlier pick beside the new one (the backward step,
   `fitting.loop._selection.backward_eliminate`): refitted without it, a pick whose
   removal costs less than the selection rule (or a negligible share) goes. The fit
   after the re-tests is the joint fit of the survivors, every parameter free.

**Model order** is its own dimension, examined every round: refitted where the
residual's spectrum asks for it (a line near or above the highest modelled mode) or
where the current estimate simulated with one mode more, not refitted, already passes
the keep rule. That simulation is made where a candidate is significant, and wherever
the next mode (`next_mode_hz`) lies above the records' Nyquist frequency: a sampled
record holds such a mode at an alias, which the spectrum cannot tell from a line, so
the data decide, and the order grows as far as they carry modes. Its refit, where
kept, is the round's pick before any effect is refitted (a truncated model's residual
is what the effects would imitate).
It can grow again in any later round, and a round that grows it is not counted as a
pick (`fitting.loop._departures`).

The forward and backward steps repeat until no candidate is kept (`max_rounds`, default
`RefitPolicy.search_limit`, is a safety limit the report names where reached). Each
alias of a pick still in the final set is then swapped into the final joint fit and
its BIC difference measured there (`fitting.loop._selection.exchange_aliases`, the
exchange step): one lower by 2 or more replaces the pick (an early pick can imitate
what the later ones leave); where no single swap pays, the aliases are swapped together
(two imitations can each hide the other's alternative). Where an exchange changed the
selection the forward steps go on from it, until no move improves the criterion; the
aliases within 10 are reported with what measurement would separate them, and what
the score test ranked first but no round established is reported with why
(`LoopResult.unestablished`).

The driver is a loop state (`_LoopState`, its fields grouped by when they change) and
one step (`_step`), with `_init` and `_terminate`, as optimistix's solvers are.

**Coloured noise.** The score tests run on residuals and Jacobians prewhitened per
channel by a noise model of the residual (`fitting.statistics._noise`: an AR(1) spectrum
and mains-hum lines from the periodogram), estimated with every candidate's column
projected out and its colour kept only where it describes what is left
(`noise_for_tests`; `_noise_part` says why), and the effective sample size of
the keep rule's likelihood ratio is the noise model's (its AR(1) coefficient: a misfit
is not noise); rival refits are compared (the aliases' BIC band, the exchanges) on the
larger of that and the residual's own lag-one correlation (`_rival_lag1`). The noise
floor is that model's noise variance (hum included).

**Verdict** (`fitting.loop._verdict`): *explained* only where the final error is within
1.5x the noise floor and every channel's prewhitened residual passes the whiteness
test (or, failing only that, the same estimate with two more modes does: model
order); otherwise *unexplained*, with the residual's signature and the selected
effects labelled the library's best imitation.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import jax.numpy as jnp
import numpy as np

import jslew
from jslew import InvalidInput
from jslew.internal import solve_options

from ..optimisation._composite import Composite
from ..optimisation._layout import rows, score_residuals
from ..optimisation._optimise import FitError, evaluate, evaluate_columns
from ..optimisation._options import UNSET, FitOptions, check_fit_options, fit_options
from ..optimisation._result import FitResult
from ..problem._baseline import BASELINE, baseline_parameters
from ..problem._problem import Experiment, FreeParameter, Problem, record_parameter
from ..statistics import _diagnostics as diag
from ..statistics._noise import blocks, describe_noise, noise_floor, noise_for_tests, whiten
from ..statistics._score import ScoreResult, bic, keep_effect, score_test
from ._ahead import RunAhead, Skipped, default_workers
from ._candidate import CandidateSpec, EffectCandidate, ModelOrderCandidate
from ._departures import (
    departure_specs,
    model_order_indicated,
    next_mode_hz,
    nyquist_hz,
    refit_model_order,
)
from ._extrapolate import extrapolation
from ._policy import DEFAULT_POLICY, RefitPolicy
from ._selection import (
    Alias,
    Removal,
    aliases,
    backward_eliminate,
    evidence_sentence,
    exchange_aliases,
    separation,
)
from ._verdict import judge, more_modes_blocks, residual_error

#: The loop's simulations' solver settings where the caller gives none: Dopri8 at
#: rtol 1e-6 / atol 1e-8, where the solver moves a fit's cost by under 0.1 of a
#: likelihood-ratio unit (`benchmarks/loop_tolerance.py`).
SOLVE_OPTIONS = jslew.SolveOptions(rtol=1e-6, atol=1e-8)

#: Every fit's search settings where the caller gives none (`close_loop`'s `fit`): 2
#: starts, 60 steps, rtol 1e-6 / atol 1e-8 and the decrement test at 1e-3 likelihood-
#: ratio units, so that a refit stops once the data cannot tell (`benchmarks/closeloop.py`).
FIT_OPTIONS = FitOptions(starts=2, max_steps=60, rtol=1e-6, atol=1e-8, lr_tol=1e-3)


def _signed_baseline(free) -> tuple[tuple[FreeParameter, ...], tuple[str, ...]] | None:
    """`free` with the baseline's parameters that are in a log coordinate made signed
    (identity, started at their preset), and their names; `None` where there are none."""
    own = {p.name for p in BASELINE}
    logs = tuple(p.name for p in free if p.name in own and p.resolved_transform().kind == "log")
    if not logs:
        return None
    return (
        tuple(dataclasses.replace(p, transform="identity") if p.name in logs else p for p in free),
        logs,
    )


# ---------------------------------------------------------------------------------
# The candidate library (MODEL-SPEC section 7): each candidate's own data on it
# ---------------------------------------------------------------------------------

# Backlash is tested inside the same model as gear compliance: its gap `b` at 0 with a
# compliance is gear compliance exactly, so one transmission effect carries both.
BACKLASH = EffectCandidate(
    "backlash",
    ("b",),
    # A rigid mesh's null has no derivative: the probe shifts the first mode ~1.7 %,
    # damped but not overdamped (an overdamped mesh is a stiff mode, `benchmarks/stiff.py`).
    {"b": 0.0, "1/k_g": 1e-4, "c_g": 10.0},
    {"b": 2e-3, "1/k_g": 3e-4, "c_g": 1.0},
    # The secant step: large against the gap law's smoothing width, small against a
    # gap worth naming.
    secant={"b": 1e-4},
    # Stiffer than 1/k_g = 1e-5 is rigid at the sampling rates; beyond these bounds a
    # mesh is a stiff solve, not a transmission (`benchmarks/stiff.py`).
    upper={"1/k_g": 1e-2, "c_g": 150.0},
    lower={"1/k_g": 1e-5},
    parent="gear_compliance",
)

#: Gear compliance: the rigid mesh's probe and bounds are backlash's (one effect).
GEAR_COMPLIANCE = EffectCandidate(
    "gear_compliance",
    ("1/k_g",),
    {"1/k_g": 1e-4, "c_g": 10.0},
    {"1/k_g": 3e-4, "c_g": 1.0},
    upper=BACKLASH.upper,
    lower=BACKLASH.lower,
    carrier=BACKLASH,
)


def candidate_specs(
    channels: Sequence[str], drag: str, problem: Problem | None = None
) -> list[CandidateSpec]:
    """The candidate library (MODEL-SPEC section 7) for fits of `channels`; with
    `problem`, the section 7a departures of its parameters and records too
    (`fitting.loop._departures`). Secant steps are large against each law's smoothing
    width (the effects' `width`), so that the secant is the exact law's one-sided
    derivative, and small against any effect worth naming (0.03 N m: 0.03 % of the
    stall torque); a small law's start is a tenth of the law's scale."""
    offsets = tuple(f"offset_{c}" for c in channels)
    specs: list[CandidateSpec] = [
        GEAR_COMPLIANCE,
        EffectCandidate(
            "coulomb_friction",
            ("T_c",),
            {"T_c": 0.0},
            {"T_c": 0.1},
            secant={"T_c": 0.03},
            small={"T_c": 0.1},
        ),
        EffectCandidate(
            "motor_deadband",
            ("e_0",),
            {"e_0": 0.0},
            {"e_0": 0.02},
            secant={"e_0": 0.01},
            small={"e_0": 0.1},
        ),
        EffectCandidate("added_mass", ("mu_a",), {"mu_a": 0.0}, {"mu_a": 0.37}, air_only=True),
        EffectCandidate(
            "sensor_offset",
            offsets,
            dict.fromkeys(offsets, 0.0),
            dict.fromkeys(offsets, 0.0),
            signed=offsets,
        ),
        # L_a = 0 has no derivative: differentiate at Table 1's 10 mH.
        # Bounded at 0.1 H (ten times Table 1's): a larger one is no armature.
        EffectCandidate(
            "motor_inductance", ("L_a",), {"L_a": 0.010}, {"L_a": 0.010}, upper={"L_a": 0.1}
        ),
    ]
    if drag == "reduced":
        # kappa = 1 is `full` drag. Two-sided: the reduced baseline on an
        # output-feedback slew takes C1 negative, which flips kappa's score; the
        # refit starts at kappa = 1 with C1 at the preset (full drag's).
        specs.append(
            EffectCandidate(
                "bending_drag",
                ("kappa",),
                {"kappa": 0.0},
                {"kappa": 1.0},
                signed=("kappa",),
                restart={"C1": 2.78},
            )
        )
    if problem is not None:
        specs += departure_specs(problem, exclude=tuple(problem.names))
    return specs


#: The model order as a candidate (no parameter: `fitting.loop._departures`).
MODEL_ORDER = ModelOrderCandidate("n_modes", (), {}, {})


@dataclasses.dataclass(frozen=True)
class CandidateReport:
    effect: str
    score: float
    p_value: float
    dof: int
    direction: dict[str, float]
    identifiable: bool
    error_if_added: float | None
    error_if_added_method: str
    refit: FitResult | None = None
    decision: str = ""
    seconds: float = 0.0


@dataclasses.dataclass(frozen=True)
class Round:
    index: int
    base: FitResult
    effects: tuple[str, ...]
    diagnostics: list[str]
    candidates: list[CandidateReport]
    chosen: str | None
    reasons: list[str]


@dataclasses.dataclass(frozen=True)
class LoopResult:
    """What `close_loop` found. `rounds[0].base` is the baseline fit, `final` the joint
    fit with the `selected` effects; `noise_floor` the error figure pure noise would
    give (the noise variance of the final residual's noise model, `noise_floor`);
    `explained` whether the final error is within 1.5x of it and the prewhitened
    residual is white (`fitting.loop._verdict.judge`); `verdict` says it in words, and
    `verdict_label` in one ("explained" or "unexplained").

    Beside those: `aliases` (`fitting.loop._selection.Alias`: candidate sets within BIC
    10 of the final one), `elimination` (the re-tests of earlier picks, one sentence
    each), `signature` (the residual's, where not plainly explained), `best_imitation`
    (where unexplained with effects selected), `model_order` (the check with more
    modes, where made), `whiteness` (per channel `(trace, channel, Q, p)`), `white`,
    `noise` (each channel's noise model), `effect_parameters` (each selected
    effect's fitted parameters), `warnings` (the loop's own cautions, in words: a
    baseline refitted in signed coordinates, a search stopped at its safety limit) and
    `unestablished` (what the score test ranked first in some round but no round
    established, with why)."""

    rounds: list[Round]
    selected: tuple[str, ...]
    final: FitResult
    baseline: FitResult
    noise_floor: float
    explained: bool
    verdict: str
    vacuum_from_air: dict | None
    timings: dict[str, float]
    problem_config: dict
    verdict_label: str = ""
    aliases: tuple[Alias, ...] = ()
    elimination: tuple[str, ...] = ()
    signature: dict | None = None
    best_imitation: dict | None = None
    model_order: dict | None = None
    whiteness: tuple = ()
    white: bool | None = None
    noise: dict = dataclasses.field(default_factory=dict)
    effect_parameters: dict = dataclasses.field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    unestablished: tuple[str, ...] = ()


def _effect_values(result: FitResult, names) -> dict[str, float]:
    return {n: float(result.values[n]) for n in names if n in result.values}


def _residual_columns(result: FitResult):
    ctx = result.context
    return np.asarray(ctx.score_residuals) * ctx.row_scale, np.asarray(ctx.row_scale)


def _diagnostics(result: FitResult, problem: Problem) -> list[str]:
    """Plain-words diagnostics of a fit's residuals."""
    out = []
    for k, ef in enumerate(result.experiments):
        if ef.model is None or ef.held_out:
            continue
        label = ef.experiment.atmosphere
        t = ef.measured.t
        dt = float(np.median(np.diff(t)))
        values = {
            n: result.values[n]
            for n, a in zip(problem.names, problem.applies(k), strict=False)
            if a and record_parameter(n) is None
        }
        # Unchecked: a signed coordinate (C2) may sit just across its physical bound.
        model = jslew.set_parameters(problem.models[k], values, check=False)
        if "e_p" in ef.model.channels and "e_a" in ef.measured.channels:
            # The fitted model's own potentiometer, e_p = c_p theta: its central
            # difference follows theta_dot (correlation 0.998 at 40 Hz; it misses the
            # first samples' jerk), enough for correlations, and needs no simulation.
            c_p = float(jslew.get_parameter(model, "c_p"))
            theta_dot = np.gradient(np.asarray(ef.model.channels["e_p"], float), t) / c_p
            e_a = np.asarray(ef.measured.channels["e_a"])
        else:
            sim = jslew.simulate(model, t, slew_deg=ef.experiment.slew_deg, throw=False)
            theta_dot = np.asarray(sim.states["w_dot"][:, 0])
            e_a = np.asarray(ef.measured.channels.get("e_a", sim.outputs["e_a"]))
        for c in problem.channels[:2]:
            r = np.asarray(ef.model.channels[c]) - np.asarray(ef.measured.channels[c])
            white = diag.whiteness_test(r, 20)
            cross = diag.cross_correlation(r, e_a, 20)
            peaks = diag.spectrum_peaks(r, dt, 2)
            corr = diag.regressor_correlations(r, diag.candidate_regressors(theta_dot, e_a))
            sentences = diag.describe(
                whiteness=white, cross=cross, peaks=peaks, correlations=corr, dt=dt
            )
            out.extend(f"{label} {c}: {s}" for s in sentences)
        shifts, why = _era_shift(ef, dt)
        if why is None:
            out.extend(f"{label}: {x}" for x in shifts)
        else:
            out.append(f"{label}: ERA of data against model not possible ({why})")
    return out


def _era_shift(ef, dt: float) -> tuple[list[str], str | None]:
    """`(sentences, None)`: the frequency and damping shifts of ERA on the data against
    ERA on the model in the free decay, or `([], why)` where ERA cannot be made there."""
    chans = [c for c in ("e_o1", "e_o2") if c in ef.measured.channels]
    if not chans:
        return [], "no gauge channel (e_o1, e_o2) fitted"
    t = ef.measured.t
    y = np.stack([ef.measured.channels[c] for c in chans], axis=1)
    m = np.stack([ef.model.channels[c] for c in chans], axis=1)
    try:
        t0, t1, _ = jslew.slew_window(t, y)
    except InvalidInput as e:  # the record's refusal (no free decay) is this finding
        return [], str(e)
    sel = (t >= t0) & (t <= t1)
    step = max(1, int(round(0.04 / dt)))
    if np.count_nonzero(sel) // step < 60:
        return [], "free decay too short"
    try:  # ERA's refusal of the window (a dead channel), or its SVD's, is this finding
        d = jslew.era(y[sel][::step], dt * step, order=6)
        mm = jslew.era(m[sel][::step], dt * step, order=6)
    except (InvalidInput, np.linalg.LinAlgError) as e:
        return [], str(e)
    comp = diag.modal_shift(
        [(x.frequency_hz, x.damping_pct) for x in mm.modes],
        [(x.frequency_hz, x.damping_pct) for x in d.modes],
    )
    return diag.describe_modal_shifts(comp), None


def _candidates(base: Problem, specs: Sequence[CandidateSpec]):
    """The candidates the fitted experiments can show (air-only ones need an air trace)
    and the composite's effects: each once, at its null, with the spec whose `refit`
    names its parameters. A candidate with a `carrier` is held by the carrier's effect
    (b = 0 with a compliance is gear_compliance exactly: one transmission effect holds
    both)."""
    has_air = any(e.atmosphere == "air" for e in base.experiments if not e.held_out)
    specs = [s for s in specs if has_air or not s.air_only]
    effects, held = [], set()
    for s in specs:
        carried = s.carrier if s.carrier is not None else s
        holder = carried.holder()  # several departures may share one effect (the gauges)
        effects.append(
            (carried, None if holder is None or holder in held else jslew.make_effect(holder))
        )
        held.add(holder)
    return specs, effects


def _by_name(specs: Sequence[CandidateSpec]) -> dict[str, CandidateSpec]:
    """`specs` by name, with the candidates their carriers hold beside them."""
    out = {s.name: s for s in specs}
    for s in specs:
        if s.carrier is not None:
            out[s.carrier.name] = s.carrier
    return out


def _composite(base: Problem, specs, selected_values):
    """The composite model for the score tests: every candidate parameter free as an
    identity coordinate, at its null or its selected value. Its structure is the same in
    every round, so its Jacobian compiles once. Returns the effects, every candidate
    parameter with its value here (a fixed order), and the specs by name."""
    specs, effects = _candidates(base, specs)
    extra = {n: spec.null.get(n, 0.0) for spec, _ in effects for n in spec.refit}
    for values in selected_values.values():
        extra.update(values)
    return [e for _, e in effects if e is not None], extra, _by_name(specs)


def _score_all(current: FitResult, base: Problem, selected, selected_values, specs):
    """Score tests of every candidate not yet selected. Candidates with a regular
    null are differentiated at the current model itself (one Jacobian); each singular
    one at its own probe, the rest at their nulls (one Jacobian each, the same
    compiled program). Returns `(scores, failed)`: name -> `(spec, ScoreResult)`, and
    name -> why its test could not be made (a simulation at the probe failed).

    **Non-smooth nulls** (`CandidateSpec.secant`: the gap `b`, the dead zone `e_0`, the
    Coulomb torque `T_c`, each at 0). There the column of a tested parameter is the
    one-sided secant $(r(e + h) - r(e))/h$ of the residuals, not the forward
    sensitivity. The sensitivity is the derivative of the *discrete* solution, taken
    in the steps the error control chose for the states alone; where the law switches
    (the mesh torque's sign at the gap's null, the hub's rate at friction's, the
    command's at the deadband's) the tangent's forcing switches with it, the steps do
    not resolve it, and the column need not converge to the solution's derivative. At
    the gap's null with a compliant mesh it does not: it is far from the secant in size
    and direction (`benchmarks/README.md`, closeloop), and a move of the data by
    rounding turned it into a score of either sign. The secant is a difference of two
    solutions, each converging with the solver's tolerance, so it converges to the
    exact solution's one-sided difference quotient; with $h$ large against the law's
    smoothing width it is that of the exact law (`CandidateSpec.secant` says which $h$). Where the
    tangent is right (friction and the deadband at the baseline) the two agree, so the
    secant changes no answer there. Each secant costs one more evaluation of the narrow
    score program below.

    **Columns.** The current model's Jacobian has every column (the nuisance
    parameters' and every candidate tested at the null); a probe's has only its
    candidates' own (`evaluate_columns`: as many tangents as the library's widest probe,
    in one compiled program that also gives the secants' second points), in place of a
    tangent for every coordinate of the composite model."""
    effects, extra, by_name = _composite(base, specs, selected_values)
    free = list(base.free) + [
        FreeParameter(n, transform="identity", initial=v) for n, v in extra.items()
    ]
    prob = base.replace(free=tuple(free), effects=tuple(effects))
    layout = prob.layout()
    here = {f.name: f.initial for f in free}
    here.update({n: v for n, v in current.values.items() if n in here})
    column = {f.name: j for j, f in enumerate(free)}
    r, scale = _residual_columns(current)
    held = set(selected) | {by_name[n].parent for n in selected if n in by_name}
    tests = {name: s for name, s in by_name.items() if name not in held}
    points: dict[tuple, list[str]] = {}
    for name, s in tests.items():
        points.setdefault(tuple(sorted(s.probe_at(selected).items())), []).append(name)
    points.setdefault((), [])  # the nuisance columns come from the model itself
    jacobians, failed = {}, {}

    def own_columns(names):
        return probe_columns(by_name, column, names)

    # A probe's Jacobian holds only its candidates' own columns (`evaluate_columns`), in
    # one program for every probe: as many tangents as the widest probe of the library.
    width = max([len(own_columns(v)) for v in library_probes(by_name).values()] or [1])

    def residuals(at, columns=None):
        """The scaled residuals at `at` (and the Jacobian: every column where `columns`
        is `()`, else those columns, the rest 0), or the reason they failed."""
        u = jnp.asarray(prob.coordinates(at))
        if columns == ():
            out, jac, aux = evaluate(score_residuals, u, layout)
        else:  # a probe's columns, or none (a secant's second point): the narrow program
            picked = columns or []
            basis = np.zeros((max(width, len(picked)), u.shape[0]))
            basis[np.arange(len(picked)), picked] = 1.0
            out, sub, aux = evaluate_columns(u, jnp.asarray(basis), layout)
            jac = np.zeros((np.shape(out)[0], u.shape[0]))
            jac[:, picked] = np.asarray(sub)[:, : len(picked)]
        status = np.asarray(aux["status"])
        if np.any(status != 0):
            why = ", ".join(jslew.STATUS[int(c)] for c in status if c != 0)
            return None, why
        res = np.asarray(out) * scale
        return (res, np.asarray(jac) * scale[:, None]) if columns is not None else res, None

    for key, names in points.items():
        at = {**here, **dict(key)}
        where = ", ".join(f"{n} = {v:g}" for n, v in key) or "the current model"
        got, why = residuals(at, columns=own_columns(names) if key else ())
        if got is None:
            failed.update({n: f"the simulation at {where} failed ({why})" for n in names})
            continue
        r_at, jac = got
        for name in names:
            for n, h in tests[name].secant.items():
                r_h, why = residuals({**at, n: at[n] + h})
                if r_h is None:
                    failed[name] = f"the simulation at {where}, {n} = {at[n] + h:g} failed ({why})"
                    break
                jac[:, column[n]] = (r_h - r_at) / h
        jacobians[key] = jac
    if () not in jacobians:
        raise jslew.SolveError(f"score tests: the current model's simulation failed ({failed})")
    # Prewhitening (`fitting.statistics._noise`): each fitted channel of each trace by the noise
    # model of its own residual, so that the tests stay calibrated for coloured noise
    # and mains hum. The noise model is estimated from the residual with every
    # candidate's column projected out (`_noise_part`), not from the residual itself: a
    # misfit an effect explains is not noise.
    dts = [
        float(np.median(np.diff(np.asarray(ef.measured.t, float)))) for ef in current.experiments
    ]
    noise_part = _noise_part(
        r,
        [jacobians[()]]
        + [
            jacobians[key][:, [column[n] for name in names for n in tests[name].tested]]
            for key, names in points.items()
            if key in jacobians and key != () and names
        ],
    )
    pieces = []
    for k, _, sl in rows(layout):
        if np.any(r[sl] != 0):
            pieces.append((sl, noise_for_tests(noise_part[sl], dts[k])))

    def white(x):
        return np.concatenate([whiten(x[sl], nm) for sl, nm in pieces], axis=0)

    r = white(r)
    jacobians = {key: white(jac) for key, jac in jacobians.items()}
    nuisance = [column[n] for n in current.names if n in column]
    jb = jacobians[()][:, nuisance]
    sigma2 = float(r @ r) / max(1, r.size - len(nuisance))
    out = {}
    for key, names in points.items():
        if key not in jacobians:
            continue
        for name in names:
            if name in failed:
                continue
            s = tests[name]
            je = jacobians[key][:, [column[n] for n in s.tested]]
            one_sided = [s.one_sided(n) for n in s.tested]
            out[name] = (s, score_test(r, jb, je, sigma2, one_sided=one_sided))
    return out, failed


def library_probes(by_name: dict[str, CandidateSpec]) -> dict[tuple, list[str]]:
    """The library's probes before anything is selected: probe point `((name, value),
    ...)` -> the candidates tested there (the exact null, `()`, left out)."""
    probes: dict[tuple, list[str]] = {}
    for s in by_name.values():
        key = tuple(sorted(s.probe_at(()).items()))
        if key:
            probes.setdefault(key, []).append(s.name)
    return probes


def probe_columns(by_name: dict[str, CandidateSpec], column: dict[str, int], names) -> list:
    """The coordinates (`column`: name -> index) that candidates `names` are tested on at
    their probe, their secants' among them."""
    own = (n for m in names for n in (*by_name[m].tested, *by_name[m].secant))
    return sorted({column[n] for n in own})


def _noise_part(r: np.ndarray, columns: Sequence[np.ndarray]) -> np.ndarray:
    """The residual `r` less its least-squares projection on `columns` (the current
    model's Jacobian and every candidate's tested columns): what no candidate (nor the
    fitted parameters) can explain, the part the noise model is estimated from.

    Why: the noise model fitted to the residual itself calls a broad misfit noise. After
    gear compliance, on backlash data, the backlash misfit's spectrum made every gauge
    channel look like AR(1) noise at the grid's edge (phi = 0.9); whitening by that
    spectrum took the misfit out of the test it belongs to (the gap's statistic fell
    from ~1500 to ~14) and let a high-frequency candidate rank first. Under the null
    the projection removes a few dozen of thousands of degrees of freedom, so the noise
    estimate is unchanged to first order (the noise's colour is not in any column);
    under an alternative in the library it removes the misfit's first-order part. What
    it leaves (a misfit outside the library, or not first order in its column: the
    backlash case kept phi at 0.7-0.9) `noise_for_tests` recognises and takes as white.
    Columns are scaled to unit norm and solved by SVD least squares (rank-deficient
    where candidates alias)."""
    x = np.concatenate([np.asarray(c, float) for c in columns], axis=1)
    norms = np.linalg.norm(x, axis=0)
    x = x[:, norms > 0] / norms[norms > 0]
    if x.shape[1] == 0:
        return r
    beta, *_ = np.linalg.lstsq(x, r, rcond=1e-10)
    return r - x @ beta


def _refit_parameter(spec: CandidateSpec, n: str, start: float) -> FreeParameter:
    """How the loop frees parameter `n` of `spec` (the transform kind is fixed per name:
    it is part of the composite's compiled program)."""
    if n in spec.signed:
        return FreeParameter(n, transform="identity", initial=float(start))
    if n in spec.bounds:
        lo, hi = spec.bounds[n]
        inside = min(max(float(start), lo + 0.02 * (hi - lo)), hi - 0.02 * (hi - lo))
        return FreeParameter(n, initial=inside, lower=lo, upper=hi)
    upper = spec.upper.get(n)
    if upper is not None:
        lower = spec.lower.get(n, 0.0)
        start = min(max(float(start), 2.0 * lower), 0.5 * upper)
        return FreeParameter(n, initial=start, lower=lower, upper=upper)
    return FreeParameter(n, initial=float(start))


def _composite_model(
    base: Problem, specs: Sequence[CandidateSpec], baseline: Sequence[FreeParameter]
) -> Composite:
    """Every candidate in one model at its null, for the baseline, every refit and the
    air-only fits: one compilation per slot count."""
    _, effects = _candidates(base, specs)
    parameters = list(baseline) + [
        _refit_parameter(spec, n, v) for spec, _ in effects for n, v in spec.refit.items()
    ]
    nulls = {n: v for spec, _ in effects for n, v in spec.null.items()}
    return Composite(base, [e for _, e in effects if e is not None], parameters, nulls=nulls)


def _refit(
    comp: Composite,
    current: FitResult,
    spec: CandidateSpec,
    score: ScoreResult,
    selected_values: dict[str, dict[str, float]],
    starts: int,
    start_at: dict[str, float] | None = None,
    **shortcuts,
) -> FitResult:
    """Refit `current`'s parameters (from its estimate; those in `start_at` from
    there instead) plus `spec`'s (from the score's one-step estimate, else their
    defaults), inside the composite model."""
    free = [
        p.restarted(spec.restart.get(p.name, current.values[p.name]))
        for p in current.context.problem.free
    ]
    step = dict(zip(spec.tested, np.asarray(score.constrained_direction), strict=False))
    starts_at = {}
    for n, default in spec.refit.items():
        if n in current.values:  # a subsumed effect's parameter: free already
            continue
        guess = float(step.get(n, default))
        if n in spec.null and n in step:  # a departure: the step is from its null
            guess = spec.null[n] + float(step[n])
        if n not in spec.signed and not (guess > 0 and math.isfinite(guess)):
            guess = default
        if n in spec.signed and default != 0 and not guess * default > 0:
            guess = default  # a signed parameter with a known sign of interest
        free.append(_refit_parameter(spec, n, guess))
        starts_at[n] = free[-1].initial
    effects = {n: v for n, v in selected_values.items() if n != spec.parent}
    # A nested candidate starts from its parent's estimate; a departure's values name
    # its holder, if any (`CandidateSpec.switched_on`).
    effects[spec.name] = spec.switched_on(starts_at, selected_values.get(spec.parent, {}))
    if start_at is not None:
        free = [
            dataclasses.replace(p, initial=start_at[p.name]) if p.name in start_at else p
            for p in free
        ]
    return comp.fit(free, effects, starts=starts, throw=False, **shortcuts)


def _generic_starts(spec: CandidateSpec, current: FitResult) -> list[tuple[str, dict]]:
    """The starts every candidate has beside the score's one-step estimate, each
    `(words, start)` over its refit parameters: a small law (`CandidateSpec.small`,
    else the candidate's default starts), the probe state (its non-zero probe values)
    and the current estimate (each parameter where the current model holds it: its
    null, or the estimate of a parameter already free)."""
    own = set(spec.refit)
    small = dict(spec.small) if spec.small else dict(spec.refit)
    probe = {n: v for n, v in spec.probe.items() if v != 0 and n in own}
    here = {n: float(current.values.get(n, spec.null.get(n, 0.0))) for n in spec.refit}
    here = {n: v for n, v in here.items() if v != 0 or n in spec.signed}
    return [
        ("a small law", small),
        ("the score test's probe", {**here, **probe}),
        ("the current estimate", here),
    ]


def _refit_candidate(
    comp: Composite,
    current: FitResult,
    spec: CandidateSpec,
    score: ScoreResult,
    selected_values: dict[str, dict[str, float]],
    options: FitOptions,
    policy: RefitPolicy = DEFAULT_POLICY,
    stopped: Callable[[], bool] = lambda: False,
) -> tuple[FitResult, str]:
    """`_refit` with `options`, and a second start where the first may lie in
    another basin: a nested candidate whose parent is selected (from the score test's
    probe: the parent's estimate can be an imitation the larger law's refit does not
    leave), a law with a small start (`CandidateSpec.small`, given
    `policy.small_start_steps` times the step limit). Where neither converged (a
    refit that ends at a bound is not converged), the generic starts every candidate
    has follow (`_generic_starts`), one rule for all, until one converges. The
    converged one of lower cost, with a note of the starts for the report ("" where
    there was one). Run ahead (`fitting.loop._ahead`), it raises `Skipped` before a
    start once `stopped()` says its result will be dropped."""

    def again(start_at=None):
        if stopped():
            raise Skipped
        args = (comp, current, spec, score, selected_values, options.starts, start_at)
        return _refit(*args, options=options)

    refit = again()
    if spec.parent is not None and spec.parent in selected_values:
        at = {n: v for n, v in spec.probe.items() if v != 0 and n in current.values}
        first = f"{spec.parent}'s estimate"
        second = "the score test's probe mesh"
        steps = 1
    elif spec.small:
        at = dict(spec.small)
        first, second = "the score's one-step estimate", "a small law"
        steps = policy.small_start_steps
    else:
        return _retry(again, refit, spec, current, "the score's one-step estimate", [])
    other = again(at)
    for _ in range(steps - 1):
        # From a small law the walk is longer (the baseline's imitation unwinds): it
        # goes on from where it stopped (the same compiled program).
        if other.converged or not all(map(math.isfinite, other.values.values())):
            break
        other = again(dict(other.values))
    where = ", ".join(f"{n} {v:g}" for n, v in at.items())
    if other.converged and (not refit.converged or other.cost < refit.cost):
        return other, (
            f"from {second} ({where}); the start at {first} "
            + ("reached a higher cost" if refit.converged else "did not converge")
        )
    if refit.converged:
        return refit, (
            f"from {first}; the start at {second} ({where}) "
            + ("reached the same or a higher cost" if other.converged else "did not converge")
        )
    return _retry(again, refit, spec, current, f"{first} and {second} ({where})", [at])


def _retry(again, refit: FitResult, spec, current, tried: str, done: list[dict]):
    """No dead ends: where `refit` did not converge, the generic starts not yet tried
    (`_generic_starts`; `done`: those already run), in order, until one converges.
    Returns `(fit, note)`: the first converged one, else `refit`."""
    if refit.converged:
        return refit, ""
    done = [{}, *done]  # the one-step estimate's start
    notes = []
    for words, at in _generic_starts(spec, current):
        if not at or any(at == d for d in done):
            continue
        done.append(at)
        other = again(at)
        where = ", ".join(f"{n} {v:g}" for n, v in at.items())
        if other.converged:
            return other, (
                f"from {words} ({where}); the start at {tried} did not converge"
                + (f", nor {'; '.join(notes)}" if notes else "")
            )
        notes.append(f"from {words} ({where})")
    return refit, (
        f"no start converged: {tried}" + (f", {', '.join(notes)}" if notes else "") if notes else ""
    )


def close_loop(
    traces: Sequence[jslew.Trace | Experiment],
    *,
    n_modes: int = 3,
    drag: str = "full",
    channels: Sequence[str] | None = None,
    alpha: float = 0.01,
    max_rounds: int | None = None,
    refit_top: int | None = None,
    starts: int = UNSET,
    refit_starts: int = 1,
    solve: jslew.SolveOptions | None = None,
    options: jslew.SolveOptions | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    fit: FitOptions | None = None,
    fit_rtol: float = UNSET,
    fit_atol: float = UNSET,
    fit_lr_tol: float | None = UNSET,
    max_steps: int = UNSET,
    vacuum_from_air: bool = True,
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
    policy: RefitPolicy | None = None,
) -> LoopResult:
    """Run the loop on measured traces (air and/or vacuum, any controller).

    **Arguments:**

    - `traces`: `jslew.Trace`s (or `fitting.Experiment`s) whose metadata say their
      atmosphere, controller and slew.
    - `n_modes`, `drag`, `channels`: the fit model (default `full` drag, as
      MODEL-SPEC section 2 says fits must).
    - `solve` (or `options`, its earlier name), `rtol`, `atol`: the simulations' solver
      settings, a `jslew.SolveOptions`, as `fitting.Problem`'s (`rtol`, `atol` shortcuts
      for those fields; `solve.max_steps` is the ODE's step limit, not `max_steps`
      below); default `SOLVE_OPTIONS` (rtol 1e-6, atol 1e-8: the solver's error under
      0.1 of a likelihood-ratio unit), its unset fields `fitting.Problem`'s.
    - `fit`: every fit's search settings, a `fitting.FitOptions`; default `FIT_OPTIONS`
      (Levenberg-Marquardt, 2 starts, 60 steps, rtol 1e-6, atol 1e-8, lr_tol 1e-3).
      `starts`, `fit_rtol`, `fit_atol`, `fit_lr_tol`, `max_steps` are shortcuts for its
      fields `starts`, `rtol`, `atol`, `lr_tol`, `max_steps`; one given both ways with
      two values is refused. Its `starts` are the baseline fit's; the refits and the
      air-only fits take `refit_starts`.
    - `alpha`: significance level, Bonferroni-corrected over each round's candidates.
    - `max_rounds`: a safety limit: at most this many rounds that grow the selection
      (each adds at most one pick). A round that grows the model order (its own
      dimension) or whose re-tests remove an earlier pick (an exchange of one pick for
      another) is not counted; at most `2 * max_rounds` rounds in all. Default `None`:
      `policy.search_limit` (30), which a normal search does not reach; the report's
      warnings name the limit where it was reached.
    - `refit_top`: how many significant candidates (by score p-value) are refitted per
      round; default all of them (refits share one compiled program, so each costs its
      solver steps only).
    - `refit_starts`: multistart count of the refits (which start from the current
      estimate and the score's one-step estimate) and the air-only fits (which start
      from the joint estimate); `fit.starts` (`starts`) is the baseline fit's.
    - `fit.rtol`, `fit.atol`, `fit.max_steps` (`fit_rtol`, `fit_atol`, `max_steps`):
      optimistix's tolerances and step limit for every fit of the loop.
      Levenberg-Marquardt's last steps at `fitting.fit`'s 1e-8 / 1e-10 are rejected
      trust-region steps that leave the estimate unchanged to the last digit, so the
      loop stops at 1e-6 / 1e-8. A fit that needs more than `max_steps` (a parameter
      running off to its null, e.g. $L_a \to 0$) is not a result.
    - `fit.lr_tol` (`fit_lr_tol`): every fit of the loop also stops where its cost is
      within this of its linearised minimum in likelihood-ratio units (the
      Gauss-Newton decrement, `fitting.fit`'s `lr_tol`): 1e-3 puts each likelihood
      ratio and BIC difference the loop decides on within 1e-3 of the minima's, and
      each estimate within about 0.03 of its standard error of the minimum. Most of a
      refit's steps were spent past that point: a misfit's Levenberg-Marquardt
      converges slowly in the last digits, and a poorly determined parameter (a mesh
      damping) creeps along a flat valley until `max_steps` (`benchmarks/README.md`,
      closeloop). `None`: the step tests only.
    - `vacuum_from_air`: also fit the air traces alone and score the vacuum prediction,
      before and after.
    - `progress`: called with one line of text as each stage starts, in this order:
      `"baseline fit ..."` (and `"baseline fit again (C1 signed ...)"` where the first
      did not converge); per round `"round k: diagnostics"`, `"round k: score
      tests"`, then `"round k: refit <candidate>"` for each candidate refitted, and
      `"round k: re-test earlier picks (...)"` once a round adds a second pick or more;
      then `"alias check: <alternative> in place of <pick>"` for each alias measured
      against the final fit (several joined by " and " in a joint swap; and `"re-test
      every pick after the exchange (...)"` where one replaced its pick), then
      `"vacuum from air ..."`. `None` (default): silent.
      (`jslew closeloop` prints them to stderr with the elapsed time.)
    - `workers`: how many of a round's refits run at once, on threads
      (`fitting.loop._ahead`); default `fitting.loop._ahead.default_workers()`, the
      CPUs this process may use, at most 4. The result does not depend on it: the refits
      are decided in the same order and each is the same pure function of the round's
      state; a refit started and then passed over costs its time and is dropped. The
      `"round k: refit <candidate>"` lines come as the loop takes each refit's result
      (with several workers it may have started earlier), so they name exactly the
      refits the rounds report.
    - `policy`: which significant candidates a round refits and which it passes over,
      and how long a second start may walk, a `fitting.loop.RefitPolicy` (its fields
      say the principle each states); default `RefitPolicy()`.

    **Raises:** `InvalidInput` for an argument that breaks its rule (before any work);
    `FitError` where the baseline fit does not converge; `jslew.SolveError` where the
    current model's simulation fails in a round's score tests.
    """
    # ---------------------------------------------------------------------------------
    # Error checking: every option refused before any work
    # ---------------------------------------------------------------------------------
    say = progress if progress is not None else _silent
    fit = fit_options(  # every fit of the loop runs with these: refused before any work
        "close_loop",
        fit,
        FIT_OPTIONS,
        names={"rtol": "fit_rtol", "atol": "fit_atol", "lr_tol": "fit_lr_tol"},
        param="fit",
        starts=starts,
        rtol=fit_rtol,
        atol=fit_atol,
        lr_tol=fit_lr_tol,
        max_steps=max_steps,
    )
    check_fit_options("close_loop", {"starts": "refit_starts"}, starts=refit_starts)
    refits = dataclasses.replace(fit, starts=refit_starts)  # the refits and air-only fits
    if solve is not None and options is not None and not bool(solve == options):
        raise InvalidInput(
            "close_loop: solve and options (its earlier name) disagree; give one of them"
        )
    param = "options" if solve is None and options is not None else "solve"
    solve = solve_options(
        "close_loop", solve or options, SOLVE_OPTIONS, param=param, rtol=rtol, atol=atol
    )
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise InvalidInput(f"close_loop: workers must be at least 1, not {workers}")
    if policy is None:
        policy = DEFAULT_POLICY
    elif not isinstance(policy, RefitPolicy):
        raise InvalidInput(f"close_loop: policy must be a RefitPolicy, not {policy!r}")
    limit = policy.search_limit if max_rounds is None else max_rounds
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise InvalidInput(f"close_loop: max_rounds must be an integer >= 1, not {max_rounds!r}")

    # ---------------------------------------------------------------------------------
    # Initial set-up: the baseline fit
    # ---------------------------------------------------------------------------------
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    base = Problem(
        list(traces),
        baseline_parameters(drag),
        n_modes=n_modes,
        drag=drag,
        channels=channels,
        options=solve,
    )
    specs = candidate_specs(base.channels, drag, base)
    by_name = _by_name(specs)
    by_name[MODEL_ORDER.name] = MODEL_ORDER  # a pick with no parameters of its own
    search = _Search(
        specs=specs,
        by_name=by_name,
        alpha=alpha,
        refit_top=refit_top,
        max_rounds=limit,
        limit_name="max_rounds" if max_rounds is not None else "RefitPolicy.search_limit",
        refits=refits,
        workers=workers,
        policy=policy,
        say=say,
        timings=timings,
    )
    t0 = time.perf_counter()
    base, comp, current, loop_warnings = _baseline_fit(base, specs, fit, say)
    timings["baseline fit"] = time.perf_counter() - t0
    baseline = current

    # ---------------------------------------------------------------------------------
    # Main loop: rounds of score tests, refits and re-tests
    # ---------------------------------------------------------------------------------
    # Forward steps with backward steps after each (`_step`) until none is kept, then
    # the exchanges (`_settle_aliases`); where an exchange changed the selection the
    # forward steps go on from it, until no move improves the criterion.
    state = _init(base, comp, current)
    seen: set[frozenset[str]] = set()
    while True:
        while not _terminate(state, search):
            state = _step(state, search)
        limited = not state.stopped
        state, settled, exchanged = _settle_aliases(state, search)
        resumed = dataclasses.replace(state, stopped=False)
        if not exchanged or frozenset(state.selected) in seen:
            break  # no move improves the criterion (or the exchanges came round again)
        if _terminate(resumed, search):
            limited = True
            break
        seen.add(frozenset(state.selected))
        state = resumed
    timings["loop"] = time.perf_counter() - t_all
    if limited:
        loop_warnings.append(
            f"the search stopped at its limit ({search.limit_name} = {search.max_rounds} "
            f"rounds that grow the selection, {2 * search.max_rounds} in all), not because "
            "no move improved it"
        )

    # ---------------------------------------------------------------------------------
    # Finish up: the aliases, the verdict, vacuum from air
    # ---------------------------------------------------------------------------------
    selected, current, elimination = list(state.selected), state.current, state.elimination
    comp, base = state.comp, state.base
    alias_list = []
    for chosen, alt, alt_fit, delta in settled:
        alt_set = tuple(alt if n == chosen else n for n in selected)
        alias_list.append(
            Alias(
                chosen=tuple(selected),
                alternative=alt_set,
                delta_bic=float(delta),
                evidence=evidence_sentence(delta)
                + f"; {chosen}: error {current.error:.4g}, {alt}: error {alt_fit.error:.4g}",
                separation=tuple(separation(chosen, alt, current, alt_fit)),
            )
        )
    floor = noise_floor(current)
    judged = judge(current, baseline, selected, policy=policy)
    explained, verdict = judged.explained, judged.sentence
    if alias_list:
        verdict += "; aliases: " + "; ".join(
            f"{' + '.join(a.alternative)} explains the data about as well (BIC {a.delta_bic:+.1f})"
            for a in alias_list
        )
    vfa = None
    if vacuum_from_air and {"air", "vacuum"} <= {e.atmosphere for e in base.experiments}:
        t0 = time.perf_counter()
        say("vacuum from air (the air traces fitted alone, before and after)")
        values = _values(current, selected, by_name)
        before = _air_only(comp, baseline, {}, refits)
        after = before if not selected else _air_only(comp, current, values, refits)
        vfa = {
            "error_before": before.error,
            "error_after": after.error,
            "converged_before": before.fit.converged,
            "converged_after": after.fit.converged,
        }
        timings["vacuum from air"] = time.perf_counter() - t0
    return LoopResult(
        rounds=list(state.rounds),
        selected=tuple(selected),
        final=current,
        baseline=baseline,
        noise_floor=floor,
        explained=explained,
        verdict=verdict,
        vacuum_from_air=vfa,
        timings=timings,
        problem_config=_final_config(current),
        verdict_label=judged.label,
        aliases=tuple(alias_list),
        elimination=tuple(elimination),
        signature=judged.signature,
        best_imitation=judged.best_imitation,
        model_order=judged.model_order,
        whiteness=judged.whiteness,
        white=judged.white,
        noise=describe_noise(blocks(current)),
        effect_parameters={
            n: [p for p in by_name[n].refit if p in current.names] for n in selected
        },
        warnings=tuple(loop_warnings),
        unestablished=_unestablished(state.rounds, selected, alias_list),
    )


def _unestablished(rounds: Sequence[Round], selected, alias_list) -> tuple[str, ...]:
    """One sentence for each candidate the score test ranked first in some round that
    no round chose and that is neither selected nor in an alias set: in which rounds it
    ranked first, and why it was not established there (its last such round's
    decision)."""
    chosen = {r.chosen for r in rounds} | set(selected)
    chosen |= {n for a in alias_list for n in a.alternative}
    firsts: dict[str, list[Round]] = {}
    for r in rounds:
        top = r.candidates[0] if r.candidates else None
        if top is not None and math.isfinite(top.score) and top.effect not in chosen:
            firsts.setdefault(top.effect, []).append(r)
    out = []
    for name, rs in firsts.items():
        which = ", ".join(str(r.index + 1) for r in rs)
        out.append(
            f"{name} ranked first by the score test in round {which} and was never "
            f"established: {rs[-1].candidates[0].decision}"
        )
    return tuple(out)


# ---------------------------------------------------------------------------------
# The search's state and its fixed settings
# ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Search:
    """What the search holds fixed once set up: the library (`specs`, and `by_name`
    with the carried candidates and the model order), `close_loop`'s options, the
    refits' `FitOptions`, the `policy`, the progress callback `say`, and `timings`, the
    record each stage's seconds are written into."""

    specs: list[CandidateSpec]
    by_name: dict[str, CandidateSpec]
    alpha: float
    refit_top: int | None
    max_rounds: int
    limit_name: str
    refits: FitOptions
    workers: int
    policy: RefitPolicy
    say: Callable[[str], None]
    timings: dict[str, float]


@dataclasses.dataclass(frozen=True)
class _LoopState:
    """The search between rounds."""

    # Updated where the model order grows: the problem and its composite model.
    base: Problem
    comp: Composite
    # Updated every round that picks: the current model and its selection.
    current: FitResult
    selected: tuple[str, ...]
    selected_values: dict[str, dict[str, float]]
    # Appended every round: the rounds' records, the aliases they found `(chosen,
    # alternative, the alternative's refit, BIC difference, the fit it was measured
    # against)`, the re-tests' sentences; the last round's candidate count.
    rounds: tuple[Round, ...]
    found: tuple[tuple[str, str, FitResult, float, FitResult], ...]
    elimination: tuple[str, ...]
    n_cand: int
    # Used for termination: the rounds run, those that grew the selection, the stop.
    index: int
    counted: int
    stopped: bool


def _baseline_fit(base: Problem, specs, fit: FitOptions, say):
    """The baseline fit inside the composite model, refitted with the baseline's log
    coordinates signed where it does not converge. Returns `(base, comp, fit,
    warnings)`; raises `FitError` where neither converges."""
    comp = _composite_model(base, specs, base.free)
    say(f"baseline fit ({', '.join(base.names)} free; {fit.starts} start(s))")
    current = comp.fit(base.free, options=fit, throw=False)
    warnings = []
    signed = _signed_baseline(base.free) if not current.converged else None
    if signed is not None:
        # A log coordinate has no minimum where the data want the parameter at or below
        # 0 (C1 with the drag held elsewhere: a tip mass under torque shaping, as the
        # reduced drag model on an output-feedback slew); a signed one has, and the
        # score tests need the baseline at a stationary point.
        free, names = signed
        ran = ", ".join(f"{n} = {current.values[n]:.3g}" for n in names)
        say(f"baseline fit again ({', '.join(names)} signed; {fit.starts} start(s))")
        base = base.replace(free=free)
        comp = _composite_model(base, specs, base.free)
        again = comp.fit(base.free, options=fit, throw=False)
        if again.converged:
            values = ", ".join(
                f"{n} = {again.values[n]:.4g} +- {again.stderr.get(n, math.nan):.2g}" for n in names
            )
            warnings.append(
                f"the baseline fit with {', '.join(names)} positive (log coordinate) did "
                f"not converge ({current.status}: {ran} after {fit.max_steps} steps, running "
                f"towards 0); refitted with {', '.join(names)} signed: {values}; every "
                "later fit keeps the signed coordinate"
                + (
                    ". A negative drag coefficient is not physical: the baseline holds the "
                    "drag where a missing departure is"
                    if any(again.values[n] < 0 for n in names)
                    else ""
                )
            )
        current = again
    if not current.converged:
        raise FitError(f"the baseline fit did not converge ({current.status}): no loop")
    return base, comp, current, warnings


def _init(base: Problem, comp: Composite, baseline: FitResult) -> _LoopState:
    """The search before its first round: the baseline, nothing selected."""
    return _LoopState(
        base=base,
        comp=comp,
        current=baseline,
        selected=(),
        selected_values={},
        rounds=(),
        found=(),
        elimination=(),
        n_cand=1,
        index=0,
        counted=0,
        stopped=False,
    )


def _terminate(state: _LoopState, search: _Search) -> bool:
    """Whether the search stops: a round found nothing to keep, or `max_rounds` rounds
    grew the selection (a round that exchanged a pick does not count), or twice that
    many ran."""
    return (
        state.stopped or state.counted >= search.max_rounds or state.index >= 2 * search.max_rounds
    )


def _values(current: FitResult, selected, by_name) -> dict[str, dict[str, float]]:
    """Each selected candidate's fitted parameters (the structural ones have none)."""
    return {
        n: _effect_values(current, by_name[n].refit)
        for n in selected
        if not by_name[n].structural()
    }


# ---------------------------------------------------------------------------------
# One round: score tests, refits, the pick and the re-tests
# ---------------------------------------------------------------------------------


def _step(state: _LoopState, search: _Search) -> _LoopState:
    """One round: diagnostics and score tests of the current model, the refits of the
    significant candidates (`_round_refits`), the pick of the lowest BIC among the kept
    ones with its aliases, and the re-tests of the earlier picks beside it."""
    index, say, timings = state.index, search.say, search.timings
    counted = state.counted + 1
    current = state.current
    t0 = time.perf_counter()
    say(f"round {index + 1}: diagnostics")
    diagnostics = _diagnostics(current, current.context.problem)
    timings[f"round {index + 1} diagnostics"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    say(f"round {index + 1}: score tests")
    scores, untestable = _score_all(
        current, state.base, list(state.selected), state.selected_values, search.specs
    )
    timings[f"round {index + 1} score tests"] = time.perf_counter() - t0
    n_cand = len(scores) + len(untestable)
    alpha_c = search.alpha / max(1, n_cand)
    ranked = sorted(scores.items(), key=lambda kv: (kv[1][1].p_value, -kv[1][1].statistic))
    t0 = time.perf_counter()
    reports, kept = _round_refits(state, search, ranked, n_cand, alpha_c)
    reports += [_untested(name, why) for name, why in untestable.items()]
    timings[f"round {index + 1} refits"] = time.perf_counter() - t0
    top = ranked[0][0] if ranked else None
    top_decision = reports[0].decision if ranked else ""
    best = _best(kept, len(current.names))
    reasons: list[str] = []
    if best is None:
        if top is None:
            reasons.append("no candidate could be tested: the loop stops")
        elif ranked[0][1][1].p_value >= alpha_c:
            reasons.append(
                "no candidate is significant: the loop stops (top score: "
                f"{top}, p = {ranked[0][1][1].p_value:.2g} >= {alpha_c:.2g})"
            )
        else:
            reasons.append(
                f"no candidate is kept: the loop stops (top score: {top}, p = "
                f"{ranked[0][1][1].p_value:.2g}: {top_decision})"
            )
        done = Round(index, current, state.selected, diagnostics, reports, None, reasons)
        return dataclasses.replace(
            state,
            rounds=state.rounds + (done,),
            n_cand=n_cand,
            index=index + 1,
            counted=counted,
            stopped=True,
        )
    name, refit, spec, why, bics = best
    lead = (
        f"score test ranks {top} first; "
        if top == name
        else f"score test ranks {top} first, but {top} was not chosen ({top_decision}); "
    )
    reasons.append(
        f"{lead}{name} refitted: error {current.error:.4g} -> {refit.error:.4g}; kept ({why})"
    )
    found = list(state.found)
    for alt, delta in aliases(bics, name, search.policy.alias_bic).items():
        alt_fit = next(k[1] for k in kept if k[0] == alt)
        found.append((name, alt, alt_fit, delta, refit))
        reasons.append(
            f"{alt} is an alias of {name}: its refit's BIC is {delta:.1f} higher (below "
            f"{search.policy.alias_bic:g}: the data do not tell them apart)"
        )
    rounds = state.rounds + (
        Round(index, current, state.selected, diagnostics, reports, name, reasons),
    )
    selected = list(state.selected)
    selected_values = dict(state.selected_values)
    if spec.parent in selected:  # the larger law replaces the one it holds
        selected.remove(spec.parent)
        selected_values.pop(spec.parent)
        reasons.append(f"{name} holds {spec.parent}: it replaces it")
    if name not in selected:  # the model order can grow more than once
        selected.append(name)
    selected_values[name] = _effect_values(refit, spec.refit)
    current = refit
    base, comp = state.base, state.comp
    if spec.structural():  # the model order grows: later rounds use its composite
        base = base.replace(n_modes=refit.context.problem.n_modes)
        comp = _composite_model(base, search.specs, base.free)
        counted -= 1  # its own dimension, not a pick
        reasons.append(
            f"the model order is its own dimension (now {base.n_modes} modes): the round "
            f"does not count against {search.limit_name} ({search.max_rounds})"
        )
    elimination = list(state.elimination)
    if len(selected) > 1:
        earlier = ", ".join(n for n in selected if n != name)
        say(f"round {index + 1}: re-test earlier picks ({earlier})")
        removal = _removal(
            comp, search.by_name, n_cand, search.alpha, search.refits, policy=search.policy
        )
        t0 = time.perf_counter()
        survivors, (current, selected_values), said = backward_eliminate(
            selected, [name], (current, dict(selected_values)), removal
        )
        timings[f"round {index + 1} re-tests"] = time.perf_counter() - t0
        dropped = [n for n in selected if n not in survivors]
        selected = survivors
        selected_values.update(_values(current, selected, search.by_name))
        reasons.extend(said)
        elimination.extend(said)
        if dropped:
            reasons.append(f"final set after the re-tests: {', '.join(selected)} (fitted jointly)")
            counted -= 1
            reasons.append(
                "this round exchanged a pick for another: it does not count against "
                f"{search.limit_name} ({search.max_rounds})"
            )
    return _LoopState(
        base=base,
        comp=comp,
        current=current,
        selected=tuple(selected),
        selected_values=selected_values,
        rounds=rounds,
        found=tuple(found),
        elimination=tuple(elimination),
        n_cand=n_cand,
        index=index + 1,
        counted=counted,
        stopped=False,
    )


@dataclasses.dataclass(frozen=True)
class _RoundSetting:
    """What one round's refit decisions read: the round's model and its error `e0`,
    the candidates to refit (`will_refit`), each one's error predicted by its score,
    whether the model order comes first, the Bonferroni count and level."""

    label: str
    current: FitResult
    e0: float
    will_refit: frozenset[str]
    predicted: dict[str, float]
    order_first: bool
    n_cand: int
    alpha: float
    alpha_c: float
    policy: RefitPolicy


@dataclasses.dataclass(frozen=True)
class _BestSoFar:
    """The round's best kept refit so far: its error, its residual's noise floor, its
    drop of the sum of squares and its name (`inf` error before one is kept)."""

    error: float = math.inf
    floor: float = 0.0
    drop: float = 0.0
    name: str | None = None


def _round_refits(state: _LoopState, search: _Search, ranked, n_cand: int, alpha_c: float):
    """The refits of one round's significant candidates, most promising first, each
    passed over where `search.policy` says a kept refit leaves no room for it; and
    the model order, which comes first where it is kept. Returns `(reports, kept)`:
    one `CandidateReport` per ranked candidate (in rank order; the model order's row
    after them, where made) and the kept refits `(name, refit, spec, n_eff, k_extra)`."""
    current = state.current
    label = f"round {state.index + 1}"
    e0 = current.error
    will_refit = frozenset(
        name
        for rank, (name, (_, sc)) in enumerate(ranked)
        if (search.refit_top is None or rank < search.refit_top)
        and sc.p_value < alpha_c
        and sc.identifiable
    )
    # The score statistic is on the prewhitened residuals: its drop of the plain
    # sum of squares is the statistic times the plain residual variance.
    s2_plain = e0**2 / max(1, current.n_obs - len(current.names))
    predicted = {
        name: math.sqrt(max(e0**2 - sc.statistic * s2_plain, 0.0)) for name, (_, sc) in ranked
    }
    # Refit the most promising first (by the score's predicted error), so that once a
    # kept refit leaves only noise the rest can be passed over: the refits of wrong
    # candidates are the costly ones (their parameters wander or run off to the null).
    # A refinement of a selected law (backlash once gear compliance is in) goes first:
    # it changes least of a model already shown to need that mechanism.
    order = sorted(
        range(len(ranked)),
        key=lambda i: (
            ranked[i][0] not in will_refit,
            ranked[i][1][0].parent not in state.selected,
            predicted[ranked[i][0]],
            i,
        ),
    )
    # A nested candidate whose parent is refitted this round is decided after it: where
    # the parent's refit alone does not converge, the two are refitted jointly.
    for i in [i for i in order if ranked[i][1][0].parent in will_refit]:
        parent = next(j for j in order if ranked[j][0] == ranked[i][1][0].parent)
        order.remove(i)
        order.insert(order.index(parent) + 1, i)
    # The model order first: where a candidate is significant and the model with one
    # mode more is kept (the current estimate simulated with it already passes the keep
    # rule, or the spectrum asks for it), the round takes the mode and refits nothing
    # else. A truncated model's residual is what every effect would be fitted to and
    # imitate (with 3 of 5 modes nearly every departure is significant); each effect is
    # tested again on the larger model next round.
    # With nothing significant the simulation is made only where the spectrum cannot
    # place the next mode (above Nyquist); no refit of an effect follows, so the model
    # order's row is the same made first or last.
    significant = [name for name, _ in ranked if name in will_refit]
    order_report = _model_order(
        current,
        state.selected_values,
        n_cand,
        search.alpha,
        search.refits,
        search.say,
        state.index,
        significant[0] if significant else None,
        search.policy,
    )
    order_first = order_report is not None and order_report[1] is not None
    setting = _RoundSetting(
        label,
        current,
        e0,
        will_refit,
        predicted,
        order_first,
        n_cand,
        search.alpha,
        alpha_c,
        search.policy,
    )
    # The refits that only the pass-over rule can stop run ahead, in `order`, on
    # `workers` threads (`fitting.loop._ahead`): the same decisions and results.
    specs_of = {ranked[i][0]: ranked[i][1] for i in order}

    def job(
        name, stopped, specs_of=specs_of, at=(state.comp, current, dict(state.selected_values))
    ):
        spec, sc = specs_of[name]
        args = (*at[:2], spec, sc, at[2], search.refits, search.policy)
        return _refit_candidate(*args, stopped=stopped)

    reports, kept, failed = [], [], set()
    now = [_BestSoFar()]  # the best kept refit so far, for the decisions and `wanted`

    def wanted(name):  # not started ahead where the rule passes it over already
        return _passed_over(name, specs_of[name][0], setting, now[0], search.policy) is None

    ahead = RunAhead(
        job,
        [
            ranked[i][0]
            for i in order
            if ranked[i][0] in will_refit
            and not order_first
            and ranked[i][1][0].parent not in will_refit
        ],
        search.workers,
        wanted,
    )
    try:
        for rank in order:
            name, (spec, sc) = ranked[rank]
            report, keep = _decide(name, spec, sc, rank, setting, now[0], ahead, search, failed)
            reports.append(report)
            if report.refit is not None and not report.refit.converged:
                failed.add(name)
            if keep is None:
                continue
            kept.append(keep)
            refit = keep[1]
            if refit.error < now[0].error:
                now[0] = _BestSoFar(
                    refit.error, noise_floor(refit), current.cost - refit.cost, name
                )
    finally:
        ahead.close()
    reports = [reports[order.index(i)] for i in range(len(ranked))]  # by score rank
    if order_report is not None:
        reports.append(order_report[0])
        if order_report[1] is not None:
            kept.append(order_report[1])
    return reports, kept


def _decide(
    name, spec, sc, rank, setting: _RoundSetting, best: _BestSoFar, ahead, search, failed=()
):
    """One ranked candidate's row of the round: refitted (the result `ahead` ran) and
    judged by the keep rule, or passed over with the reason. A nested candidate whose
    parent is refitted this round waits for it, and is refitted jointly with it (every
    parameter of the larger law free) where the parent's refit alone did not converge
    (`failed`: the round's refits so far that did not). Returns `(report, kept entry or
    None)`."""
    refit, keep = None, None
    error = setting.predicted[name]
    method = "predicted from the score test's one-step estimate (no refit)"
    t_c = time.perf_counter()
    parent = spec.parent
    refitted = name in setting.will_refit
    passed = _passed_over(name, spec, setting, best, search.policy) if refitted else None
    if refitted and setting.order_first:
        decision = (
            "not refitted: the model order comes first (the n_modes row: its refit "
            "is kept); the effects are tested again on the larger model in the "
            "next round"
        )
    elif refitted and parent in setting.will_refit and parent in failed:
        search.say(f"{setting.label}: refit {name}")
        (refit, starts_note), seconds = ahead.take(name)
        t_c = time.perf_counter() - seconds
        joint = f"jointly with {parent}, whose refit alone did not converge"
        starts_note = f"{joint}; {starts_note}" if starts_note else joint
        error, method, decision, keep = _judge_refit(name, spec, refit, starts_note, setting)
    elif refitted and parent in setting.will_refit:
        decision = (
            f"not refitted: {name} holds {parent} (at its null); {parent} is "
            f"refitted first, and {name}'s extra parameters are score-tested at "
            f"{parent}'s estimate in the next round if it is kept"
        )
    elif passed is not None:
        decision = passed
        ahead.skip(name)
    elif refitted:
        search.say(f"{setting.label}: refit {name}")
        (refit, starts_note), seconds = ahead.take(name)
        t_c = time.perf_counter() - seconds
        error, method, decision, keep = _judge_refit(name, spec, refit, starts_note, setting)
    elif sc.p_value >= setting.alpha_c:
        decision = f"not refitted: p = {sc.p_value:.2g} >= {setting.alpha_c:.2g}"
    elif not sc.identifiable:
        decision = "not refitted: not identifiable beside the baseline parameters"
    else:
        decision = f"not refitted: ranked {rank + 1} (only the top {search.refit_top} are)"
    report = CandidateReport(
        effect=name,
        score=float(sc.statistic),
        p_value=float(sc.p_value),
        dof=int(sc.dof),
        direction={
            n: float(d) for n, d in zip(spec.tested, np.asarray(sc.direction), strict=False)
        },
        identifiable=bool(sc.identifiable),
        error_if_added=error,
        error_if_added_method=method,
        refit=refit,
        decision=decision,
        seconds=time.perf_counter() - t_c,
    )
    return report, keep


def _passed_over(
    name, spec, setting: _RoundSetting, best: _BestSoFar, policy: RefitPolicy
) -> str | None:
    """Why the round passes over refitting candidate `name` after the kept refit `best`
    (`policy`'s `pass_over`, `explained_share`, `alias_share`, `smooth_share`), or
    `None` where it is refitted. The same rule, read with the decisions so far, tells
    `RunAhead` which refits not to start ahead."""
    e0 = setting.e0
    drop_pred = e0**2 - setting.predicted[name] ** 2
    # What the best kept refit so far left above its noise floor, of what the round's
    # model left there (inf before one is kept).
    at_floor = best.error <= policy.pass_over * best.floor
    left, gap = best.error**2 - best.floor**2, e0**2 - best.floor**2
    near_floor = at_floor or left <= policy.explained_share * gap
    share = f"{100 * drop_pred / best.drop:.4g} % of that refit's drop" if best.drop else ""
    if near_floor and drop_pred < policy.alias_share * best.drop:
        reached = (
            f"within {policy.pass_over:g}x its residual's noise floor {best.floor:.4g}"
            if at_floor
            else f"{best.error / best.floor:.2g}x its residual's noise floor "
            f"{best.floor:.4g}, leaving {100 * left / gap:.2g} % of the sum of "
            f"squares above that floor (at most {100 * policy.explained_share:g} %)"
        )
        return (
            f"not refitted: a kept refit ({best.name}) already reached error "
            f"{best.error:.4g}, {reached}, and the score predicts this candidate "
            f"{share} (an alias would need {100 * policy.alias_share:.0f} %, allowing "
            "for a one-step prediction's understatement)"
        )
    if not spec.secant and drop_pred < policy.smooth_share * best.drop:
        return (
            f"not refitted: a kept refit ({best.name}) already reached error "
            f"{best.error:.4g}, and the score predicts this candidate {share}; "
            "its law is smooth at its null, so its refit could be neither this "
            "round's pick nor an alias of it unless that one-step prediction "
            f"understated it {1 / policy.smooth_share:.0f}-fold (smooth candidates are "
            f"passed over under {100 * policy.smooth_share:.0f} %); it is score-tested "
            "again next round"
        )
    return None


def _judge_refit(name, spec, refit: FitResult, starts_note: str, setting: _RoundSetting):
    """A refit's error, method and decision for the report, and its kept entry `(name,
    refit, spec, n_eff, k_extra)` where the keep rule keeps it (else `None`)."""
    current = setting.current
    if not refit.converged:
        decision = f"refit did not converge ({refit.status}): not a result"
        if starts_note:
            decision += f" ({starts_note})"
        return None, "refit did not converge", decision, None
    method = "refitted with its parameters free"
    if starts_note:
        method += f" ({starts_note})"
    n_eff = _n_eff(refit.n_obs, _lag1(refit))
    k_extra = len(refit.names) - len(current.names)
    dec = keep_effect(
        current.cost,
        refit.cost,
        n_eff,
        k_extra,
        len(current.names),
        n_candidates=setting.n_cand,
        alpha=setting.alpha,
        n_one_sided=_one_sided_count(spec, refit.names, current.names),
        name=name,
    )
    decision = dec.reason + f" (effective N {n_eff:.0f} of {refit.n_obs})"
    keep = (name, refit, spec, _rival_n_eff(refit), k_extra) if dec.keep else None
    why = setting.policy.negligible(current.error, refit.error, noise_floor(refit))
    if keep is not None and why is not None:
        keep, decision = None, f"{why} ({decision})"
    return refit.error, method, decision, keep


def _untested(name: str, why: str) -> CandidateReport:
    """The row of a candidate whose score test could not be made."""
    return CandidateReport(
        effect=name,
        score=math.nan,
        p_value=math.nan,
        dof=0,
        direction={},
        identifiable=False,
        error_if_added=None,
        error_if_added_method="no score test",
        decision=f"not tested: {why}",
    )


# ---------------------------------------------------------------------------------
# After the rounds: the aliases settled against the final fit
# ---------------------------------------------------------------------------------


def _settle_aliases(state: _LoopState, search: _Search):
    """Each alias a round found, swapped in for the pick it rivals against the final
    joint fit (`exchange_aliases`); one that pays replaces the pick, and every pick is
    then re-tested beside the new one (the picks made to make up for the imitation it
    replaced may be redundant now), the aliases settled again where that removed one.
    Returns `(state, settled aliases, exchanged)`: the state with the selection and
    its fit after the exchanges, the aliases as `(chosen, alternative, its fit, BIC
    difference)`, and whether an exchange changed the selection."""
    comp, by_name, say, timings = state.comp, search.by_name, search.say, search.timings
    refits, n_cand = search.refits, state.n_cand

    def swap(changes, at, picks):
        if any(by_name[c].structural() or by_name[a].structural() for c, a, _ in changes):
            return None  # a structure, not a slot
        t0 = time.perf_counter()
        words = " and ".join(f"{a} in place of {c}" for c, a, _ in changes)
        say(f"alias check: {words}")
        swapped = _swap(
            comp,
            at,
            [(by_name[c], by_name[a], alt_fit) for c, a, alt_fit in changes],
            _values(at, picks, by_name),
            refits,
        )
        timings[f"alias check {words}"] = time.perf_counter() - t0
        return swapped if swapped.converged else None

    def delta_bic(other, at):
        n_ref = _rival_n_eff(at)
        return _bic(other, n_ref) - _bic(at, n_ref)

    selected, current, found = list(state.selected), state.current, list(state.found)
    elimination = list(state.elimination)
    settled, changed = [], False
    for _ in range(len(selected) + 1):
        selected, current, settled, exchanged, found = exchange_aliases(
            found, selected, current, swap, delta_bic, search.policy
        )
        elimination.extend(exchanged)
        changed = changed or bool(exchanged)
        if not exchanged or len(selected) < 2:
            break
        say(f"re-test every pick after the exchange ({', '.join(selected)})")
        t0 = time.perf_counter()
        rule = _removal(
            comp, by_name, n_cand, search.alpha, refits, "after the exchange", search.policy
        )
        survivors, (current, _), said = backward_eliminate(
            selected, [], (current, _values(current, selected, by_name)), rule
        )
        timings["re-tests after the exchange"] = time.perf_counter() - t0
        elimination.extend(said)
        if survivors == selected:
            break
        selected = survivors
    values = {n: {} for n in selected if by_name[n].structural()}
    values.update(_values(current, selected, by_name))
    state = dataclasses.replace(
        state,
        current=current,
        selected=tuple(selected),
        selected_values=values,
        found=tuple(found),
        elimination=tuple(elimination),
    )
    return state, settled, changed


def _air_only(comp: Composite, result: FitResult, effects, options: FitOptions):
    """`result`'s air traces fitted alone (`effects` switched on), the vacuum predicted
    (`fitting.loop._extrapolate.extrapolation`). A vacuum record's own parameters stay
    at their estimates (pinned)."""
    prob = result.context.problem
    vacuum = {
        k
        for k, e in zip(prob.record_keys, prob.experiments, strict=True)
        if e.atmosphere == "vacuum"
    }
    free = [
        p.restarted(result.values[p.name])
        for p in prob.free
        if (record_parameter(p.name) or ("", ""))[1] not in vacuum
    ]
    return extrapolation(
        comp.fit(free, effects, hold_out="vacuum", options=options, throw=False),
        preset=False,
    )


def _model_order(
    current, selected_values, n_cand, alpha, options, say, index, rival, policy=DEFAULT_POLICY
):
    """The model-order candidate of one round (`fitting.loop._departures`): the current
    model refitted with one mode more and judged by the same likelihood-ratio and BIC
    rule as an effect with one parameter, where either the residual's spectrum asks for
    it (`model_order_indicated`) or the current estimate simulated with one mode more
    and not refitted already passes that rule. The simulation is made where a candidate
    is significant (`rival`: the top-ranked one, else `None`) and where the next mode
    lies above the records' Nyquist frequency (a record holds it at an alias, which the
    spectrum's rule cannot place). The refit starts from that estimate and
    Levenberg-Marquardt only accepts steps that lower the cost, so the second sign is a
    sufficient one, at the price of one simulation. A kept refit is the round's pick,
    taken before any effect is refitted (`close_loop`): the small effects would
    otherwise imitate the next mode (a motor inductance or a mass scale in place of a
    fifth mode). Returns `None` where neither sign was looked for, else `(report, kept
    entry or None)`."""
    t_c = time.perf_counter()
    n = current.context.problem.n_modes

    def rule(cost, n_eff):  # the keep rule of an effect with one parameter
        return keep_effect(
            current.cost,
            cost,
            n_eff,
            1,
            len(current.names),
            n_candidates=n_cand,
            alpha=alpha,
            n_one_sided=0,
            name=f"{n + 1} modes",
        )

    def report(error, method, decision, refit=None):
        return CandidateReport(
            effect=MODEL_ORDER.name,
            score=math.nan,
            p_value=math.nan,
            dof=1,
            direction={},
            identifiable=True,
            error_if_added=error,
            error_if_added_method=method,
            refit=refit,
            decision=decision,
            seconds=time.perf_counter() - t_c,
        )

    problem = current.context.problem
    following, nyquist = next_mode_hz(problem), nyquist_hz(current)
    folded = following >= nyquist
    if folded:  # a sampled record holds the mode at its alias: the spectrum cannot place it
        indicated = False
        why = (
            f"mode {n + 1} would lie near {following:.3g} Hz, above the records' Nyquist "
            f"frequency {nyquist:.3g} Hz: a record holds it only at an alias, where the "
            "residual's spectrum cannot tell it from a line"
        )
    else:
        indicated, why = model_order_indicated(current, problem, policy=policy)
    if not indicated and (rival is not None or folded):
        more = more_modes_blocks(current, extra=1)
        if more is None:
            return None
        dec = rule(residual_error(more) ** 2, _n_eff(current.n_obs, _lag1(current)))
        sim = (
            f"{why}; {'' if rival is None else f'{rival} is significant, and '}the current "
            f"estimate simulated with {n + 1} modes (not refitted) gives error "
            f"{residual_error(more):.4g}: {dec.reason}"
        )
        if not dec.keep:
            method = f"the current estimate simulated with {n + 1} modes (no refit)"
            return report(residual_error(more), method, f"not refitted: {sim}"), None
        indicated, why = True, sim
    if not indicated:
        return None
    say(f"round {index + 1}: refit with {n + 1} modes")
    refit = refit_model_order(
        current, dict(selected_values), starts=options.starts, options=options
    )
    keep = None
    if refit.converged:
        n_eff = _n_eff(refit.n_obs, _lag1(refit))
        dec = rule(refit.cost, n_eff)
        decision = f"{why}: refitted with {n + 1} modes; {dec.reason}"
        small = policy.negligible(current.error, refit.error, noise_floor(refit))
        if dec.keep and small is not None:
            decision = f"{why}: refitted with {n + 1} modes; {small} ({dec.reason})"
        elif dec.keep:
            keep = (MODEL_ORDER.name, refit, MODEL_ORDER, _rival_n_eff(refit), 1)
        error, method = refit.error, f"refitted with {n + 1} modes"
    else:
        decision = f"{why}: the refit with {n + 1} modes did not converge ({refit.status})"
        error, method = None, "refit did not converge"
    return report(error, method, decision, refit), keep


def _removal(
    comp,
    by_name,
    n_cand,
    alpha,
    options,
    beside="beside the later picks",
    policy: RefitPolicy = DEFAULT_POLICY,
):
    """The re-test of a pick for `backward_eliminate`: the state `(fit, effect values)`
    refitted without the pick, and the selection rule on the two, practical
    significance included (`RefitPolicy.negligible`: a pick whose removal costs a
    negligible share goes); the model order is decided by its own refit and stays."""

    def removal(n, state):
        fit_, values_ = state
        if by_name[n].structural():
            return Removal(False, math.inf, f"{n} stays: the model order is not re-tested")
        reduced = _without(comp, fit_, by_name[n], values_, options)
        if not reduced.converged:
            return Removal(False, math.inf, f"{n} stays: the fit without it did not converge")
        n_eff = _n_eff(fit_.n_obs, _lag1(fit_))
        dec = keep_effect(
            reduced.cost,
            fit_.cost,
            n_eff,
            len(fit_.names) - len(reduced.names),
            len(reduced.names),
            n_candidates=n_cand,
            alpha=alpha,
            n_one_sided=_one_sided_count(by_name[n], fit_.names, reduced.names),
            name=n,
        )
        rest = {m: v for m, v in values_.items() if m != n}
        small = policy.negligible(reduced.error, fit_.error, noise_floor(fit_))
        reason = dec.reason if small is None or not dec.keep else f"{small} ({dec.reason})"
        return Removal(
            not dec.keep or small is not None,
            dec.lr.statistic,
            f"re-test of {n} {beside}: {reason}",
            (reduced, rest),
        )

    return removal


def _final_config(result: FitResult) -> dict:
    """`result`'s problem configuration (`Problem.describe`) with each effect's free
    parameters at their estimates: the problem holds the values its effects were
    switched on at, which for a free parameter is where the fit started."""
    config = result.context.problem.describe()
    for effect in config["effects"]:
        effect["parameters"] = {
            n: float(result.values.get(n, v)) for n, v in effect["parameters"].items()
        }
    return config


def _silent(_: str) -> None:
    """No progress report."""


def _bic(result: FitResult, n_ref: float) -> float:
    """A fit's BIC on the effective sample size `n_ref` (one for fits compared)."""
    return bic(max(result.cost, 1e-300) * n_ref, max(1, round(n_ref)), len(result.names))


def _best(kept, n_params: int):
    """The kept refit with the lowest BIC, all on one effective sample size (the
    smallest of theirs), so that nested candidates (backlash holds gear compliance)
    are compared fairly: the larger one wins only if its extra fit pays for its extra
    parameters. Returns `(name, refit, spec, why, bics)` (`bics`: name -> BIC of every
    kept refit) or `None`."""
    if not kept:
        return None
    n_ref = min(k[3] for k in kept)
    scored = [
        (bic(max(refit.cost, 1e-300) * n_ref, max(1, round(n_ref)), n_params + k_extra), name)
        for name, refit, _, _, k_extra in kept
    ]
    bics = {name: b for b, name in scored}
    order = sorted(range(len(kept)), key=lambda i: scored[i][0])
    name, refit, spec, _, _ = kept[order[0]]
    if len(kept) == 1:
        return name, refit, spec, "the only significant refit", bics
    others = ", ".join(
        f"{scored[i][1]} {scored[i][0] - scored[order[0]][0]:+.1f}" for i in order[1:]
    )
    why = f"lowest BIC of the {len(kept)} significant refits; others: {others}"
    return name, refit, spec, why, bics


def _without(
    comp: Composite,
    current: FitResult,
    spec: CandidateSpec,
    selected_values: dict[str, dict[str, float]],
    options: FitOptions,
) -> FitResult:
    """`current` refitted without `spec`'s effect (its parameters pinned at their
    nulls), every other parameter free from its current estimate."""
    drop = set(spec.refit)
    free = [
        p.restarted(current.values[p.name])
        for p in current.context.problem.free
        if p.name not in drop
    ]
    effects = {n: v for n, v in selected_values.items() if n != spec.name}
    return comp.fit(free, effects, options=options, throw=False)


def _swap(
    comp: Composite,
    current: FitResult,
    changes: Sequence[tuple[CandidateSpec, CandidateSpec, FitResult]],
    selected_values: dict[str, dict[str, float]],
    options: FitOptions,
) -> FitResult:
    """`current` (the fit of the effects in `selected_values`) refitted with each
    `(out, into, into_fit)` of `changes` applied: `into`'s effect in place of `out`'s,
    `into`'s parameters from `into_fit` (its refit in the round that found it) unless
    `into` is in `current` already (then `out` only goes), the rest from `current`."""
    outs = {out.name for out, _, _ in changes}
    effects = {n: v for n, v in selected_values.items() if n not in outs}
    new = [(into, fit) for _, into, fit in changes if into.name not in effects]
    stay = {q for v in effects.values() for q in v} | {q for into, _ in new for q in into.refit}
    drop = {q for out, _, _ in changes for q in out.refit} - stay
    free = [
        p.restarted(current.values[p.name])
        for p in current.context.problem.free
        if p.name not in drop
    ]
    have = {p.name for p in free}
    for into, into_fit in new:
        for n, default in into.refit.items():
            if n not in have:
                free.append(_refit_parameter(into, n, float(into_fit.values.get(n, default))))
                have.add(n)
        effects[into.name] = _effect_values(into_fit, into.refit)
    return comp.fit(free, effects, options=options, throw=False)


def _lag1(result: FitResult) -> float:
    """The lag-one autocorrelation for the keep rule's effective sample size (Bartlett's):
    the noise models' AR(1) coefficient (mean over channels; `fitting.statistics._noise`,
    hum apart). The likelihood ratio's null is the noise: a misfit is a deterministic
    signal that a candidate may explain, and the residual's own lag-one correlation,
    near 1 under a large misfit, would cut the sample to `n / 100` and take away the
    power to name its cause."""
    phis = [b.noise.phi for b in blocks(result)]
    return float(np.mean(phis)) if phis else 0.0


def _rival_lag1(result: FitResult) -> float:
    """The lag-one autocorrelation for comparing rival refits (the BIC among a round's
    kept refits, whose band is the aliases, and the exchanges): the larger of the
    residual's own (mean over channels) and the noise models' (`_lag1`). Two rivals
    fitted beside a misfit that neither explains each absorb some of it: their
    difference carries that misfit's correlation, not only the noise's, and a band
    measured on the noise's sample size alone would take an imitation for a finding and
    leave the exchanges nothing to settle. Mains hum pulls the residual's own down,
    hence the larger of the two."""
    own = []
    for ef in result.experiments:
        if ef.model is None or ef.held_out:
            continue
        for c in ef.measured.channels:
            r = np.asarray(ef.model.channels[c]) - np.asarray(ef.measured.channels[c])
            r = r - r.mean()
            den = float(r @ r)
            if den > 0:
                own.append(float(r[1:] @ r[:-1]) / den)
    return max(float(np.mean(own)) if own else 0.0, _lag1(result))


def _rival_n_eff(result: FitResult) -> float:
    """The effective sample size on which rival refits are compared (`_rival_lag1`)."""
    return _n_eff(result.n_obs, _rival_lag1(result))


def _n_eff(n: int, rho: float) -> float:
    """Bartlett's effective sample size of an AR(1)-like residual."""
    rho = min(max(rho, 0.0), 0.99)
    return max(n * (1 - rho) / (1 + rho), n / 100)


def _one_sided_count(spec: CandidateSpec, names, before) -> int:
    """One-sided parameters for the likelihood ratio's chi-bar-square: exact for one
    new parameter; with more, the plain chi-square on their count (conservative)."""
    new = [n for n in names if n not in before]
    return 1 if len(new) == 1 and spec.one_sided(new[0]) else 0

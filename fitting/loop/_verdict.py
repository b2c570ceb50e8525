r"""The close-the-loop verdict: is what is left of the residual noise, and if not, what
does it look like?

**Explained** exactly where the final residual is consistent with its fitted noise
model (`fitting.statistics._noise`: per channel an AR($p$) part, $p$ by BIC, mains hum
lines at their aliases, Nyquist included, and a quantisation grid's rounding bias),
that is where both hold for the final fit:

1. its error is within `RefitPolicy.floor_factor` (1.5) times the noise floor
   (`fitting.statistics._noise.noise_floor`: the noise model's variance, with
   coloured noise, hum and quantisation counted, and its colour kept only where the
   noise band, the bins where the data are mostly noise, agrees: a misfit where the
   panel responds is not counted as noise), and
2. every fitted channel's innovations under its noise model (the residual less the
   hum lines and rounding bias, filtered by the AR polynomial) pass the Ljung-Box
   test with $h - p$ degrees of freedom (`fitting.statistics._noise.whiteness`, 1 %
   Bonferroni-corrected over the channels).

Calibration (`benchmarks/verdict_controls.py`, benchmarks/README.md "The verdict on
no-effect controls"): the truth's own model fitted to its noisy traces is called
unexplained at about the tests' level under white, AR(1) up to 0.95, 50/60 Hz hum
sampled at 100 and 200 Hz, quantisation and AR(1) with hum.

Where (1) holds and (2) fails, the **model order** is checked: the same estimate
simulated with `RefitPolicy.more_modes` (2) more panel modes. If that residual passes
(1) and (2), what the tests found is the fit model's modal truncation (structure the
chosen `n` modes cannot hold), the verdict is still *explained*, and the sentence says
so.

Otherwise **unexplained**, with the residual's **signature** (`signature`): which
channels carry structure beyond their noise, at which frequencies (lines above the
noise spectrum), in which atmospheres, whether it grows with the motion's amplitude
(the slope of the excess rms against the signal's rms over time windows), and whether
it sits before or after the slew's transient; and the selected effects are reported as
the library's **best imitation**, not as findings.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jslew.internal import filter_jit, lockstep

from ..optimisation._layout import signed_names
from ..statistics._noise import Block, blocks, estimate_noise, noise_floor, whiteness
from ._policy import DEFAULT_POLICY, RefitPolicy
from ._selection import _transient_end


@dataclasses.dataclass(frozen=True)
class Verdict:
    """`explained`; `label` ("explained" or "unexplained"); `sentence`; `white` (the
    whiteness test's outcome), `whiteness` (per channel `(trace, channel, Q, p)`);
    `signature` (JSON-ready, `None` when explained and white); `model_order` (the
    check's record, or `None` where not made); `best_imitation` (JSON-ready, `None`
    unless unexplained with effects selected)."""

    explained: bool
    label: str
    sentence: str
    white: bool
    whiteness: tuple
    signature: dict | None
    model_order: dict | None
    best_imitation: dict | None


def _fmt_hz(f: float) -> str:
    return f"{f:.3g} Hz"


def signature(bs: Sequence[Block], policy: RefitPolicy = DEFAULT_POLICY) -> dict:
    """The residual's signature (module docstring), JSON-ready, with `"words"`: one
    sentence. A channel carries structure where its residual's mean square exceeds its
    noise variance by `policy.floor_factor` squared; a bin is a line above the noise
    spectrum at `policy.line_alarm`."""
    excess = policy.floor_factor**2
    chans, lines, atm_excess = [], {}, {}
    growth, early_share = [], []
    for b in bs:
        ms = float(np.mean(b.r**2))
        ratio = ms / b.noise.variance if b.noise.variance > 0 else math.inf
        atm_excess.setdefault(b.atmosphere, []).append(ratio)
        if ratio > excess:
            chans.append(
                {
                    "trace": b.label,
                    "atmosphere": b.atmosphere,
                    "channel": b.channel,
                    "excess": ratio,
                }
            )
        # Lines above the noise spectrum.
        x = b.r - b.r.mean()
        n = x.size
        p = np.abs(np.fft.rfft(x)) ** 2 / n
        spec = b.noise.spectrum()
        k = np.arange(1, p.size)
        keep = np.ones(p.size, bool)
        keep[list(b.noise.hum_bins)] = False
        keep[0] = False
        ratio_k = np.where(keep, p / np.where(spec > 0, spec, np.inf), 0.0)
        thr = -math.log(policy.line_alarm / max(1, k.size))
        df = 1.0 / (n * b.noise.dt)
        for kk in np.flatnonzero(ratio_k > thr):
            f = round(float(kk * df), 2)
            lines[f] = lines.get(f, 0.0) + float(p[kk] - spec[kk]) * 2 / n
        # Amplitude and timing of the excess.
        split = _transient_end(b.t, b.y)
        exc = b.r**2 - b.noise.variance
        total = float(np.sum(np.clip(exc, 0, None)))
        if total > 0 and ratio > excess:
            early_share.append(float(np.sum(np.clip(exc[b.t <= split], 0, None))) / total)
            w = np.array_split(np.arange(n), 10)
            sig = np.array(
                [np.sqrt(np.mean((b.y[i] - np.mean(b.y[-max(1, n // 10) :])) ** 2)) for i in w]
            )
            ex = np.array([max(float(np.mean(exc[i])), 0.0) for i in w])
            ok = (sig > 0) & (ex > 0)
            if np.count_nonzero(ok) >= 4:
                growth.append(float(np.polyfit(np.log(sig[ok]), 0.5 * np.log(ex[ok]), 1)[0]))
    # Merge neighbouring lines (within 0.2 Hz) and keep the strongest few.
    merged: list[list[float]] = []
    for f in sorted(lines):
        if merged and f - merged[-1][0] <= 0.2:
            merged[-1][1] += lines[f]
        else:
            merged.append([f, lines[f]])
    merged.sort(key=lambda x: -x[1])
    top = [{"hz": f, "power": pw} for f, pw in merged[:5]]
    atms = sorted(a for a, v in atm_excess.items() if max(v) > excess)
    slope = float(np.median(growth)) if growth else None
    share = float(np.mean(early_share)) if early_share else None
    if slope is None:
        amplitude = "not measured"
    elif slope >= 0.5:
        amplitude = "grows with the motion's amplitude"
    else:
        amplitude = "does not grow with the motion's amplitude"
    if share is None:
        timing = "not measured"
    elif share >= 0.7:
        timing = "during the slew's transient"
    elif share <= 0.3:
        timing = "after the slew's transient"
    else:
        timing = "both during and after the slew's transient"
    words = []
    if chans:
        words.append(
            "structure beyond the noise in "
            + ", ".join(
                f"{c['atmosphere']} {c['channel']} ({c['excess']:.2g}x its noise variance)"
                for c in chans
            )
        )
    else:
        words.append("no channel's residual exceeds its noise variance by 1.5^2")
    if top:
        words.append(
            "lines above the noise spectrum at " + ", ".join(_fmt_hz(x["hz"]) for x in top)
        )
    if atms:
        all_atms = sorted(atm_excess)
        words.append(
            ("in " + " and ".join(atms) + (" only" if len(atms) < len(all_atms) else ""))
            if len(all_atms) > 1
            else f"in {atms[0]} (the only atmosphere recorded)"
        )
    if slope is not None:
        words.append(f"{amplitude} (excess rms ~ signal rms^{slope:.2f} over time windows)")
    if share is not None:
        words.append(f"{timing} ({100 * share:.0f} % of the excess before its end)")
    return {
        "channels": chans,
        "frequencies_hz": top,
        "atmospheres": atms,
        "amplitude": amplitude,
        "amplitude_exponent": slope,
        "timing": timing,
        "transient_share": share,
        "words": "; ".join(words),
    }


@filter_jit
def _outputs(model, ts, slew_deg, delay, options, signed):
    """One record's outputs and status, solved as the fits solve it
    (`jslew.internal.lockstep`, a batch of one): the sign rules of the fit's signed
    coordinates waived (`signed`: a `C2` or `C_v` fitted across 0), the record shifted
    by its trigger delay `delay` (s; `None`: none)."""
    batch = eqx.filter_vmap(lambda _: model)(jnp.zeros(1))
    solved = lockstep(
        lambda _: batch,
        jnp.zeros(0),
        ts,
        jnp.reshape(slew_deg, (1,)),
        options,
        delay=None if delay is None else (lambda _: jnp.reshape(delay, (1,))),
        signed=signed,
    )
    return {c: x[0] for c, x in solved.outputs.items()}, solved.status[0]


def more_modes_blocks(result, extra: int = DEFAULT_POLICY.more_modes) -> list[Block] | None:
    """The residual blocks of `result`'s estimate simulated with `extra` more panel
    modes (with `extra=0`, `result`'s own residuals), or `None` if a simulation
    failed. The records are solved as the fits solve them: a record's own parameters
    (MODEL-SPEC section 7a: `delay@<record>`, `slew_deg@<record>`; no `SlewModel`
    parameter) act on it as in the fits (`fitting.problem._problem`), and the sign rule
    of a parameter fitted in a signed coordinate is waived (the fits' `signed`)."""
    problem = result.context.problem
    more = problem.replace(n_modes=problem.n_modes + extra)
    signed = signed_names(more)
    out = []
    for k, (e, ef) in enumerate(zip(more.experiments, result.experiments, strict=True)):
        if ef.held_out or ef.model is None:
            continue
        key = more.record_keys[k]
        delay = result.values.get(f"delay@{key}")
        outputs, status = _outputs(
            more.model(k, result.values, check=False),
            np.asarray(e.trace.t, float),
            np.asarray(result.values.get(f"slew_deg@{key}", e.slew_deg), float),
            None if delay is None else np.asarray(delay, float),
            more.options,
            signed,
        )
        if int(status) != 0:
            return None
        t = np.asarray(ef.measured.t, float)
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        for c, y in ef.measured.channels.items():
            y = np.asarray(y, float)
            r = np.asarray(outputs[c], float)[e.window] - y
            out.append(Block(k, e.label, e.atmosphere, c, t, y, r, estimate_noise(r, dt, y=y)))
    return out


def residual_error(bs: Sequence[Block]) -> float:
    """The MODEL-SPEC section 9 error of residual blocks (the fits' `error`)."""
    return float(math.sqrt(np.mean([np.mean(b.r**2) / np.var(b.y) for b in bs])))


def _floor(bs: Sequence[Block]) -> float:
    return float(math.sqrt(np.mean([b.noise.variance / np.var(b.y) for b in bs])))


def judge(
    final,
    baseline,
    selected: Sequence[str],
    *,
    model_order: bool = True,
    policy: RefitPolicy = DEFAULT_POLICY,
) -> Verdict:
    """The verdict on `final` (the loop's final fit; `baseline` its first, `selected`
    the effects in it); `model_order`: make the model-order check where it applies;
    `policy`: its rules (`floor_factor`, `more_modes`, `line_alarm`)."""
    bs = blocks(final)
    floor = _floor(bs) if bs else noise_floor(final)
    error = final.error
    factor = policy.floor_factor
    at_floor = error <= factor * floor
    white = whiteness(bs)
    check = None
    if at_floor and white.white:
        return Verdict(
            True,
            "explained",
            f"explained: the final error {error:.4g} is within {factor:g}x the noise "
            f"floor {floor:.4g} and every channel's residual, prewhitened by its noise "
            "model, passes the whiteness test",
            True,
            white.blocks,
            None,
            None,
            None,
        )
    failing = ", ".join(f"{lab} {c} (Q = {q:.0f})" for lab, c, q, _ in white.failing)
    if at_floor and model_order:
        more = more_modes_blocks(final, policy.more_modes)
        if more is not None:
            e_m, f_m = residual_error(more), _floor(more)
            w_m = whiteness(more)
            n_more = final.context.problem.n_modes + policy.more_modes
            check = {
                "n_modes": n_more,
                "error": e_m,
                "noise_floor": f_m,
                "white": w_m.white,
                "explains": bool(e_m <= factor * f_m and w_m.white),
            }
            if check["explains"]:
                return Verdict(
                    True,
                    "explained",
                    f"explained: the final error {error:.4g} is within {factor:g}x the "
                    f"noise floor {floor:.4g}; the whiteness test finds structure in "
                    f"{failing}, and the same estimate with {n_more} modes takes it away "
                    f"(error {e_m:.4g}, white): the {final.context.problem.n_modes}-mode fit "
                    "model's modal truncation (model order), not a missing effect",
                    False,
                    white.blocks,
                    signature(bs, policy),
                    check,
                    None,
                )
    sig = signature(bs, policy)
    why = []
    if not at_floor:
        why.append(
            f"the final error {error:.4g} is {error / floor:.1f}x the noise floor {floor:.4g}"
        )
    else:
        why.append(f"the final error {error:.4g} is within {factor:g}x the noise floor {floor:.4g}")
    if not white.white:
        why.append(f"the prewhitened residual is not white in {failing}")
    if check is not None:
        why.append(f"{check['n_modes']} modes do not take it away (error {check['error']:.4g})")
    imitation = None
    tail = "residual structure the library does not explain"
    if selected:
        imitation = {
            "effects": list(selected),
            "error_before": baseline.error,
            "error_after": error,
            "note": "the library's best imitation of the residual, not a finding",
        }
        tail += (
            f"; the best imitation the library found: {', '.join(selected)} (error "
            f"{baseline.error:.4g} -> {error:.4g}), an imitation, not a finding"
        )
    return Verdict(
        False,
        "unexplained",
        f"unexplained: {'; '.join(why)}: {tail}. Signature: {sig['words']}",
        white.white,
        white.blocks,
        sig,
        check,
        imitation,
    )


__all__ = [
    "Verdict",
    "judge",
    "more_modes_blocks",
    "residual_error",
    "signature",
]

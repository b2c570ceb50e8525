r"""Which candidates the close-the-loop search keeps, whatever the order it found them
in: backward elimination of earlier picks, alias groups (candidate sets the data cannot
tell apart), and what measurement would separate two aliases.

- **Backward elimination** (`backward_eliminate`). After a pick is kept, every earlier
  pick is tested for removal: the model is refitted without it (its parameters at
  their null, the rest free), and the pick stays only if the likelihood ratio of the
  model with it against the model without still passes the selection rule
  (`fitting.statistics._score.keep_effect`: significant at the Bonferroni-corrected level and
  lowering the BIC). A pick made redundant by a later one (an imitation of what the
  later pick is) costs less than that threshold and goes; the weakest goes first,
  then the rest are tested again against the smaller model.
- **Aliases** (`aliases`). Two candidate sets whose BICs (on one effective sample
  size) differ by less than `RefitPolicy.alias_bic` (10) explain the data about equally well: the
  report names both and the evidence between them (Kass & Raftery 1995: a BIC
  difference under 10 is not "very strong" evidence).
- **Exchange** (`exchange_aliases`). At the end each alias is swapped into the final
  joint fit for the pick it rivals; one that lowers the BIC there by
  `RefitPolicy.exchange_bic` (2) or more replaces the pick (found early, beside fewer
  effects, a pick can be an imitation of what the later picks leave: friction for a
  dead zone before the calibration is in), and the pick becomes its alias. Where no
  single swap pays, the pairs are swapped together (`joint_changes`): two imitations
  can each hide the other's alternative.
- **Separation** (`separation`). Where the two sets' fitted predictions differ most,
  against the noise: by trace (atmosphere, slew), channel, and before or after the
  slew's transient; plus, for the effects whose physics says so (`SIGNATURES`), the
  experiment that would tell them apart.

**References.** Kass & Raftery (1995), "Bayes factors", JASA 90, section 3.2 (the
BIC scale); Miller (2002), *Subset Selection in Regression*, ch. 3 (forward selection
with backward elimination, "stepwise", and the exchange step).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np

from ._policy import DEFAULT_POLICY, RefitPolicy

#: Where an effect shows itself, for the sentence saying how to separate two aliases.
#: A candidate not named here (any `CandidateSpec` may take part) gets the measured
#: comparison only.
SIGNATURES = {
    "gear_compliance": "a linear mesh spring: the same fraction of any slew, both atmospheres",
    "backlash": "a free play: relatively largest in small motions and at reversals",
    "coulomb_friction": "a constant torque against the hub's motion: relatively largest in "
    "a small or slow slew, and in the settling tail",
    "motor_deadband": "a dead zone of the command: acts only where |e_a| is small, late in "
    "the slew and in the tail, whatever the slew's speed",
    "added_mass": "air only: absent in vacuum",
    "sensor_offset": "a constant per channel: visible before the slew starts and at rest after it",
    "motor_inductance": "a lag of the armature current: acts at high frequency, in the "
    "slew's first instants",
    "bending_drag": "air only, growing with the panel's bending speed (large slews)",
}


@dataclasses.dataclass(frozen=True)
class Removal:
    """The test of removing one pick: `drop` (its removal costs less than the selection
    threshold), `statistic` (the likelihood ratio that keeps it; lower: weaker),
    `reason` (one sentence) and `state` (the model without it, for the next test)."""

    drop: bool
    statistic: float
    reason: str
    state: object = None


def backward_eliminate(
    picks: Sequence[str],
    protect: Sequence[str],
    state,
    removal: Callable[[str, object], Removal],
) -> tuple[list[str], object, list[str]]:
    """Backward elimination of `picks` (module docstring), never testing `protect`
    (the pick just kept).

    **Arguments:**

    - `picks`: the selected candidates, in the order found.
    - `protect`: picks not tested for removal.
    - `state`: the current model (anything `removal` understands).
    - `removal`: `removal(name, state) -> Removal` refits `state` without `name` and
      decides.

    **Returns:** `(survivors, state, reasons)`: the picks that stay (in order), the
    model without the dropped ones, and one sentence per test.
    """
    survivors = list(picks)
    reasons: list[str] = []
    while True:
        tests = {n: removal(n, state) for n in survivors if n not in protect}
        reasons += [t.reason for t in tests.values()]
        dropped = [n for n, t in tests.items() if t.drop]
        if not dropped:
            return survivors, state, reasons
        weakest = min(dropped, key=lambda n: tests[n].statistic)
        survivors.remove(weakest)
        state = tests[weakest].state
        reasons.append(
            f"{weakest} removed: the later picks make it redundant (the weakest of "
            f"{', '.join(dropped)}); the others are tested again without it"
        )


def exchange_aliases(
    found: Sequence[tuple[str, str, object, float, object]],
    picks: Sequence[str],
    state,
    swap: Callable[[tuple[tuple[str, str, object], ...], object, tuple[str, ...]], object | None],
    delta_bic: Callable[[object, object], float],
    policy: RefitPolicy = DEFAULT_POLICY,
) -> tuple[list[str], object, list[tuple[str, str, object, float]], list[str], list[tuple]]:
    """Settle the aliases the rounds found against the final model: the exchange step
    of a stepwise selection. Each alternative is swapped in for the pick it rivals in
    the final joint fit; where that lowers the BIC by `policy.exchange_bic` or more the
    alternative replaces the pick (the rounds compared them beside fewer effects, and
    an early pick may be an imitation of what the later ones leave), and every pair is
    measured again against the new model, until no swap pays. Where no single swap
    pays, the pairs are swapped together (`joint_changes`): two early picks can each
    be an imitation that only the other's alternative exposes (a filter pole for a
    gain, then a mass scale for a tip mass beside the pole), so that each alternative
    alone loses to the pick it rivals. The lowest BIC of those joint refits, lower by
    `policy.exchange_bic` or more, replaces its picks the same way.

    **Arguments:**

    - `found`: `(chosen, alternative, the alternative's fit, BIC difference, the state
      that difference was measured against)` for each alias a round found.
    - `picks`, `state`: the final selection and its joint fit.
    - `swap`: `swap(changes, state, picks)` refits `state` (the fit of `picks`) with
      each `(chosen, alternative, alternative's fit)` of `changes` applied: the
      alternative in the chosen's place (where the alternative is a pick already, the
      chosen only goes); `None` where that is not a result.
    - `delta_bic`: `delta_bic(other, state)`, other's BIC minus state's.
    - `policy`: the alias threshold (`alias_bic`), the evidence an exchange needs
      (`exchange_bic`) and how many pairs are swapped together (`joint_pairs`).

    **Returns:** `(picks, state, aliases, reasons, found)`: the selection and its fit
    after the exchanges, the aliases of that selection as `(chosen, alternative, its
    fit, BIC difference)` with the difference below `policy.alias_bic` (negative where
    the alternative fits slightly better, by less than `policy.exchange_bic`), one sentence per
    exchange, and every pair as measured last (`found`'s form, an exchanged pick's
    pair the other way round included: to settle again after the selection changes).
    """
    need = policy.exchange_bic
    picks = list(picks)
    measured = {(c, a): (fit, delta, against) for c, a, fit, delta, against in found}
    reasons: list[str] = []
    settled: list[tuple[str, str, object, float]] = []
    tried: set = set()  # joint changes measured against a state, by picks
    for _ in range(len(measured) + 2):  # each exchange lowers the BIC: it ends
        settled, exchanged = [], False
        for (chosen, alt), (fit, delta, against) in list(measured.items()):
            if chosen not in picks or alt in picks:
                continue
            if against is not state:
                swapped = swap(((chosen, alt, fit),), state, tuple(picks))
                delta = math.inf if swapped is None else float(delta_bic(swapped, state))
                fit = fit if swapped is None else swapped
                measured[(chosen, alt)] = (fit, delta, state)
            if delta <= -need:
                reasons.append(
                    f"exchange: {alt} in place of {chosen}: swapped into the final joint "
                    f"fit it lowers the BIC by {-delta:.1f} (>= {need:g}); "
                    f"{alt} is selected and {chosen} is its alias"
                )
                picks[picks.index(chosen)] = alt
                measured[(alt, chosen)] = (state, -delta, fit)
                state = fit
                exchanged = True
                break
            settled.append((chosen, alt, fit, delta))
        if exchanged:
            continue
        best = None
        for changes in joint_changes(list(measured), picks, policy.joint_pairs):
            key = (tuple(picks), changes)
            if key in tried:
                continue
            tried.add(key)
            fits = tuple((c, a, measured[(c, a)][0]) for c, a in changes)
            swapped = swap(fits, state, tuple(picks))
            if swapped is None:
                continue
            delta = float(delta_bic(swapped, state))
            if best is None or delta < best[0]:
                best = (delta, changes, swapped)
        if best is None or best[0] > -need:
            break
        delta, changes, swapped = best
        words = " and ".join(
            f"{a} in place of {c}" if a not in picks else f"{c} dropped ({a} is in)"
            for c, a in changes
        )
        reasons.append(
            f"joint exchange: {words}: no one of these swaps pays alone, together in the "
            f"final joint fit they lower the BIC by {-delta:.1f} (>= {need:g}); "
            "the replaced picks are their aliases"
        )
        new = {c: a for c, a in changes}
        picks = list(dict.fromkeys(new.get(n, n) for n in picks))
        for c, a in changes:  # each replaced pick measured again against the new model
            measured[(a, c)] = (state, math.nan, None)
        state = swapped
    pairs = [(c, a, fit, delta, against) for (c, a), (fit, delta, against) in measured.items()]
    return picks, state, [s for s in settled if s[3] < policy.alias_bic], reasons, pairs


def joint_changes(
    pairs: Sequence[tuple[str, str]],
    picks: Sequence[str],
    at_most: int = DEFAULT_POLICY.joint_pairs,
):
    """The joint swaps of `exchange_aliases`: every set of two or more alias pairs
    `(chosen, alternative)` whose chosen are picks, each pick replaced at most once and
    no alternative replaced in the same set (an alternative that is a pick already, or
    that replaces two picks, stands for dropping the chosen beside it), over the first
    `at_most` such pairs in the order found (`RefitPolicy.joint_pairs`)."""
    usable = [(c, a) for c, a in pairs if c in picks and c != a][:at_most]
    out = []
    for k in range(2, len(usable) + 1):
        for combo in itertools.combinations(usable, k):
            chosen = [c for c, _ in combo]
            alts = [a for _, a in combo]
            if len(set(chosen)) < k or set(chosen) & set(alts):
                continue
            out.append(tuple(combo))
    return out


@dataclasses.dataclass(frozen=True)
class Alias:
    """Two candidate sets the data do not tell apart: `chosen` and `alternative`
    (each a tuple of candidate names), `delta_bic` (the alternative's BIC minus the
    chosen's, >= 0), `separation` (sentences: what measurement would separate them)
    and `evidence` (one sentence)."""

    chosen: tuple[str, ...]
    alternative: tuple[str, ...]
    delta_bic: float
    evidence: str
    separation: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {
            "chosen": list(self.chosen),
            "alternative": list(self.alternative),
            "delta_bic": self.delta_bic,
            "evidence": self.evidence,
            "separation": list(self.separation),
        }


def aliases(
    bics: dict[str, float], chosen: str, limit: float = DEFAULT_POLICY.alias_bic
) -> dict[str, float]:
    """The candidates whose BIC is within `limit` of `chosen`'s (name -> BIC
    difference, >= 0 where `chosen` is the lowest)."""
    b0 = bics[chosen]
    return {n: b - b0 for n, b in bics.items() if n != chosen and b - b0 < limit}


def evidence_sentence(delta: float) -> str:
    """The BIC difference in words (Kass & Raftery's scale, as $2 \\ln B$)."""
    if delta < 2:
        words = "no evidence either way"
    elif delta < 6:
        words = "positive but weak evidence"
    else:
        words = "strong, not very strong, evidence"
    return f"BIC difference {delta:.1f}: {words} for the chosen set"


def separation(a: str, b: str, fit_a, fit_b, floor_rms: dict | None = None) -> list[str]:
    """Sentences saying what would separate the aliases `a` (fitted as `fit_a`) and `b`
    (`fit_b`): where their fitted predictions differ most on the records at hand,
    against each channel's noise (`floor_rms`: `(label, channel) -> noise rms`, else
    the rms of `fit_a`'s residual), before and after the slew's transient; and what
    each one's physics predicts elsewhere (`SIGNATURES`)."""
    rows = []
    for ea, eb in zip(fit_a.experiments, fit_b.experiments, strict=False):
        if ea.model is None or eb.model is None:
            continue
        label = str(getattr(ea.experiment, "label", ""))
        atm = str(getattr(ea.experiment, "atmosphere", ""))
        t = np.asarray(ea.measured.t, float)
        for c in ea.model.channels:
            d = np.asarray(ea.model.channels[c], float) - np.asarray(eb.model.channels[c], float)
            noise = (floor_rms or {}).get((label, c))
            if not noise:
                r = np.asarray(ea.model.channels[c]) - np.asarray(ea.measured.channels[c])
                noise = float(np.std(r)) or 1.0
            split = _transient_end(t, np.asarray(ea.measured.channels[c], float))
            early, late = t <= split, t > split
            for part, sel in (("during the slew's transient", early), ("after it", late)):
                if np.count_nonzero(sel) > 1:
                    rows.append((float(np.sqrt(np.mean(d[sel] ** 2))) / noise, atm, label, c, part))
    out = []
    if rows:
        rows.sort(reverse=True)
        ratio, atm, label, c, part = rows[0]
        out.append(
            f"the two fits differ most in {atm} {c} {part} ({label}): by {ratio:.2g} times "
            "the noise rms there; a longer or repeated record of that channel and stretch "
            "would separate them"
            if ratio < 1
            else f"the two fits differ most in {atm} {c} {part} ({label}), by {ratio:.2g} "
            "times the noise rms"
        )
        atms = {x[1] for x in rows}
        if len(atms) > 1:
            by_atm = {m: max(x[0] for x in rows if x[1] == m) for m in atms}
            out.append(
                "largest difference by atmosphere: "
                + ", ".join(f"{m} {v:.2g}x noise" for m, v in sorted(by_atm.items()))
            )
    for n in (a, b):
        for part in n.split("+"):
            if part in SIGNATURES:
                out.append(f"{part}: {SIGNATURES[part]}")
    if any(p in SIGNATURES for p in (*a.split("+"), *b.split("+"))):
        out.append(
            "a slew of another size or speed, and a record in the other atmosphere, test "
            "those predictions"
        )
    return out


def _transient_end(t: np.ndarray, y: np.ndarray) -> float:
    """Where the slew's transient ends in one channel: the first time after which the
    deviation from its final value stays below 10 % of its largest."""
    if t.size < 4:
        return float(t[-1]) if t.size else 0.0
    tail = max(1, t.size // 10)
    dev = np.abs(y - np.mean(y[-tail:]))
    peak = float(np.max(dev))
    if peak <= 0:
        return float(t[0])
    above = np.flatnonzero(dev > 0.1 * peak)
    return float(t[above[-1]]) if above.size else float(t[0])


__all__ = [
    "SIGNATURES",
    "Alias",
    "Removal",
    "aliases",
    "backward_eliminate",
    "evidence_sentence",
    "exchange_aliases",
    "joint_changes",
    "separation",
]

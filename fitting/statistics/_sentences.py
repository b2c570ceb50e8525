"""The diagnostics in plain words: one short English sentence per finding, to say what
the model misses before the candidate effects are ranked."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ._mode_shift import ModalComparison
from ._regressors import RegressorCorrelation
from ._score import _fmt, format_p
from ._spectrum import SpectralPeak
from ._whiteness import CrossCorrelation, WhitenessTest

_ORDINALS = ("first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth")


def _ordinal(i: int) -> str:
    return f"{_ORDINALS[i - 1]}-mode" if 1 <= i <= len(_ORDINALS) else f"mode-{i}"


def _pct(conf: float) -> str:
    return f"{100 * conf:g} %"


def describe_whiteness(w: WhitenessTest, alpha: float = 0.01) -> str:
    """E.g. "residual is not white: Ljung-Box Q = 312 on 20 lags, p < 1e-6; 14 of 20
    lags outside the 99 % band"."""
    verdict = "is not white" if w.p_value < alpha else "is consistent with white noise"
    return (
        f"residual {verdict}: Ljung-Box Q = {_fmt(w.statistic)} on {w.dof} lags, "
        f"{format_p(w.p_value)}; {w.n_outside} of {w.max_lag} lags outside the "
        f"{_pct(w.confidence)} band (lag-1 autocorrelation {w.lag1:.2f})"
    )


def describe_cross_correlation(
    c: CrossCorrelation, input_name: str = "e_a", dt: float | None = None
) -> str:
    """E.g. "residual correlates with past e_a: peak r = 0.31 at lag 5 (0.05 s);
    12 of 41 lags outside the band"; negative lags are flagged as expected under
    feedback."""
    c = CrossCorrelation(*c)
    out = np.abs(c.ccf) > c.band
    n_out = int(np.count_nonzero(out))
    total = c.lags.size
    if n_out == 0:
        return (
            f"residual is uncorrelated with {input_name}: all {total} lags within the "
            f"band (|r| < {c.band:.2g})"
        )
    pos = c.lags > 0
    i = int(np.argmax(np.abs(c.ccf)))
    lag = int(c.lags[i])
    when = f" ({lag * dt:.3g} s)" if dt is not None else ""
    n_pos = int(np.count_nonzero(out & pos))
    n_nonpos = n_out - n_pos
    if n_pos:
        ip = int(np.flatnonzero(pos)[np.argmax(np.abs(c.ccf[pos]))])
        lag = int(c.lags[ip])
        when = f" ({lag * dt:.3g} s)" if dt is not None else ""
        text = (
            f"residual correlates with past {input_name}: peak r = {c.ccf[ip]:.2f} at lag "
            f"{lag}{when}; {n_out} of {total} lags outside the band"
        )
        if n_nonpos:
            text += f" ({n_nonpos} at lags <= 0)"
        return text
    return (
        f"residual correlates with {input_name} only at lags <= 0 (peak r = {c.ccf[i]:.2f} "
        f"at lag {lag}{when}; {n_out} of {total} lags outside the band): expected under "
        "feedback, not a sign of missing dynamics from the input"
    )


def describe_peaks(peaks: Sequence[SpectralPeak]) -> str:
    """E.g. "residual spectrum peaks at 1.23 Hz (41 % of the power), 3.4 Hz (12 %)"."""
    if not peaks:
        return "residual spectrum has no peaks"
    peaks = [SpectralPeak(*p) for p in peaks]
    parts = [f"{p.frequency_hz:.3g} Hz ({100 * p.power_fraction:.0f} %" for p in peaks]
    parts[0] += " of the power)"
    parts[1:] = [s + ")" for s in parts[1:]]
    return "residual spectrum peaks at " + ", ".join(parts)


def describe_correlations(
    correlations: Mapping[str, RegressorCorrelation], alpha: float = 0.01
) -> list[str]:
    """One sentence per significant signal, strongest first, e.g. "residual correlates
    with sgn(theta_dot) (r = 0.41, p = 2e-5; effective N 120 of 2000)"; or one saying
    that none is."""
    sig = [(k, c) for k, c in correlations.items() if c.p_value < alpha]
    if not sig:
        names = ", ".join(correlations) or "no signal"
        return [f"residual correlates with none of {names} at the {100 * alpha:g} % level"]
    sig.sort(key=lambda kc: -abs(kc[1].corr))
    return [
        f"residual correlates with {k} (r = {c.corr:.2f}, {format_p(c.p_value)}; "
        f"effective N {c.n_effective:.0f} of {c.n})"
        for k, c in sig
    ]


def _shift_words(shift: float) -> str:
    pct = abs(100 * shift)
    if pct < 0.5:
        return "within 0.5 % of the model"
    return f"{pct:.0f} % {'below' if shift < 0 else 'above'} the model"


def _damping_words(diff: float) -> str:
    if abs(diff) < 0.05:
        return "damping equal to the model's"
    side = "above" if diff > 0 else "below"
    return f"damping {abs(diff):.2g} percentage points {side} the model's"


def describe_modal_shifts(
    comparison: ModalComparison | Mapping[str, ModalComparison], tol: float = 0.02
) -> list[str]:
    """One sentence per mode, e.g. "first-mode frequency 8 % below the model, damping
    0.3 percentage points above the model's". Given several conditions (name to
    comparison), shifts that agree within `tol` are said once: "... in air and vacuum
    alike"."""
    if isinstance(comparison, ModalComparison):
        return [
            f"{_ordinal(p.mode)} frequency {_shift_words(p.relative_shift)}, "
            f"{_damping_words(p.damping_difference)}"
            for p in comparison.pairs
        ]
    names = list(comparison)
    modes = sorted({p.mode for c in comparison.values() for p in c.pairs})
    out = []
    for m in modes:
        got = {k: p for k in names for p in comparison[k].pairs if p.mode == m}
        shifts = [p.relative_shift for p in got.values()]
        conds = list(got)
        where = " and ".join(conds) if len(conds) <= 2 else ", ".join(conds)
        if len(conds) > 1 and max(shifts) - min(shifts) <= tol:
            mean = float(np.mean(shifts))
            freq = f"{_shift_words(mean)} in {where} alike"
        else:
            freq = ", ".join(f"{_shift_words(p.relative_shift)} in {k}" for k, p in got.items())
        damp = ", ".join(f"{_damping_words(p.damping_difference)} in {k}" for k, p in got.items())
        missing = [k for k in names if k not in got]
        tail = f" (not found in {', '.join(missing)})" if missing else ""
        out.append(f"{_ordinal(m)} frequency {freq}; {damp}{tail}")
    return out


def describe(
    *,
    whiteness: WhitenessTest | None = None,
    cross: CrossCorrelation | None = None,
    peaks: Sequence[SpectralPeak] | None = None,
    correlations: Mapping[str, RegressorCorrelation] | None = None,
    modal: ModalComparison | Mapping[str, ModalComparison] | None = None,
    input_name: str = "e_a",
    dt: float | None = None,
    alpha: float = 0.01,
) -> list[str]:
    """Short plain-English sentences for whichever diagnostics are given, in the order
    whiteness, cross-correlation, spectrum, signal correlations, modes.

    **Arguments:**

    - `whiteness`: from `whiteness_test`.
    - `cross`: from `cross_correlation`, with `input_name` and the sample interval
      `dt` (to give lags in s).
    - `peaks`: from `spectrum_peaks`.
    - `correlations`: from `regressor_correlations`.
    - `modal`: from `modal_shift`, or a mapping condition name to it.
    - `alpha`: the level for "not white" and "correlates".

    **Returns:** a list of sentences.
    """
    out: list[str] = []
    if whiteness is not None:
        out.append(describe_whiteness(whiteness, alpha))
    if cross is not None:
        out.append(describe_cross_correlation(cross, input_name, dt))
    if peaks is not None:
        out.append(describe_peaks(peaks))
    if correlations is not None:
        out.extend(describe_correlations(correlations, alpha))
    if modal is not None:
        out.extend(describe_modal_shifts(modal))
    return out

r"""Residual diagnostics after a baseline fit: is the residual white, what does it
correlate with, at which frequencies is it structured, and how do the model's modes
differ from the data's? Each answer also as a short plain-English sentence
(`describe`), to say what the model misses before ranking candidate effects with
`fitting.statistics._score.score_test`.

All functions take numpy arrays (one channel of one trace: the residual $r_t$ of
`fitting.problem._problem` restricted to that channel, sampled uniformly) and return numpy
arrays or small dataclasses. Concatenating channels or traces joins unrelated samples
and blurs the lags: diagnose each channel separately.

This module gathers them, one concept a module:

- `fitting.statistics._whiteness`: autocorrelation and its band, the Ljung-Box test,
  cross-correlation with the input;
- `fitting.statistics._spectrum`: the Welch power spectrum and its peaks;
- `fitting.statistics._regressors`: correlation with candidate signals, the effective sample
  size, the correlation's $p$-value;
- `fitting.statistics._mode_shift`: the model's modes matched to the data's;
- `fitting.statistics._sentences`: the plain-English sentences.
"""

from ._mode_shift import (
    ModalComparison as ModalComparison,
    ModeShift as ModeShift,
    modal_shift as modal_shift,
)
from ._regressors import (
    RegressorCorrelation as RegressorCorrelation,
    candidate_regressors as candidate_regressors,
    correlation_p_value as correlation_p_value,
    effective_sample_size as effective_sample_size,
    regressor_correlations as regressor_correlations,
)
from ._sentences import (
    describe as describe,
    describe_correlations as describe_correlations,
    describe_cross_correlation as describe_cross_correlation,
    describe_modal_shifts as describe_modal_shifts,
    describe_peaks as describe_peaks,
    describe_whiteness as describe_whiteness,
)
from ._spectrum import (
    SpectralPeak as SpectralPeak,
    power_spectrum as power_spectrum,
    spectrum_peaks as spectrum_peaks,
)
from ._whiteness import (
    Autocorrelation as Autocorrelation,
    CrossCorrelation as CrossCorrelation,
    WhitenessTest as WhitenessTest,
    _normal_quantile as _normal_quantile,
    autocorrelation as autocorrelation,
    cross_correlation as cross_correlation,
    whiteness_test as whiteness_test,
)

__all__ = [
    "Autocorrelation",
    "CrossCorrelation",
    "ModalComparison",
    "ModeShift",
    "RegressorCorrelation",
    "SpectralPeak",
    "WhitenessTest",
    "autocorrelation",
    "candidate_regressors",
    "correlation_p_value",
    "cross_correlation",
    "describe",
    "describe_correlations",
    "describe_cross_correlation",
    "describe_modal_shifts",
    "describe_peaks",
    "describe_whiteness",
    "effective_sample_size",
    "modal_shift",
    "power_spectrum",
    "regressor_correlations",
    "spectrum_peaks",
    "whiteness_test",
]

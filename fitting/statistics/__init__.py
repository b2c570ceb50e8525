"""How sure a fit is and what its residual says: profiles, score tests, the residual
diagnostics (scipy-backed) and their sentences."""

from ._diagnostics import (
    autocorrelation as autocorrelation,
    cross_correlation as cross_correlation,
    regressor_correlations as regressor_correlations,
    spectrum_peaks as spectrum_peaks,
    whiteness_test as whiteness_test,
)
from ._profile import (
    Profile as Profile,
    profile as profile,
)
from ._score import (
    ScoreResult as ScoreResult,
    bic as bic,
    keep_effect as keep_effect,
    likelihood_ratio as likelihood_ratio,
    score_test as score_test,
)

"""How sure a fit is and what its residual says: profiles, score tests, the residual
diagnostics (scipy-backed) and their sentences."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._diagnostics": (
            "autocorrelation",
            "cross_correlation",
            "regressor_correlations",
            "spectrum_peaks",
            "whiteness_test",
        ),
        "._profile": (
            "Profile",
            "profile",
        ),
        "._score": (
            "ScoreResult",
            "bic",
            "keep_effect",
            "likelihood_ratio",
            "score_test",
        ),
    },
)

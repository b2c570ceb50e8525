"""fitting: fit jslew's slewing-panel model to measured traces and modal data."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        ".loop": (
            "Extrapolation",
            "LoopResult",
            "air_to_vacuum",
            "close_loop",
            "extrapolation",
        ),
        ".optimisation": (
            "TABLE3",
            "Composite",
            "FitError",
            "FitOptions",
            "FitResult",
            "ModalFit",
            "ModalProblem",
            "ModalTarget",
            "calibrate_table3",
            "fit",
            "fit_modal",
            "table3_targets",
        ),
        ".problem": (
            "Experiment",
            "FreeParameter",
            "Problem",
        ),
        ".reports": (
            "loop_report",
            "write_loop_report",
        ),
        ".statistics": (
            "Profile",
            "ScoreResult",
            "autocorrelation",
            "bic",
            "cross_correlation",
            "keep_effect",
            "likelihood_ratio",
            "profile",
            "regressor_correlations",
            "score_test",
            "spectrum_peaks",
            "whiteness_test",
        ),
    },
)

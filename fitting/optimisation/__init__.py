"""Solving a fitting problem: the problem packed with its residuals, the lockstep with
sensitivities, the compiled least-squares solvers, what a fit found (estimates,
covariance), trace fits, modal fits, fits inside a composite model."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._composite": ("Composite",),
        "._fit": ("fit",),
        "._modal": (
            "TABLE3",
            "ModalFit",
            "ModalProblem",
            "ModalTarget",
            "calibrate_table3",
            "fit_modal",
            "table3_targets",
        ),
        "._optimise": ("FitError",),
        "._options": ("FitOptions",),
        "._result": ("FitResult",),
    },
)

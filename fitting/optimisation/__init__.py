"""Solving a fitting problem: the problem packed with its residuals, the lockstep with
sensitivities, the compiled least-squares solvers, what a fit found (estimates,
covariance), trace fits, modal fits, fits inside a composite model."""

from ._composite import (
    Composite as Composite,
)
from ._fit import (
    fit as fit,
)
from ._modal import (
    TABLE3 as TABLE3,
    ModalFit as ModalFit,
    ModalProblem as ModalProblem,
    ModalTarget as ModalTarget,
    calibrate_table3 as calibrate_table3,
    fit_modal as fit_modal,
    table3_targets as table3_targets,
)
from ._optimise import (
    FitError as FitError,
)
from ._result import (
    FitResult as FitResult,
)

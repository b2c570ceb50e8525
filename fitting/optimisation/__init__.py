"""Solving a fitting problem: the compiled least-squares solvers, the lockstep with
sensitivities, trace fits, modal fits, fits inside a composite model."""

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

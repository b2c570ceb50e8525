"""fitting: fit jslew's slewing-panel model to measured traces and modal data."""

import jslew as _jslew  # noqa: F401  (turns on float64 before any array is made)

from ._extrapolate import Extrapolation as Extrapolation, air_to_vacuum as air_to_vacuum
from ._fit import fit as fit
from ._modal import (
    TABLE3 as TABLE3,
    ModalFit as ModalFit,
    ModalProblem as ModalProblem,
    ModalTarget as ModalTarget,
    calibrate_table3 as calibrate_table3,
    fit_modal as fit_modal,
    table3_targets as table3_targets,
)
from ._problem import Experiment as Experiment, FreeParameter as FreeParameter, Problem as Problem
from ._profile import Profile as Profile, profile as profile
from ._result import FitResult as FitResult
from ._solve import FitError as FitError

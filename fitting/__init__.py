"""fitting: fit jslew's slewing-panel model to measured traces and modal data."""

from ._composite import Composite as Composite
from ._diagnostics import (
    autocorrelation as autocorrelation,
    cross_correlation as cross_correlation,
    regressor_correlations as regressor_correlations,
    spectrum_peaks as spectrum_peaks,
    whiteness_test as whiteness_test,
)
from ._extrapolate import (
    Extrapolation as Extrapolation,
    air_to_vacuum as air_to_vacuum,
    extrapolation as extrapolation,
)
from ._fit import fit as fit
from ._loop import LoopResult as LoopResult, close_loop as close_loop
from ._loop_report import loop_report as loop_report, write_loop_report as write_loop_report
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
from ._score import (
    ScoreResult as ScoreResult,
    bic as bic,
    keep_effect as keep_effect,
    likelihood_ratio as likelihood_ratio,
    score_test as score_test,
)
from ._solve import FitError as FitError

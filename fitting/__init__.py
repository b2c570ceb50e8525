"""fitting: fit jslew's slewing-panel model to measured traces and modal data."""

from .loop import (
    Extrapolation as Extrapolation,
    LoopResult as LoopResult,
    air_to_vacuum as air_to_vacuum,
    close_loop as close_loop,
    extrapolation as extrapolation,
)
from .optimisation import (
    TABLE3 as TABLE3,
    Composite as Composite,
    FitError as FitError,
    FitResult as FitResult,
    ModalFit as ModalFit,
    ModalProblem as ModalProblem,
    ModalTarget as ModalTarget,
    calibrate_table3 as calibrate_table3,
    fit as fit,
    fit_modal as fit_modal,
    table3_targets as table3_targets,
)
from .problem import (
    Experiment as Experiment,
    FreeParameter as FreeParameter,
    Problem as Problem,
)
from .reports import (
    loop_report as loop_report,
    write_loop_report as write_loop_report,
)
from .statistics import (
    Profile as Profile,
    ScoreResult as ScoreResult,
    autocorrelation as autocorrelation,
    bic as bic,
    cross_correlation as cross_correlation,
    keep_effect as keep_effect,
    likelihood_ratio as likelihood_ratio,
    profile as profile,
    regressor_correlations as regressor_correlations,
    score_test as score_test,
    spectrum_peaks as spectrum_peaks,
    whiteness_test as whiteness_test,
)

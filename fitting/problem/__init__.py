"""A fitting problem: experiments, free parameters and their transforms."""

from ._problem import (
    Experiment as Experiment,
    FreeParameter as FreeParameter,
    Problem as Problem,
)

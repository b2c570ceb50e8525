"""A fitting problem: experiments, free parameters and their transforms, the packed
layout and its residuals."""

from ._problem import (
    Experiment as Experiment,
    FreeParameter as FreeParameter,
    Problem as Problem,
)

"""A fitting problem: experiments, free parameters and their transforms."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._problem": (
            "Experiment",
            "FreeParameter",
            "Problem",
        ),
    },
)

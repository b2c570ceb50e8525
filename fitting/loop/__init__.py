"""Close the loop: candidates, rounds, the verdict; air-to-vacuum extrapolation."""

from jslew.internal import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._extrapolate": (
            "Extrapolation",
            "air_to_vacuum",
            "extrapolation",
        ),
        "._loop": (
            "LoopResult",
            "close_loop",
        ),
        "._policy": ("RefitPolicy",),
    },
)

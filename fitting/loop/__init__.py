"""Close the loop: candidates, rounds, the verdict; air-to-vacuum extrapolation."""

from ._extrapolate import (
    Extrapolation as Extrapolation,
    air_to_vacuum as air_to_vacuum,
    extrapolation as extrapolation,
)
from ._loop import (
    LoopResult as LoopResult,
    close_loop as close_loop,
)

"""Solving the model: simulate one slew or a lockstep batch, with a status; how
programs are compiled; bounded memory."""

from ._options import SolveOptions as SolveOptions
from ._solve import (
    Simulation as Simulation,
    simulate as simulate,
    simulate_batch as simulate_batch,
)
from ._status import (
    STATUS as STATUS,
    STATUS_MESSAGES as STATUS_MESSAGES,
    Status as Status,
)

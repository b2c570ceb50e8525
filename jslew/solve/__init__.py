"""Solving the model: simulate one slew or a lockstep batch, with a status; how
programs are compiled; bounded memory."""

from ._solve import (
    STATUS as STATUS,
    STATUS_MESSAGES as STATUS_MESSAGES,
    Simulation as Simulation,
    simulate as simulate,
    simulate_batch as simulate_batch,
)

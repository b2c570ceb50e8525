"""Solving the model: simulate one slew or a lockstep batch, with a status; how
programs are compiled; bounded memory."""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._options": ("SolveOptions",),
        "._solve": (
            "Simulation",
            "simulate",
            "simulate_batch",
        ),
        "._status": (
            "STATUS",
            "STATUS_MESSAGES",
            "SolveError",
            "Status",
        ),
    },
)

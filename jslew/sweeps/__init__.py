"""Monte Carlo sweeps: sampling, the per-sample summaries, chunked and sharded
execution, persistence and the Dask path (one concept per module)."""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "._config": ("SweepConfig",),
        "._distributions": ("draw_samples",),
        "._run": ("run_sweep",),
        "._store": ("read_sweep",),
        "._summaries": ("sweep_function",),
    },
)

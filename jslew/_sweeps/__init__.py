"""Monte Carlo sweeps: sampling, the per-sample summaries, chunked and sharded
execution, persistence and the Dask path (one concept per module)."""

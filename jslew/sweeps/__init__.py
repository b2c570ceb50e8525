"""Monte Carlo sweeps: sampling, the per-sample summaries, chunked and sharded
execution, persistence and the Dask path (one concept per module)."""

from ._config import (
    SweepConfig as SweepConfig,
)
from ._distributions import (
    draw_samples as draw_samples,
)
from ._run import (
    run_sweep as run_sweep,
)
from ._store import (
    read_sweep as read_sweep,
)
from ._summaries import (
    sweep_function as sweep_function,
)

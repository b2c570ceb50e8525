"""Plots of a sweep's summaries against its parameters (matplotlib, no pyplot
state; written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io._atomic import atomic_path
from ._summaries import SUMMARIES, SUMMARY_UNITS

_LOG_SCALE_RATIO = 50.0
_SCATTER_MAX = 20_000


def _log_axis(x: np.ndarray) -> bool:
    x = x[np.isfinite(x)]
    return x.size > 1 and np.all(x > 0) and x.max() / x.min() > _LOG_SCALE_RATIO


def plot_summaries(df, parameters: list[str], path: str | Path) -> Path:
    """A grid of scatter plots, one row per summary and one column per swept
    parameter, successful samples in blue and failed ones as red ticks on the
    lower edge (above 20 000 samples, hexagonal-bin densities instead of points).
    Written to `path` (PNG) atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows, cols = len(SUMMARIES), len(parameters)
    fig = Figure(figsize=(2.8 * cols + 0.6, 1.9 * rows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, sharex="col")
    ok = (df["status"] == 0).to_numpy()
    n = len(df)
    size = float(np.clip(2000.0 / max(n, 1), 0.3, 12.0))
    for j, p in enumerate(parameters):
        x = df[p].to_numpy()
        for i, s in enumerate(SUMMARIES):
            ax = axes[i, j]
            y = df[s].to_numpy()
            good = ok & np.isfinite(y)
            if n > _SCATTER_MAX:  # a density: a scatter of 1e5 points costs ~0.5 GB
                ax.hexbin(
                    x[good],
                    y[good],
                    gridsize=50,
                    bins="log",
                    mincnt=1,
                    xscale="log" if _log_axis(x) else "linear",
                    cmap="Blues",
                    linewidths=0,
                )
            else:
                ax.scatter(x[good], y[good], s=size, alpha=0.6, lw=0, rasterized=True)
            if np.any(~ok):
                ax.plot(
                    x[~ok],
                    np.zeros(int(np.sum(~ok))),
                    "|",
                    color="C3",
                    ms=6,
                    transform=ax.get_xaxis_transform(),
                )
            if _log_axis(x):
                ax.set_xscale("log")
            if j == 0:
                ax.set_ylabel(f"{s}\n[{SUMMARY_UNITS[s]}]", fontsize=8)
            if i == rows - 1:
                ax.set_xlabel(p)
            ax.tick_params(labelsize=7)
    failed = int(np.sum(~ok))
    fig.suptitle(f"{n} samples, {failed} failed (red ticks)", fontsize=9)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path

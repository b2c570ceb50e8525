"""Reports of a fit: JSON and plots, each written atomically (a temporary file in the
target's folder, then `os.replace`: a reader sees the old file or the whole new one)."""

from __future__ import annotations

import json
import math
import os
import textwrap

import numpy as np

from jslew import InvalidInput
from jslew.internal import atomic_path, save_figure as _save_figure

from ..optimisation._result import FitResult, _clean


def write_report(path: str | os.PathLike, report: dict) -> None:
    """Write `report` as JSON atomically (NaN and inf as `null`)."""
    text = json.dumps(_clean(report), indent=2, allow_nan=False) + "\n"
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def clock_lines(clock: dict | None) -> list[str]:
    """The report's sentence on each record's clock (the `clock` section: per
    atmosphere, the record's file and `jslew.internal.read_record`'s `ClockShift`):
    which shift put it on the model's, and how it was obtained (`--t-zero`)."""
    return [
        f"- clock of the {atm} record ({c['file']}): {c['rule']}"
        for atm, c in (clock or {}).items()
    ]


def save_figure(fig, path: str | os.PathLike) -> None:
    """Save a matplotlib figure atomically (format from the suffix, PNG by default)."""
    _save_figure(fig, path, dpi=110, bbox_inches=None)


def plot_fit(result: FitResult, path: str | os.PathLike, *, extrapolation=None) -> None:
    """Measured vs fitted per channel and the residuals, one column per experiment.

    **Arguments:**

    - `result`: a trace `FitResult`.
    - `path`: the image file (format from its suffix, PNG by default).
    - `extrapolation`: an `Extrapolation`; its vacuum prediction from the air fit is
      drawn dashed in the vacuum columns.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    exps = [e for e in result.experiments if e.measured is not None]
    if not exps:
        raise InvalidInput("plot_fit: the result has no experiments to plot")
    channels = list(exps[0].measured.channel_names)
    predicted = {}
    if extrapolation is not None:
        for p in extrapolation.predictions:
            predicted[p.experiment.label] = p
    nrow, ncol = 2 * len(channels), len(exps)
    names = list(result.names)
    table_h = 0.22 * (len(names) + 1) + 0.2
    fig = Figure(figsize=(max(4.8 * ncol, 6.0), 1.6 * nrow + 0.6 + table_h))
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(nrow + 1, ncol, height_ratios=[1.6] * nrow + [table_h])
    axes = np.empty((nrow, ncol), dtype=object)
    for j in range(ncol):
        for i in range(nrow):
            share = axes[0, j] if i else None
            axes[i, j] = fig.add_subplot(grid[i, j], sharex=share)
            if i < nrow - 1:
                axes[i, j].tick_params(labelbottom=False)
    for j, e in enumerate(exps):
        t = e.measured.t
        label = e.experiment.label
        if e.experiment.trace.source:
            label = f"{e.experiment.atmosphere}: {os.path.basename(e.experiment.trace.source)}"
        label += " (held out)" if e.held_out else ""
        title = "\n".join(textwrap.wrap(label, 48))
        axes[0, j].set_title(f"{title}\nerror {e.error:.4g}", fontsize=9)
        pred = predicted.get(e.experiment.label)
        for i, c in enumerate(channels):
            ax, axr = axes[2 * i, j], axes[2 * i + 1, j]
            y = e.measured.channels[c]
            ax.plot(t, y, ".", ms=2, color="0.45", label="measured")
            if e.model is not None:
                yhat = e.model.channels[c]
                ax.plot(t, yhat, "-", lw=1.1, color="C0", label="fitted")
                axr.plot(t, yhat - y, "-", lw=0.8, color="C0")
            if pred is not None and pred.model is not None and pred is not e:
                ax.plot(t, pred.model.channels[c], "--", lw=1.0, color="C3", label="from air")
            err = e.channel_errors.get(c, math.nan)
            ax.set_ylabel(f"{c}, V", fontsize=8)
            axr.set_ylabel("resid.", fontsize=8)
            ax.text(0.99, 0.95, f"nrmse {err:.3g}", transform=ax.transAxes, ha="right",
                    va="top", fontsize=7)  # fmt: skip
            axr.axhline(0.0, color="0.7", lw=0.6)
            for a in (ax, axr):
                a.tick_params(labelsize=7)
        axes[-1, j].set_xlabel("t, s", fontsize=8)
    for j in range(ncol):
        axes[0, j].legend(fontsize=7, loc="best")
    _parameter_table(fig.add_subplot(grid[nrow, :]), result)
    fig.suptitle(f"jslew fit: {len(names)} free parameter(s), error {result.error:.4g}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def _parameter_table(ax, result: FitResult) -> None:
    """The fitted parameters as a table (value, standard error) on `ax`, which holds
    nothing else: a title line with every value would run off the figure."""
    ax.axis("off")
    rows = []
    for n in result.names:
        se = result.stderr.get(n, math.nan)
        rows.append([n, f"{result.values[n]:.6g}", "n/a" if not math.isfinite(se) else f"{se:.3g}"])
    if not rows:
        return
    table = ax.table(
        cellText=rows,
        colLabels=["parameter", "value", "std. error"],
        loc="center",
        cellLoc="left",
        colLoc="left",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width([0, 1, 2])


def plot_profile(prof, path: str | os.PathLike) -> None:
    """A profile likelihood's delta chi^2 against the parameter."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.5, 3.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ok = np.asarray(prof.converged)
    ax.plot(prof.values[ok], prof.delta_chi2[ok], "o-", ms=3)
    ax.axhline(3.84, color="0.6", lw=0.8, ls="--")
    ax.axvline(prof.estimate, color="0.6", lw=0.8)
    ax.set_xlabel(prof.name)
    ax.set_ylabel("delta chi^2")
    fig.tight_layout()
    save_figure(fig, path)

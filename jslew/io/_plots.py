"""Plots of slews, like the paper's Figs. 2-3: angle, root strain and command
against time."""

from __future__ import annotations

import os
from collections.abc import Sequence

from ._atomic import save_figure
from ._traces import Trace


def plot_slew(traces: Sequence[Trace], path: str | os.PathLike, *, labels=None) -> None:
    """Angle $e_p$, root strain $e_{o1}$ and command $e_a$ against time, one line
    per trace (e.g. air and vacuum), written atomically to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [
        ("e_p", "angle e_p (V)"),
        ("e_o1", "root strain e_o1 (V)"),
        ("e_a", "command e_a (V)"),
    ]
    fig, axes = plt.subplots(len(rows), 1, figsize=(7, 7), sharex=True)
    for i, tr in enumerate(traces):
        label = labels[i] if labels else f"{tr.atmosphere}, {tr.controller}"
        for ax, (ch, _) in zip(axes, rows, strict=True):
            if ch in tr.channels:
                ax.plot(tr.t, tr.channels[ch], label=label, lw=1.2)
    for ax, (_, name) in zip(axes, rows, strict=True):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("jslew: simulated slew (noise-free canonical model)")
    save_figure(fig, path)
    plt.close(fig)

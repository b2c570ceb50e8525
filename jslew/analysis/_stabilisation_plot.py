"""The stabilisation diagram of an ERA order sweep, drawn to a PNG file."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence

from .._exceptions import InvalidInput
from ..io._atomic import atomic_path
from ._stabilisation import StabilisationOrder


def plot_stabilisation(
    result_list: Sequence[StabilisationOrder],
    path,
    *,
    max_freq_hz: float | None = None,
    title: str | None = None,
) -> str:
    """Draw a stabilisation diagram (frequency against order) to a PNG file.

    Markers: `o` a new mode (not frequency-stable), `+` stable in frequency,
    filled triangle stable in frequency and damping; modes flagged
    non-structural are drawn faint. The file is written atomically (a temporary
    file in the same folder, then `os.replace`), with the Agg backend, without
    touching pyplot's global state.

    **Arguments:**

    - `result_list`: the output of [`stabilisation`][].
    - `path`: the PNG file to write.
    - `max_freq_hz`: optional upper limit of the frequency axis.
    - `title`: optional title.

    **Returns:**

    `path`, as a string.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = os.fspath(path)
    entries = list(result_list)
    if not entries:
        raise InvalidInput("result_list is empty: run stabilisation() first")
    fig = Figure(figsize=(8, 5.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    styles = {
        "new": dict(marker="o", facecolors="none", edgecolors="tab:gray", s=22),
        "freq": dict(marker="+", c="tab:blue", s=40),
        "both": dict(marker="^", c="tab:red", s=30),
    }
    labels = {
        "new": "new",
        "freq": "stable frequency",
        "both": "stable frequency + damping",
    }
    pts: dict[tuple[str, bool], list[tuple[float, int]]] = {}
    for entry in entries:
        for md, fs, st in zip(entry.modes, entry.freq_stable, entry.stable, strict=True):
            kind = "both" if st else ("freq" if fs else "new")
            pts.setdefault((kind, md.is_structural), []).append((md.frequency_hz, entry.order))
    for kind in ("new", "freq", "both"):
        for structural in (True, False):
            xy = pts.get((kind, structural))
            if not xy:
                continue
            x, yv = zip(*xy, strict=True)
            lab = labels[kind] + ("" if structural else " (non-structural)")
            ax.scatter(x, yv, alpha=1.0 if structural else 0.25, label=lab, **styles[kind])
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    if max_freq_hz is not None:
        ax.set_xlim(0, max_freq_hz)
    else:
        ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title("\n".join(textwrap.wrap(title, 70)), fontsize=10)
    if pts:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    return path

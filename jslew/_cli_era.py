"""`jslew era` (modal identification of a trace) and `jslew table3` (the paper's
Table 3 on the model)."""

from __future__ import annotations

import argparse

import numpy as np

from ._atomic import write_json, write_text
from ._cli_common import add_memory_option, max_memory
from ._era import _hankel_sizes, era, plot_stabilisation, stabilisation
from ._memory import check_memory
from ._table3 import DEFAULT_CHANNELS, parameter_readings, slew_window, table3
from ._traces import CHANNELS, read_trace


def register(sub) -> None:
    p = sub.add_parser(
        "era",
        help="identify modes from a trace with ERA and print the modal table",
        description="Identify the closed-loop modes of a slew record (a section 8 trace) "
        "with the Eigensystem Realization Algorithm and print frequency, damping and the "
        "accuracy indicators (EMAC, MPC, CMI) of each mode. Default window: from the peak "
        "of the strain envelope to the end of the record (the closed loop has no input "
        "after t = 0, so the free decay is everything after the slew's transient); "
        "default channels: the strain channels present. A settled offset in a channel "
        "shows as a real pole near 0.",
    )
    p.add_argument("trace", metavar="TRACE.csv", help="the trace to identify from")
    p.add_argument("--t-start", type=float, help="window start, s (default: detected)")
    p.add_argument("--t-end", type=float, help="window end, s (default: end of the record)")
    p.add_argument(
        "--order",
        type=int,
        help="ERA model order (default: ERA's rule, singular values and stabilisation)",
    )
    p.add_argument(
        "--channels",
        help="comma-separated channels to identify from (default: the strain channels "
        "present, e_o1,e_o2[,e_o3])",
    )
    p.add_argument(
        "--max-order", type=int, default=40, help="largest order tried and plotted (default 40)"
    )
    p.add_argument(
        "--max-hankel",
        type=float,
        default=DEFAULT_MAX_HANKEL,
        metavar="N",
        help="largest Hankel matrix H0, in entries (block rows x channels x columns): a "
        "longer window is cut to its first samples that fit, and the output says so "
        f"(default {DEFAULT_MAX_HANKEL:.0e}, seconds of work; 0: no cap, bounded by "
        "--max-memory)",
    )
    add_memory_option(p)
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write a stabilisation diagram")
    p.set_defaults(func=run_era)

    p = sub.add_parser(
        "table3",
        help="the paper's Table 3 on the model, beside the paper's figures",
        description="Modes 1-3 in air and vacuum with both controllers: vacuum from the "
        "linear eigenvalues and from ERA on the simulated slew; air from ERA on the "
        "simulated (nonlinear) slew and from an equivalent linearisation of the quadratic "
        "drag at the slew's amplitude. Printed beside the paper's analysis and experiment "
        "rows with the differences.",
    )
    p.add_argument("--drag", choices=("full", "reduced"), default="full")
    p.add_argument("--t-end", type=float, default=30.0, help="simulated duration, s")
    p.add_argument("--rate", type=float, default=50.0, help="sample rate, Hz")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter reading applied to every model (repeatable), e.g. c_s=0.00858",
    )
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    p.add_argument("--md", metavar="FILE", help="write the table as markdown")
    p.add_argument(
        "--readings",
        action="store_true",
        help="also print the vacuum linear modes of the parameter readings tried in docs/table3.md",
    )
    p.set_defaults(func=run_table3)


def _channels(arg: str | None, present: tuple[str, ...]) -> list[str]:
    if arg is None:
        chosen = [c for c in present if c.startswith("e_o")]
        if not chosen:
            chosen = [c for c in present if c != "e_a"]
        if not chosen:
            raise ValueError("the trace has no strain or angle channel to identify from")
        return chosen
    chosen = [c.strip() for c in arg.split(",") if c.strip()]
    if not chosen:
        raise ValueError(f"--channels = {arg!r}: name at least one channel")
    for c in chosen:
        if c not in CHANNELS:
            raise ValueError(f"--channels: unknown channel {c!r} (known: {', '.join(CHANNELS)})")
        if c not in present:
            raise ValueError(
                f"--channels: channel {c!r} is not in the trace (it has {', '.join(present)})"
            )
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"--channels = {arg!r}: a channel is named twice")
    return chosen


def _uniform_dt(t: np.ndarray, path: str) -> float:
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not np.all(np.abs(steps - dt) <= 1e-6 * max(dt, 1e-300)):
        raise ValueError(
            f"{path}: ERA needs uniformly sampled data; the time steps in the window range "
            f"from {steps.min():.6g} to {steps.max():.6g} s"
        )
    return dt


#: `jslew era`'s default cap on the entries of the Hankel matrix $H_0$: 4e6 (32 MB),
#: a window of 10,000 samples of two channels; the SVD and the stabilisation take
#: seconds. A 2e5-sample record uncapped: a 1000 x 2e5 $H_0$, 5.7 GB and minutes.
DEFAULT_MAX_HANKEL = 4e6


def _hankel_entries(n: int, m: int, order: int | None, max_order: int) -> int:
    """Entries of ERA's default $H_0$ for `n` samples of `m` channels (0 where the
    window is too short for it)."""
    try:
        rows, cols, _ = _hankel_sizes(n, m, order or max_order, None, None, clip=order is None)
    except ValueError:
        return 0
    return rows * m * cols


def _capped_samples(n: int, m: int, order: int | None, max_order: int, cap: float) -> int:
    """The leading samples of an `n`-sample window ERA uses: all, or the most whose
    $H_0$ holds at most `cap` entries (`cap <= 0`: all). A free decay's signal is at its
    start, so the samples left out are its quietest."""
    if cap <= 0 or _hankel_entries(n, m, order, max_order) <= cap:
        return n
    lo, hi = 4, n  # entries(lo) <= cap < entries(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _hankel_entries(mid, m, order, max_order) <= cap:
            lo = mid
        else:
            hi = mid
    return lo


def _stab_orders(y: np.ndarray, order: int, max_order: int) -> list[int]:
    T, m = y.shape
    top = max(max_order, order + 4)
    rows = max(2, -(-4 * top // m), min(-(-T // 50), 1000 // m))
    rows = min(rows, T // 2)
    top = min(top, rows * m, T - rows)
    return list(range(2, top + 1, 2))


def run_era(args: argparse.Namespace) -> int:
    path = args.trace
    tr = read_trace(path)
    chans = _channels(args.channels, tr.channel_names)
    if args.order is not None and args.order < 2:
        raise ValueError(f"--order = {args.order}: must be >= 2 (a mode needs two states)")
    if args.max_order < 2:
        raise ValueError(f"--max-order = {args.max_order}: must be >= 2")
    if not (np.isfinite(args.max_hankel) and args.max_hankel >= 0):
        raise ValueError(f"--max-hankel = {args.max_hankel}: must be >= 0 (0: no cap)")
    strain = [c for c in chans if c.startswith("e_o")] or chans
    t0, t1, reason = slew_window(
        tr.t,
        tr.as_array(strain),
        tr.channels.get("e_a"),
        t_start=args.t_start,
        t_end=args.t_end,
    )
    win = tr.window(t0, t1)
    if win.t.size < 4:
        raise ValueError(f"{path}: window [{t0:g}, {t1:g}] s holds {win.t.size} samples")
    dt = _uniform_dt(win.t, path)
    available = win.t.size
    used = _capped_samples(available, len(chans), args.order, args.max_order, args.max_hankel)
    capped = used < available
    if capped:
        win = tr.window(win.t[0], win.t[used - 1])
    entries = _hankel_entries(win.t.size, len(chans), args.order, args.max_order)
    # H0, H1, the SVD's factors and its workspace: about five copies of H0.
    check_memory(
        f"{path}: ERA of {win.t.size} samples x {len(chans)} channels ({entries} Hankel entries)",
        5 * 8 * entries + 8 * tr.t.size * (len(tr.channels) + 1),
        max_memory(args),
        "shorten the window (--t-start, --t-end) or keep the --max-hankel cap",
    )
    y = win.as_array(chans)
    try:
        res = era(y, dt, order=args.order, max_order=args.max_order)
    except ValueError as e:
        raise ValueError(
            f"{path}, window [{win.t[0]:g}, {win.t[-1]:g}] s ({win.t.size} samples), "
            f"channels {','.join(chans)}: {e}"
        ) from None
    lines = [
        f"{path}: {tr.atmosphere or 'atmosphere ?'}, {tr.controller or 'controller ?'}",
        f"window: [{win.t[0]:g}, {win.t[-1]:g}] s, {win.t.size} samples at {1 / dt:g} Hz "
        f"({reason})",
        f"channels: {', '.join(chans)}",
        f"order: {res.order} ({res.order_reason}); Hankel {res.rows} block rows x "
        f"{res.cols} columns",
        " mode  frequency_hz  damping_pct    cmi   emac    mpc  structural",
    ]
    for row in res.table():
        lines.append(
            f" {row['mode']:4d}  {row['frequency_hz']:12.4f}  {row['damping_pct']:11.3f}"
            f"  {row['cmi']:5.1f}  {row['emac']:5.3f}  {row['mpc']:5.3f}  "
            f"{'yes' if row['is_structural'] else 'no'}"
        )
    reals = [p.eigenvalue.real for p in res.real_poles]
    lines.append(
        " real poles (1/s): " + (", ".join(f"{r:.4g}" for r in reals) if reals else "none")
    )
    lines.append(f" structural: CMI >= 50 %; {len(res.structural_modes)} of {len(res.modes)} modes")
    if capped:
        lines.append(
            f"note: window cut to its first {used} of {available} samples (to "
            f"{win.t[-1]:g} s) so that the Hankel matrix H0 holds at most "
            f"{args.max_hankel:.3g} entries (--max-hankel; 0 for no cap); decimate the "
            "record to keep a longer span"
        )
    print("\n".join(lines))
    if args.json:
        write_json(
            args.json,
            {
                "trace": str(path),
                "atmosphere": tr.atmosphere,
                "controller": tr.controller,
                "window": {
                    "t_start": float(win.t[0]),
                    "t_end": float(win.t[-1]),
                    "samples": int(win.t.size),
                    "rule": reason,
                },
                "channels": chans,
                "dt": dt,
                "order": res.order,
                "order_reason": res.order_reason,
                "rows": res.rows,
                "cols": res.cols,
                "hankel_cap": {
                    "max_entries": float(args.max_hankel),
                    "limited": capped,
                    "samples_available": int(available),
                    "samples_used": int(win.t.size),
                },
                "modes": res.table(),
                "real_poles": [
                    {"rate_per_s": float(p.eigenvalue.real), "cmi": float(p.cmi)}
                    for p in res.real_poles
                ],
            },
        )
    if args.plot:
        orders = _stab_orders(y, res.order, args.max_order)
        stab = stabilisation(y, dt, orders)
        found = [md.frequency_hz for e in stab for md in e.modes if md.is_structural]
        top = min(0.5 / dt, 1.25 * max(found)) if found else 0.5 / dt
        plot_stabilisation(
            stab,
            args.plot,
            max_freq_hz=top,
            title=f"{path}: stabilisation ({', '.join(chans)}; chosen order {res.order})",
        )
    return 0


def _parse_set(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--set {item!r}: write NAME=VALUE, e.g. c_s=0.00858")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set {item!r}: {value!r} is not a number") from None
    return out


def run_table3(args: argparse.Namespace) -> int:
    if not args.t_end > 0:
        raise ValueError(f"--t-end = {args.t_end}: must be > 0")
    if not args.rate > 0:
        raise ValueError(f"--rate = {args.rate}: must be > 0")
    tab = table3(
        drag=args.drag,
        t_end=args.t_end,
        rate=args.rate,
        parameters=_parse_set(args.set),
        channels=DEFAULT_CHANNELS,
    )
    print(tab.text())
    if args.json:
        write_json(args.json, tab.json_rows())
    if args.md:
        write_text(args.md, tab.markdown())
    if args.readings:
        print("\nparameter readings: vacuum, linear eigenvalues (Hz / % per mode)")
        for r in parameter_readings():
            modes = "  ".join(f"{f:.3f}/{d:.1f}" for f, d in r["modes"][:3]) or "not matched"
            par = ", ".join(f"{k}={v:.4g}" for k, v in r["parameters"].items()) or "-"
            print(f" {r['controller']:16s} {r['reading']:40s} {par:16s} {modes}")
    return 0

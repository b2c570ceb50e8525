"""`jslew simulate`, `jslew modes` and `jslew paper`.

The parsers need only the standard library and the model's names; each command
imports the model, the solver and the plots when it runs (`jslew --help` loads no
JAX)."""

from __future__ import annotations

import argparse
import os

import numpy as np

from .._exceptions import InvalidInput
from ..io._atomic import atomic_paths, write_json, write_text
from ..model._names import CONTROLLER_NAMES, DRAG_MODELS
from ..solve._memory import check_memory
from ._common import (
    add_memory_option,
    add_model_options,
    check_outputs,
    finite_float,
    max_memory,
    model_from_args,
    positive_int,
)


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a slew and write a noise-free canonical trace",
        description="Simulate a slew of the preset 'paper' model and write a trace "
        "(MODEL-SPEC section 8) with channels e_p,e_o1,e_o2,e_o3,e_a.",
    )
    add_model_options(p)
    p.add_argument("--slew-deg", type=finite_float, default=30.0, help="slew S, degrees")
    p.add_argument("--t-end", type=finite_float, default=20.0, help="duration, s")
    p.add_argument("--rate", type=finite_float, default=100.0, help="sample rate, Hz")
    p.add_argument("--rtol", type=finite_float, default=1e-8)
    p.add_argument("--atol", type=finite_float, default=1e-10)
    p.add_argument("--out", required=True, help="trace CSV to write")
    p.add_argument("--plot", help="PNG: angle, root strain and command against time")
    add_memory_option(p)
    p.set_defaults(func=run_simulate)

    p = sub.add_parser(
        "modes",
        help="print the closed-loop modal table",
        description="Closed-loop eigenvalues of the model linearised at rest: "
        "frequency |lambda|/2pi, damping -Re(lambda)/|lambda|, and the share of each "
        "mode's kinetic energy in the hub rotation.",
    )
    add_model_options(p)
    p.add_argument("--json", help="write the table as JSON rows")
    p.set_defaults(func=run_modes)

    p = sub.add_parser(
        "paper",
        help="the paper's 30 deg slew in air and vacuum with both controllers",
        description="Simulate the paper's 30 deg slew in air and in vacuum with both "
        "controllers, print the modal tables and write traces and plots to --out.",
    )
    p.add_argument("--out", default="paper-out", help="output folder")
    p.add_argument("--drag", choices=DRAG_MODELS, default="full")
    p.add_argument("--modes", type=int, default=3)
    p.add_argument("--t-end", type=finite_float, default=20.0)
    p.add_argument("--rate", type=finite_float, default=100.0)
    add_memory_option(p)
    p.set_defaults(func=run_paper)


def sample_times(t_end: float, rate: float, models=(), limit: int | None = None) -> np.ndarray:
    """The sample times `0, 1/rate, .., t_end`; with `models`, the memory of simulating
    each of them is checked against `limit` first (before anything is allocated)."""
    from ..solve._solve import simulation_bytes

    if not t_end > 0:
        raise InvalidInput(f"--t-end = {t_end}: must be > 0")
    if not rate > 0:
        raise InvalidInput(f"--rate = {rate}: must be > 0")
    if not np.isfinite(t_end * rate):
        raise InvalidInput(f"--t-end * --rate = {t_end * rate}: must be finite")
    n = int(round(t_end * rate))
    if n < 1:
        raise InvalidInput(f"--t-end * --rate = {t_end * rate}: need at least 2 samples")
    for model in models:
        check_memory(
            f"{n + 1} samples (--t-end {t_end:g} s at --rate {rate:g} Hz)",
            simulation_bytes(model, n + 1),
            limit,
            "lower --t-end or --rate",
        )
    return np.arange(n + 1) / rate


def _simulate_trace(model, slew_deg, ts, rtol=1e-8, atol=1e-10):
    from ..io._traces import Trace
    from ..solve._solve import simulate

    sim = simulate(model, ts, slew_deg=slew_deg, rtol=rtol, atol=atol)
    meta = {
        "source": f"jslew simulate (noise-free canonical model, drag={model.drag}, "
        f"n_modes={model.n_modes}, rtol={rtol:g})"
    }
    return Trace.from_simulation(sim, model, slew_deg=slew_deg, meta=meta)


def run_simulate(args: argparse.Namespace) -> int:
    from ..io._plots import plot_slew
    from ..io._traces import write_trace

    check_outputs({"--out": args.out, "--plot": args.plot})
    model = model_from_args(args)
    ts = sample_times(args.t_end, args.rate, [model], max_memory(args))
    trace = _simulate_trace(model, args.slew_deg, ts, args.rtol, args.atol)
    with atomic_paths([args.out, *([args.plot] if args.plot else [])]) as tmp:
        write_trace(tmp[0], trace)  # both land only if both are written
        if args.plot:
            plot_slew([trace], tmp[1])
    peak = np.max(np.abs(trace.channels["e_o1"]))
    print(
        f"wrote {args.out}: {len(ts)} samples, {args.atmosphere}, {args.controller}, "
        f"{args.slew_deg:g} deg, drag={args.drag}; peak |e_o1| = {peak:.4g} V "
        "(max over the simulated samples)"
    )
    return 0


def format_table(table, title: str) -> str:
    lines = [title, " mode  frequency_hz  damping_pct  hub_share"]
    for m in table.modes:
        lines.append(
            f" {m.mode:4d}  {m.frequency_hz:12.4f}  {m.damping_pct:11.3f}  {m.hub_share:9.3f}"
        )
    lines.append(" real poles (1/s): " + ", ".join(f"{p:.4g}" for p in table.real_poles))
    return "\n".join(lines)


def run_modes(args: argparse.Namespace) -> int:
    from ..analysis._linear import modal_table

    check_outputs({"--json": args.json})
    model = model_from_args(args)
    table = modal_table(model)
    print(
        format_table(
            table,
            f"closed-loop modes, linearised at rest ({args.atmosphere}, "
            f"{args.controller}, n={args.modes}; quadratic drag has no linear part)",
        )
    )
    if args.json:
        write_json(args.json, table.rows())
    return 0


def paper_files() -> list[str]:
    """The files `jslew paper` writes into its folder (and nothing else)."""
    names = [f"{a}_{c}.csv" for c in CONTROLLER_NAMES for a in ("air", "vacuum")]
    return [*names, *(f"slew_{c}.png" for c in CONTROLLER_NAMES), "summary.txt"]


def run_paper(args: argparse.Namespace) -> int:
    from ..analysis._linear import modal_table
    from ..io._plots import plot_slew
    from ..io._traces import write_trace
    from ..model._presets import paper

    check_outputs(folders={"--out": (args.out, paper_files())})
    model = paper("air", "torque_shaping", n_modes=positive_int("modes", args.modes))
    ts = sample_times(args.t_end, args.rate, [model], max_memory(args))
    summary = []
    traces: dict[str, object] = {}
    for controller in CONTROLLER_NAMES:
        for atmosphere in ("air", "vacuum"):
            model = paper(atmosphere, controller, n_modes=args.modes, drag=args.drag)
            tr = _simulate_trace(model, 30.0, ts)
            traces[f"{atmosphere}_{controller}.csv"] = tr
            e = tr.channels["e_o1"]
            peak = np.max(np.abs(e))
            above = np.nonzero(np.abs(e) > 0.05 * peak)[0]
            settle = float(tr.t[above[-1]]) if above.size else 0.0
            summary.append((atmosphere, controller, peak, settle))
        print(
            format_table(
                modal_table(paper("vacuum", controller, n_modes=args.modes)),
                f"\n{controller}: closed-loop modes in vacuum (linear eigenvalues)",
            )
        )
    lines = [
        "",
        "30 deg slew, simulated (noise-free, drag=" + args.drag + "):",
        " atmosphere  controller        peak|e_o1| V  settling_5%_s",
    ]
    for atm, ctrl, peak, settle in summary:
        lines.append(f" {atm:10s}  {ctrl:16s}  {peak:12.4f}  {settle:13.2f}")
    lines.append(" settling: last sample with |e_o1| above 5 % of its peak")
    text = "\n".join(lines)
    print(text)
    names = paper_files()
    with atomic_paths([os.path.join(args.out, n) for n in names]) as tmp:
        out = dict(zip(names, tmp, strict=True))
        for name, tr in traces.items():
            write_trace(out[name], tr)
        for c in CONTROLLER_NAMES:
            plot_slew([traces[f"air_{c}.csv"], traces[f"vacuum_{c}.csv"]], out[f"slew_{c}.png"])
        write_text(out["summary.txt"], text + "\n")
    print(f"\nwrote traces, plots and summary.txt to {args.out}/")
    return 0

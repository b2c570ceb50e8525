"""`jslew closeloop`: fit, diagnose the residual, add the missing effect, report.

Added to the `jslew` command by `fitting.cli._commands`.
"""

from __future__ import annotations

import argparse
import importlib.resources
import sys
import time
from collections.abc import Callable

from jslew import InvalidInput
from jslew.internal import (
    add_mapping_options,
    add_t_zero_option,
    check_distinct_records,
    check_outputs,
    finite_float,
    read_record,
)


def register(sub) -> None:
    p = sub.add_parser(
        "closeloop",
        help="find what the model lacks: fit, residual diagnostics, score tests, refit",
        description="Fit C1, C2, C_v to the traces, diagnose the residual, rank every "
        "MODEL-SPEC section 7 effect by a score test at its null, refit the best, keep "
        "only significant ones (likelihood ratio and BIC), repeat; write DIR/report.json, "
        "DIR/report.md and plots.",
    )
    p.add_argument("--air", help="air trace CSV (MODEL-SPEC section 8)")
    p.add_argument("--vacuum", help="vacuum trace CSV")
    p.add_argument(
        "--example",
        action="store_true",
        help="use the bundled example traces (virtual lab, an undeclared effect)",
    )
    p.add_argument(
        "--controller",
        choices=("output_feedback", "torque_shaping"),
        help="override the traces' controller",
    )
    p.add_argument("--slew-deg", type=finite_float, help="override the traces' slew, degrees")
    p.add_argument(
        "--out",
        help="report folder (default closeloop-report); an existing folder keeps its other "
        "files, the report's files are replaced",
    )
    p.add_argument("--modes", type=int, default=3, help="fit model's number of modes")
    p.add_argument("--drag", choices=("full", "reduced"), default="full")
    p.add_argument("--alpha", type=finite_float, default=0.01, help="significance level")
    p.add_argument(
        "--max-rounds",
        type=int,
        default=None,
        help="a safety limit on the rounds that grow the selection (a round that grows "
        "the model order or whose re-tests remove an earlier pick is not counted; at most "
        "twice this many in all); default: the search runs until no move improves it, "
        "within fitting.loop.RefitPolicy's search_limit (30), named in the report where "
        "reached",
    )
    p.add_argument("--starts", type=int, default=2, help="multistart count per fit")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="refits of a round run at once, on threads (default: the CPUs this process "
        "may use, at most 4; the result does not depend on it)",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress lines on stderr (one a stage of the loop, with the elapsed time)",
    )
    add_t_zero_option(p)
    add_mapping_options(p)
    p.set_defaults(func=run)


def example_paths() -> tuple[str, str]:
    root = importlib.resources.files("jslew") / "examples"
    return str(root / "air.csv"), str(root / "vacuum.csv")


def progress_printer() -> Callable[[str], None]:
    """A `close_loop` progress callback: each stage on a line of stderr, after the
    seconds since this printer was made."""
    start = time.perf_counter()

    def say(stage: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f} s] {stage}", file=sys.stderr, flush=True)

    return say


def run(args: argparse.Namespace) -> int:
    from ..loop._loop import close_loop
    from ..reports._loop_report import LOOP_FILES, write_loop_report

    out = args.out or "closeloop-report"
    inputs = {"--air": args.air, "--vacuum": args.vacuum}
    if args.example:
        if args.air or args.vacuum:
            raise InvalidInput("--example uses the bundled traces: give no --air/--vacuum")
        args.air, args.vacuum = example_paths()
        inputs = {"--example's air": args.air, "--example's vacuum": args.vacuum}
    check_outputs(folders={"--out": (out, LOOP_FILES)}, inputs=inputs)
    if not (args.air or args.vacuum):
        raise InvalidInput("give --air and/or --vacuum trace files, or --example")
    if args.modes < 1:
        raise InvalidInput(f"--modes = {args.modes}: must be >= 1")
    if not 0 < args.alpha < 1:
        raise InvalidInput(f"--alpha = {args.alpha}: must be in (0, 1)")
    if args.workers is not None and args.workers < 1:
        raise InvalidInput(f"--workers = {args.workers}: must be >= 1")
    traces, records, clock = [], {}, {}
    for atm, path in (("air", args.air), ("vacuum", args.vacuum)):
        if path:
            trace, shift = read_record(
                path, args, atmosphere=atm, controller=args.controller, slew_deg=args.slew_deg
            )
            traces.append(trace)
            records[f"--{atm}"] = (path, trace)
            clock[atm] = {"file": path, **shift.to_dict()}
            if shift.shifted:
                print(f"clock: {path}: {shift.rule}")
    check_distinct_records(records)
    print(
        f"jslew closeloop: {len(traces)} trace(s); fitting C1, C2, C_v, then scoring "
        "every section 7 effect ...",
        flush=True,
    )
    say = None if args.quiet else progress_printer()
    res = close_loop(
        traces,
        n_modes=args.modes,
        drag=args.drag,
        alpha=args.alpha,
        max_rounds=args.max_rounds,
        starts=args.starts,
        progress=say,
        workers=args.workers,
    )
    if say is not None:
        say(f"writing the report into {out}")
    rep = write_loop_report(res, out, clock=clock)
    print(f"error before: {rep['error_before']:.4g}  (baseline fit, MODEL-SPEC section 9)")
    for w in res.warnings:  # the loop's own (a baseline refitted signed)
        print(f"warning: {w}")
    print(
        f"error after:  {rep['error_after']:.4g}  (with {', '.join(res.selected) or 'no effect'})"
    )
    print(
        f"noise floor:  {rep['noise_floor']:.4g}  (noise level of the final residual: "
        "coloured noise and hum counted)"
    )
    for r in res.rounds:
        for reason in r.reasons:
            print(f"round {r.index + 1}: {reason}")
    if rep.get("vacuum_from_air"):
        v = rep["vacuum_from_air"]
        print(f"vacuum predicted from air: error {v['error_before']:.4g} -> {v['error_after']:.4g}")
    print(f"verdict: {rep['verdict']}")
    print(f"wrote {out}/report.json, report.md, fit_before.png, fit_after.png, candidates.png")
    return 0

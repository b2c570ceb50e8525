"""`jslew sweep CONFIG.toml --out DIR [--resume] [--scheduler ADDRESS]`: a Monte
Carlo sweep (see `docs/sweeps.md`)."""

from __future__ import annotations

import argparse
import sys

from .._exceptions import InvalidInput
from ..sweeps._scheduler import DEFAULT_SCHEDULER_TIMEOUT
from ._common import add_memory_option, finite_float, max_memory


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="Monte Carlo sweep of parameters -> summaries (chunked, resumable)",
        description=(
            "Sample the [parameters] of CONFIG.toml, simulate every sample (vmapped, "
            "in chunks, sharded across local devices or as Dask tasks), and write "
            "DIR/sweep.parquet with the samples, the summaries (peak root strain, "
            "5 % settling time, residual angle, first-mode damping, drag energy), "
            "statuses and the configuration."
        ),
    )
    p.add_argument("config", metavar="CONFIG.toml", help="the sweep configuration")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in DIR, skipping finished chunks (a chunk whose file "
        "is damaged or fails its checksum is named and recomputed; a samples.npy or a "
        "config that differs from the one the sweep was started with is refused)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the chunks on a running Dask cluster (tcp://host:port or a "
        "scheduler .json file); DIR must be shared with its workers",
    )
    p.add_argument(
        "--scheduler-timeout",
        type=finite_float,
        default=DEFAULT_SCHEDULER_TIMEOUT,
        metavar="SECONDS",
        help="give up on a --scheduler that does not answer as a Dask scheduler "
        f"within SECONDS (default {DEFAULT_SCHEDULER_TIMEOUT:g})",
    )
    p.add_argument(
        "--max-chunks",
        type=int,
        metavar="N",
        help="stop after N chunks (resume later with --resume)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_memory_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..sweeps._config import SweepConfig
    from ..sweeps._run import failures, run_sweep
    from ..sweeps._scheduler import check_address, check_timeout
    from ..sweeps._store import SWEEP_FILES
    from ._common import check_outputs

    inputs = {"the config": args.config, "--scheduler": args.scheduler}  # may be a .json file
    check_outputs(folders={"--out": (args.out, SWEEP_FILES)}, inputs=inputs)
    if args.max_chunks is not None and args.max_chunks < 1:
        raise InvalidInput(f"--max-chunks = {args.max_chunks}: must be >= 1")
    check_timeout(args.scheduler_timeout, "--scheduler-timeout")
    if args.scheduler is not None and not args.scheduler.strip().endswith(".json"):
        check_address(args.scheduler, "--scheduler")  # the file's is checked when read
    config = SweepConfig.from_toml(args.config)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr)

    df = run_sweep(
        config,
        args.out,
        resume=args.resume,
        scheduler=args.scheduler,
        progress=False if args.no_progress else None,
        max_chunks=args.max_chunks,
        log=log,
        max_memory=max_memory(args),
        scheduler_timeout=args.scheduler_timeout,
    )
    if df is None:
        print(f"stopped after {args.max_chunks} chunk(s); continue with --resume")
        return 0
    ok = df["status"] == 0
    print(f"{len(df)} samples, {failures(df)} -> {args.out}/sweep.parquet")
    cols = [c for c in df.attrs["jslew"]["summaries"]]
    q = df.loc[ok, cols].quantile([0.05, 0.5, 0.95]).T
    q.columns = ["p5", "median", "p95"]
    units = df.attrs["jslew"]["units"]
    q.insert(0, "unit", [units[c] for c in cols])
    print(q.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0

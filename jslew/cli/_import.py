"""`jslew import`: a lab file (CSV with any header, .mat, TDMS, HDF5) to a trace file
and a record of what was done."""

from __future__ import annotations

import argparse
import os

from .._exceptions import InvalidInput
from ._common import add_mapping_options, check_outputs, finite_float, mapping_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "import",
        help="a lab file (CSV with any header, .mat, TDMS, HDF5) to a trace file",
        description="Read a lab file, map its columns to the trace's channels (--map), "
        "convert units to V (mV, microstrain through the gauge factor, an angle through "
        "the pot gain), flip signs, find the slew's start and drop the pre-trigger "
        "stretch, resample with an anti-alias filter, and write a MODEL-SPEC section 8 "
        "trace with the metadata given here, and beside it OUT.import.json, the record of "
        "what was done (docs/import.md).",
    )
    p.add_argument("source", metavar="FILE", help="the lab file")
    p.add_argument("-o", "--out", required=True, metavar="OUT.csv", help="the trace to write")
    p.add_argument("--atmosphere", choices=("air", "vacuum"), help="the trace's atmosphere")
    p.add_argument("--controller", choices=("output_feedback", "torque_shaping"),
                   help="the trace's controller (also tells the trigger a step from a "
                   "ramp)")  # fmt: skip
    p.add_argument("--slew-deg", type=finite_float, help="the commanded slew, degrees")
    p.add_argument("--precision", type=int, default=10,
                   help="significant digits of the samples (default 10)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace OUT if it exists")
    add_mapping_options(p, required=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..io.importers import import_trace, sidecar_path, write_imported

    out, side = args.out, sidecar_path(args.out)
    if not os.path.exists(args.source):
        raise InvalidInput(f"{args.source}: cannot read: no such file")
    check_outputs({"--out": out, "--out (its record)": side}, inputs={"the lab file": args.source})
    if not args.force:
        for target in (out, side):
            if os.path.exists(target):
                raise InvalidInput(f"{target}: exists; give --force to replace it")
    mapping = mapping_from_args(args, always=True)
    imported = import_trace(
        args.source,
        mapping,
        atmosphere=args.atmosphere,
        controller=args.controller,
        slew_deg=args.slew_deg,
    )
    write_imported(out, imported, precision=args.precision)
    rec, tr = imported.record, imported.trace
    print(f"{args.source} ({rec['format']}) -> {out}, record {side}")
    print(f"clock: {rec['clock']['rule']}" + (
        f" ({rec['clock']['column']!r})" if rec["clock"].get("column") else ""))  # fmt: skip
    for ch, info in rec["channels"].items():
        print(f"  {ch:5s} <- {info['column']!r}: {info['unit']} ({info['unit_from']}), "
              f"x {info['factor']:.6g} to V")  # fmt: skip
    print(f"start: {rec['trigger']['rule']}")
    res = rec["resample"]
    print("rate: " + (f"{res['from_hz']:g} Hz -> {res['to_hz']:g} Hz (anti-alias filtered)"
                      if res else f"{rec['rate_hz']:g} Hz as recorded" if rec["rate_hz"]
                      else "non-uniform clock, as recorded"))  # fmt: skip
    print(f"{tr.t.size} samples, t = {tr.t[0]:g} .. {tr.t[-1]:g} s; atmosphere "
          f"{tr.atmosphere or '?'}, controller {tr.controller or '?'}, slew "
          f"{tr.slew_deg if tr.slew_deg is not None else '?'} deg")  # fmt: skip
    return 0

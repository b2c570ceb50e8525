"""`jslew era` (modal identification of a trace) and `jslew table3` (the paper's
Table 3 on the model).

ERA's own modules are numpy's; the model (for the modes ERA's are matched to, and
for Table 3) is imported when a command runs it, so `--help` loads no JAX."""

from __future__ import annotations

import argparse

import numpy as np

from .._exceptions import InvalidInput
from ..analysis._era import era
from ..analysis._mac import mac_matrix
from ..analysis._realisation import (
    DEFAULT_CMI_THRESHOLD,
    HANKEL_MAX_BYTES,
    largest_hankel,
    uniform_dt,
)
from ..analysis._stabilisation import GROWTH_DAMPING_PCT, noise_reasons, stabilisation
from ..analysis._stabilisation_plot import plot_stabilisation
from ..analysis._windows import (
    MIN_PERIODS,
    check_span,
    dead_channels,
    slew_window,
    structural_band,
)
from ..io._atomic import write_json, write_text
from ..io._traces import CHANNELS
from ..solve._memory import check_memory
from ._common import (
    add_mapping_options,
    add_memory_option,
    check_outputs,
    finite_float,
    max_memory,
    read_input,
)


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
        "shows as a real pole near 0. Default Hankel size: the largest the window allows "
        "(half the samples as block rows) within a 512 MiB cap on H0; its SVD grows as the "
        "cube of the samples, so resample a heavily oversampled record first (--rate). "
        "With the trace's "
        "atmosphere and controller known, the modes are compared with the model's linear "
        "modes (frequency, damping, MAC of the shapes at the gauges). A mode is structural "
        "when its CMI is at least 50 %, it does not grow and the window holds two of its "
        "periods; only structural modes are matched to the model's. Refused: a dead "
        "channel (constant, within its own quantisation, or negligible against the "
        "others) and a window of 5 samples or fewer.",
    )
    p.add_argument("trace", metavar="TRACE.csv", help="the trace to identify from")
    p.add_argument("--t-start", type=finite_float, help="window start, s (default: detected)")
    p.add_argument("--t-end", type=finite_float, help="window end, s (default: end of the record)")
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
        "--rows",
        type=int,
        help="block rows of the Hankel matrix (default: the largest within the memory cap)",
    )
    p.add_argument(
        "--cols",
        type=int,
        help="columns of the Hankel matrix (default: the samples the block rows leave)",
    )
    p.add_argument("--atmosphere", choices=("air", "vacuum"),
                   help="override the trace's atmosphere (for the model's modes)")  # fmt: skip
    p.add_argument("--controller", choices=("output_feedback", "torque_shaping"),
                   help="override the trace's controller (for the model's modes)")  # fmt: skip
    p.add_argument("--modes", type=int, default=3,
                   help="panel modes of the model compared with (default 3)")  # fmt: skip
    p.add_argument("--no-model", action="store_true",
                   help="do not compare with the model's linear modes")  # fmt: skip
    p.add_argument(
        "--max-hankel",
        type=finite_float,
        default=DEFAULT_MAX_HANKEL,
        metavar="N",
        help="largest default Hankel matrix H0, in entries (block rows x channels x "
        "columns): the block rows and columns shrink to fit, a long window then uses its "
        f"first samples, and the output says so (default {DEFAULT_MAX_HANKEL:.0e}, seconds "
        f"of work; 0: the {HANKEL_MAX_BYTES / 2**20:g} MiB cap, and --max-memory)",
    )
    add_memory_option(p)
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write a stabilisation diagram")
    add_mapping_options(p)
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
    p.add_argument("--t-end", type=finite_float, default=30.0, help="simulated duration, s")
    p.add_argument("--rate", type=finite_float, default=50.0, help="sample rate, Hz")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter reading applied to every model (repeatable), e.g. c_s=0.00858",
    )
    p.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    p.add_argument("--md", metavar="FILE", help="write the table as markdown")
    add_memory_option(p)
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
            raise InvalidInput("the trace has no strain or angle channel to identify from")
        return chosen
    chosen = [c.strip() for c in arg.split(",") if c.strip()]
    if not chosen:
        raise InvalidInput(f"--channels = {arg!r}: name at least one channel")
    for c in chosen:
        if c not in CHANNELS:
            raise InvalidInput(f"--channels: unknown channel {c!r} (known: {', '.join(CHANNELS)})")
        if c not in present:
            raise InvalidInput(
                f"--channels: channel {c!r} is not in the trace (it has {', '.join(present)})"
            )
    if len(set(chosen)) != len(chosen):
        raise InvalidInput(f"--channels = {arg!r}: a channel is named twice")
    return chosen


#: `jslew era`'s default cap on the entries of the Hankel matrix $H_0$: 4e6 (32 MB),
#: so that its SVD and the stabilisation take seconds whatever the record's length;
#: a longer window uses its first `rows + cols` samples (a free decay's signal is at
#: its start) and the output says so.
DEFAULT_MAX_HANKEL = 4e6


def _stab_orders(m: int, order: int, max_order: int, rows: int, cols: int) -> list[int]:
    top = min(max(max_order, order + 4), rows * m, cols)
    return list(range(2, top + 1, 2))


def _hankel(args, T: int, m: int) -> tuple[int, int, str]:
    """Block rows and columns: as given, else the largest within the cap."""
    for name in ("rows", "cols"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise InvalidInput(f"--{name} = {value}: must be >= 1")
    if args.rows is not None and args.cols is not None:
        return args.rows, args.cols, "given"
    if args.rows is not None:
        return args.rows, max(T - args.rows, 1), "rows given, columns the samples left"
    if args.cols is not None:
        return max(T - args.cols, 1), args.cols, "columns given, rows the samples left"
    if args.max_hankel > 0:
        rows, cols = largest_hankel(T, m, max_bytes=max(int(8 * args.max_hankel), 32 * m))
        cap = f"{args.max_hankel:.3g} entries (--max-hankel)"
    else:
        rows, cols = largest_hankel(T, m)
        cap = f"{HANKEL_MAX_BYTES / 2**20:g} MiB (--max-hankel 0)"
    return rows, cols, f"largest the window allows within {cap} for H0"


def _shape(shape, chans) -> tuple[dict, dict]:
    shape = np.asarray(shape, complex)
    return (
        {c: float(v.real) for c, v in zip(chans, shape, strict=True)},
        {c: float(np.degrees(np.angle(v))) for c, v in zip(chans, shape, strict=True)},
    )


def _model_modes(args, tr, chans):
    """The model's linear modes at the channels, or `(None, reason)`."""
    if args.no_model:
        return None, "not asked (--no-model)"
    atm = args.atmosphere or tr.atmosphere
    ctrl = args.controller or tr.controller
    if atm is None or ctrl is None:
        return (
            None,
            "the trace's atmosphere or controller is unknown (give --atmosphere, --controller)",
        )
    if args.modes < 1:
        raise InvalidInput(f"--modes = {args.modes}: must be >= 1")
    from ..analysis._linear import modal_table
    from ..model._presets import paper

    tab = modal_table(paper(atm, ctrl, n_modes=args.modes), channels=tuple(chans))
    return (atm, ctrl, tab), ""


def _refuse_dead(path, where: str, y, chans: list[str], picked: bool) -> None:
    """One line naming the file, where, each dead channel and its rule
    (`dead_channels`), and how to leave them out: ERA does not fail on a dead
    channel, it reports modes bent by it."""
    dead = dead_channels(y, chans)
    if not dead:
        return
    names = {name for name, _ in dead}
    alive = [c for c in chans if c not in names]
    why = "; ".join(f"{name} {rule}" for name, rule in dead)
    if not alive:
        fix = "no channel is left to identify from"
    elif picked:
        fix = f"leave it out of --channels (--channels {','.join(alive)})"
    else:
        fix = (
            "it is one of the default channels (the strain channels present): leave it "
            f"out with --channels {','.join(alive)}"
        )
    raise InvalidInput(f"{path}: {where}: ERA cannot identify from a dead channel ({why}); {fix}")


def _check_span(path, n: int, dt: float, where: str) -> None:
    try:
        check_span(n, dt, where)
    except ValueError as e:
        raise InvalidInput(f"{path}: {e}") from None


def run_era(args: argparse.Namespace) -> int:
    check_outputs({"--json": args.json, "--plot": args.plot}, inputs={"the trace": args.trace})
    path = args.trace
    tr = read_input(path, args)
    chans = _channels(args.channels, tr.channel_names)
    n_rec = tr.t.size
    rec_dt = float(tr.t[-1] - tr.t[0]) / (n_rec - 1) if n_rec > 1 else 1.0
    _check_span(path, n_rec, rec_dt, f"the record (t = {tr.t[0]:g} .. {tr.t[-1]:g} s)")
    _refuse_dead(path, "the record", tr.as_array(chans), chans, args.channels is not None)
    if args.order is not None and args.order < 2:
        raise InvalidInput(f"--order = {args.order}: must be >= 2 (a mode needs two states)")
    if args.max_order < 2:
        raise InvalidInput(f"--max-order = {args.max_order}: must be >= 2")
    if not (np.isfinite(args.max_hankel) and args.max_hankel >= 0):
        raise InvalidInput(f"--max-hankel = {args.max_hankel}: must be >= 0 (0: no cap)")
    strain = [c for c in chans if c.startswith("e_o")] or chans
    try:
        t0, t1, reason = slew_window(
            tr.t,
            tr.as_array(strain),
            tr.channels.get("e_a"),
            t_start=args.t_start,
            t_end=args.t_end,
        )
    except ValueError as e:
        raise InvalidInput(f"{path}: {e}") from None
    where = f"the window [{t0:g}, {t1:g}] s"
    try:
        win = tr.window(t0, t1)
    except ValueError as e:
        raise InvalidInput(f"{path}: {e}") from None
    dt = uniform_dt(win.t, path, steps="the time steps in the window")
    _check_span(path, win.t.size, dt, where)
    y = win.as_array(chans)
    _refuse_dead(path, where, y, chans, args.channels is not None)
    rows, cols, hankel_rule = _hankel(args, *y.shape)
    available, used = win.t.size, min(win.t.size, rows + cols)
    capped = used < available and args.rows is None and args.cols is None
    entries = rows * len(chans) * cols
    # H0, H1, the SVD's factors and its workspace: about five copies of H0.
    check_memory(
        f"{path}: ERA of {win.t.size} samples x {len(chans)} channels ({entries} Hankel entries)",
        5 * 8 * entries + 8 * tr.t.size * (len(tr.channels) + 1),
        max_memory(args),
        "shorten the window (--t-start, --t-end), set --rows/--cols or keep the --max-hankel cap",
    )
    try:
        res = era(y, dt, order=args.order, max_order=args.max_order, rows=rows, cols=cols)
    except ValueError as e:
        raise InvalidInput(
            f"{path}, window [{win.t[0]:g}, {win.t[-1]:g}] s ({win.t.size} samples), "
            f"channels {','.join(chans)}: {e}"
        ) from None
    lines = [
        f"{path}: {tr.atmosphere or 'atmosphere ?'}, {tr.controller or 'controller ?'}",
        f"window: [{win.t[0]:g}, {win.t[-1]:g}] s, {win.t.size} samples at {1 / dt:g} Hz "
        f"({reason})",
        f"channels: {', '.join(chans)}",
        f"order: {res.order} ({res.order_reason}); Hankel {res.rows} block rows x "
        f"{res.cols} columns ({hankel_rule})",
        " mode  frequency_hz  damping_pct    cmi   emac    mpc    msv  structural",
    ]
    rows_out = res.table()
    model, model_note = _model_modes(args, tr, chans)
    shapes = [md.shape for md in res.modes]
    # era's rule for `is_structural`; each row says which parts a noise mode fails.
    span_s = (res.rows + res.cols - 1) * dt
    f_lo, _ = structural_band(res.rows + res.cols, dt)
    for row, md in zip(rows_out, res.modes, strict=True):
        row["shape"], row["shape_phase_deg"] = _shape(md.shape, chans)
        row["noise_reasons"] = noise_reasons(md, span_s, DEFAULT_CMI_THRESHOLD, pair=True)
    model_json = None
    if model is not None:
        atm, ctrl, tab = model
        model_shapes = [[m.shape[c] for c in chans] for m in tab.modes]
        cross = mac_matrix(shapes, model_shapes) if shapes else np.zeros((0, len(tab.modes)))
        for i, row in enumerate(rows_out):
            # A noise mode is never matched to a model mode (its MAC stays in "mac").
            j = int(np.argmax(cross[i])) if cross.shape[1] and row["is_structural"] else None
            row["model_mode"] = None if j is None else j + 1
            row["model_mac"] = None if j is None else float(cross[i, j])
        model_json = {
            "atmosphere": atm,
            "controller": ctrl,
            "n_modes": args.modes,
            "rule": "jslew.modal_table of the preset paper, linearised at rest; shapes at "
            "the channels, C psi, divided by the largest element; a structural ERA mode "
            "is matched to the model mode of largest MAC, a noise mode to none",
            "modes": [
                {
                    "mode": m.mode,
                    "frequency_hz": m.frequency_hz,
                    "damping_pct": m.damping_pct,
                    **dict(zip(("shape", "shape_phase_deg"),
                               _shape([m.shape[c] for c in chans], chans), strict=True)),
                }
                for m in tab.modes
            ],
            "mac": cross.tolist(),
        }  # fmt: skip
    for row in rows_out:
        other = [r for r in row["noise_reasons"] if not r.startswith("CMI")]  # CMI: a column
        lines.append(
            f" {row['mode']:4d}  {row['frequency_hz']:12.4f}  {row['damping_pct']:11.3f}"
            f"  {row['cmi']:5.1f}  {row['emac']:5.3f}  {row['mpc']:5.3f}  {row['msv']:5.3f}  "
            f"{'yes' if row['is_structural'] else 'no'}"
            + (f" ({'; '.join(other)})" if other else "")
            + (
                f"   model mode {row['model_mode']} (MAC {row['model_mac']:.3f})"
                if row.get("model_mode")
                else ""
            )
        )
    reals = [p.eigenvalue.real for p in res.real_poles]
    lines.append(
        " real poles (1/s): " + (", ".join(f"{r:.4g}" for r in reals) if reals else "none")
    )
    lines.append(
        f" structural: CMI >= {DEFAULT_CMI_THRESHOLD:g} %, damping >= 0 and at least "
        f"{MIN_PERIODS:g} periods in the {span_s:g} s used (f >= {f_lo:.3g} Hz); "
        f"{len(res.structural_modes)} of {len(res.modes)} modes"
    )
    if capped:
        lines.append(
            f"note: the Hankel matrix uses the first {used} of the window's {available} "
            f"samples (to {win.t[used - 1]:g} s) so that H0 holds at most "
            f"{args.max_hankel:.3g} entries (--max-hankel; 0 for the {HANKEL_MAX_BYTES / 2**20:g} "
            "MiB cap); resample the record to span more of it"
        )
    if model is not None:
        slow = [m for m in model[2].modes if m.frequency_hz < f_lo]
        if slow:
            lines.append(
                f"note: the {span_s:g} s used hold fewer than {MIN_PERIODS:g} periods of "
                + ", ".join(f"model mode {m.mode} ({m.frequency_hz:.4g} Hz)" for m in slow)
                + f": ERA cannot report {'them' if len(slow) > 1 else 'it'} as structural; "
                "lengthen the window"
            )
    if model is None:
        lines.append(f" model: no comparison ({model_note})")
    else:
        lines.append(
            f" model ({model[0]}, {model[1]}, linear): "
            + ", ".join(f"{m.frequency_hz:.4f} Hz / {m.damping_pct:.2f} %" for m in model[2].modes)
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
                "hankel_rule": hankel_rule,
                "hankel_cap": {
                    "max_entries": float(args.max_hankel),
                    "limited": capped,
                    "samples_available": int(available),
                    "samples_used": int(used),
                },
                "modes": rows_out,
                "structural_rule": {
                    "cmi_min_pct": DEFAULT_CMI_THRESHOLD,
                    "damping_min_pct": GROWTH_DAMPING_PCT,
                    "min_periods": MIN_PERIODS,
                    "span_s": span_s,
                    "min_frequency_hz": f_lo,
                    "rule": f"CMI >= {DEFAULT_CMI_THRESHOLD:g} %, not growing (damping >= "
                    f"{GROWTH_DAMPING_PCT:g} %, round-off), and for a pair at least "
                    f"{MIN_PERIODS:g} damped periods in the span_s seconds of samples the "
                    "Hankel matrices use; a real pole: the first two",
                },
                "real_poles": [
                    {
                        "rate_per_s": float(p.eigenvalue.real),
                        "cmi": float(p.cmi),
                        "msv": float(p.msv),
                        "is_structural": bool(p.is_structural),
                        "noise_reasons": noise_reasons(
                            p, span_s, DEFAULT_CMI_THRESHOLD, pair=False
                        ),
                    }
                    for p in res.real_poles
                ],
                "mac_modes": mac_matrix(shapes).tolist() if shapes else [],
                "model": model_json,
                "model_note": model_note,
            },
        )
    if args.plot:
        orders = _stab_orders(y.shape[1], res.order, args.max_order, res.rows, res.cols)
        stab = stabilisation(y, dt, orders, rows=res.rows, cols=res.cols)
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
            raise InvalidInput(f"--set {item!r}: write NAME=VALUE, e.g. c_s=0.00858")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InvalidInput(f"--set {item!r}: {value!r} is not a number") from None
    return out


def run_table3(args: argparse.Namespace) -> int:
    from ..analysis._parameter_readings import parameter_readings
    from ..analysis._table3 import table3

    check_outputs({"--json": args.json, "--md": args.md})
    if not args.t_end > 0:
        raise InvalidInput(f"--t-end = {args.t_end}: must be > 0")
    if not args.rate > 0:
        raise InvalidInput(f"--rate = {args.rate}: must be > 0")
    if not np.isfinite(args.t_end * args.rate):
        raise InvalidInput(f"--t-end * --rate = {args.t_end * args.rate}: must be finite")
    tab = table3(
        drag=args.drag,
        t_end=args.t_end,
        rate=args.rate,
        parameters=_parse_set(args.set),
        max_memory=max_memory(args),  # refused before any work, one line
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

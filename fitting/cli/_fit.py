"""`jslew fit`: fit C1, C2 and the gear-train damping C_v (or any parameters) to an
air and/or a vacuum trace, and predict the vacuum trace from the air one.

The work is the `fitting` package's; this module only reads the options, prints a
summary and writes the JSON report and the plots (together, atomically). It is
added to the `jslew` command by `fitting.cli._commands`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from jslew import InvalidInput
from jslew.internal import (
    add_mapping_options,
    add_t_zero_option,
    atomic_paths,
    check_distinct_records,
    check_outputs,
    finite_float,
    read_record,
)

from ..optimisation._options import RULES

DEFAULT_FREE = ("C1", "C2", "C_v")


def register(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit C1, C2, C_v (or other parameters) to air and/or vacuum traces",
        description="Fit the free parameters of the preset 'paper' model to measured "
        "traces (MODEL-SPEC section 8) by least squares weighted as the section 9 error "
        "figure, with standard errors, 95 % intervals, correlations and identifiability "
        "warnings. With both an air and a vacuum trace: the joint fit, and a fit on the "
        "air trace alone that predicts the vacuum trace (vacuum_from_air). C1, C2 belong "
        "to the air (0 in vacuum); the other parameters are shared.",
    )
    p.add_argument("--air", metavar="A.csv", help="trace measured in air")
    p.add_argument("--vacuum", metavar="V.csv", help="trace measured in vacuum")
    p.add_argument(
        "--free",
        help="comma-separated free parameters (default C1,C2,C_v; without an air trace, C_v alone)",
    )
    p.add_argument("--json", metavar="FILE", help="write the report as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="plot measured vs fitted, residuals")
    p.add_argument("--controller", choices=("output_feedback", "torque_shaping"),
                   help="override the traces' controller metadata")  # fmt: skip
    p.add_argument("--slew-deg", type=finite_float, help="override the traces' slew_deg metadata")
    p.add_argument("--modes", type=int, default=3, help="number of panel modes n (default 3)")
    p.add_argument("--drag", choices=("full", "reduced"), default="full",
                   help="drag model (default full, MODEL-SPEC section 2)")  # fmt: skip
    p.add_argument("--effect", action="append", default=[], metavar="NAME",
                   help="add a section 7 effect (repeatable), e.g. gear_compliance")  # fmt: skip
    p.add_argument("--channels", help="comma-separated channels to fit (default: the first "
                   "trace's; every trace must have them)")  # fmt: skip
    p.add_argument("--t-max", type=finite_float, help="fit samples with t <= T only, s "
                   "(on the model's clock: after --t-zero's shift)")  # fmt: skip
    add_t_zero_option(p)
    p.add_argument("--initial", help="starting values, NAME=VALUE,...")
    p.add_argument("--fix", help="fixed parameter values, NAME=VALUE,...")
    p.add_argument("--starts", type=int, default=4, help="multi-start count (default 4)")
    p.add_argument("--solver", default="levenberg_marquardt",
                   choices=("levenberg_marquardt", "gauss_newton", "dogleg", "bfgs"))  # fmt: skip
    p.add_argument("--max-steps", type=int, default=100, help="solver steps per start")
    p.add_argument("--rtol", type=finite_float, default=1e-8, help="ODE relative tolerance")
    p.add_argument("--atol", type=finite_float, default=1e-10, help="ODE absolute tolerance")
    p.add_argument("--max-ode-steps", type=int, default=16384, help="ODE step limit")
    p.add_argument("--profile", action="append", default=[], metavar="NAME",
                   help="also compute the profile likelihood of NAME (repeatable)")  # fmt: skip
    add_mapping_options(p)
    p.set_defaults(func=run)


def _pairs(text: str | None, option: str) -> dict[str, float]:
    out: dict[str, float] = {}
    if not text:
        return out
    for item in text.split(","):
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise InvalidInput(f"--{option}: {item!r} is not NAME=VALUE")
        try:
            number = float(value)
        except ValueError:
            raise InvalidInput(f"--{option}: {name} = {value!r} is not a number") from None
        if not math.isfinite(number):
            raise InvalidInput(f"--{option}: {name} = {value!r} must be finite")
        out[name] = number
    return out


def _names(text: str | None, option: str) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InvalidInput(f"--{option}: give at least one name")
    return names


#: The numeric flags and their rules (the fit options' and the solver's,
#: `fitting.optimisation._options.RULES`), checked before any work so that a refusal
#: names the flag as the user typed it, not the option it becomes.
_FLAGS = {
    "--modes": ("modes", RULES["max_steps"]),
    "--starts": ("starts", RULES["max_steps"]),
    "--max-steps": ("max_steps", RULES["max_steps"]),
    "--rtol": ("rtol", RULES["rtol"]),
    "--atol": ("atol", RULES["atol"]),
    "--max-ode-steps": ("max_ode_steps", RULES["max_steps"]),
}


def run(args: argparse.Namespace) -> int:
    import fitting
    import jslew

    from ..problem._problem import AIR_PARAMETERS
    from ..reports._report import plot_fit, plot_profile, write_report

    if not args.air and not args.vacuum:
        raise InvalidInput("give --air A.csv, --vacuum V.csv, or both")
    outputs = {"--json": args.json, "--plot": args.plot}
    for name in args.profile:
        outputs[f"--plot (profile of {name})"] = _profile_plot(args.plot, name)
    check_outputs(outputs, inputs={"--air": args.air, "--vacuum": args.vacuum})
    for flag, (field, rule) in _FLAGS.items():
        broken = rule(getattr(args, field))
        if broken:
            raise InvalidInput(f"{flag} = {getattr(args, field)!r}: {broken}")
    notes: list[str] = []
    experiments = []
    controllers = {}
    records, clock = {}, {}
    for atm, path in (("air", args.air), ("vacuum", args.vacuum)):
        if not path:
            continue
        trace, shift = read_record(path, args, controller=args.controller, slew_deg=args.slew_deg)
        if trace.atmosphere not in (None, atm):
            raise InvalidInput(
                f"{path}: its header says atmosphere: {trace.atmosphere}, but it is given as "
                f"--{atm}; pass it as --{trace.atmosphere} (or correct its header)"
            )
        records[f"--{atm}"] = (path, trace)
        clock[atm] = {"file": path, **shift.to_dict()}
        if shift.shifted:
            notes.append(f"{path}: {shift.rule}")
        controllers[path] = trace.controller
        experiments.append(fitting.Experiment(trace, atmosphere=atm, t_max=args.t_max))
    check_distinct_records(records)
    if len(set(controllers.values())) > 1:
        (a, ca), (v, cv) = controllers.items()
        warning = (
            f"{a} was recorded with {ca} and {v} with {cv}: each is fitted with its own "
            "controller, and the vacuum predicted from the air changes controller too "
            "(pass --controller if the headers are wrong)"
        )
        print(f"jslew fit: warning: {warning}", file=sys.stderr)
        notes.append(f"warning: {warning}")

    free = _names(args.free, "free")
    if free is None:
        free = [n for n in DEFAULT_FREE if args.air or n not in AIR_PARAMETERS]
        if not args.air:
            notes.append("no air trace: C1, C2 (the air's) are not fitted; C_v alone is free")
    initial = _pairs(args.initial, "initial")
    unknown = [n for n in initial if n not in free]
    if unknown:
        raise InvalidInput(f"--initial: {', '.join(unknown)} not among the free parameters")
    free_params = [_free_parameter(n, initial.get(n), args.drag) for n in free]
    effects = tuple(jslew.make_effect(name) for name in args.effect)
    problem = fitting.Problem(
        experiments,
        free_params,
        n_modes=args.modes,
        drag=args.drag,
        effects=effects,
        fixed=_pairs(args.fix, "fix"),
        channels=_names(args.channels, "channels"),
        rtol=args.rtol,
        atol=args.atol,
        max_ode_steps=args.max_ode_steps,
    )
    for name in args.profile:
        if name not in problem.names:
            raise InvalidInput(f"--profile {name}: not among the free parameters")
    kwargs = dict(solver=args.solver, starts=args.starts, max_steps=args.max_steps, throw=False)

    result = fitting.fit(problem, **kwargs)
    report = {"jslew_fit": 1, "inputs": {"air": args.air, "vacuum": args.vacuum}}
    report["clock"] = clock  # each record's clock against the model's (--t-zero)
    report["problem"] = problem.describe()
    report.update(_fit_section(result))
    failures = [] if result.converged else [f"the fit did not converge ({result.status})"]

    extrapolation = None
    if args.air and args.vacuum:
        extrapolation = fitting.air_to_vacuum(problem, **kwargs)
        section = extrapolation.to_dict()
        if not extrapolation.converged:
            section = _failed(section, extrapolation.fit)
            failures.append(f"the air-only fit did not converge ({extrapolation.fit.status})")
        report["vacuum_from_air"] = section

    profiles = {}
    if result.converged:
        for name in args.profile:
            profiles[name] = fitting.profile(result, name)
        if profiles:
            report["profiles"] = {n: p.to_dict() for n, p in profiles.items()}
    report["notes"] = notes

    _print(result, extrapolation, profiles, notes)
    plots = bool(args.plot and result.converged)
    files = [args.json] if args.json else []
    if plots:
        files += [args.plot, *(_profile_plot(args.plot, name) for name in profiles)]
    with atomic_paths(files) as tmp:  # the report and its plots land together
        if args.json:
            write_report(tmp.pop(0), report)
        if plots:
            plot_fit(result, tmp.pop(0), extrapolation=extrapolation if extrapolation else None)
            for prof in profiles.values():
                plot_profile(prof, tmp.pop(0))
    if failures:  # a fit, not the input, failed: written up first, then refused by kind
        message = "; ".join(failures) + (f" (report: {args.json})" if args.json else "")
        raise fitting.FitError(message)
    return 0


def _profile_plot(plot: str | None, name: str) -> str | None:
    """The file of `name`'s profile plot beside `--plot`: `STEM.profile-NAME.EXT`."""
    if plot is None:
        return None
    stem, ext = os.path.splitext(plot)
    return f"{stem}.profile-{name.replace('/', '_')}{ext or '.png'}"


def _free_parameter(name: str, initial: float | None, drag: str):
    """`name` as the fit frees it: `C1`, `C2`, `C_v` in the close-the-loop baseline's
    coordinates (`fitting.problem._baseline.baseline_parameters`: signed `C2`, `C_v`,
    whose truth may be 0, where a log coordinate runs off towards 0 and never converges:
    the bundled example's air-only fit did), the others with the library's default
    transform."""
    import dataclasses

    import fitting

    from ..problem._baseline import baseline_parameters

    baseline = {p.name: p for p in baseline_parameters(drag)}
    if name in baseline:
        p = baseline[name]
        return dataclasses.replace(p, initial=p.initial if initial is None else initial)
    return fitting.FreeParameter(name, initial=initial)


def _fit_section(result) -> dict:
    d = result.to_dict()
    section = {
        "converged": d["converged"],
        "status": d["status"],
        "params": d["params"],
        "stderr": d["stderr"],
        "intervals_95": d["intervals_95"],
        "correlations": d["correlations"],
        "error": d["error"],
        "error_before": d["error_before"],
        "channel_errors": {e["atmosphere"]: e["channel_errors"] for e in d["experiments"]},
        "warnings": d["warnings"],
        "solver": {
            "name": d["solver"],
            "iterations": d["iterations"],
            "starts": d["starts"],
        },
        "statistics": {
            "cost": d["cost"],
            "residual_variance": d["residual_variance"],
            "dof": d["dof"],
            "n_obs": d["n_obs"],
            "coordinates": d["coordinates"],
            "identifiability": d["identifiability"],
        },
        "method": d["method"],
    }
    return section if result.converged else _failed(section, result)


def _failed(section: dict, result) -> dict:
    """A failed fit is no result: its numbers move to `last_iterate`."""
    out = dict(section)
    out["last_iterate"] = {"params": out.get("params"), "error": out.get("error")}
    for key in ("params", "stderr", "intervals_95", "error", "correlations"):
        if key in out:
            out[key] = None
    out["converged"] = False
    return out


def _print(result, extrapolation, profiles, notes) -> None:
    print("joint fit:" if extrapolation is not None else "fit:")
    print(result.summary())
    for e in result.experiments:
        errs = ", ".join(f"{c} {v:.4g}" for c, v in e.channel_errors.items())
        print(f"  {e.experiment.label}: error {e.error:.4g} ({errs})")
    if extrapolation is not None:
        x = extrapolation
        print("vacuum from air (fit on air only):")
        print("\n".join("  " + line for line in x.fit.summary().splitlines()))
        print(
            f"  predicted vacuum error {x.error:.4g} +- {x.error_stderr:.2g}"
            + (f" (literal preset: {x.preset_error:.4g})" if x.preset_error is not None else "")
        )
    for name, prof in profiles.items():
        lo, hi = (f"{x:.5g}" if x is not None else "(beyond the grid)" for x in prof.interval)
        print(f"profile {name}: 95 % interval {lo} .. {hi} (delta chi^2 = 3.84)")
    for n in notes:
        print(f"note: {n}")

"""The close-the-loop report: `report.json`, `report.md` and plots, written into the
report folder whole or not at all (each file to a temporary name beside it; all are
renamed into place once every one is written). The folder's other files are kept."""

from __future__ import annotations

import math
import os

from jslew.internal import atomic_paths, check_folder_target, save_figure, write_text

from ..loop._loop import LoopResult
from ..optimisation._result import _clean
from ._report import clock_lines, plot_fit, write_report

LOOP_FILES = ("report.json", "report.md", "fit_before.png", "fit_after.png", "candidates.png")
"""The files `write_loop_report` writes into its folder, and nothing else."""

METHOD = {
    "error_before": "MODEL-SPEC section 9 error of the baseline fit (C1, C2, C_v free, no "
    "effect) over every fitted channel of every given trace",
    "error_after": "the same error of the final fit, with the selected effects and their "
    "parameters free",
    "candidates.score": "score (Lagrange-multiplier) statistic at the effect's null, baseline "
    "parameters projected out, from the model's forward-mode Jacobian (no refit)",
    "candidates.p_value": "chi-square (chi-bar-square for one-sided parameters) tail of the "
    "score statistic; compare with alpha / number of candidates",
    "candidates.error_if_added": "error of the refit with the effect's parameters free where "
    "refitted (error_if_added_method says which), else predicted from the score's one-step "
    "Gauss-Newton estimate",
    "noise_floor": "error a perfect model would have against these data: per channel the "
    "noise variance of the final residual's noise model (an AR(1) spectrum fitted to its "
    "periodogram's band medians and refined by Whittle's likelihood, plus mains-hum lines), "
    "over var(y)",
    "verdict": "explained only where the final error is within 1.5x the noise floor and every "
    "channel's residual, prewhitened by its noise model, passes the Ljung-Box test (1 %, "
    "Bonferroni over channels); where only the whiteness fails, the same estimate with 2 more "
    "modes is tried (model order); otherwise unexplained, with the residual's signature",
    "aliases": "candidate sets whose BICs (one effective sample size) differ by less than 10, "
    "each swapped into the final joint fit (one lower there by 2 or more replaced the pick: "
    "see elimination)",
    "selected_details": "each selected effect's parameters at the final joint fit: estimate, "
    "standard error and 95 % interval (transform-mapped) in physical units",
    "vacuum_from_air": "air traces fitted alone (vacuum held out), vacuum traces predicted "
    "and scored with the section 9 error; before: baseline model, after: selected effects",
    "unestablished": "each candidate the score test ranked first in some round that no "
    "round chose and no alias set holds, with why it was not established",
    "model": "the final fit's configuration: its model order (n_modes, grown by the loop "
    "where selected), the effects with their free parameters at the final estimates, and "
    "each free parameter's transform and starting value (free[].initial)",
}


def loop_report(res: LoopResult) -> dict:
    """The JSON report (the contract: `error_before`, `error_after`, `selected_effects`,
    `params_before`, `params_after`, `candidates`, `vacuum_from_air`)."""
    first = res.rounds[0]
    rounds = []
    for r in res.rounds:
        rounds.append(
            {
                "round": r.index + 1,
                "effects_in_model": list(r.effects),
                "error": r.base.error,
                "diagnostics": list(r.diagnostics),
                "candidates": [_candidate(c) for c in r.candidates],
                "chosen": r.chosen,
                "reasons": list(r.reasons),
            }
        )
    return _clean(
        {
            "error_before": res.baseline.error,
            "error_after": res.final.error,
            "selected_effects": list(res.selected),
            "params_before": dict(res.baseline.values),
            "params_after": dict(res.final.values),
            "stderr_before": dict(res.baseline.stderr),
            "stderr_after": dict(res.final.stderr),
            "candidates": [_candidate(c) for c in first.candidates],
            "vacuum_from_air": res.vacuum_from_air,
            "noise_floor": res.noise_floor,
            "explained": res.explained,
            "verdict": res.verdict,
            "rounds": rounds,
            "converged": res.final.converged,
            "warnings": [*res.warnings, *res.final.warnings],
            "timings_s": dict(res.timings),
            "model": res.problem_config,
            "method": METHOD,
            "verdict_label": res.verdict_label,
            "white": res.white,
            "whiteness": [
                {"trace": lab, "channel": c, "ljung_box_q": q, "p_value": p}
                for lab, c, q, p in res.whiteness
            ],
            "signature": res.signature,
            "best_imitation": res.best_imitation,
            "model_order": res.model_order,
            "aliases": [a.to_dict() for a in res.aliases],
            "elimination": list(res.elimination),
            "unestablished": list(res.unestablished),
            "noise": dict(res.noise),
            "selected_details": selected_details(res),
        }
    )


def selected_details(res: LoopResult) -> list[dict]:
    """Each selected effect with its parameters' estimates, standard errors and 95 %
    intervals in physical units (`unit`)."""
    out = []
    for name in res.selected:
        params = []
        for p in res.effect_parameters.get(name, ()):
            lo, hi = res.final.intervals.get(p, (None, None))
            params.append(
                {
                    "parameter": p,
                    "unit": unit(p),
                    "estimate": res.final.values.get(p),
                    "stderr": res.final.stderr.get(p),
                    "interval_95": [lo, hi],
                }
            )
        out.append({"effect": name, "parameters": params})
    return out


#: Physical units of the parameters a loop may fit (MODEL-SPEC sections 6, 7, 7a).
UNITS = {
    "C1": "N s^2/m^3 per m",
    "C2": "N s^2/m^3 per m",
    "C_v": "N m s/rad (motor side)",
    "1/k_g": "rad/(N m)",
    "c_g": "N m s/rad",
    "b": "rad",
    "T_c": "N m",
    "e_0": "V",
    "mu_a": "kg/m",
    "L_a": "H",
    "kappa": "1",
    "EI": "N m^2",
    "rho": "kg/m",
    "I_m": "kg m^2",
    "c_p": "V/rad",
    "c_s": "V per unit strain",
    "k_p": "1",
    "k_1": "1",
    "k_2": "1",
    "k_3": "1",
    "a": "1/s",
    "delay": "s",
    "slew_deg": "deg",
    "point_mass": "kg",
    "m": "kg",
    "x_m": "m",
    "k_r": "N m/rad",
    "x_r": "m",
}


def unit(name: str) -> str:
    """`name`'s physical unit (`UNITS`; a sensor offset is in V, a scale factor is
    dimensionless), or `""` where the table does not say."""
    if name.startswith("offset_"):
        return "V"
    if name.startswith(("s_", "scale_")):
        return "1"
    return UNITS.get(name, "")


def _candidate(c) -> dict:
    return {
        "effect": c.effect,
        "score": c.score,
        "p_value": c.p_value,
        "dof": c.dof,
        "error_if_added": c.error_if_added,
        "error_if_added_method": c.error_if_added_method,
        "one_step_estimate": c.direction,
        "identifiable": c.identifiable,
        "decision": c.decision,
        "params_if_added": dict(c.refit.values) if c.refit is not None else None,
    }


def _model_line(model: dict | None) -> list[str]:
    """The final model and the solver every simulation of the loop ran with."""
    if not model:
        return []
    return [
        f"- model: {model['n_modes']} modes, {model['drag']} drag, channels "
        f"{', '.join(model['channels'])}; every simulation by {model['ode_solver']} at rtol "
        f"{model['rtol']:g}, atol {model['atol']:g}"
    ]


def report_markdown(rep: dict) -> str:
    lines = [
        "# jslew closeloop report",
        "",
        f"**Verdict:** {rep['verdict']}",
        "",
        *[f"**Warning:** {w}\n" for w in rep.get("warnings") or ()],
        f"- error before: {rep['error_before']:.4g} ({METHOD['error_before']})",
        f"- error after: {rep['error_after']:.4g} ({METHOD['error_after']})",
        f"- noise floor: {rep['noise_floor']:.4g} ({METHOD['noise_floor']})",
        *_model_line(rep.get("model")),
        *clock_lines(rep.get("clock")),
        f"- selected effects: {', '.join(rep['selected_effects']) or 'none'}",
    ]
    for d in rep.get("selected_details") or []:
        for p in d["parameters"]:
            lo, hi = p["interval_95"]
            lines.append(
                f"  - {d['effect']}: {p['parameter']} = {_pm(p['estimate'], p['stderr'])} "
                f"{p['unit']} (95 %: {_f(lo)} .. {_f(hi)})"
            )
    sig = rep.get("signature")
    if sig:
        lines.append(f"- residual signature: {sig['words']}")
    if rep.get("best_imitation"):
        b = rep["best_imitation"]
        lines.append(
            f"- best imitation (not a finding): {', '.join(b['effects'])}, error "
            f"{b['error_before']:.4g} -> {b['error_after']:.4g}"
        )
    if rep.get("model_order"):
        m = rep["model_order"]
        lines.append(
            f"- model order: the final estimate with {m['n_modes']} modes: error "
            f"{m['error']:.4g} (its noise floor {m['noise_floor']:.4g}), "
            f"{'white' if m['white'] else 'not white'}"
        )
    failing = [w for w in rep.get("whiteness") or [] if w["p_value"] is not None]
    if failing:
        worst = min(failing, key=lambda w: w["p_value"])
        lines.append(
            f"- whiteness (prewhitened residual, Ljung-Box): "
            f"{'passes' if rep.get('white') else 'fails'}; lowest p = "
            f"{worst['p_value']:.2g} ({worst['trace']} {worst['channel']})"
        )
    if rep.get("aliases"):
        lines += ["", "## Aliases (candidate sets the data do not tell apart)", ""]
        for a in rep["aliases"]:
            lines.append(
                f"- {' + '.join(a['chosen'])} or {' + '.join(a['alternative'])}: {a['evidence']}"
            )
            lines += [f"  - to separate them: {x}" for x in a["separation"]]
    if rep.get("elimination"):
        lines += ["", "## Re-tests of earlier picks (backward elimination)", ""]
        lines += [f"- {x}" for x in rep["elimination"]]
    if rep.get("unestablished"):
        lines += ["", "## Ranked first, never established", ""]
        lines += [f"- {x}" for x in rep["unestablished"]]
    vfa = rep.get("vacuum_from_air")
    if vfa:
        lines.append(
            f"- vacuum predicted from air: error {_f(vfa['error_before'])} (baseline) -> "
            f"{_f(vfa['error_after'])} (selected effects) ({METHOD['vacuum_from_air']})"
        )
    lines += ["", "## Parameters", "", "| parameter | before | after |", "| --- | --- | --- |"]
    names = list(dict.fromkeys([*rep["params_before"], *rep["params_after"]]))
    for n in names:
        b, a = rep["params_before"].get(n), rep["params_after"].get(n)
        sb, sa = rep["stderr_before"].get(n), rep["stderr_after"].get(n)
        lines.append(f"| {n} | {_pm(b, sb)} | {_pm(a, sa)} |")
    lines.append("")
    lines.append(
        "± one standard error from the Gauss-Newton covariance scaled by the residual variance."
    )
    for r in rep["rounds"]:
        lines += [
            "",
            f"## Round {r['round']} (model effects: "
            f"{', '.join(r['effects_in_model']) or 'none'}; error {r['error']:.4g})",
            "",
        ]
        lines += [f"- {s}" for s in r["diagnostics"]]
        lines += [
            "",
            "| candidate | score | p | error if added | how | decision |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for c in r["candidates"]:
            lines.append(
                f"| {c['effect']} | {_f(c['score'], '.3g')} | {_f(c['p_value'], '.2g')} | "
                f"{_f(c['error_if_added'])} | {c['error_if_added_method']} | {c['decision']} |"
            )
        lines += ["", *[f"**{x}**" for x in r["reasons"]]]
    lines += ["", "## How each number was obtained", ""]
    lines += [f"- `{k}`: {v}" for k, v in METHOD.items()]
    return "\n".join(lines) + "\n"


def _f(x, spec: str = ".4g") -> str:
    """`x` formatted, or `n/a` for a number that does not exist (an untested candidate's
    score, a refit that did not converge)."""
    return "n/a" if x is None else format(x, spec)


def _pm(v, s) -> str:
    if v is None:
        return "-"
    return f"{v:.4g}" + (f" ± {s:.2g}" if s is not None else "")


def plot_candidates(rep: dict, path: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # Candidates without a score test (the model order, an untestable one) have no bar.
    cands = [c for c in rep["candidates"] if c["score"] is not None and math.isfinite(c["score"])]
    fig = Figure(figsize=(7, 0.5 * len(cands) + 1.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    scores = [max(c["score"], 1e-3) for c in cands]
    ax.barh([c["effect"] for c in cands][::-1], scores[::-1], color="tab:blue")
    ax.set_xscale("log")
    ax.set_xlabel("score statistic at the null (round 1; higher: more evidence)")
    ax.set_title("candidate effects, ranked by the score test")
    fig.tight_layout()
    save_figure(fig, path, dpi=110, bbox_inches=None)


def write_loop_report(
    res: LoopResult, out_dir: str | os.PathLike, *, clock: dict | None = None
) -> dict:
    """Write [`LOOP_FILES`][] (`report.json`, `report.md`, `fit_before.png`,
    `fit_after.png`, `candidates.png`) into `out_dir`, whole or not at all.

    `clock`: each record's clock against the model's (`jslew closeloop --t-zero`),
    kept as the report's `clock` section.

    `out_dir` is made if missing (with its parents); in an existing folder only
    these five files are replaced, everything else is left as it was.

    **Raises:**

    `ValueError` before anything is written if `out_dir` is a file, is not
    writable or cannot be made, or holds a folder under one of the five names;
    `OSError` (naming the file) if a write fails, leaving the old files.
    """
    out_dir = os.fspath(out_dir)
    check_folder_target(out_dir, LOOP_FILES)
    rep = loop_report(res)
    if clock is not None:
        rep["clock"] = clock
    with atomic_paths([os.path.join(out_dir, n) for n in LOOP_FILES]) as tmp:
        out = dict(zip(LOOP_FILES, tmp, strict=True))
        write_report(out["report.json"], rep)
        write_text(out["report.md"], report_markdown(rep))
        plot_fit(res.baseline, out["fit_before.png"])
        plot_fit(res.final, out["fit_after.png"])
        plot_candidates(rep, out["candidates.png"])
    return rep


__all__ = ["LOOP_FILES", "loop_report", "report_markdown", "write_loop_report"]

"""Benchmark: what passing over smooth candidates (`fitting.loop.RefitPolicy.smooth_share`)
skips, and whether a skipped refit could have mattered.

    python benchmarks/pass_over.py [--realistic NAME ...] [--seed 1]
        [--family NAME ...] [--controllers C ...] [--example] [--json out.jsonl]

Each case is looped with the rule off (`smooth_share = 0`: every significant smooth
candidate refitted, as before the rule), one refit worker, and the rule is then
applied to the rounds' reports: in each round the refits in the loop's order (by the
score's predicted error), and a smooth candidate (no secant: not friction, the dead
zone or the gap) whose predicted drop of the sum of squares is under `--share` of the
best kept refit's drop so far would be passed over. For each such candidate it prints
the predicted share, the share its refit actually reached (the understatement is
their ratio), the refit's seconds (what the rule saves), and whether it was the
round's pick or an alias of it (which the rule must never skip). Cases: the realistic
family's (`benchmarks/realistic.py`, `--realistic`, on `--seed`), `tests/test_loop.py`'s
family under each controller (`--family`, `--controllers`) and the bundled example
(`--example`, the CLI's defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fitting.loop._loop as loop_module  # noqa: E402
import jslew  # noqa: E402

#: The candidates the rule never passes over: those with a secant (a non-smooth null),
#: as the loop's own library defines them.
SECANT = {s.name for s in loop_module.candidate_specs(("e_p",), "full") if s.secant} | {
    loop_module.BACKLASH.name
}


def would_skip(res, share: float) -> list[dict]:
    """The rule applied to `res`'s rounds (looped with it off): the refits it would pass
    over, each with its predicted and actual share of the best kept refit's drop."""
    out = []
    for r in res.rounds:
        e0 = r.base.error
        s2 = e0**2 / max(1, r.base.n_obs - len(r.base.names))
        cands = [c for c in r.candidates if c.effect != "n_modes" and not math.isnan(c.score)]
        pred = {c.effect: math.sqrt(max(e0**2 - c.score * s2, 0.0)) for c in cands}
        best_err, best_drop = math.inf, 0.0
        for c in sorted((c for c in cands if c.refit is not None), key=lambda c: pred[c.effect]):
            drop_pred = e0**2 - pred[c.effect] ** 2
            kept = c.decision.startswith("keep")
            if c.effect not in SECANT and drop_pred < share * best_drop:
                actual = (e0**2 - c.refit.cost) / best_drop if c.refit.converged else math.nan
                out.append(
                    dict(
                        round=r.index + 1,
                        candidate=c.effect,
                        predicted_share=drop_pred / best_drop,
                        actual_share=actual,
                        seconds=c.seconds,
                        converged=bool(c.refit.converged),
                        pick_or_alias=r.chosen == c.effect
                        or any(f"{c.effect} is an alias of" in x for x in r.reasons),
                    )
                )
            if kept and c.refit.error < best_err:
                best_err, best_drop = c.refit.error, e0**2 - c.refit.cost
    return out


def run(kind: str, name: str, seed: int):
    if kind == "realistic":
        from benchmarks.realistic import CASES, loop

        case = CASES[name]
        traces, _ = case.traces(seed=seed)
        return loop(case, traces)
    if kind == "example":
        from jslew.cli._main import main as cli

        got = {}
        original = loop_module.close_loop

        def capture(*args, **kw):
            got["res"] = original(*args, **kw)
            return got["res"]

        loop_module.close_loop = capture
        try:
            cli(["closeloop", "--example", "--quiet", "--out", tempfile.mkdtemp() + "/rep"])
        finally:
            loop_module.close_loop = original
        return got["res"]
    from tests import test_loop

    effect = None if name == "control" else name
    effects = [jslew.make_effect(effect, **test_loop.CASES[effect])] if effect else []
    traces, _ = test_loop.lab(effects, controller=kind, **test_loop.DATA.get(name, {}))
    return test_loop.loop(traces)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--realistic", nargs="*", default=[])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--family", nargs="*", default=[])
    ap.add_argument("--controllers", nargs="*", default=["output_feedback"])
    ap.add_argument("--example", action="store_true")
    ap.add_argument("--share", type=float, default=loop_module.DEFAULT_POLICY.smooth_share)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    # The rule off: every refit, to judge it (`close_loop` reads the module's default
    # policy where it is given none, as `tests.test_loop.loop` gives it).
    loop_module.DEFAULT_POLICY = dataclasses.replace(loop_module.DEFAULT_POLICY, smooth_share=0.0)
    loop_module.default_workers = lambda: 1
    jobs = [("realistic", n) for n in args.realistic]
    jobs += [(c, n) for c in args.controllers for n in args.family]
    jobs += [("example", "example")] if args.example else []
    worst, saved, total = 0.0, 0.0, 0.0
    for kind, name in jobs:
        t0 = time.perf_counter()
        res = run(kind, name, args.seed)
        wall = time.perf_counter() - t0
        skips = would_skip(res, args.share)
        row = dict(kind=kind, case=name, seed=args.seed, wall_s=wall, skips=skips)
        total += wall
        saved += sum(s["seconds"] for s in skips)
        ratios = [s["actual_share"] / s["predicted_share"] for s in skips if s["converged"]]
        worst = max([worst, *ratios])
        bad = [s["candidate"] for s in skips if s["pick_or_alias"]]
        print(
            f"{kind} {name}: {wall:.0f} s; would pass over "
            + (
                ", ".join(
                    f"{s['candidate']} (r{s['round']}: predicted {s['predicted_share']:.3f}, "
                    f"refit {s['actual_share']:.3f}, {s['seconds']:.0f} s)"
                    for s in skips
                )
                or "nothing"
            )
            + (f"; A PICK OR ALIAS: {bad}" if bad else ""),
            flush=True,
        )
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(row) + "\n")
    print(
        f"share {args.share:g}: would save {saved:.0f} s of {total:.0f} s; the largest "
        f"understatement (refit / predicted share) {worst:.2f}x"
    )


if __name__ == "__main__":
    main()

"""Benchmark: a round's run-ahead (`fitting.loop._ahead.RunAhead`) beside the one it
replaced (`HeldAhead` below: at most `workers` results waiting to be taken, every
started refit run to its end), in the same process, on one random-lab case.

The loop's decisions and results do not depend on how the refits are dealt to threads
(each refit is a pure function of the round's state): the script checks that both runs
select the same effects with the same errors, and times each round's refits
(`LoopResult.timings`). Order: a warm-up of one round (the programs of the baseline
and of round 1's refits compile there), then `RunAhead`, then `HeldAhead`: a program
first needed in round 2 compiles in `RunAhead`'s run, so its times hold that and the
comparison does not favour it.

    python benchmarks/run_ahead.py [--seed 511] [--rounds 2] [--workers N]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fitting.loop._loop as loop_module  # noqa: E402
from benchmarks import random_lab  # noqa: E402
from fitting import close_loop  # noqa: E402
from fitting.loop._ahead import RunAhead, default_workers  # noqa: E402


class HeldAhead:
    """The run-ahead before `wanted` and `stopped` (7e42448): at most `workers`
    started results waiting to be taken (a long refit holds the other threads idle once
    one result waits), and a refit started and then skipped runs to its end (its
    retries too) before the round ends."""

    def __init__(self, job, names, workers, wanted=None):
        self._job = job
        self._queue = list(names)
        self._workers = int(workers)
        self._started = {}
        self._pool = (
            concurrent.futures.ThreadPoolExecutor(self._workers) if self._workers > 1 else None
        )
        self._fill()

    def _timed(self, name):
        t0 = time.perf_counter()
        out = self._job(name, lambda: False)
        return out, time.perf_counter() - t0

    def _fill(self):
        if self._pool is None:
            return
        while self._queue and len(self._started) < self._workers:
            name = self._queue.pop(0)
            self._started[name] = self._pool.submit(self._timed, name)

    def take(self, name):
        future = self._started.pop(name, None)
        if future is None:
            if name in self._queue:
                self._queue.remove(name)
            out = self._timed(name)
        else:
            self._fill()
            out = future.result()
        self._fill()
        return out

    def skip(self, name):
        if name in self._queue:
            self._queue.remove(name)
        self._started.pop(name, None)
        self._fill()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def run(traces, rounds, workers, ahead_class):
    loop_module.RunAhead = ahead_class
    try:
        t0 = time.perf_counter()
        res = close_loop(traces, max_rounds=rounds, workers=workers)
        return res, time.perf_counter() - t0
    finally:
        loop_module.RunAhead = RunAhead


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=511)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    workers = args.workers or default_workers()
    case = random_lab.draw_case(args.seed)
    data = random_lab.lab(case)
    print(f"seed {args.seed}: {case.describe()}; present {', '.join(data.present)}")
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {workers} workers")
    _, warm = run(data.traces, 1, workers, RunAhead)
    print(f"warm-up (one round, compiles): {warm:.0f} s")
    got = {}
    for label, cls in (("RunAhead", RunAhead), ("HeldAhead", HeldAhead)):
        res, wall = run(data.traces, args.rounds, workers, cls)
        got[label] = res
        refits = {k: v for k, v in res.timings.items() if k.endswith("refits")}
        line = ", ".join(f"{k} {v:.0f} s" for k, v in refits.items())
        print(
            f"{label}: loop {wall:.0f} s; {line}; selected {', '.join(res.selected)}; "
            f"error {res.final.error:.6g}"
        )
    a, b = got["RunAhead"], got["HeldAhead"]
    same = a.selected == b.selected and a.final.error == b.final.error
    print(f"same selection and final error: {same}")
    for ra, rb in zip(a.rounds, b.rounds, strict=True):
        for ca, cb in zip(ra.candidates, rb.candidates, strict=True):
            if (ca.effect, ca.error_if_added, ca.decision) != (
                cb.effect,
                cb.error_if_added,
                cb.decision,
            ):
                print(
                    f"  round {ra.index + 1} {ca.effect}: differs "
                    f"({ca.decision[:60]} | {cb.decision[:60]})"
                )


if __name__ == "__main__":
    main()

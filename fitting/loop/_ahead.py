"""A round's refits run ahead on threads, decided in order.

The loop refits a round's candidates in a fixed order and decides, before each, whether
it is still worth refitting (a kept refit that left only noise passes the rest over).
Each refit is a pure function of the round's state (the current fit, the candidate, its
score), so it may run before that decision: `RunAhead` keeps `workers` of them running
at once on threads (JAX runs compiled programs outside the GIL), whatever results wait
to be taken (a long refit does not hold the other threads idle), and hands out their
results in the loop's order. The decisions and the results are those of refitting one
by one. Work that a decision will drop is not spent where it can be known (`wanted`,
read with the decisions so far each time the work is dealt out): such a job is not
started, and one already running is told to stop (`stopped`) and ends at its next step
(a refit at its next start); should it be taken after all, it runs again then. A
skipped job is told to stop too, so a round's end waits at most one step of it. With
one worker nothing runs ahead: each job runs when it is taken.
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
import time
from collections.abc import Callable, Sequence


def default_workers() -> int:
    """The CPUs this process may run on (`os.sched_getaffinity` where the platform has
    it), at most 4: past that a round rarely has more refits worth running ahead."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        n = os.cpu_count() or 1
    return max(1, min(4, n))


class Skipped(Exception):
    """Raised by a job that reads `stopped()` true: its result would be dropped."""


class RunAhead:
    """`job(name, stopped)` for each of `names`, in order, `workers` at once
    (`stopped()`: whether the job has been told to stop; a job of several steps checks
    it between them and raises `Skipped`).

    - `wanted(name)` (optional): read in the caller's thread whenever work is dealt
      out; a name it says no to is not started (it stays queued) and, running, is told
      to stop. It must be a prediction of `skip`, never a decision: a job taken after
      all runs then (again, if it was stopped).
    - `take(name)`: `(job's result, its seconds)`, waiting for it (or running it now,
      if it has not started or was stopped).
    - `skip(name)`: it will not be taken (not started: it never is; started: it is
      told to stop and its result is dropped).
    - `close()`: tells whatever still runs to stop and waits for it (at most its
      current step).
    """

    def __init__(
        self,
        job: Callable[[str, Callable[[], bool]], object],
        names: Sequence[str],
        workers: int,
        wanted: Callable[[str], bool] | None = None,
    ):
        self._job = job
        self._queue = list(names)
        self._workers = int(workers)
        self._wanted = wanted if wanted is not None else (lambda name: True)
        self._started: dict[str, concurrent.futures.Future] = {}
        self._stops: dict[str, threading.Event] = {}
        self._submitted: list[concurrent.futures.Future] = []
        self._pool = (
            concurrent.futures.ThreadPoolExecutor(self._workers) if self._workers > 1 else None
        )
        self._fill()

    def _timed(self, name: str, stop: threading.Event):
        t0 = time.perf_counter()
        out = self._job(name, stop.is_set)
        return out, time.perf_counter() - t0

    def _fill(self) -> None:
        """Deal out the work: stop running jobs no longer wanted, then start wanted
        queued ones, in order, while fewer than `workers` run."""
        if self._pool is None:
            return
        for name, future in self._started.items():
            if not future.done() and not self._wanted(name):
                self._stops[name].set()
        self._submitted = [f for f in self._submitted if not f.done()]  # stopped ones too
        running = len(self._submitted)
        for name in list(self._queue):
            if running >= self._workers:
                break
            if not self._wanted(name):
                continue  # certain to be passed over now: not started
            self._queue.remove(name)
            self._stops[name] = threading.Event()
            self._started[name] = self._pool.submit(self._timed, name, self._stops[name])
            self._submitted.append(self._started[name])
            running += 1

    def take(self, name: str):
        future = self._started.pop(name, None)
        out = None
        if future is not None:
            self._fill()
            while not future.done():  # deal out the work again as each job ends
                concurrent.futures.wait(
                    self._submitted, return_when=concurrent.futures.FIRST_COMPLETED
                )
                self._fill()
            try:
                out = future.result()
            except Skipped:  # stopped as unwanted, and taken after all: run it now
                out = None
        if out is None:
            if name in self._queue:
                self._queue.remove(name)
            out = self._timed(name, threading.Event())
        self._fill()
        return out

    def skip(self, name: str) -> None:
        if name in self._queue:
            self._queue.remove(name)
        if self._started.pop(name, None) is not None:
            self._stops[name].set()
        self._fill()

    def close(self) -> None:
        for stop in self._stops.values():
            stop.set()  # nothing is taken after close: whatever still runs is dropped
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

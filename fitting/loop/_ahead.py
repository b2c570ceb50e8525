"""A round's refits run ahead on threads, decided in order.

The loop refits a round's candidates in a fixed order and decides, before each, whether
it is still worth refitting (a kept refit that left only noise passes the rest over).
Each refit is a pure function of the round's state (the current fit, the candidate, its
score), so it may run before that decision: `RunAhead` runs the next `workers` of them
at once on threads (JAX runs compiled programs outside the GIL) and hands out their
results in the loop's order. The decisions and the results are those of refitting one
by one. Work that a decision will drop is not spent where it can be known: a job whose
pass-over is already certain when a thread frees (`wanted`, read with the decisions
so far) is not started then (it runs when taken, if it is); a job started and then
skipped is told so (`stopped`), and ends at its next step (a refit at its next start),
so a round's end waits at most one step of it. With one worker nothing runs ahead:
each job runs when it is taken.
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
    """`job(name, stopped)` for each of `names`, in order, up to `workers` at once
    (`stopped()`: whether the job was skipped after it started; a job of several
    steps checks it between them and may raise `Skipped`).

    - `wanted(name)` (optional): read when a thread frees, in the caller's thread; a
      name it says no to is not started then (it stays queued: a later fill or
      `take` runs it). It must be a prediction of `skip`, never a decision.
    - `take(name)`: `(job's result, its seconds)`, waiting for it (or running it now,
      if it has not started).
    - `skip(name)`: it will not be taken (not started: it never is; started: it is
      told to stop and its result is dropped).
    - `close()`: waits for what is still running (started, then skipped: at most its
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
        self._wanted = wanted
        self._started: dict[str, concurrent.futures.Future] = {}
        self._stops: dict[str, threading.Event] = {}
        self._pool = (
            concurrent.futures.ThreadPoolExecutor(self._workers) if self._workers > 1 else None
        )
        self._fill()

    def _timed(self, name: str):
        stop = self._stops.setdefault(name, threading.Event())
        t0 = time.perf_counter()
        out = self._job(name, stop.is_set)
        return out, time.perf_counter() - t0

    def _fill(self) -> None:
        if self._pool is None:
            return
        for name in list(self._queue):
            if len(self._started) >= self._workers:  # at most `workers` results ahead
                break
            if self._wanted is not None and not self._wanted(name):
                continue  # certain to be passed over now: not started
            self._queue.remove(name)
            self._stops[name] = threading.Event()
            self._started[name] = self._pool.submit(self._timed, name)

    def take(self, name: str):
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

    def skip(self, name: str) -> None:
        if name in self._queue:
            self._queue.remove(name)
        future = self._started.pop(name, None)
        if future is not None:
            self._stops[name].set()
        self._fill()

    def close(self) -> None:
        for stop in self._stops.values():
            stop.set()  # nothing is taken after close: whatever still runs is dropped
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

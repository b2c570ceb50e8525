"""A round's refits run ahead on threads, decided in order.

The loop refits a round's candidates in a fixed order and decides, before each, whether
it is still worth refitting (a kept refit that left only noise passes the rest over).
Each refit is a pure function of the round's state (the current fit, the candidate, its
score), so it may run before that decision: `RunAhead` runs the next `workers` of them
at once on threads (JAX runs compiled programs outside the GIL) and hands out their
results in the loop's order. The decisions and the results are those of refitting one
by one; a refit started and then passed over is waited for at the end of the round and
dropped. With one worker nothing runs ahead: each job runs when it is taken.
"""

from __future__ import annotations

import concurrent.futures
import os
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


class RunAhead:
    """`job(name)` for each of `names`, in order, up to `workers` at once.

    - `take(name)`: `(job's result, its seconds)`, waiting for it (or running it now,
      if it has not started).
    - `skip(name)`: it will not be taken (not started: it never is; started: its result
      is dropped).
    - `close()`: waits for what is still running (started, then skipped).
    """

    def __init__(
        self,
        job: Callable[[str], object],
        names: Sequence[str],
        workers: int,
    ):
        self._job = job
        self._queue = list(names)
        self._workers = int(workers)
        self._started: dict[str, concurrent.futures.Future] = {}
        self._pool = (
            concurrent.futures.ThreadPoolExecutor(self._workers) if self._workers > 1 else None
        )
        self._fill()

    def _timed(self, name: str):
        t0 = time.perf_counter()
        out = self._job(name)
        return out, time.perf_counter() - t0

    def _fill(self) -> None:
        if self._pool is None:
            return
        while self._queue and len(self._started) < self._workers:
            name = self._queue.pop(0)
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
        self._started.pop(name, None)
        self._fill()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

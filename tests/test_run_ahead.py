"""The loop's refits run ahead on threads (`fitting.loop._ahead.RunAhead`): results in
the caller's order whatever order the jobs finish in, at most `workers` at once, a
skipped job never started (or told to stop and its result dropped), a job `wanted`
declines not started ahead (or, running, told to stop) but run when taken, a long job
not holding the other threads idle, and with one worker nothing runs before it is
taken. The loop's own results with several workers are those with one:
`tests/test_example.py` compares the bundled example's, run with the default workers,
against its golden."""

from __future__ import annotations

import threading
import time

import pytest

from fitting.loop._ahead import RunAhead, Skipped, default_workers


class Jobs:
    """Jobs that sleep (later names shorter, so they finish out of order) and record
    how many run at once."""

    def __init__(self):
        self.lock = threading.Lock()
        self.running = 0
        self.most = 0
        self.ran = []

    def __call__(self, name, stopped):
        with self.lock:
            self.running += 1
            self.most = max(self.most, self.running)
            self.ran.append(name)
        time.sleep(0.05 * (6 - int(name[1:])))
        with self.lock:
            self.running -= 1
        return f"result of {name}"


NAMES = [f"j{i}" for i in range(6)]


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_come_in_order_with_at_most_workers_at_once(workers):
    jobs = Jobs()
    ahead = RunAhead(jobs, NAMES, workers)
    try:
        for name in NAMES:
            out, seconds = ahead.take(name)
            assert out == f"result of {name}"
            assert seconds > 0
    finally:
        ahead.close()
    assert sorted(jobs.ran) == NAMES  # each once
    assert jobs.most <= workers
    if workers > 1:
        assert jobs.most == workers  # they did run at once


def test_skipped_jobs_are_not_started_or_their_results_are_dropped():
    jobs = Jobs()
    ahead = RunAhead(jobs, NAMES, 2)
    try:
        assert ahead.take("j0")[0] == "result of j0"  # j1 and j2 have started by now
        ahead.skip("j1")  # started: dropped
        ahead.skip("j4")  # not started: never is
        for name in ("j2", "j3", "j5"):
            assert ahead.take(name)[0] == f"result of {name}"
    finally:
        ahead.close()
    assert "j4" not in jobs.ran


def test_one_worker_runs_each_job_when_it_is_taken():
    jobs = Jobs()
    ahead = RunAhead(jobs, NAMES, 1)
    time.sleep(0.05)
    assert jobs.ran == []  # nothing ahead
    ahead.take("j0")
    ahead.skip("j1")
    assert jobs.ran == ["j0"]
    ahead.close()


def test_an_exception_in_a_job_reaches_the_caller():
    def job(name, stopped):
        if name == "j1":
            raise ValueError("j1 failed")
        return name

    ahead = RunAhead(job, NAMES[:3], 2)
    try:
        assert ahead.take("j0")[0] == "j0"
        with pytest.raises(ValueError, match="j1 failed"):
            ahead.take("j1")
    finally:
        ahead.close()


def test_a_job_wanted_declines_is_not_started_ahead_but_runs_when_taken():
    jobs = Jobs()
    declined = {"j1", "j2"}
    ahead = RunAhead(jobs, NAMES, 2, wanted=lambda name: name not in declined)
    try:
        time.sleep(0.05)
        assert sorted(jobs.ran) == ["j0", "j3"]  # the next two it wants
        for name in NAMES:
            assert ahead.take(name)[0] == f"result of {name}"  # declined ones run now
    finally:
        ahead.close()
    assert sorted(jobs.ran) == NAMES


def test_a_skipped_job_is_told_to_stop_and_ends_at_its_next_step():
    """A job of many short steps, skipped while it runs: it reads `stopped()` between
    steps and ends long before its steps are done; the round's `close` does not wait
    for them."""
    steps_done = []

    def job(name, stopped):
        for k in range(200):
            if stopped():
                raise Skipped
            time.sleep(0.01)
            steps_done.append((name, k))
        return name

    ahead = RunAhead(job, ["a", "b"], 2)
    try:
        time.sleep(0.05)
        ahead.skip("b")
        assert ahead.take("a")[0] == "a"
    finally:
        t0 = time.perf_counter()
        ahead.close()
        waited = time.perf_counter() - t0
    assert waited < 0.5
    assert sum(n == "b" for n, _ in steps_done) < 50


def test_a_long_job_does_not_hold_the_other_threads_idle():
    """While the caller waits for a long first job, the second thread runs the rest
    one after another (not one result ahead and then idle)."""
    ran = []

    def job(name, stopped):
        time.sleep(0.6 if name == "long" else 0.02)
        ran.append(name)
        return name

    names = ["long", "s1", "s2", "s3", "s4"]
    ahead = RunAhead(job, names, 2)
    try:
        assert ahead.take("long")[0] == "long"
        assert ran[:4] == ["s1", "s2", "s3", "s4"]  # all done before the long one
        for name in names[1:]:
            assert ahead.take(name)[0] == name
    finally:
        ahead.close()
    assert sorted(ran) == sorted(names)  # nothing ran twice


def test_a_running_job_no_longer_wanted_stops_and_runs_again_if_taken():
    unwanted = set()
    runs = []

    def job(name, stopped):
        runs.append(name)
        for _ in range(100):
            if stopped():
                raise Skipped
            time.sleep(0.005)
        return f"result of {name}"

    ahead = RunAhead(job, ["a", "b", "c"], 2, wanted=lambda name: name not in unwanted)
    try:
        time.sleep(0.05)  # a and b run
        unwanted.add("b")  # the decisions so far pass b over ...
        assert ahead.take("a")[0] == "result of a"  # ... so b is told to stop, c starts
        assert ahead.take("b")[0] == "result of b"  # taken after all: it runs again
        assert ahead.take("c")[0] == "result of c"
    finally:
        ahead.close()
    assert runs.count("b") == 2 and runs.count("a") == 1 and runs.count("c") == 1


def test_default_workers_is_within_one_and_four():
    assert 1 <= default_workers() <= 4

"""Jobs over worker processes (a2a_jax.workers): dependencies respected, results back in the
parent, the same results with one worker as with two, failures named, a dead worker reported."""

import os

import pytest

from a2a_jax.errors import UserError
from a2a_jax.workers import SINGLE_THREAD_FLAGS, Job, run_jobs, worker_cores


def square(x, log):
    log(f"squaring {x}")
    return x * x, os.getpid(), os.environ.get("XLA_FLAGS", ""), sorted(os.sched_getaffinity(0))


def refuse(log):
    raise UserError("bad value x=3; set x=2")


def crash(log):
    raise ZeroDivisionError("boom")


def die(log):
    os._exit(3)


def _run(jobs, workers):
    order, results, lines = [], {}, []

    def on_done(job, result):
        order.append(job.name)
        results[job.name] = result

    run_jobs(jobs, workers, on_done, lines.append)
    return order, results, lines


JOBS = [Job("c", square, (3,), after=("a", "b")), Job("a", square, (1,), group="g"),
        Job("b", square, (2,), after=("gone",), group="g")]  # "gone": not among the jobs, counts as done


@pytest.mark.parametrize("workers", [1, 2])
def test_jobs_run_after_their_dependencies_and_report_back(workers):
    flags = os.environ.get("XLA_FLAGS")
    order, results, lines = _run(JOBS, workers)
    assert order[-1] == "c" and sorted(order) == ["a", "b", "c"]
    assert {k: v[0] for k, v in results.items()} == {"a": 1, "b": 4, "c": 9}
    assert sorted(lines) == ["squaring 1", "squaring 2", "squaring 3"]
    pids = {v[1] for v in results.values()}
    if workers == 1:
        assert pids == {os.getpid()}
    else:  # spawned workers, each on its share of the cores (one each on a 2-core machine)
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
        shares = worker_cores(2)
        assert all(v[3] in shares for v in results.values())
        assert all((SINGLE_THREAD_FLAGS in v[2]) == (len(shares[0]) == 1) for v in results.values())
        assert os.environ.get("XLA_FLAGS") == flags  # the parent's own flags kept


def test_a_jobs_user_error_names_the_job_and_other_failures_carry_the_traceback():
    with pytest.raises(UserError, match=r"bad value x=3; set x=2 \(in job 'r'\)"):
        _run([Job("r", refuse), Job("a", square, (1,))], 2)
    with pytest.raises(RuntimeError, match=r"(?s)job 'z' failed in worker .*ZeroDivisionError: boom"):
        _run([Job("z", crash)], 2)
    with pytest.raises(RuntimeError, match=r"worker \d died \(exit code 3\) running job 'd'"):
        _run([Job("d", die)], 2)


def test_jobs_waiting_on_each_other_are_refused():
    with pytest.raises(ValueError, match="wait on each other"):
        _run([Job("a", square, (1,), after=("b",)), Job("b", square, (2,), after=("a",))], 1)

"""ser.parallel: forked jobs give the results of jobs run in turn, in job order."""

from __future__ import annotations

import os

import numpy as np
import pytest

from ser import parallel

DATA = np.arange(1000.0)  # inherited by the forked workers, never sent to them


def _job(i: int, send):
    send(f"start {i}")
    rng = np.random.default_rng(i)
    value = float(rng.standard_normal() + DATA[i])
    send(f"done {i}")
    return i, value, os.getpid()


def test_forked_jobs_equal_jobs_in_turn_and_keep_job_order():
    messages, finished = [], []
    in_turn = parallel.fork_map(_job, 5, 1)
    forked = parallel.fork_map(_job, 5, 2, on_message=messages.append,
                               on_result=lambda i, r: finished.append(i), order=[4, 3, 2, 1, 0])
    assert [r[:2] for r in forked] == [r[:2] for r in in_turn]
    assert {r[2] for r in forked} != {os.getpid()}  # they ran elsewhere
    assert sorted(finished) == [0, 1, 2, 3, 4]
    assert sorted(messages) == sorted([f"start {i}" for i in range(5)] + [f"done {i}" for i in range(5)])
    for i in range(5):  # each job's messages in the order it sent them
        assert messages.index(f"start {i}") < messages.index(f"done {i}")


def _nested(i: int, send):
    return parallel.workers("auto", 4)


def test_jobs_inside_a_worker_run_in_turn():
    assert parallel.fork_map(_nested, 2, 2) == [1, 1]


def _fails(i: int, send):
    if i == 1:
        raise ValueError("job 1 is broken")
    return i


def test_a_failed_job_raises_in_the_parent():
    with pytest.raises(ValueError, match="job 1 is broken"):
        parallel.fork_map(_fails, 3, 2)
    with pytest.raises(ValueError, match="job 1 is broken"):
        parallel.fork_map(_fails, 3, 1)

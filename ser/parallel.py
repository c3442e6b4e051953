"""Independent jobs in forked processes: ensemble members, protocol folds.

Training one small LSTM does not use more than one core well, but the members
of an ensemble, and the folds of a protocol, do not depend on each other. Each
job depends only on its seed and data, so running them side by side gives the
same results as running them in turn, in a fraction of the wall time.

Workers are forked, so they inherit the data (features of whole corpora)
instead of receiving a copy; only Linux forks here (elsewhere, and under
``torchrun``, whose ranks already share each job, the jobs run in turn). A
job can send messages (log lines) to the parent, which handles them in order
of arrival; the results come back in job order. Jobs started inside a worker
run in turn: no nested pools.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence

_SHARED: dict = {}  # what the forked workers inherit: the job function and the message queue


def workers(requested: int | str, n_jobs: int, threads: int = 1) -> int:
    """Processes for ``n_jobs`` jobs: ``requested`` (a whole number, or ``"auto"``: one
    per CPU core this process may use), at most one per job; 1 where forking is not
    used (not Linux, under torchrun, or inside a worker already) and where each job
    wants several ``threads``: a forked child that starts an OpenMP team of its own
    after the parent has used one hangs (GNU OpenMP), so workers run one thread each."""
    if threads > 1 or _SHARED.get("inside") or int(os.environ.get("WORLD_SIZE", "1")) > 1 \
            or not sys.platform.startswith("linux"):
        return 1
    if requested == "auto":
        requested = len(os.sched_getaffinity(0))
    return max(1, min(int(requested), n_jobs))


def _run(index: int):
    _SHARED["inside"] = True
    return _SHARED["fn"](index, _SHARED["queue"].put)


def fork_map(fn: Callable, n_jobs: int, n_workers: int,
             on_message: Callable | None = None, on_result: Callable | None = None,
             order: Sequence[int] | None = None) -> list:
    """``[fn(i, send) for i in range(n_jobs)]`` in ``n_workers`` forked processes.

    ``send(message)`` hands a picklable message to ``on_message`` in the parent (in a
    relay thread, in order of arrival); ``on_result(i, result)`` is called in the
    parent as each job finishes. ``order`` is the order to start the jobs in (longest
    first keeps the tail short). With one worker the jobs run here, in turn."""
    order = list(range(n_jobs)) if order is None else list(order)
    if n_workers <= 1:
        out = [None] * n_jobs
        for i in order:
            out[i] = fn(i, on_message or (lambda message: None))
            if on_result is not None:
                on_result(i, out[i])
        return out
    import multiprocessing
    import threading
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("fork")
    queue = ctx.SimpleQueue()  # put() writes at once: a job's messages precede its result
    _SHARED.update(fn=fn, queue=queue)

    def relay():
        while (message := queue.get()) is not None:
            if on_message is not None:
                on_message(message)

    try:
        # the processes fork at the first submit, before this process starts its thread
        with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
            futures = {pool.submit(_run, i): i for i in order}
            reader = threading.Thread(target=relay, daemon=True)
            reader.start()
            out = [None] * n_jobs
            try:
                for future in as_completed(futures):
                    i = futures[future]
                    out[i] = future.result()
                    if on_result is not None:
                        on_result(i, out[i])
            except BaseException:
                for future in futures:  # a failed job stops the ones not yet started
                    future.cancel()
                raise
            finally:
                queue.put(None)
                reader.join()
    finally:
        _SHARED.clear()
    return out

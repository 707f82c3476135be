"""Independent jobs (trainings) run side by side in worker processes, within a memory budget.

The demo's trainings, and the experience curve's, are independent of one another and each runs on one
BLAS thread (:data:`bodyschema.model.network.BLAS_THREADS`): on a machine of two cores, two at a time
take about half the wall time. :func:`run_jobs` starts the jobs in the order given, at most ``workers``
at once, and starts one only while the estimated peak memory of those running plus its own stays
within :func:`memory_budget_gb` (a job alone always runs). Each job runs in a fresh ``spawn``-ed process
(no state inherited from the caller's threads), which exits after it, so that its memory is returned.
With ``workers <= 1``, or a single job, everything runs in this process, in order.

A job's callable must be picklable: a :func:`functools.partial` of a module-level function. What it
returns is dropped; jobs write their results to files (atomically). The first job that fails stops the
others (their workers are terminated) and its exception is raised; jobs that finished stay finished.

Within one process, :func:`in_threads` spreads blocks of numpy work (which releases the GIL) over threads.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")

#: Share of the machine's physical memory that jobs running side by side may use, by their estimates.
MEMORY_SHARE = 0.5
#: Seconds between checks of the running jobs.
POLL_S = 0.2


@dataclass(frozen=True)
class Job:
    """One job: ``name`` (for messages), ``fn`` (called with no arguments; picklable) and ``memory_gb``,
    its estimated peak memory in GB (0: negligible)."""

    name: str
    fn: Callable[[], Any]
    memory_gb: float = 0.0


def memory_budget_gb() -> float:
    """:data:`MEMORY_SHARE` of this machine's physical memory, in GB (infinite where it cannot be read)."""
    try:
        return MEMORY_SHARE * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 1e9
    except (AttributeError, ValueError, OSError):
        return float("inf")


def in_threads(fn: Callable[[T], Any], items: Sequence[T], threads: int) -> None:
    """``fn(item)`` for every item, on at most ``threads`` threads; in this thread, in order, when one
    suffices. The first exception a call raises is raised here, once every call has been started."""
    n = max(1, min(int(threads), len(items)))
    if n == 1:
        for item in items:
            fn(item)
        return
    with ThreadPoolExecutor(max_workers=n) as pool:
        for f in [pool.submit(fn, item) for item in items]:
            f.result()


def _timed(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run_jobs(
    jobs: Sequence[Job],
    workers: int,
    on_done: Callable[[Job, float], None] | None = None,
    budget_gb: float | None = None,
) -> None:
    """Run ``jobs`` as the module docstring says; ``on_done(job, seconds)`` is called in this process as
    each one finishes (in the order they finish). ``budget_gb``: default :func:`memory_budget_gb`."""
    done = on_done or (lambda job, s: None)
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            done(job, _timed(job.fn))
        return
    budget = memory_budget_gb() if budget_gb is None else budget_gb
    waiting = list(jobs)
    pool = mp.get_context("spawn").Pool(min(workers, len(jobs)), maxtasksperchild=1)
    try:
        running: list[tuple[Job, Any]] = []
        while waiting or running:
            in_use = sum(job.memory_gb for job, _ in running)
            while (
                waiting
                and len(running) < workers
                and (not running or in_use + waiting[0].memory_gb <= budget)
            ):
                job = waiting.pop(0)
                running.append((job, pool.apply_async(_timed, (job.fn,))))
                in_use += job.memory_gb
            finished = [(job, res) for job, res in running if res.ready()]
            for job, res in finished:
                running.remove((job, res))
                done(job, res.get())  # re-raises the job's exception
            if not finished:
                time.sleep(POLL_S)
        pool.close()
    finally:  # on an error or an interrupt the running jobs are stopped; either way the workers are gone
        pool.terminate()
        pool.join()

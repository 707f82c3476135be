"""Trajectories as Ray tasks (``simulate --ray``): the :data:`.record.Executor` of a Ray cluster.

The jobs go out in chunks of :data:`RAY_CHUNK` trajectories, one Ray task each; each task returns its
chunk's :class:`.record.TrajectoryRecord` objects through Ray's object store, and the driver writes
the recording (the two arm dumps in :data:`.record.WRITE_PROCESSES` processes of its own, as a
``--workers`` pool writes them), so the workers need no shared filesystem. Chunks are collected in
job order, so the records, and the dumps written from them, are the same bytes as with ``workers``
processes: trajectory ``i`` depends on ``(seed, i)`` only (:mod:`.record`).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
from collections.abc import Iterator
from typing import Any

from bodyschema import _ray
from bodyschema.sim import record
from bodyschema.sim.errors import SimError

#: Trajectories per Ray task: small enough for progress per trajectory and for balance over the
#: workers, large enough that a task's overhead (about 1 ms) is nothing beside its ~0.1-0.5 s of work.
RAY_CHUNK = 2


def ray_executor(ray: Any, chunk: int = RAY_CHUNK) -> record.Executor:
    """The executor that runs ``chunk`` jobs per Ray task on the connected cluster (``ray.init`` done).
    Every chunk of a call (one batch of :data:`.record.WRITE_BATCH` jobs) is submitted when it is made
    (Ray schedules them on the free CPUs, one CPU each); records come back in job order as their chunks
    finish."""
    if not isinstance(chunk, int) or chunk < 1:
        raise SimError(f"chunk: expected an integer >= 1 trajectories per task, got {chunk!r}")
    task = ray.remote(num_cpus=1, max_retries=3)(record.run_chunk)

    def execute(jobs: list[record.Job]) -> Iterator[record.TrajectoryRecord]:
        refs = [task.remote(jobs[i : i + chunk]) for i in range(0, len(jobs), chunk)]  # submitted now
        return (rec for ref in refs for rec in ray.get(ref))

    return execute


def simulate_on_ray(address: str | None, out: str | os.PathLike[str], **kw: Any) -> dict:
    """:func:`bodyschema.sim.simulate` into ``out`` (its keyword arguments but ``workers``) with its
    trajectories run as Ray tasks: on the cluster at ``address`` (``"auto"``: this node's), or on an
    embedded local Ray (None), shut down after."""
    ray = _ray.require(SimError, "simulate --ray")
    from bodyschema import sim

    # the processes that write the arm dumps (as a --workers pool does), forked before this process
    # joins Ray: a fork after would copy Ray's threads. In a process already on Ray, the driver writes all.
    fork = "fork" in mp.get_all_start_methods() and not ray.is_initialized()
    with mp.get_context("fork").Pool(record.WRITE_PROCESSES) if fork else contextlib.nullcontext() as writers:
        started = _ray.connect(ray, address, SimError)
        try:
            return sim.simulate(out, executor=ray_executor(ray), writers=writers, **kw)
        finally:
            if started:
                ray.shutdown()

"""Jobs side by side (:mod:`bodyschema._parallel`): every job runs once, in worker processes, within the
memory budget, and a failing job's error reaches the caller."""

from __future__ import annotations

import functools
import itertools
import os
import time
from pathlib import Path

import pytest

from bodyschema._parallel import MEMORY_SHARE, Job, memory_budget_gb, run_jobs

#: Seconds a job waits for its partner's mark before it gives up (never reached when they run together).
WAIT_S = 60.0


def _mark(folder: Path, name: str) -> None:
    """Write this process's id into ``folder/name``."""
    (folder / name).write_text(str(os.getpid()), encoding="utf-8")


def _meet(folder: Path, name: str, partner: str) -> None:
    """Mark ``name``, then wait for ``partner``'s mark: returns only if the two jobs run at once."""
    _mark(folder, name)
    deadline = time.monotonic() + WAIT_S
    while not (folder / partner).exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{partner} never ran beside {name}")
        time.sleep(0.05)


def _span(folder: Path, name: str) -> None:
    """Record when this job starts and ends (``time.time()``, s), a short sleep apart."""
    start = time.time()
    time.sleep(0.3)
    (folder / name).write_text(f"{start} {time.time()}", encoding="utf-8")


def _fail(message: str) -> None:
    raise ValueError(message)


def test_jobs_run_once_each_in_worker_processes(tmp_path: Path) -> None:
    names = [f"job{i}" for i in range(5)]
    finished: list[str] = []
    jobs = [Job(n, functools.partial(_mark, tmp_path, n)) for n in names]
    run_jobs(jobs, 2, lambda job, s: finished.append(job.name))
    assert sorted(finished) == names
    pids = {int((tmp_path / n).read_text()) for n in names}
    assert os.getpid() not in pids
    # one fresh process per job: each returns its memory when it ends
    assert len(pids) == len(names)


def test_two_workers_run_two_jobs_at_once(tmp_path: Path) -> None:
    jobs = [
        Job("a", functools.partial(_meet, tmp_path, "a", "b")),
        Job("b", functools.partial(_meet, tmp_path, "b", "a")),
    ]
    run_jobs(jobs, 2)  # each job waits for the other: this returns only if they ran side by side
    assert (tmp_path / "a").is_file() and (tmp_path / "b").is_file()


def test_one_worker_runs_the_jobs_here_in_order(tmp_path: Path) -> None:
    order: list[str] = []
    jobs = [Job(n, functools.partial(_mark, tmp_path, n)) for n in ("first", "second")]
    run_jobs(jobs, 1, lambda job, s: order.append(job.name))
    assert order == ["first", "second"]
    assert {int((tmp_path / n).read_text()) for n in order} == {os.getpid()}


def test_jobs_over_the_memory_budget_run_one_at_a_time(tmp_path: Path) -> None:
    names = ("big1", "big2", "big3")
    jobs = [Job(n, functools.partial(_span, tmp_path, n), memory_gb=6.0) for n in names]
    run_jobs(jobs, 2, budget_gb=10.0)  # any two together would need 12 GB
    spans = sorted(tuple(map(float, (tmp_path / n).read_text().split())) for n in names)
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert start >= end


def test_a_failing_job_raises_its_error_here(tmp_path: Path) -> None:
    jobs = [
        Job("ok", functools.partial(_mark, tmp_path, "ok")),
        Job("bad", functools.partial(_fail, "the second job failed")),
    ]
    with pytest.raises(ValueError, match="the second job failed"):
        run_jobs(jobs, 2)


def test_the_memory_budget_is_a_share_of_this_machines_memory() -> None:
    budget = memory_budget_gb()
    assert 0.0 < budget < float("inf")
    physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 1e9
    assert budget == pytest.approx(MEMORY_SHARE * physical)

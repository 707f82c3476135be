"""Benchmark of Ray: ``simulate --ray`` against ``--workers 2``, and sweeps on a local Ray.

Records (all on this machine's 2 cores, in one run):

1. Simulator throughput (trajectories/s, seed 0, :data:`SIM_TRAJECTORIES` trajectories, 5 h of robot
   time): ``workers=2`` (a process pool), then on Ray: *cold*, as ``bodyschema simulate --ray`` runs
   (forking its two writer processes, starting an embedded local Ray of this machine's CPUs and shutting
   it down: all of its start-up counted), and *warm*, on a local Ray that is already running and whose
   workers have simulated before (as on a cluster that is up). Pool and cold runs alternate,
   :data:`SIM_REPEATS` times each, and the best of each is compared, so that a slow spell of a shared
   host does not fall on one peer only (single runs of 200 trajectories scattered from 0.73 to 0.85).
   Target: Ray ÷ pool >= 0.8, on the cold runs. Starting and stopping Ray and its workers' first
   set-up cost about 7 s (timed apart: ``ray.init`` 3-4 s, the workers' import and model build on
   their first task about 2 s, ``ray.shutdown`` 1.5 s): a quarter of a 1 h run, a sixth of a 2 h one
   (whose ratios, best of 2, were 0.93 and 0.77 in two runs), a twentieth of this one.
   ``driver_write_s``: the part of the warm run after the last record came back (the driver writing
   the dumps: the arm dumps in two forked processes, as the pool writes them, beside the skin dump).
2. A sweep of 8 small trials (the ``fast`` recipe at its own epochs and early stopping on 400 trajectories,
   2 h of experience, hidden 16/32/48/64 x seed 1/2; about 20 s each, most of it training, as a sweep's
   trials draw no figures) on a local Ray of 2 CPUs, against the same 8 trials run one after another in
   one process (:func:`bodyschema.pipeline.run_trial`, no Ray at all). Both start from the same recording
   and dataset, made beforehand (the trials' shared input; a sweep makes it once). The sweep's wall time
   includes starting and stopping Ray (about 5.5 s) and Ray Tune's start of the first trials (about 2 s):
   with 1 h trials (about 10 s each) these fixed costs alone were a tenth of the sequential time, and
   the ratio 0.52-0.64 from run to run. Target: sweep / sequential <= 0.6.
3. The same sweep command again, every trial finished: wall time ÷ the first run's. Target <= 0.1.

Run as a script to print the records as JSON: ``python benchmarks/bench_ray.py``.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

SIM_TRAJECTORIES = 1000
#: The local Ray of the warm simulation and of the sweep: this machine's 2 CPUs, quiet.
RAY_INIT = {"num_cpus": 2, "include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
SIM_REPEATS = 2
SWEEP_SPEC = """\
[fixed]
recipe = "fast"
trajectories = 400

[grid]
hidden = [16, 32, 48, 64]
seed = [1, 2]
"""


def _same_bytes(a: Path, b: Path) -> bool:
    """Whether every file under ``a`` has the same bytes under ``b``."""
    return all((b / p.relative_to(a)).read_bytes() == p.read_bytes() for p in a.rglob("*") if p.is_file())


def _sim(base: Path) -> list[dict]:
    import ray

    from bodyschema import sim
    from bodyschema.sim import cluster, record

    n = SIM_TRAJECTORIES
    pool_s: list[float] = []
    cold_s: list[float] = []
    identical = True
    # the two peers alternate (pool, Ray, pool, Ray): a slow spell of a shared host then hits both
    for rep in range(SIM_REPEATS):
        pool, on_ray = base / f"pool{rep}", base / f"ray{rep}"
        t0 = time.perf_counter()
        sim.simulate(pool, trajectories=n, seed=0, workers=2, progress=False)
        pool_s.append(time.perf_counter() - t0)
        # as `bodyschema simulate --ray` runs: simulate_on_ray forks its writers, starts an embedded Ray
        # (of this machine's CPUs) and shuts it down
        t0 = time.perf_counter()
        cluster.simulate_on_ray(None, on_ray, trajectories=n, seed=0, progress=False)
        cold_s.append(time.perf_counter() - t0)
        identical = identical and _same_bytes(pool, on_ray)
        shutil.rmtree(on_ray)
        if rep:
            shutil.rmtree(pool)

    # as simulate_on_ray does: the processes that write the arm dumps are forked before Ray is joined
    with mp.get_context("fork").Pool(record.WRITE_PROCESSES) as writers:
        ray.init(**RAY_INIT)
        cluster.simulate_on_ray(None, base / "warmup", trajectories=8, seed=1, progress=False)
        received: list[float] = []
        on_ray_exec = cluster.ray_executor(ray)

        def execute(jobs: list) -> Iterator:
            yield from on_ray_exec(jobs)
            received.append(time.perf_counter())  # every record is back: the rest is the driver's write

        t0 = time.perf_counter()
        sim.simulate(
            base / "ray_warm", trajectories=n, seed=0, progress=False, executor=execute, writers=writers
        )
        warm_s = time.perf_counter() - t0
        write_s = t0 + warm_s - received[-1]
        ray.shutdown()
    identical = identical and _same_bytes(base / "pool0", base / "ray_warm")
    best_pool, best_cold = min(pool_s), min(cold_s)
    return [
        {
            "name": f"simulate {n} trajectories: --ray (local, cold) / --workers 2, best of {SIM_REPEATS}",
            "workers2_traj_per_s": round(n / best_pool, 2),
            "ray_cold_traj_per_s": round(n / best_cold, 2),
            "ratio": round(best_pool / best_cold, 3),
            "target": ">= 0.8",
            "byte_identical": identical,
            "workers2_wall_s": [round(t, 2) for t in pool_s],
            "ray_cold_wall_s": [round(t, 2) for t in cold_s],
        },
        {
            "name": f"simulate {n} trajectories: --ray (local Ray already up, warm workers) / --workers 2",
            "ray_warm_traj_per_s": round(n / warm_s, 2),
            "ratio": round(best_pool / warm_s, 3),
            "target": ">= 0.8",
            "ray_warm_wall_s": round(warm_s, 2),
            "driver_write_s": round(write_s, 2),
        },
    ]


def _sweep(base: Path) -> list[dict]:
    import ray

    from bodyschema import sweep
    from bodyschema.pipeline.chain import shared_inputs

    base.mkdir(parents=True, exist_ok=True)
    spec = base / "spec.toml"
    spec.write_text(SWEEP_SPEC)
    s = sweep.load_spec(spec)
    seed_dir = base / "inputs"
    shared_inputs(seed_dir, s.trials[0]["settings"])  # the shared recording and dataset, made once

    def fresh(name: str) -> Path:
        d = base / name
        for sub in ("recordings", "datasets"):
            shutil.copytree(seed_dir / sub, d / sub)
        shutil.copy(seed_dir / "steps.json", d / "steps.json")  # the index that says they are made
        return d

    seq = fresh("sequential")
    t0 = time.perf_counter()
    for t in s.trials:
        sweep.run_trial(t, seq)
    seq_s = time.perf_counter() - t0

    par = fresh("sweep")
    t0 = time.perf_counter()
    ray.init(**RAY_INIT)
    res = sweep.sweep(spec, par, progress=False)
    ray.shutdown()
    sweep_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    again = sweep.sweep(spec, par, progress=False)  # no Ray is started: nothing is left to run
    rerun_s = time.perf_counter() - t0
    return [
        {
            "name": f"sweep of {len(s.trials)} small trials on local Ray (2 CPUs) / one after another",
            "sequential_s": round(seq_s, 2),
            "sweep_s": round(sweep_s, 2),
            "ratio": round(sweep_s / seq_s, 3),
            "target": "<= 0.6",
            "ran": res["ran"],
        },
        {
            "name": "rerun of the finished sweep (every trial skipped) / first run",
            "rerun_s": round(rerun_s, 2),
            "first_s": round(sweep_s, 2),
            "ratio": round(rerun_s / sweep_s, 3),
            "target": "<= 0.1",
            "ran": again["ran"],
            "skipped": again["skipped"],
        },
    ]


def run() -> list[dict]:
    # stdout carries the JSON records only: whatever Ray prints goes to stderr
    with tempfile.TemporaryDirectory(prefix="bench_ray_") as tmp, contextlib.redirect_stdout(sys.stderr):
        base = Path(tmp)
        return _sim(base / "sim") + _sweep(base / "sweep")


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))

"""Benchmark of the double-touch simulator: real-time factor and peak memory.

``run()`` returns one record per case: building the model, a 20-trajectory run (1 and 2 workers) and
the default 200-trajectory run (2 workers), then the same 20-trajectory runs with iCub_SIM's hands
(``hands="icub_sim"``, target: >= 100x with 2 workers). Real-time factor = robot time (s, the dumps' span) /
wall time (s). Peak memory: the largest resident set (MiB) of this process and of the largest of
its finished worker processes so far (``getrusage``, Linux KiB; a high-water mark over the cases run
until then, not per case). Also: the share of trajectories that end touching their
target region or a neighbour, and how many of the 32 palm/forearm regions were targeted. A 1,000-trajectory
run (about 5 h of robot time) goes through ``prepare`` with no line skipped: long runs' stamps hold; the
driver's peak memory after it shows whether memory grows with a run's length.

Run as a script to print the records as JSON: ``python benchmarks/bench_sim.py [--quick]``.
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile
import time

from bodyschema.sim import neighbours, simulate
from bodyschema.sim.behaviour import palm_forearm_regions
from bodyschema.sim.model import get_model


def _peak_mib() -> tuple[float, float]:
    """Peak resident set (MiB) of this process and of its largest finished child so far."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return own, kids


def _case(trajectories: int, workers: int, hands: str = "urdf") -> dict:
    """Simulate ``trajectories`` (seed 0) with ``workers`` processes and the ``hands`` geometry into a
    temporary folder; its record."""
    with tempfile.TemporaryDirectory(prefix="bench_sim_") as out:
        t0 = time.perf_counter()
        man = simulate(out, trajectories=trajectories, seed=0, workers=workers, progress=False, hands=hands)
        wall = time.perf_counter() - t0
    trajs = man["trajectories"]
    hit = sum(
        bool(set(e["touched_regions"]) & ({e["target_region"]} | neighbours(e["target_region"], hands=hands)))
        for e in trajs
    )
    exact = sum(e["target_region"] in e["touched_regions"] for e in trajs)
    own, kids = _peak_mib()
    return {
        "name": f"simulate {trajectories} trajectories, {workers} worker(s)"
        + ("" if hands == "urdf" else f", {hands} hands"),
        "hands": hands,
        "trajectories": trajectories,
        "workers": workers,
        "wall_s": round(wall, 2),
        "robot_s": round(man["duration"], 1),
        "real_time_factor": round(man["duration"] / wall, 1),
        "touch_target_or_neighbour": round(hit / len(trajs), 3),
        "touch_target": round(exact / len(trajs), 3),
        "targets_covered": len({e["target_region"] for e in trajs} & set(palm_forearm_regions())),
        "peak_rss_mib_main": round(own, 1),
        "peak_rss_mib_worker": round(kids, 1),
    }


def _long_case(trajectories: int = 1000, seed: int = 11, workers: int = 2) -> dict:
    """A long run end to end: ``trajectories`` (seed 11, whose 1,000-trajectory run once had rx stamps
    that went backwards at a trajectory boundary) simulated, then prepared strictly (no ``skip_bad``)."""
    from bodyschema import dataset

    with tempfile.TemporaryDirectory(prefix="bench_sim_long_") as tmp:
        t0 = time.perf_counter()
        man = simulate(f"{tmp}/rec", trajectories=trajectories, seed=seed, workers=workers, progress=False)
        sim_s = time.perf_counter() - t0
        sim_peak, _ = _peak_mib()
        t0 = time.perf_counter()
        meta = dataset.prepare(f"{tmp}/rec", f"{tmp}/d.parquet", progress=False)
        prep_s = time.perf_counter() - t0
    return {
        "name": f"simulate {trajectories} trajectories (seed {seed}, {workers} workers), prepare strictly",
        "trajectories": trajectories,
        "robot_h": round(man["duration"] / 3600, 2),
        "simulate_s": round(sim_s, 1),
        "real_time_factor": round(man["duration"] / sim_s, 1),
        "prepare_s": round(prep_s, 1),
        # a high-water mark: no higher than after the 200-trajectory case means the driver's memory
        # does not grow with the run (the dumps are written a batch at a time)
        "peak_rss_mib_main_after_simulate": round(sim_peak, 1),
        "records": meta["records"],
        "skipped_lines": meta["skipped_lines"],
        "target": "prepares with no skipped line",
        "ok": not any(meta["skipped_lines"].values()),
    }


def run(quick: bool = False) -> list[dict]:
    """Benchmark records: building the model once, then 20 trajectories with 1 and with 2 workers and,
    unless ``quick``, the default 200 with 2 workers (the workers fork from the built model)."""
    t0 = time.perf_counter()
    get_model()
    cases = [
        {"name": "build the MuJoCo model (once per process)", "wall_s": round(time.perf_counter() - t0, 2)}
    ]
    cases += [_case(20, 1), _case(20, 2)]
    if not quick:
        cases.append(_case(200, 2))
        cases.append(_long_case())
    t0 = time.perf_counter()
    get_model(hands="icub_sim")
    cases.append(
        {"name": "build the MuJoCo model, icub_sim hands", "wall_s": round(time.perf_counter() - t0, 2)}
    )
    cases += [_case(20, 1, "icub_sim"), _case(20, 2, "icub_sim")]
    return cases


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv[1:]), indent=2))

"""Trainings side by side: independent trainings on two worker processes ÷ the same one after another.

Method: simulate ``trajectories`` double touches (seed 0, 2 workers) and ``prepare`` them (thesis
defaults); then train the demo's four thesis-recipe models on that dataset, ``epochs`` epochs each (the
thesis model and its Gaussian-target and bias variants,
:data:`bodyschema.pipeline.defaults.DEMO_VARIANTS`): first one after another in this process, then side by
side with :func:`bodyschema._parallel.run_jobs` on 2 workers, as ``bodyschema demo`` runs them. Both wall
times count every training from its start to the last one's end, the workers' start-up included. The two
sets of weights must be equal to the bit. Target: ratio ≤ 0.75 on two cores. 0.5 would be perfect, but the
thesis recipe's full-batch epochs are bound by memory bandwidth, and two of them share the memory bus: in
the demo each took up to 15 % longer beside another, and about 25 % here. Each worker process also starts
its interpreter and imports (about 1 s).

``run()`` returns one record; run as a script to print it as JSON:
``python benchmarks/bench_parallel.py [--trajectories N] [--epochs E]``.
"""

from __future__ import annotations

import argparse
import functools
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bodyschema import dataset, model
from bodyschema._parallel import Job, run_jobs
from bodyschema.pipeline.defaults import DEMO_VARIANTS
from bodyschema.sim import simulate

TARGET = 0.75


def _trainings(data: Path, out: Path, epochs: int) -> list[Job]:
    settings = {"thesis": {}, **DEMO_VARIANTS}
    return [
        Job(
            name,
            functools.partial(
                model.train, data, out / name, recipe="thesis", epochs=epochs, progress=False, **kw
            ),
        )
        for name, kw in settings.items()
    ]


def _weights(folder: Path) -> list[np.ndarray]:
    return [np.asarray(w) for w in model.load(folder).network.weights]


def side_by_side(*, trajectories: int = 200, epochs: int = 100, work: Path | None = None) -> dict:
    """The benchmark of the module docstring, in ``work`` (a temporary folder when None); its record."""
    with tempfile.TemporaryDirectory(prefix="bench_parallel_") as tmp:
        root = Path(work or tmp)
        simulate(root / "rec", trajectories=trajectories, seed=0, workers=2, progress=False)
        dataset.prepare(root / "rec", root / "data.parquet", progress=False)
        data = root / "data.parquet"
        seconds: dict[str, float] = {}
        for label, workers in (("one_after_another", 1), ("side_by_side", 2)):
            jobs = _trainings(data, root / label, epochs)
            t0 = time.perf_counter()
            run_jobs(jobs, workers)
            seconds[label] = time.perf_counter() - t0
        pairs = [(root / "one_after_another" / j.name, root / "side_by_side" / j.name) for j in jobs]
        same = all(
            np.array_equal(a, b)
            for first, second in pairs
            for a, b in zip(_weights(first), _weights(second), strict=True)
        )
    ratio = seconds["side_by_side"] / seconds["one_after_another"]
    return {
        "name": "four thesis-recipe trainings side by side on 2 workers ÷ one after another",
        "trajectories": trajectories,
        "epochs": epochs,
        "trainings": [j.name for j in jobs],
        "one_after_another_s": round(seconds["one_after_another"], 1),
        "side_by_side_s": round(seconds["side_by_side"], 1),
        "same_weights": same,
        "ratio": round(ratio, 3),
        "target": f"<= {TARGET}, the same weights",
    }


def run() -> dict:
    return side_by_side()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", type=int, default=200)
    ap.add_argument("--epochs", type=int, default=100)
    args = ap.parse_args()
    print(json.dumps(side_by_side(trajectories=args.trajectories, epochs=args.epochs)))

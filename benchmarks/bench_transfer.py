"""Transfer to iCub_SIM: a model trained on simulated data only predicts the real iCub_SIM recording's touch.

Method: simulate ``trajectories`` double touches with iCub_SIM's hands (``hands="icub_sim"``, seed
``seed``, 2 workers), ``prepare`` them (thesis defaults: every 5th merged record, touch at t+1; by
their tx stamps, the sample times; split seed ``seed``), train the ``fast`` recipe (``hidden`` units,
weight seed 1, its own early-stopped epochs) on that dataset's training split alone; then ``prepare``
the shared iCub_SIM recording and predict the touch of every one of its learning pairs
(both of its splits: the model has seen none of them) from its own joint angles and actions. Score:
AUROC per region (:func:`bodyschema.evaluate.metrics.auroc`, Mann-Whitney) over the regions the
recording labels (10 and 22-25) and their macro mean. Target: macro AUROC >= 0.9. No threshold or
tolerance is involved: AUROC ranks the scores.

``run()`` returns one record; run as a script to print it as JSON:
``python benchmarks/bench_transfer.py [--trajectories N] [--hidden H] [--seed S]``. Needs the recording
at ../shared/icub-logs/icubsim-double-touch-2015/ (a record with an ``error`` otherwise).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bodyschema import body, dataset, model
from bodyschema.evaluate import metrics
from bodyschema.sim import simulate

RECORDING = Path(__file__).resolve().parents[1].parent / "shared" / "icub-logs" / "icubsim-double-touch-2015"


def transfer(
    recording: Path = RECORDING,
    *,
    trajectories: int = 200,
    hidden: int = 50,
    seed: int = 0,
    workers: int = 2,
    work: Path | None = None,
) -> dict:
    """The transfer check (module docstring) in ``work`` (a temporary folder when None); its record."""
    with tempfile.TemporaryDirectory(prefix="bench_transfer_") as tmp:
        root = Path(work or tmp)
        t0 = time.perf_counter()
        simulate(
            root / "sim",
            trajectories=trajectories,
            seed=seed,
            workers=workers,
            progress=False,
            hands="icub_sim",
        )
        t_sim = time.perf_counter() - t0
        dataset.prepare(root / "sim", root / "sim.parquet", seed=seed, stamp="tx", progress=False)
        t0 = time.perf_counter()
        summary = model.train(
            root / "sim.parquet", root / "model", recipe="fast", hidden=hidden, progress=False
        )
        t_train = time.perf_counter() - t0
        dataset.prepare(recording, root / "real.parquet", progress=False)
        pairs = dataset.learning_pairs(dataset.load(root / "real.parquet"))
        fm = model.load(root / "model")
        q, a = np.asarray(pairs.q), np.asarray(pairs.action)
        pred = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:])
        labels = np.asarray(pairs.touch).astype(bool)
        scores = np.asarray(pred.touch, dtype=float)
    labelled = [r.number for r in body.REGIONS if labels[:, r.number - 1].any()]
    per = {}
    for r in labelled:
        au = metrics.auroc(scores[:, r - 1], labels[:, r - 1])
        per[r] = {"name": body.region(r).name, "auroc": au, "positives": int(labels[:, r - 1].sum())}
    valid = [v["auroc"] for v in per.values() if v["auroc"] is not None]
    return {
        "name": "transfer: touch AUROC on the iCub_SIM recording, fast model trained on icub_sim simulation",
        "trajectories": trajectories,
        "recipe": "fast",
        "hidden": hidden,
        "seed": seed,
        "epochs": summary["epochs"],
        "train_records": summary.get("n_train"),
        "real_pairs": len(labels),
        "regions": per,
        "auroc_macro": float(np.mean(valid)) if valid else None,
        "target": ">= 0.9",
        "simulate_s": round(t_sim, 1),
        "train_s": round(t_train, 1),
    }


def run() -> dict:
    """The default transfer check (200 trajectories, 50 hidden units, seed 0)."""
    if not (RECORDING / "skin_events" / "data.log").is_file():
        return {"name": "transfer to iCub_SIM", "error": f"recording not found at {RECORDING}"}
    return transfer()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectories", type=int, default=200)
    ap.add_argument("--hidden", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", type=Path, help="keep the intermediate files in this folder")
    args = ap.parse_args()
    if not (RECORDING / "skin_events" / "data.log").is_file():
        print(json.dumps(run()))
    else:
        rec = transfer(trajectories=args.trajectories, hidden=args.hidden, seed=args.seed, work=args.work)
        print(json.dumps(rec, indent=2, default=str))

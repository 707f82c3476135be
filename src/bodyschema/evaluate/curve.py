"""The experience curve: what a recipe learns from more hours of self-touch, on the same test pairs.

The thesis had one hour of iCub_SIM experience; the simulator gives as many as asked. For each model
named in ``curve``, its recipe is retrained, with the very settings that made it (``model.json``'s
``train_kwargs``), on the first H hours of the evaluated dataset's training experience
(:func:`bodyschema.model.data.experience_subset`: training trajectories in recorded order; every test
trajectory kept), for each H below the model's own experience; the model itself is the point at its own
experience. Every point is scored by :func:`bodyschema.evaluate.scoring.score` on the same test pairs
(looked up on that module at each call, as every scorer's caller does).
Retrained models go to ``out/curve/NAME_Hh/``; the points to ``out/curve.csv``.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from bodyschema._io import atomic_open
from bodyschema.evaluate import scoring
from bodyschema.evaluate.loading import Data, load_model
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.evaluate.predictors import ModelPredictor

#: Columns of a curve point (``curve.csv``): hours in h, RMSE in deg, wall time in s; the touch AP macro
#: over all regions and over each kind of region (:func:`bodyschema.evaluate.metrics.macro_by_kind`).
COLUMNS = (
    "model",
    "recipe",
    "hours",
    "requested_hours",
    "train_pairs",
    "joint_rmse_deg_mean",
    "touch_auroc_macro",
    "touch_ap_macro",
    "touch_ap_fingertip",
    "touch_ap_palm",
    "touch_ap_forearm",
    "touch_f1_macro",
    "onset_rate",
    "taxel_auroc_macro",
    "localization_mm_median",
    "localization_mm_p90",
    "train_s",
    "path",
)
#: The columns that come from the point's scores (:func:`bodyschema.evaluate.scoring.score`); the taxel
#: ones are None on a dataset without per-taxel bits, or for a model without taxel outputs.
SCORED = COLUMNS[COLUMNS.index("joint_rmse_deg_mean") : COLUMNS.index("train_s")]


def _point(
    name: str, fm: Any, metrics: Mapping[str, Any], requested: float | None, path: Any
) -> dict[str, Any]:
    ds = (fm.config or {}).get("dataset") or {}
    summary = (fm.config or {}).get("summary") or {}
    return {
        "model": name,
        "recipe": ((fm.config or {}).get("recipe") or {}).get("name"),
        "hours": ds.get("train_hours"),
        "requested_hours": requested,
        "train_pairs": ds.get("n_train"),
        **{k: metrics.get(k) for k in SCORED},
        "train_s": summary.get("train_s"),
        "path": str(path),
    }


def experience_curve(
    models: Mapping[str, scoring.Scored],
    curve: Mapping[str, Sequence[float]],
    data: Data,
    dataset_path: str | os.PathLike[str],
    out: Path,
    progress: bool = True,
    workers: int = 1,
) -> list[dict[str, Any]]:
    """Curve points (:data:`COLUMNS`) of each model named in ``curve`` (name -> hours, h), as the module
    docstring says; ``models``: name -> :class:`bodyschema.evaluate.scoring.Scored` of the trained models.
    The retrainings are independent: ``workers`` > 1 runs them side by side in that many processes
    (:func:`bodyschema._parallel.run_jobs`, most experience first, without progress bars), each scored
    here as it finishes; the points are the same for any ``workers``."""
    from bodyschema import model
    from bodyschema._parallel import Job, run_jobs

    rows: list[dict[str, Any]] = []
    todo: list[tuple[str, float, Path, dict[str, Any]]] = []
    for name, hours in curve.items():
        if name not in models:
            raise EvaluateError(f"curve: no model named {name!r} among {sorted(models)}")
        base = models[name]
        fm = base.predictor.fm
        cfg = (fm.config or {}).get("recipe") or {}
        kwargs = cfg.get("train_kwargs")
        if not isinstance(kwargs, dict):
            raise EvaluateError(
                f"curve: model {name!r} ({base.predictor.path}) does not record the settings that trained it "
                "(model.json recipe.train_kwargs); retrain it with this bodyschema"
            )
        own = ((fm.config or {}).get("dataset") or {}).get("train_hours") or float("inf")
        rows.append(_point(name, fm, base.metrics, None, base.predictor.path))
        for h in sorted({float(h) for h in hours}):
            if not h > 0:
                raise EvaluateError(f"curve: hours must be > 0; got {h!r} for {name!r}")
            if h >= own * 0.999:
                continue  # the model itself is that point
            todo.append((name, h, Path(out) / "curve" / f"{name}_{h:g}h", kwargs))
    todo.sort(key=lambda t: -t[1])
    side_by_side = workers > 1 and len(todo) > 1
    jobs = [
        Job(
            str(i),
            functools.partial(
                model.train,
                dataset_path,
                path,
                **{**kwargs, "hours": h, "progress": progress and not side_by_side},
            ),
            model.training_memory_gb(h, bool(kwargs.get("taxels"))),
        )
        for i, (_, h, path, kwargs) in enumerate(todo)
    ]

    def scored(job: Job, seconds: float) -> None:
        name, h, path, _ = todo[int(job.name)]
        # a point needs the model's own decoding only (the others cost more than its prediction)
        p = ModelPredictor(f"{name} ({h:g} h)", load_model(path), path, decodings=False)
        rows.append(_point(name, p.fm, scoring.score(p, data, p.codec).metrics, h, path))

    run_jobs(jobs, workers, scored)
    rows.sort(key=lambda r: (r["model"], r["hours"] or 0.0))
    with atomic_open(Path(out) / "curve.csv") as fh:
        pd.DataFrame(rows, columns=list(COLUMNS)).to_csv(fh, index=False, lineterminator="\n")
    return rows

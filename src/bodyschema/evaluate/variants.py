"""The variant models of thesis Figs. 4.3 and 4.5: their training histories, given or trained here.

Fig. 4.3 sets Gaussian against sigmoidal joint targets, Fig. 4.5 the bias variants (bias in input and
hidden layer, no bias) against the input-only bias. :func:`variant_histories` reads the histories of
given variant models, or, without ``variants``, trains the variants of :data:`VARIANT_OPTIONS` with the
main model's recipe, hidden size and seed, for ``epochs`` epochs (default :data:`VARIANT_EPOCHS`), into
``out/variants/``; what became of each (its cost in s, or why it could not be trained) is recorded under
``variants`` in metrics.json.
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from bodyschema._io import write_json
from bodyschema.errors import BodyschemaError
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate.loading import load_model, model_history
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.model import recipe_config

#: Epochs of each variant model trained by evaluate() itself (when no ``variants`` are given).
VARIANT_EPOCHS = 100
#: The variants of Figs. 4.3 and 4.5 and the training options that make them.
VARIANT_OPTIONS: dict[str, dict[str, str]] = {
    "gaussian": {"joint_target": "gaussian"},
    "bias_both": {"bias": "both"},
    "bias_none": {"bias": "none"},
}


def variant_histories(
    fm: Any,
    variants: Mapping[str, str | os.PathLike[str]] | None,
    train_variants: bool,
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
    workers: int = 1,
    hours: float = 0.0,
) -> tuple[dict[str, pd.DataFrame | None], dict[str, Any]]:
    """The training histories of the variant models and what is known of each: given ones are read,
    missing ones trained here (when ``variants`` is None and ``train_variants``; side by side on
    ``workers`` processes, without progress bars, when more than one: the same models; ``hours``: the
    dataset's training experience, h, that each sees, for the memory estimate) or left empty."""
    given = dict(variants or {})
    histories: dict[str, pd.DataFrame | None] = {}
    info: dict[str, Any] = {}
    train_here = variants is None and train_variants
    if train_here:
        trained = _train_variants(recipe_config(fm), dataset_path, out, epochs, progress, workers, hours)
    for name in VARIANT_OPTIONS:
        histories[name] = None
        if name in given:
            info[name] = {"source": "given", "path": str(given[name])}
            try:
                histories[name] = model_history(load_model(given[name]))
            except EvaluateError as exc:
                info[name]["error"] = f"{type(exc).__name__}: {exc}"
        elif train_here:
            info[name] = trained[name]
            if info[name].get("trained"):
                histories[name] = model_history(load_model(info[name]["path"]))
        else:
            info[name] = {"source": None, "error": "variants not trained"}
        h = histories[name]
        if h is not None:
            info[name].update(
                epochs=int(h["epoch"].iloc[-1]),
                final_train_mse=mt.finite_or_none(h["train_mse"].iloc[-1]),
                final_test_mse=mt.finite_or_none(h["test_mse"].iloc[-1]) if "test_mse" in h else None,
            )
    return histories, info


def _train_variants(
    cfg: Mapping[str, Any],
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
    workers: int,
    hours: float,
) -> dict[str, dict[str, Any]]:
    """Train every variant of :data:`VARIANT_OPTIONS` (:func:`_train_variant`, as jobs of
    :func:`bodyschema._parallel.run_jobs` on ``workers`` processes, each estimated at
    :func:`bodyschema.model.training_memory_gb` of ``hours`` h); what each recorded, by name."""
    from bodyschema import model
    from bodyschema._parallel import Job, run_jobs

    side = workers > 1
    jobs = [
        Job(
            name,
            functools.partial(
                _train_variant, cfg, name, opts, dataset_path, out, epochs, progress and not side
            ),
            model.training_memory_gb(hours),
        )
        for name, opts in VARIANT_OPTIONS.items()
    ]
    run_jobs(jobs, workers)
    return {name: _read_variant_info(out, name) for name in VARIANT_OPTIONS}


def _train_variant(
    cfg: Mapping[str, Any],
    name: str,
    opts: Mapping[str, str],
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
) -> None:
    """Train one variant with the main model's recipe, hidden size and seed into ``out/variants/NAME``;
    what became of it (its cost in s, or why it could not be trained) into ``out/variants/NAME.json``
    (:func:`_read_variant_info`): a job of :func:`bodyschema._parallel.run_jobs`, which keeps no result."""
    from bodyschema import model

    path = out / "variants" / name
    kw: dict[str, Any] = {
        "recipe": cfg["name"],
        "hidden": cfg["hidden"],
        "seed": cfg["seed"],
        "epochs": epochs,
        "progress": progress,
        "bias": cfg["bias"],
        "joint_target": cfg["joint_target"],
    }
    if cfg["name"] == "fast":
        kw["touch_loss"] = cfg["touch_loss"]
    if cfg.get("touch_target"):
        kw["touch_target"] = cfg["touch_target"]
    kw.update(opts)
    info: dict[str, Any] = {"source": "trained", "path": str(path)}
    t0 = time.perf_counter()
    try:
        model.train(dataset_path, path, **kw)
    except BodyschemaError as exc:  # a variant that cannot be trained leaves its panel empty
        info.update(trained=False, error=f"{type(exc).__name__}: {exc}")
    else:
        info.update(
            trained=True,
            options=dict(opts),
            recipe=kw["recipe"],
            requested_epochs=epochs,
            seconds=round(time.perf_counter() - t0, 2),
        )
    write_json(out / "variants" / f"{name}.json", info)


def _read_variant_info(out: Path, name: str) -> dict[str, Any]:
    """What :func:`_train_variant` recorded of variant ``name``."""
    return json.loads((out / "variants" / f"{name}.json").read_text(encoding="utf-8"))

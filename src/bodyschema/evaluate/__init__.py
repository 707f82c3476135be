"""The evaluation stage: metrics, the thesis's figures and an HTML report of a trained forward model.

``evaluate(model_path, dataset_path, out_dir)`` writes ``metrics.json``, the PNG figures (thesis Figs.
4.3, 4.5, 4.6, 5.1-5.5 on this data, a skin map, simulator renders of touch postures) and a
self-contained ``report.html``. The metric functions (:mod:`bodyschema.evaluate.metrics`) work on plain
arrays; the baselines (:mod:`bodyschema.evaluate.baselines`) are compared in the same table.
"""

from __future__ import annotations

from bodyschema.evaluate.core import FIGURES, METRICS_FORMAT, VARIANT_EPOCHS, evaluate, load_metrics, score
from bodyschema.evaluate.metrics import (
    EvaluateError,
    auroc,
    average_precision,
    best_threshold,
    f1_scores,
    joint_errors,
    mse,
    output_mse,
    touch_metrics,
    touch_onset_leads,
    zero_action_metrics,
)

__all__ = [
    "FIGURES",
    "METRICS_FORMAT",
    "VARIANT_EPOCHS",
    "EvaluateError",
    "auroc",
    "average_precision",
    "best_threshold",
    "evaluate",
    "f1_scores",
    "joint_errors",
    "load_metrics",
    "mse",
    "output_mse",
    "score",
    "touch_metrics",
    "touch_onset_leads",
    "zero_action_metrics",
]

"""The evaluation stage: metrics, the thesis's figures and an HTML report of a trained forward model.

``evaluate(model_path, dataset_path, out_dir)`` writes ``metrics.json``, the PNG figures (thesis Figs.
4.3, 4.5, 4.6, 5.1-5.5 on this data, a skin map, simulator renders of touch postures) and a
self-contained ``report.html``, all in a fresh folder beside ``out_dir`` that is swapped in once
complete, with the report marker (:data:`bodyschema._io.REPORT_MARKER`) listing its files. The metric
functions (:mod:`bodyschema.evaluate.metrics`) work on plain arrays; every predictor
(:mod:`bodyschema.evaluate.predictors`: models, baselines, the oracle) is scored by one function,
:func:`score` (:mod:`bodyschema.evaluate.scoring`), into one table. The steps of one evaluation are
:mod:`bodyschema.evaluate.core`'s: loading (:mod:`~bodyschema.evaluate.loading`), scoring, the variants
(:mod:`~bodyschema.evaluate.variants`), the experience curve (:mod:`~bodyschema.evaluate.curve`), figures
(:mod:`~bodyschema.evaluate.figures_run`, drawn by :mod:`~bodyschema.evaluate.figures`), ``metrics.json``
(:mod:`~bodyschema.evaluate.metrics_file`) and the report (:mod:`~bodyschema.evaluate.report`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from bodyschema import _io
from bodyschema.evaluate import core
from bodyschema.evaluate.figures_run import FIGURES
from bodyschema.evaluate.metrics import (
    EvaluateError,
    auroc,
    average_precision,
    f1_scores,
    joint_errors,
    mse,
    output_mse,
    touch_metrics,
    touch_onset_leads,
    zero_action_metrics,
)
from bodyschema.evaluate.metrics_file import METRICS_FORMAT, load_metrics
from bodyschema.evaluate.scoring import score
from bodyschema.evaluate.variants import VARIANT_EPOCHS

__all__ = [
    "FIGURES",
    "METRICS_FORMAT",
    "VARIANT_EPOCHS",
    "EvaluateError",
    "auroc",
    "average_precision",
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


def evaluate(
    model_path: str | os.PathLike[str],
    dataset_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    overwrite: bool = True,
    **kw: Any,
) -> dict[str, Any]:
    """:func:`.core.evaluate` (its keyword arguments: variants, baselines, render, figures, progress, others,
    train_variants, variant_epochs, mlp_max_iter, name, curve, further, workers) into a fresh folder beside
    ``out_dir``, swapped in for ``out_dir`` once every file and the report marker are written
    (:func:`bodyschema._io.output_dir`). ``out_dir`` may be missing, an empty folder or a report
    (replaced only with ``overwrite``); anything else is refused with
    :class:`bodyschema._io.OutputError`. Paths recorded under the temporary name are rewritten to
    ``out_dir``'s."""
    name = Path(out_dir).name
    with _io.output_dir(out_dir, "report", overwrite=overwrite) as tmp:
        metrics = core.evaluate(model_path, dataset_path, tmp, **kw)
        _io.retarget(tmp, tmp.name, name)
        _io.write_report_marker(tmp)
    return _io.replace_in(metrics, tmp.name, name)

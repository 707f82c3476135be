"""``metrics.json``: what one evaluation writes of its results (:func:`assemble`), and reading it back
(:func:`load_metrics`).

The file is a JSON object with ``"format": METRICS_FORMAT`` and ``"version": METRICS_VERSION``: the model
and dataset evaluated, the table of every predictor (:func:`bodyschema.evaluate.scoring.summary` rows) with
the best one marked, the main model's metrics in detail, the variants, the experience curve, the scores on
further datasets and :data:`NOTES` on how the numbers were made. Units are in the key names (``_deg``,
``_ms``, ``_s``); MSE is eq. 4.2 per output neuron.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema import __version__
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate.loading import Data, model_history
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.evaluate.scoring import HEADLINE, Scored, best_predictor, summary
from bodyschema.model import recipe_config

METRICS_FORMAT = "bodyschema-metrics"
METRICS_VERSION = 2
#: How the numbers of metrics.json were made (its ``notes``).
NOTES: tuple[str, ...] = (
    "test_mse: eq. 4.2, mean squared error per output neuron over the test pairs, targets "
    "encoded with the model's codec",
    "joint errors: decoded next joint angles (deg), each predictor's own decoding; models also "
    "show the 'thesis' (eqs. 4.3-4.4) and 'lsq' decoders",
    "touch decisions: each predictor's own per-region thresholds, chosen on training data only "
    "(models: validation trajectories or training pairs, stored in the model); F1 at 0.5 beside",
    "macro AUROC/AP/F1: mean over the regions with at least one positive test pair "
    "(count in *_defined_regions); undefined per-region values are null",
    "onsets: per region, a 0 -> 1 step of the actual touch inside a test trajectory; predicted "
    "when the predictor's decision is set within one record of it",
    "anticipation: ms by which the predicted any-region touch began before each actual onset in a "
    "test trajectory; negative = late; never-predicted onsets counted apart",
    "zero action: predictions with action = 0 at touching test postures, against the posture's own touch",
    "taxel_level (datasets prepared with --taxels): per-taxel AUROC/AP macro over the taxels touched in "
    "the test pairs; localization: mm from each test touch's actual centre (the mean of its firing "
    "taxels, in the link's frame) to the predicted one (the score-weighted mean of the part's taxels, or "
    "of its regions' centres for region_localization); undefined predictions count as infinite errors",
)


def assemble(
    model_path: Any,
    dataset_path: Any,
    fm: Any,
    data: Data,
    main: Scored,
    entries: Mapping[str, Mapping[str, Any]],
    details: Mapping[str, Any],
    variant_info: Mapping[str, Any],
    curve_rows: Sequence[Mapping[str, Any]],
    further_scores: Mapping[str, Any],
) -> dict[str, Any]:
    """metrics.json's content: the table of every predictor (``entries``: name -> :func:`score` metrics),
    the main model's details (``main``'s metrics and :func:`main_details`), the rest as given."""
    rc = recipe_config(fm)
    mm = main.metrics
    return {
        "format": METRICS_FORMAT,
        "version": METRICS_VERSION,
        "bodyschema_version": __version__,
        "model": {"path": str(model_path), "name": main.predictor.name, "recipe": rc["name"], "settings": rc},
        "dataset": _dataset_entry(dataset_path, data),
        "predictors": {n: summary(e) for n, e in entries.items()},
        "best": best_predictor(entries),
        "best_rule": "the oracle aside, the best mean rank over "
        + ", ".join(label for _k, label, _h in HEADLINE)
        + "; ties to the lower RMSE",
        # the main model in detail
        "test_mse": mm["test_mse"],
        "train_mse": details["train_mse"],
        "history_final_test_mse": _final(fm, "test_mse"),
        "joint_rmse_deg": {**mm["joints"]["rmse_deg"], "mean": mm["joints"]["rmse_mean"]},
        "joint_mae_deg": {**mm["joints"]["mae_deg"], "mean": mm["joints"]["mae_mean"]},
        "joint_errors_by_decoder": mm["decodings"],
        "touch_auroc_macro": mm["touch_auroc_macro"],
        "touch_auroc_defined_regions": mm["touch"]["auroc_defined_regions"],
        "touch_ap_macro": mm["touch_ap_macro"],
        "touch_f1_macro": mm["touch_f1_macro"],
        "touch_f1_micro": mm["touch_f1_micro"],
        "touch_f1_macro_at_0.5": mm["touch_f1_macro_at_0.5"],
        "touch_f1_micro_at_0.5": mm["touch_f1_micro_at_0.5"],
        "touch_f1_defined_regions": mm["touch"]["f1_defined_regions"],
        "touch_thresholds": mm["thresholds"],
        "touch_per_region": mm["touch"]["per_region"],
        "onsets": mm["onsets"],
        "anticipation_ms_median": mm["anticipation"]["median_ms"],
        "anticipation": mm["anticipation"],
        "zero_action": details["zero_action"],
        "zero_action_postures": len(details["zero_idx"]),
        "variants": dict(variant_info),
        "curve": list(curve_rows),
        "further": dict(further_scores),
        "taxel_level": {
            n: _taxel_entry(e, keep_per_taxel=n == main.predictor.name)
            for n, e in entries.items()
            if e.get("available") and ("region_localization" in e or "taxel_metrics" in e)
        },
        "notes": list(NOTES),
    }


def _taxel_entry(e: Mapping[str, Any], keep_per_taxel: bool) -> dict[str, Any]:
    """A predictor's taxel-level metrics in detail (:func:`bodyschema.evaluate.taxels.score_taxels`),
    the per-taxel values only where ``keep_per_taxel``."""
    out = {k: e[k] for k in ("localization", "region_localization") if k in e}
    if "taxel_metrics" in e:
        tm = dict(e["taxel_metrics"])
        if not keep_per_taxel:
            tm.pop("per_taxel", None)
        out["taxels"] = tm
    return out


def _dataset_entry(dataset_path: Any, data: Data) -> dict[str, Any]:
    """metrics.json's ``dataset``: its path, records, pairs and how they split; touching pairs are those
    with some region's next touch > 0.5."""
    te, tr = data.test, data.train
    return {
        "path": str(dataset_path),
        "records": len(data.df),
        "pairs": len(data.q),
        "train_pairs": int(tr.size),
        "test_pairs": int(te.size),
        "test_trajectories": len(np.unique(data.trajectory[te])),
        "test_touching_pairs": int((data.touch[te].max(axis=1) > 0.5).sum()),
    }


def _final(fm: Any, col: str) -> float | None:
    """The last epoch's ``col`` of ``fm``'s training history; None without one."""
    h = model_history(fm)
    if h is None or col not in h:
        return None
    return mt.finite_or_none(h[col].iloc[-1])


def load_metrics(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``metrics.json`` written by :func:`bodyschema.evaluate.evaluate`; a wrong file is an
    :class:`EvaluateError`."""
    p = Path(path)
    try:
        obj = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise EvaluateError(
            f"{p}: cannot read metrics JSON ({exc}); expected a metrics.json from evaluate"
        ) from exc
    if not isinstance(obj, dict) or obj.get("format") != METRICS_FORMAT:
        raise EvaluateError(f"{p}: not a bodyschema metrics file (expected format {METRICS_FORMAT!r})")
    return obj

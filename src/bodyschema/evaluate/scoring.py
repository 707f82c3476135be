"""Scoring: the one function, :func:`score`, that every predictor's every row goes through, and the tables
made of its results.

:func:`score` gives a predictor's headline metrics on a dataset's test pairs; :func:`score_all` scores an
evaluation's line-up (:func:`bodyschema.evaluate.predictors.make_predictors`), :func:`generalisation`
its models on further datasets, and the experience curve (:mod:`bodyschema.evaluate.curve`) its retrained
models. Callers look :func:`score` up on this module when they call it, so that one replacement of it
(a test's spy) sees every row. :func:`summary` is a scored predictor's table row, :func:`table` the
table's entries (:func:`unavailable_entry`: the row of one that could not be scored), :func:`best_predictor`
the best of the table (:data:`HEADLINE`); :func:`main_details` what only the main model gets beside its row.

Choices where the thesis is silent:

* Encoded targets use each predictor's own codec, so a Gaussian-target model is scored against Gaussian
  codes; MSE per output neuron is eq. 4.2 averaged over neurons and test pairs. Baselines without an
  output code are scored against the main model's codec (their joints and touch encoded by it).
* Touch decisions use each predictor's own per-region thresholds, chosen on training data only (a
  model's stored ones; a baseline's on the training pairs); F1 at 0.5 is shown beside them.
* The best predictor: the oracle aside, the one with the best mean rank over next-joint RMSE, touch
  AUROC, AP and F1 at its own thresholds (a missing value ranks last); ties go to the lower RMSE.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import body
from bodyschema.coding import DECODERS
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate import predictors as pr
from bodyschema.evaluate import taxels as tx
from bodyschema.evaluate.loading import Data

#: The headline numbers of the summary table: key, label, whether higher is better.
HEADLINE: tuple[tuple[str, str, bool], ...] = (
    ("joint_rmse_deg_mean", "next-joint RMSE (deg)", False),
    ("touch_auroc_macro", "touch AUROC macro", True),
    ("touch_ap_macro", "touch AP macro", True),
    ("touch_f1_macro", "touch F1 macro @own thresholds", True),
)


@dataclass
class Scored:
    """A predictor's scores on one dataset's test pairs and its test outputs (for the figures)."""

    predictor: pr.Predictor
    metrics: dict[str, Any]
    outputs: pr.Outputs


def _joint_entry(q_pred: np.ndarray, q_true: np.ndarray) -> dict[str, Any]:
    """Per-joint and mean RMSE and MAE (deg) of predicted next joint angles ``q_pred`` (N, 14) against
    ``q_true`` (:func:`mt.joint_errors`)."""
    return mt.joint_errors(q_pred, q_true, body.JOINT_NAMES)


def score(predictor: pr.Predictor, data: Data, codec: Any) -> Scored:
    """Every headline metric of ``predictor`` on ``data``'s test pairs: the one scoring path.

    ``codec``: the output codec that predictors without an output code of their own are encoded with for
    the MSE (eq. 4.2). Metrics: ``test_mse`` (all, joints, touch), next-joint RMSE and MAE (deg; the
    predictor's own decoding, and each decoding it offers), touch AUROC/AP/F1 (:func:`mt.touch_metrics`,
    F1 at 0.5 and at the predictor's thresholds; their macro AUROC and AP per kind of region,
    ``touch_by_kind``, :func:`mt.macro_by_kind`), touch onsets predicted per region within one record
    (:func:`mt.onset_hits`), and the anticipation of touch onsets (:func:`mt.touch_onset_leads`, on the
    predictor's decisions); ``predict_s``: its prediction's wall time, s. On a dataset with per-taxel
    bits, also the taxel-level metrics (:func:`bodyschema.evaluate.taxels.score_taxels`: per-taxel
    AUROC/AP of a predictor with taxel scores, the localization error of its touches from its taxels
    and from its regions' centres; the geometry from the simulator, recorded as unavailable without it).
    """
    te = data.test
    t0 = time.perf_counter()
    out = predictor.predict(data.q[te], data.action[te])
    predict_s = time.perf_counter() - t0
    own = predictor.codec if predictor.codec is not None else codec
    raw = out.raw
    if raw is None and out.q_next is not None and own is not None:
        raw = own.encode_targets(out.q_next, np.clip(out.touch, 0.0, 1.0))
    m: dict[str, Any] = {"name": predictor.name, **predictor.describe(), "available": True}
    if raw is not None and own is not None:
        target = own.encode_targets(data.q_next[te], data.touch[te])  # the joints and the 42 regions
        m["test_mse"] = mt.output_mse(raw[:, : target.shape[1]], target, own.n_joint_out)
    else:
        m["test_mse"] = {"all": None, "joints": None, "touch": mt.mse(out.touch, data.touch[te])}
    m["joints"] = None if out.q_next is None else _joint_entry(out.q_next, data.q_next[te])
    m["joint_rmse_deg_mean"] = None if out.q_next is None else m["joints"]["rmse_mean"]
    m["joint_mae_deg_mean"] = None if out.q_next is None else m["joints"]["mae_mean"]
    m["decodings"] = {d: _joint_entry(q, data.q_next[te]) for d, q in out.decodings.items()}
    for d, je in m["decodings"].items():
        m[f"joint_rmse_deg_mean_{d}"] = je["rmse_mean"]
    tm = mt.touch_metrics(out.touch, data.touch[te], body.REGION_NAMES, thresholds=predictor.thresholds)
    m["touch"] = tm
    for key in ("auroc_macro", "ap_macro", "f1_micro_at_0.5", "f1_macro_at_0.5", "f1_micro", "f1_macro"):
        m[f"touch_{key}"] = tm[key]
    by_kind = mt.macro_by_kind(tm["per_region"], [r.kind for r in body.REGIONS])
    m["touch_by_kind"] = by_kind
    for kind, e in by_kind.items():
        m[f"touch_ap_{kind}"] = e["ap"]
    m["thresholds"] = [float(t) for t in predictor.thresholds]
    m["onsets"] = mt.onset_hits(data.touch[te], out.touched, data.trajectory[te])
    m["onset_rate"] = m["onsets"]["rate"]
    m["anticipation"] = mt.touch_onset_leads(
        data.touch[te], out.touched.astype(np.float64), data.trajectory[te], data.time[te]
    )
    m["anticipation_ms_median"] = m["anticipation"]["median_ms"]
    m["predict_s"] = round(predict_s, 3)
    if data.taxels is not None and data.taxels_now is not None:
        why: dict[str, str] = {}
        geometry = pr.safely("geometry", lambda: data.taxel_geometry, why)
        m.update(tx.score_taxels(geometry, data.taxels[te], data.taxels_now[te], out.taxels, out.touch))
        if why:
            m["localization_unavailable"] = why["geometry"]
    return Scored(predictor, m, out)


def score_all(
    predictors: Sequence[pr.Predictor], data: Data, codec: Any, unavailable: dict[str, str]
) -> list[Scored]:
    """:func:`score` of each predictor; the first (the main model) must score, any other that fails
    (the oracle without a simulator, say) is recorded in ``unavailable`` with its reason."""
    out = [score(predictors[0], data, codec)]
    for p in predictors[1:]:
        s = pr.safely(p.name, lambda p=p: score(p, data, codec), unavailable)
        if s is not None:
            out.append(s)
    return out


def table(
    scored: Sequence[Scored], expected: Sequence[str], unavailable: dict[str, str]
) -> dict[str, dict[str, Any]]:
    """The table's entries by name: each scored predictor's metrics, then a row
    (:func:`unavailable_entry`) for each ``expected`` name that was not scored, its reason taken out of
    ``unavailable`` ("not scored" without one)."""
    entries = {s.predictor.name: s.metrics for s in scored}
    for missing in [n for n in expected if n not in entries]:
        entries[missing] = unavailable_entry(missing, unavailable.pop(missing, "not scored"))
    return entries


def unavailable_entry(name: str, reason: str) -> dict[str, Any]:
    """The table row of a predictor that could not be made or scored, with the reason."""
    return {"name": name, "available": False, "reason": reason}


def best_predictor(entries: Mapping[str, Mapping[str, Any]]) -> str | None:
    """The name of the best predictor (module docstring: best mean rank over :data:`HEADLINE`, the oracle
    and unavailable ones aside; ties to the lower RMSE); None if there is none."""
    names = [n for n, e in entries.items() if e.get("available") and e.get("kind") != "oracle"]
    if not names:
        return None
    ranks = np.zeros(len(names))
    for key, _label, higher in HEADLINE:
        vals = np.array([np.nan if entries[n].get(key) is None else float(entries[n][key]) for n in names])
        keyed = np.where(np.isnan(vals), np.inf, -vals if higher else vals)
        ranks += pd.Series(keyed).rank(method="min").to_numpy()
    rmse = [entries[n].get("joint_rmse_deg_mean") for n in names]
    order = sorted(range(len(names)), key=lambda i: (ranks[i], np.inf if rmse[i] is None else rmse[i]))
    return names[order[0]]


def summary(m: Mapping[str, Any]) -> dict[str, Any]:
    """The table row of a scored predictor: headline numbers, without per-joint and per-region detail."""
    if not m.get("available", False):
        return dict(m)
    keep = (
        "name", "kind", "recipe", "path", "notes", "decoder", "thresholds_chosen_on", "available", "test_mse",
        "joint_rmse_deg_mean", "joint_mae_deg_mean", *(f"joint_rmse_deg_mean_{d}" for d in DECODERS),
        "touch_auroc_macro", "touch_ap_macro", "touch_f1_macro_at_0.5", "touch_f1_micro_at_0.5",
        "touch_f1_macro", "touch_f1_micro", "onset_rate", "anticipation_ms_median", "fit_s", "predict_s",
        "touch_by_kind", *tx.SUMMARY_KEYS,
    )  # fmt: skip
    out = {k: m.get(k) for k in keep if k in m}
    o = m.get("onsets") or {}
    out.update(onsets=o.get("n_onsets"), onsets_hit=o.get("n_hit"), onset_rate_macro=o.get("macro"))
    return out


def generalisation(
    scored: Sequence[Scored],
    datasets: Mapping[str, str | os.PathLike[str]],
    codec: Any,
    touch_target: str | None = None,
) -> dict[str, Any]:
    """Each model of ``scored`` through :func:`score` on each further dataset's test pairs (label -> path;
    e.g. a recording simulated with another seed, none of whose trajectories any model saw), labelled
    with ``touch_target`` (the main model's, as the main dataset is; None: each dataset's own)."""
    out: dict[str, Any] = {}
    models = [s.predictor for s in scored if s.predictor.kind == "model"]
    for label, path in datasets.items():
        d = Data.load(path, touch_target)
        out[label] = {
            "path": str(path),
            "test_pairs": int(d.test.size),
            "test_trajectories": len(np.unique(d.trajectory[d.test])),
            "predictors": {p.name: summary(score(p, d, codec).metrics) for p in models},
        }
    return out


def main_details(fm: Any, data: Data, scored: Scored) -> dict[str, Any]:
    """What only the main model gets: its training MSE (eq. 4.2 on the training pairs) and training-pair
    touch, and touch predicted from the posture alone (action = 0) at every touching test posture, against
    that posture's own touch (thesis Fig. 5.5, measured; at the model's thresholds)."""
    tr, te = data.train, data.test
    main = scored.predictor
    assert isinstance(main, pr.ModelPredictor)  # make_predictors puts the main model first
    p_train = main.predict(data.q[tr], data.action[tr], decodings=False)  # its raw code and touch only
    y_train = fm.codec.encode_targets(data.q_next[tr], data.touch[tr])
    idx = te[data.touch_now[te].max(axis=1) > 0.5]
    zero_touch = np.zeros((0, body.N_REGIONS))
    if idx.size:
        zero_touch = main.predict(data.q[idx], np.zeros_like(data.action[idx]), decodings=False).touch
    return {
        "train_mse": mt.output_mse(p_train.raw[:, : y_train.shape[1]], y_train, fm.codec.n_joint_out),
        "train_touch": p_train.touch,
        "zero_idx": idx,
        "zero_touch": zero_touch,
        "zero_action": mt.zero_action_metrics(
            (zero_touch > scored.predictor.thresholds).astype(np.float64), data.touch_now[idx]
        ),
    }

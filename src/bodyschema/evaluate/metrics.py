"""Metrics of the forward model, as plain functions of numpy arrays.

Every function returns Python floats (or ``None`` where a metric is undefined, for example the AUROC of a
region that never touches), so that the results go into JSON unchanged: never NaN.

Conventions: ``scores`` are predicted touch probabilities in [0, 1], shape (N, 42) or (N,); ``labels``
are the binary targets of the same shape. Joint angles are in degrees. Times are in seconds, leads are
reported in milliseconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from bodyschema._io import json_safe
from bodyschema.errors import BodyschemaError
from bodyschema.model import thresholds as _thresholds


class EvaluateError(BodyschemaError):
    """The evaluation stage got inputs that it cannot evaluate (missing files, mismatched shapes, ...)."""


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` when it is finite, else ``None`` (JSON has no NaN)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _check_same_shape(a: np.ndarray, b: np.ndarray, what: str) -> None:
    if a.shape != b.shape:
        raise EvaluateError(f"{what}: shapes differ, {a.shape} vs {b.shape}; expected equal shapes")


# ---------------------------------------------------------------------------------------------------
# errors of the network's outputs


def mse(y: np.ndarray, d: np.ndarray) -> float | None:
    """Mean squared error per output neuron, thesis eq. 4.2: ``MSE = 1/n sum_i (y_i - d_i)^2``.

    Averaged over all neurons and all records (unitless activations). ``None`` for empty input.
    """
    y = np.asarray(y, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    _check_same_shape(y, d, "mse")
    if y.size == 0:
        return None
    return finite_or_none(np.mean((y - d) ** 2))


def output_mse(y: np.ndarray, d: np.ndarray, n_joint: int) -> dict[str, float | None]:
    """Eq. 4.2 on the whole output (``all``), its first ``n_joint`` columns (``joints``) and the rest
    (``touch``)."""
    y = np.asarray(y, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    _check_same_shape(y, d, "output_mse")
    return {
        "all": mse(y, d),
        "joints": mse(y[:, :n_joint], d[:, :n_joint]),
        "touch": mse(y[:, n_joint:], d[:, n_joint:]),
    }


def joint_errors(q_pred: np.ndarray, q_true: np.ndarray, names: Sequence[str]) -> dict[str, Any]:
    """Decoded joint-angle errors, deg: per joint ``MAE = mean|e|`` and ``RMSE = sqrt(mean e^2)`` with
    ``e = q_pred - q_true``; plus their means over the joints (``mae_mean``, ``rmse_mean``)."""
    q_pred = np.asarray(q_pred, dtype=np.float64)
    q_true = np.asarray(q_true, dtype=np.float64)
    _check_same_shape(q_pred, q_true, "joint_errors")
    if q_pred.ndim != 2 or q_pred.shape[1] != len(names):
        raise EvaluateError(f"joint_errors: expected shape (N, {len(names)}), got {q_pred.shape}")
    if q_pred.shape[0] == 0:
        none = {n: None for n in names}
        return {"mae_deg": none, "rmse_deg": dict(none), "mae_mean": None, "rmse_mean": None}
    e = q_pred - q_true
    mae = np.mean(np.abs(e), axis=0)
    rmse = np.sqrt(np.mean(e**2, axis=0))
    return {
        "mae_deg": {n: finite_or_none(v) for n, v in zip(names, mae, strict=True)},
        "rmse_deg": {n: finite_or_none(v) for n, v in zip(names, rmse, strict=True)},
        "mae_mean": finite_or_none(np.mean(mae)),
        "rmse_mean": finite_or_none(np.mean(rmse)),
    }


# ---------------------------------------------------------------------------------------------------
# touch as a classification


def average_ranks(x: np.ndarray) -> np.ndarray:
    """The 1-based ranks of the values of a 1-D array, ties given the mean of the ranks they span (the
    "average" ranks of the Mann-Whitney statistic): a value ``v`` whose group of ``c`` equal values
    ends at rank ``r`` gets ``r - (c - 1) / 2``."""
    _, group, counts = np.unique(np.asarray(x, dtype=np.float64), return_inverse=True, return_counts=True)
    return (np.cumsum(counts) - (counts - 1) / 2.0)[group.ravel()]


def auroc(scores: np.ndarray, labels: np.ndarray) -> float | None:
    """Area under the ROC curve of one region, by the Mann-Whitney U statistic.

    ``AUROC = (sum of the ranks of the positives - P(P+1)/2) / (P N)`` with average ranks for ties, i.e.
    the probability that a random positive scores above a random negative (ties count 1/2). ``None``
    when there are no positives or no negatives.
    """
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(labels).ravel() > 0.5
    _check_same_shape(s, y, "auroc")
    n_pos = int(y.sum())
    n_neg = y.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return None
    ranks = average_ranks(s)
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2.0
    return finite_or_none(u / (n_pos * n_neg))


def average_precision(scores: np.ndarray, labels: np.ndarray) -> float | None:
    """Average precision of one region (:func:`bodyschema.model.thresholds.average_precision`: the step
    definition ``AP = sum_k (R_k - R_{k-1}) P_k`` that scikit-learn uses); ``None`` without positives."""
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(labels).ravel()
    _check_same_shape(s, y, "average_precision")
    return finite_or_none(_thresholds.average_precision(s, y))


def f1_scores(scores: np.ndarray, labels: np.ndarray, threshold: Any = 0.5) -> dict[str, Any]:
    """F1 of "score > threshold" against the labels, per region (columns) and pooled; ``threshold`` is
    one number, or one per region (column).

    ``micro``: F1 of the pooled counts over all regions, ``2 TP / (2 TP + FP + FN)``. ``macro``: the mean
    of the per-region F1 over the regions with at least one positive label (``n_defined`` of them);
    regions without positives get ``None`` per region and are left out of the mean.
    """
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels) > 0.5
    _check_same_shape(s, y, "f1_scores")
    if s.ndim == 1:
        s, y = s[:, None], y[:, None]
    p = s > threshold
    tp = (p & y).sum(axis=0)
    fp = (p & ~y).sum(axis=0)
    fn = (~p & y).sum(axis=0)
    per = _thresholds.f1_from_counts(tp, fp, fn)
    defined = y.sum(axis=0) > 0
    per_list = [finite_or_none(v) if d else None for v, d in zip(per, defined, strict=True)]
    macro = finite_or_none(np.mean(per[defined])) if defined.any() else None
    micro = finite_or_none(_thresholds.f1_from_counts(tp.sum(), fp.sum(), fn.sum()))
    t = np.asarray(threshold, dtype=np.float64)
    return {
        "threshold": float(t) if t.ndim == 0 else [float(v) for v in t],
        "micro": micro,
        "macro": macro,
        "per_region": per_list,
        "n_defined": int(defined.sum()),
    }


def per_region_table(
    scores: np.ndarray, labels: np.ndarray, names: Sequence[str], threshold: float = 0.5
) -> list[dict[str, Any]]:
    """One row per region: ``name``, actual ``rate`` (fraction of records touching), ``predicted_rate``
    (mean score), ``auroc``, ``ap`` (average precision) and ``f1`` at ``threshold``; ``None`` where
    undefined."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels) > 0.5
    _check_same_shape(s, y, "per_region_table")
    f1 = f1_scores(s, y, threshold)["per_region"]
    rows = []
    for j, name in enumerate(names):
        rows.append(
            {
                "region": j + 1,
                "name": name,
                "positives": int(y[:, j].sum()),
                "rate": finite_or_none(y[:, j].mean()) if len(y) else None,
                "predicted_rate": finite_or_none(s[:, j].mean()) if len(s) else None,
                "auroc": auroc(s[:, j], y[:, j]),
                "ap": average_precision(s[:, j], y[:, j]),
                "f1": f1[j],
            }
        )
    return rows


def macro(values: Sequence[float | None]) -> tuple[float | None, int]:
    """Mean of the defined (non-None) values and how many there were."""
    ok = [v for v in values if v is not None]
    return (finite_or_none(np.mean(ok)) if ok else None), len(ok)


#: The kinds of region (:attr:`bodyschema.body.Region.kind`) that :func:`macro_by_kind` averages over.
REGION_KINDS = ("fingertip", "palm", "forearm")


def macro_by_kind(table: Sequence[dict[str, Any]], kinds: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The macro AUROC and AP of :func:`per_region_table`'s rows over each kind of region: for each kind
    of :data:`REGION_KINDS`, the mean over the rows of that kind where each is defined (regions with
    positives), how many regions that was (``regions``) and their positives. ``kinds``: the kind of each
    row's region, in the table's order."""
    if len(kinds) != len(table):
        raise EvaluateError(f"macro_by_kind: {len(kinds)} kinds for {len(table)} regions; expected one each")
    out: dict[str, dict[str, Any]] = {}
    for kind in REGION_KINDS:
        rows = [r for r, k in zip(table, kinds, strict=True) if k == kind]
        ap, n = macro([r["ap"] for r in rows])
        auc, _n = macro([r["auroc"] for r in rows])
        out[kind] = {
            "auroc": auc,
            "ap": ap,
            "regions": n,
            "positives": int(sum(r["positives"] for r in rows)),
        }
    return out


def touch_metrics(
    scores: np.ndarray,
    labels: np.ndarray,
    names: Sequence[str],
    *,
    thresholds: np.ndarray | None = None,
) -> dict[str, Any]:
    """Touch classification metrics on test records.

    Per-region AUROC and AP with their macro means over the regions where they are defined; micro and
    macro F1 at 0.5, and at the predictor's own per-region ``thresholds`` (42,) where given (chosen on
    training data only, :mod:`bodyschema.model.thresholds`).
    """
    table = per_region_table(scores, labels, names)
    auc_macro, n_auc = macro([r["auroc"] for r in table])
    ap_macro, n_ap = macro([r["ap"] for r in table])
    f05 = f1_scores(scores, labels, 0.5)
    out: dict[str, Any] = {
        "auroc_macro": auc_macro,
        "auroc_defined_regions": n_auc,
        "ap_macro": ap_macro,
        "ap_defined_regions": n_ap,
        "f1_micro_at_0.5": f05["micro"],
        "f1_macro_at_0.5": f05["macro"],
        "f1_defined_regions": f05["n_defined"],
        "f1_micro": None,
        "f1_macro": None,
        "touch_mse": mse(scores, np.asarray(labels, dtype=np.float64)),
        "per_region": table,
    }
    if thresholds is not None:
        ft = f1_scores(scores, labels, thresholds)
        out.update(f1_micro=ft["micro"], f1_macro=ft["macro"])
        for row, t, f in zip(table, np.asarray(thresholds, dtype=np.float64), ft["per_region"], strict=True):
            row.update(threshold=float(t), f1_at_threshold=f)
    return out


# ---------------------------------------------------------------------------------------------------
# anticipation of touch (thesis Fig. 5.4, measured)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in a 1-D boolean array (stop exclusive)."""
    m = np.r_[False, np.asarray(mask, dtype=bool), False]
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def trajectory_blocks(trajectory: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the contiguous blocks of equal trajectory id, in record order."""
    traj = np.asarray(trajectory)
    if traj.size == 0:
        return []
    change = (np.flatnonzero(traj[1:] != traj[:-1]) + 1).tolist()
    return list(zip([0, *change], [*change, traj.size], strict=True))


def touch_onset_leads(
    actual: np.ndarray,
    predicted: np.ndarray,
    trajectory: np.ndarray,
    time_s: np.ndarray,
    threshold: float = 0.5,
) -> dict[str, Any]:
    """How long before each actual touch onset the predicted touch began, in ms.

    ``actual`` (N, 42) binary and ``predicted`` (N, 42) probabilities are reduced to "any region":
    actual ``a_t = max_j actual_tj > 0.5``, predicted ``p_t = max_j predicted_tj > threshold``. Records
    are taken in their order, grouped by ``trajectory``. An onset is a 0 -> 1 step of ``a`` inside a
    trajectory (a trajectory that starts touching has no onset there). For an onset at record i:

    * if ``p_i``: the predicted run holding i is followed back to its first record k (not past the end of
      the previous actual touch, nor the trajectory start); lead = ``time_i - time_k`` >= 0;
    * else the first record k >= i of the same actual touch with ``p_k``; lead = ``time_i - time_k`` < 0
      (late);
    * if there is no such k, the onset is "never predicted" and has no lead.

    Returns ``leads_ms`` (list, rounded to 1e-3 ms), ``median_ms``, ``q25_ms``, ``q75_ms``, ``iqr_ms``,
    ``n_onsets``,
    ``n_predicted``, ``n_never_predicted``, ``n_early`` (lead > 0), ``n_late`` (lead < 0).
    """
    a = np.asarray(actual, dtype=np.float64)
    p = np.asarray(predicted, dtype=np.float64)
    _check_same_shape(a, p, "touch_onset_leads")
    a_any = (a.max(axis=1) > 0.5) if a.ndim == 2 and a.shape[1] else a.ravel() > 0.5
    p_any = (p.max(axis=1) > threshold) if p.ndim == 2 and p.shape[1] else p.ravel() > threshold
    traj = np.asarray(trajectory)
    t = np.asarray(time_s, dtype=np.float64)
    if traj.shape[0] != a_any.shape[0] or t.shape[0] != a_any.shape[0]:
        raise EvaluateError(
            f"touch_onset_leads: trajectory ({traj.shape[0]}) and time ({t.shape[0]}) need one entry per "
            f"record ({a_any.shape[0]})"
        )
    leads: list[float] = []
    never = 0
    for lo, hi in trajectory_blocks(traj):
        a_seg, p_seg, t_seg = a_any[lo:hi], p_any[lo:hi], t[lo:hi]
        prev_end = 0  # first record after the previous actual touch run
        for start, stop in runs(a_seg):
            if start == 0:  # touching from the first record: no onset observed
                prev_end = stop
                continue
            if p_seg[start]:
                k = start
                while k - 1 >= prev_end and p_seg[k - 1]:
                    k -= 1
                leads.append((t_seg[start] - t_seg[k]) * 1000.0)
            else:
                hits = np.flatnonzero(p_seg[start:stop])
                if hits.size:
                    leads.append((t_seg[start] - t_seg[start + hits[0]]) * 1000.0)
                else:
                    never += 1
            prev_end = stop
    arr = np.round(np.asarray(leads, dtype=np.float64), 3)  # to the microsecond: clock rounding aside
    q25, med, q75 = np.percentile(arr, [25, 50, 75]) if arr.size else (None, None, None)
    return {
        "leads_ms": [float(v) for v in arr],
        "median_ms": finite_or_none(med),
        "q25_ms": finite_or_none(q25),
        "q75_ms": finite_or_none(q75),
        "iqr_ms": finite_or_none(q75 - q25) if arr.size else None,
        "n_onsets": int(arr.size + never),
        "n_predicted": int(arr.size),
        "n_never_predicted": int(never),
        "n_early": int((arr > 0).sum()),
        "n_late": int((arr < 0).sum()),
    }


def onset_hits(
    actual: np.ndarray, touched: np.ndarray, trajectory: np.ndarray, window: int = _thresholds.ONSET_WINDOW
) -> dict[str, Any]:
    """Touch onsets predicted per region: the share of actual onsets with a predicted touch nearby.

    An onset of region r is a 0 -> 1 step of ``actual[:, r]`` (binary, (N, 42)) between two records of
    one trajectory (records in order, grouped by ``trajectory``; a trajectory that starts touching has no
    onset there). It is *predicted* when ``touched[:, r]`` (the predictor's decisions, bool (N, 42)) is
    set on a record within ``window`` records of it (i - window .. i + window, inside the trajectory):
    :func:`bodyschema.model.thresholds.touch_onsets`, the definition the thresholds are chosen by.

    Returns ``n_onsets``, ``n_hit``, ``rate`` (pooled over all regions' onsets), ``macro`` (the mean of
    the per-region rates over regions with an onset, ``n_regions`` of them) and ``per_region`` (number ->
    ``[onsets, hits]``).
    """
    a = np.asarray(actual) > 0.5
    p = np.asarray(touched, dtype=bool)
    _check_same_shape(a, p, "onset_hits")
    traj = np.asarray(trajectory)
    if traj.shape[0] != a.shape[0]:
        raise EvaluateError(f"onset_hits: trajectory has {traj.shape[0]} entries for {a.shape[0]} records")
    region, near = _thresholds.touch_onsets(a, traj, window)
    hit = p[near, region[:, None]].any(axis=1)  # (K,): a decision near each onset
    onsets = np.bincount(region, minlength=a.shape[1])
    hits = np.bincount(region, weights=hit, minlength=a.shape[1]).astype(np.int64)
    has = onsets > 0
    rates = hits[has] / onsets[has]
    return {
        "window_records": int(window),
        "n_onsets": int(onsets.sum()),
        "n_hit": int(hits.sum()),
        "rate": finite_or_none(hits.sum() / onsets.sum()) if onsets.sum() else None,
        "macro": finite_or_none(rates.mean()) if has.any() else None,
        "n_regions": int(has.sum()),
        "per_region": {int(r + 1): [int(onsets[r]), int(hits[r])] for r in np.flatnonzero(has)},
    }


# ---------------------------------------------------------------------------------------------------
# touch from posture alone (thesis Fig. 5.5, measured)


def zero_action_metrics(scores: np.ndarray, actual: np.ndarray, threshold: float = 0.5) -> dict[str, Any]:
    """Touch predicted with a zero action at touching postures, against the posture's actual touch.

    ``scores`` (M, 42) are the predictions with action = 0, ``actual`` (M, 42) the touch of the same
    posture. ``region_accuracy``: fraction of the M*42 region decisions "score > threshold" that match;
    ``exact_match``: fraction of postures with all 42 right; ``any_touch_hit_rate``: fraction of postures
    (all of which touch) where some region scores > threshold; ``touched_region_recall``: fraction of the
    actually touched regions that score > threshold; ``f1_micro``.
    """
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(actual) > 0.5
    _check_same_shape(s, y, "zero_action_metrics")
    n = int(s.shape[0])
    if n == 0:
        return {
            "n_postures": 0,
            "region_accuracy": None,
            "exact_match": None,
            "any_touch_hit_rate": None,
            "touched_region_recall": None,
            "f1_micro": None,
        }
    p = s > threshold
    return {
        "n_postures": n,
        "region_accuracy": finite_or_none(np.mean(p == y)),
        "exact_match": finite_or_none(np.mean(np.all(p == y, axis=1))),
        "any_touch_hit_rate": finite_or_none(np.mean(p.any(axis=1))),
        "touched_region_recall": finite_or_none(p[y].mean()) if y.any() else None,
        "f1_micro": f1_scores(s, y, threshold)["micro"],
    }


def sanitize(obj: Any) -> Any:
    """A copy of ``obj`` fit for JSON: numpy scalars/arrays to Python, non-finite floats to ``None``."""
    return json_safe(obj)

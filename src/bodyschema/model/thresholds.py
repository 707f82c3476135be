"""Per-region touch decision thresholds: when does a touch probability mean "touched"?

A touch output is a probability-like activation in [0, 1]; a decision needs a threshold, and one 0.5 for
all 42 regions is a poor one: rare regions (a thumb tip, the forearm's edge patches) never reach it, and
the thesis's own network kept every palm and forearm output below it (§5.2). Each region ``r`` gets its
own threshold

    t_r = argmax_{t in GRID} F1_r(t),   F1_r(t) = 2 TP / (2 TP + FP + FN) of "p_r > t"

on pairs that the network was *not* fitted to where the recipe has them (the ``fast`` and ``schema``
recipes' validation trajectories), else on the training pairs (the thesis recipes, which have no
validation split). Never on test pairs. Ties go to the threshold nearest 0.5. A region without a positive
among those pairs gets the single threshold that maximises F1 pooled over all regions (micro F1); with no
positive at all, 0.5.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bodyschema import body
from bodyschema.model.network import ModelError

#: Candidate thresholds: 0.01, 0.02, ..., 0.99.
GRID = np.round(np.arange(1, 100) / 100.0, 2)


def f1_over_grid(scores: np.ndarray, labels: np.ndarray, grid: np.ndarray = GRID) -> np.ndarray:
    """F1 of "score > t" for every ``t`` in ``grid`` (NaN where TP + FP + FN = 0), from sorted scores."""
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(labels).ravel() > 0.5
    if s.shape != y.shape:
        raise ModelError(f"scores {s.shape} and labels {y.shape} differ in size")
    pos = np.sort(s[y])
    every = np.sort(s)
    n_pred = every.size - np.searchsorted(every, grid, side="right")
    tp = pos.size - np.searchsorted(pos, grid, side="right")
    return f1_from_counts(tp, n_pred - tp, pos.size - tp)


def f1_from_counts(tp: Any, fp: Any, fn: Any) -> np.ndarray:
    """``F1 = 2 TP / (2 TP + FP + FN)`` of counts (arrays or numbers); NaN where the denominator is 0."""
    tp, fp, fn = (np.asarray(v, dtype=np.float64) for v in (tp, fp, fn))
    den = 2.0 * tp + fp + fn
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 2.0 * tp / np.where(den > 0, den, 1.0), np.nan)


def average_precision(scores: np.ndarray, labels: np.ndarray) -> float | None:
    """Average precision of one region: ``AP = sum_k (R_k - R_{k-1}) P_k`` over the distinct score
    thresholds from high to low (precision P_k and recall R_k of "score >= threshold k"), the step
    definition that scikit-learn uses. ``None`` when there are no positives."""
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = (np.asarray(labels).ravel() > 0.5).astype(np.float64)
    if s.shape != y.shape:
        raise ModelError(f"scores {s.shape} and labels {y.shape} differ in size")
    n_pos = y.sum()
    if n_pos == 0:
        return None
    order = np.argsort(-s, kind="mergesort")
    s, y = s[order], y[order]
    tp = np.cumsum(y)
    fp = np.cumsum(1.0 - y)
    # the last index of each run of equal scores is where a threshold takes effect
    last = np.r_[np.nonzero(np.diff(s))[0], s.size - 1]
    tp, fp = tp[last], fp[last]
    precision = tp / (tp + fp)
    d_recall = np.diff(np.r_[0.0, tp / n_pos])
    ap = float(np.sum(d_recall * precision))
    return ap if np.isfinite(ap) else None


def macro_average_precision(scores: np.ndarray, labels: np.ndarray) -> float:
    """Mean :func:`average_precision` over the columns (regions) of ``scores``/``labels`` (N, R) that
    have a positive label; NaN when none has."""
    aps = [average_precision(scores[:, r], labels[:, r]) for r in range(np.shape(scores)[1])]
    defined = [a for a in aps if a is not None]
    return float(np.mean(defined)) if defined else float("nan")


def _best(f1: np.ndarray, grid: np.ndarray) -> float:
    f = np.nan_to_num(f1, nan=-1.0)
    best = np.flatnonzero(f == f.max())
    return float(grid[best[np.argmin(np.abs(grid[best] - 0.5))]])


def choose_thresholds(
    scores: np.ndarray, labels: np.ndarray, grid: np.ndarray = GRID
) -> tuple[np.ndarray, dict[str, Any]]:
    """Thresholds (42,) for touch ``scores`` (N, 42) against binary ``labels`` (N, 42), as the module
    docstring states; also ``{"fallback": t, "fallback_regions": [region numbers]}``."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels) > 0.5
    if s.ndim != 2 or s.shape != y.shape or s.shape[1] != body.N_REGIONS:
        raise ModelError(
            f"expected scores and labels of shape (N, {body.N_REGIONS}); got {s.shape}, {y.shape}"
        )
    fallback = _best(f1_over_grid(s, y, grid), grid) if y.any() else 0.5
    out = np.full(body.N_REGIONS, fallback)
    missing = []
    for r in range(body.N_REGIONS):
        if y[:, r].any():
            out[r] = _best(f1_over_grid(s[:, r], y[:, r], grid), grid)
        else:
            missing.append(r + 1)
    return out, {"fallback": fallback, "fallback_regions": missing}


def check_thresholds(values: Any, where: str) -> np.ndarray:
    """``values`` as a (42,) float array of thresholds in [0, 1]; a :class:`ModelError` naming ``where``
    otherwise."""
    try:
        t = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{where}: touch thresholds are not numbers ({exc})") from exc
    if t.shape != (body.N_REGIONS,) or not np.all((t >= 0.0) & (t <= 1.0)):
        raise ModelError(
            f"{where}: expected {body.N_REGIONS} touch thresholds in [0, 1]; got shape {t.shape}"
        )
    return t

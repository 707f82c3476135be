"""Per-region touch decision thresholds: when does a touch probability mean "touched"?

A touch output is a probability-like activation in [0, 1]; a decision needs a threshold, and one 0.5 for
all 42 regions is a poor one: rare regions (a thumb tip, the forearm's edge patches) never reach it, and
the thesis's own network kept every palm and forearm output below it (§5.2). Each region ``r`` gets its
own threshold, the one of the grid 0.01 ... 0.99 that maximises

    F1_r(t) = 2 TP / (2 TP + FP + FN) of "p_r > t"

among the thresholds that catch enough of the region's **touch onsets**: where the choosing pairs come
with their trajectories (records in order), an onset is a 0 -> 1 step of the region's label between two
records of one trajectory, and it is caught at ``t`` when ``p_r > t`` on a record within
:data:`ONSET_WINDOW` (1) record of it (:func:`touch_onsets`; the same definition scores onsets in
:mod:`bodyschema.evaluate`). The allowed thresholds are those that catch at least :data:`ONSET_RECALL`
(95 %) of the region's onsets, or, where none does, as many as the best of them catches. Missing a touch
altogether is the error a robot can least afford, and a threshold chosen for F1 alone often misses the
first touching record of a touch that the network is slow to believe (the README's "The model" measures
what the constraint gains and costs). Without trajectories (or ``onset_recall=None``) the rule is F1
alone.

The choosing pairs are ones that the network was *not* fitted to where the recipe has them (the ``fast``
and ``schema`` recipes' validation trajectories), else the training pairs (the thesis recipes, which have
no validation split). Never test pairs. Ties go to the threshold nearest 0.5. A region without a
positive among those pairs gets the single threshold that maximises F1 pooled over all regions (micro
F1); with no positive at all, 0.5.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bodyschema import body
from bodyschema.model.network import ModelError

#: Candidate thresholds: 0.01, 0.02, ..., 0.99.
GRID = np.round(np.arange(1, 100) / 100.0, 2)
#: Share of a region's touch onsets (in the choosing pairs) that its threshold must catch, where any does.
ONSET_RECALL = 0.95
#: An onset is caught by a positive decision this many records before or after it (or at it).
ONSET_WINDOW = 1


def touch_onsets(
    labels: np.ndarray, trajectory: np.ndarray, window: int = ONSET_WINDOW
) -> tuple[np.ndarray, np.ndarray]:
    """Every touch onset of binary ``labels`` (N, R), records in order and grouped by ``trajectory`` (N,).

    An onset of region r is a 0 -> 1 step of ``labels[:, r]`` between two records of one trajectory (a
    trajectory that starts touching has no onset there). Returns ``region`` (K,), the column of each
    onset, and ``near`` (K, 2 window + 1), the record indices i - window ... i + window of its first
    touching record i, clipped into its trajectory (the edge record repeated): a decision is *near* the
    onset when it is set on one of them. Onsets are listed by record, then region."""
    y = np.asarray(labels) > 0.5
    traj = np.asarray(trajectory)
    if y.ndim != 2 or traj.shape != (y.shape[0],):
        raise ModelError(f"expected labels (N, R) and a trajectory (N,); got {y.shape}, {traj.shape}")
    if window < 0:
        raise ModelError(f"expected an onset window >= 0 records; got {window}")
    n = y.shape[0]
    if n < 2:
        return np.zeros(0, dtype=np.intp), np.zeros((0, 2 * window + 1), dtype=np.intp)
    same = traj[1:] == traj[:-1]
    rows, region = np.nonzero(y[1:] & ~y[:-1] & same[:, None])
    rows = rows + 1  # the first touching record
    # each record's trajectory block: [first, last]
    idx = np.arange(n)
    first = np.maximum.accumulate(np.where(np.r_[True, ~same], idx, 0))
    last = np.minimum.accumulate(np.where(np.r_[~same, True], idx, n - 1)[::-1])[::-1]
    near = rows[:, None] + np.arange(-window, window + 1)[None, :]
    near = np.clip(near, first[rows][:, None], last[rows][:, None])
    return region.astype(np.intp), near


def onset_record_weights(
    labels: np.ndarray, trajectory: np.ndarray, weight: float, window: int = ONSET_WINDOW
) -> np.ndarray:
    """Per-record, per-region loss weights (N, R), float32: ``weight`` on each touching record within
    ``window`` records of one of its region's onsets (:func:`touch_onsets`; with a window of 1, the first
    two records of each touch), 1 elsewhere."""
    y = np.asarray(labels) > 0.5
    region, near = touch_onsets(y, trajectory, window)
    w = np.ones(y.shape, dtype=np.float32)
    cols = np.broadcast_to(region[:, None], near.shape)
    touching = y[near, cols]
    w[near[touching], cols[touching]] = weight
    return w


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
    scores: np.ndarray,
    labels: np.ndarray,
    trajectory: np.ndarray | None = None,
    *,
    onset_recall: float | None = ONSET_RECALL,
    grid: np.ndarray = GRID,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Thresholds (42,) for touch ``scores`` (N, 42) against binary ``labels`` (N, 42), as the module
    docstring states: per region the F1-best threshold of those that catch ``onset_recall`` of its touch
    onsets (where ``trajectory`` (N,) gives the records' trajectories, in record order; None: F1 alone).

    Also returns ``{"fallback": t, "fallback_regions": [region numbers], "onset_recall": target,
    "onsets": K, "onsets_caught": k, "onset_short_regions": [regions where no threshold catches the
    target share]}`` (the onset counts of the choosing pairs at the chosen thresholds)."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels) > 0.5
    if s.ndim != 2 or s.shape != y.shape or s.shape[1] != body.N_REGIONS:
        raise ModelError(
            f"expected scores and labels of shape (N, {body.N_REGIONS}); got {s.shape}, {y.shape}"
        )
    if onset_recall is not None and not 0.0 < onset_recall <= 1.0:
        raise ModelError(f"expected an onset recall in (0, 1] or None; got {onset_recall!r}")
    use_onsets = trajectory is not None and onset_recall is not None
    # each onset's region and the best score on the records near it (none without trajectories)
    region, peak = np.zeros(0, dtype=np.intp), np.zeros(0)
    if use_onsets:
        region, near = touch_onsets(y, trajectory)
        peak = s[near, region[:, None]].max(axis=1, initial=0.0)
    fallback = _best(f1_over_grid(s, y, grid), grid) if y.any() else 0.5
    out = np.full(body.N_REGIONS, fallback)
    missing, short = [], []
    for r in range(body.N_REGIONS):
        if not y[:, r].any():
            missing.append(r + 1)
            continue
        f1 = np.nan_to_num(f1_over_grid(s[:, r], y[:, r], grid), nan=-1.0)
        mine = region == r
        if mine.any():
            caught = (peak[mine][None, :] > grid[:, None]).mean(axis=1)
            need = min(float(onset_recall), float(caught.max()))
            if need < onset_recall:
                short.append(r + 1)
            f1 = np.where(caught >= need, f1, -2.0)
        out[r] = _best(f1, grid)
    return out, {
        "fallback": fallback,
        "fallback_regions": missing,
        "onset_recall": onset_recall if use_onsets else None,
        "onsets": int(region.size),
        "onsets_caught": int((peak > out[region]).sum()),
        "onset_short_regions": short,
    }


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

"""Touch at taxel resolution: per-taxel classification, and where on the skin a touch is predicted.

Both need a dataset prepared with ``--taxels`` (its per-taxel bits, :data:`bodyschema.body.TAXELS` order)
and are computed by :func:`bodyschema.evaluate.scoring.score` for every predictor, on the test pairs.

**Per taxel.** The AUROC and AP (:func:`.metrics.auroc`, :func:`.metrics.average_precision`) of each
taxel touched at least once in the test pairs, from a predictor's per-taxel scores; ``macro``: their
mean over those taxels.

**Localization.** A *touch* is a test pair and a skin part (a link: each arm's hand and forearm) of
which at least one taxel fires at the pair's target record. Positions ``x_i`` (m) are in the part's
link frame (:class:`Geometry`); the fingertips' follow the posture's hands (the touching arm points).

* actual: the geometric centre of the firing taxels F of the part, ``a = (1/|F|) sum_{i in F} x_i``.
  The dataset keeps which taxels fire, not their pressures, so this is skinManager's geometric centre of
  the contact rather than its pressure-weighted CoP.
* predicted, from per-taxel scores ``s_i`` in [0, 1] (a taxel model, the oracle, k-NN): the
  response-weighted mean over the part's taxels P, ``p = sum_{i in P} s_i x_i / sum_{i in P} s_i``;
* predicted, from per-region scores ``s_r`` (any predictor; a region-level model has only these): the
  same mean over the part's regions R, each at its centre ``c_r`` (the mean position of its taxels),
  ``p = sum_{r in R} s_r c_r / sum_{r in R} s_r``.
* error: ``|p - a|`` in mm. Where the part's scores sum to 0 the prediction is undefined: such a touch
  is counted (``undefined``) and enters the percentiles as an infinite error (a missed touch is not
  localized well), so a percentile is None (JSON) once it reaches them.
* ``onset``: the same over the touches whose part had no firing taxel at the pair's current record.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bodyschema import body
from bodyschema.evaluate import metrics as mt

#: The links whose touches are localized: (name, skin part), in :data:`bodyschema.body.TAXELS` order.
PARTS: tuple[tuple[str, body.SkinPart], ...] = (
    ("left_hand", body.SkinPart.LEFT_HAND),
    ("left_forearm", body.SkinPart.LEFT_FOREARM),
    ("right_hand", body.SkinPart.RIGHT_HAND),
    ("right_forearm", body.SkinPart.RIGHT_FOREARM),
)
#: Percentiles of the localization error that the metrics report.
PERCENTILES = (50, 90)


@dataclass
class Geometry:
    """Where the taxels and the regions are, for a set of pairs.

    ``positions`` (K, 736, 3) m: every taxel of :data:`bodyschema.body.TAXELS` in its link's frame, for
    K hand configurations; ``config`` (N,) int: each pair's configuration (its target posture's);
    ``centres`` (K, 42, 3) m: each region's centre, the mean of its taxels' positions.
    """

    positions: np.ndarray
    config: np.ndarray

    def __post_init__(self) -> None:
        k = len(self.positions)
        self.centres = np.zeros((k, body.N_REGIONS, 3))
        of_taxel = body.TAXEL_REGIONS
        for r in range(body.N_REGIONS):
            cols = np.flatnonzero(of_taxel == r + 1)
            if len(cols):
                self.centres[:, r] = self.positions[:, cols].mean(axis=1)

    @classmethod
    def of(cls, q_next: np.ndarray, taxels: np.ndarray, hands: str | None) -> Geometry:
        """The simulator's taxel geometry (:func:`bodyschema.sim.taxel_positions`) for the pairs'
        target postures ``q_next`` (N, 14) deg. The hand configuration only matters where a hand's
        taxels fire (``taxels`` (N, 736), the pairs' bits): the others keep configuration 0."""
        from bodyschema import sim

        kw: dict[str, Any] = {"hands": hands} if hands else {}
        hand_cols = np.isin(body.TAXELS[:, 0], [int(body.SkinPart.LEFT_HAND), int(body.SkinPart.RIGHT_HAND)])
        rows = np.flatnonzero(np.asarray(taxels)[:, hand_cols].any(axis=1))
        positions, pointing = sim.taxel_positions(np.asarray(q_next)[rows], **kw)
        config = np.zeros(len(q_next), dtype=np.int64)
        config[rows] = pointing
        return cls(positions, config)


def part_columns() -> dict[str, np.ndarray]:
    """The columns of :data:`bodyschema.body.TAXELS` on each part of :data:`PARTS`."""
    return {name: np.flatnonzero(body.TAXELS[:, 0] == int(part)) for name, part in PARTS}


def part_regions() -> dict[str, np.ndarray]:
    """The region columns (0-based) whose taxels lie on each part of :data:`PARTS`."""
    return {
        name: np.unique(body.TAXEL_REGIONS[cols][body.TAXEL_REGIONS[cols] > 0]) - 1
        for name, cols in part_columns().items()
    }


def taxel_metrics(scores: np.ndarray, labels: np.ndarray) -> dict[str, Any]:
    """Per-taxel AUROC and AP of ``scores`` (N, 736) in [0, 1] against the bits ``labels`` (N, 736), over
    the taxels with at least one positive; ``auroc_macro``, ``ap_macro``: their means, ``n_touched``:
    how many taxels they average over."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels) > 0
    if s.shape != y.shape:
        raise mt.EvaluateError(f"taxel scores have shape {s.shape}; the labels {y.shape}")
    touched = np.flatnonzero(y.any(axis=0))
    au = [mt.auroc(s[:, j], y[:, j]) for j in touched]
    ap = [mt.average_precision(s[:, j], y[:, j]) for j in touched]
    auroc_macro, _ = mt.macro(au)
    ap_macro, _ = mt.macro(ap)
    return {
        "n_touched": len(touched),
        "auroc_macro": auroc_macro,
        "ap_macro": ap_macro,
        "auroc_min": mt.finite_or_none(min((a for a in au if a is not None), default=None)),
        "per_taxel": {
            "columns": touched.tolist(),
            "auroc": au,
            "ap": ap,
        },
    }


def _weighted(w: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sum_i w_i x_i / sum_i w_i`` per row (w (n, m), x (n, m, 3)) and whether it is defined (the
    weights' sum > 0)."""
    total = w.sum(axis=1)
    ok = total > 0
    num = np.einsum("nm,nmk->nk", w, x)
    out = np.full((len(w), 3), np.nan)
    out[ok] = num[ok] / total[ok, None]
    return out, ok


def touch_errors(
    geometry: Geometry,
    truth: np.ndarray,
    truth_now: np.ndarray,
    taxel_scores: np.ndarray | None = None,
    region_scores: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The touches of the pairs (module docstring) and their localization errors (mm).

    ``truth``, ``truth_now`` (N, 736): the taxel bits at each pair's target and current record. Exactly
    one of ``taxel_scores`` (N, 736) and ``region_scores`` (N, 42) gives the prediction. Returns arrays
    over the touches: ``error_mm`` (inf where undefined), ``onset`` (bool) and ``part`` (index into
    :data:`PARTS`).
    """
    if (taxel_scores is None) == (region_scores is None):
        raise mt.EvaluateError("touch_errors: expected exactly one of taxel_scores and region_scores")
    truth = np.asarray(truth) > 0
    now = np.asarray(truth_now) > 0
    scores = np.asarray(taxel_scores if taxel_scores is not None else region_scores, dtype=np.float64)
    errs, onsets, parts = [], [], []
    regions = part_regions()
    for k, (name, cols) in enumerate(part_columns().items()):
        rows = np.flatnonzero(truth[:, cols].any(axis=1))
        if not len(rows):
            continue
        cfg = geometry.config[rows]
        x = geometry.positions[:, cols][cfg]  # (n, m, 3): each touch's configuration
        actual, _ = _weighted(truth[np.ix_(rows, cols)].astype(np.float64), x)
        if taxel_scores is not None:
            pred, ok = _weighted(scores[np.ix_(rows, cols)], x)
        else:
            rc = regions[name]
            pred, ok = _weighted(scores[np.ix_(rows, rc)], geometry.centres[:, rc][cfg])
        e = np.full(len(rows), np.inf)
        e[ok] = 1e3 * np.linalg.norm(pred[ok] - actual[ok], axis=1)
        errs.append(e)
        onsets.append(~now[np.ix_(rows, cols)].any(axis=1))
        parts.append(np.full(len(rows), k))
    return {
        "error_mm": _joined(errs, np.float64),
        "onset": _joined(onsets, bool),
        "part": _joined(parts, np.int64),
    }


def _joined(arrays: list[np.ndarray], dtype: Any) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros(0, dtype=dtype)


def error_summary(error_mm: np.ndarray) -> dict[str, Any]:
    """``n``, ``undefined`` (infinite errors) and the :data:`PERCENTILES` (mm; None where infinite or
    without touches) of localization errors; ``mean_mm`` over the defined ones."""
    e = np.asarray(error_mm, dtype=np.float64)
    finite = e[np.isfinite(e)]
    out: dict[str, Any] = {"n": int(e.size), "undefined": int(e.size - finite.size)}
    for p in PERCENTILES:
        out[f"p{p}_mm"] = mt.finite_or_none(np.percentile(e, p, method="inverted_cdf")) if e.size else None
    out["mean_mm"] = mt.finite_or_none(finite.mean()) if finite.size else None
    return out


def localization(
    geometry: Geometry,
    truth: np.ndarray,
    truth_now: np.ndarray,
    taxel_scores: np.ndarray | None = None,
    region_scores: np.ndarray | None = None,
) -> dict[str, Any]:
    """:func:`error_summary` of every touch and of the onsets, overall and per part, from
    :func:`touch_errors` (the same arguments)."""
    t = touch_errors(geometry, truth, truth_now, taxel_scores, region_scores)
    return {
        "all": error_summary(t["error_mm"]),
        "onset": error_summary(t["error_mm"][t["onset"]]),
        "parts": {name: error_summary(t["error_mm"][t["part"] == k]) for k, (name, _p) in enumerate(PARTS)},
    }


def flat(loc: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The headline numbers of a :func:`localization` result, as ``{prefix}_mm_median`` and so on."""
    return {
        f"{prefix}_mm_median": loc["all"]["p50_mm"],
        f"{prefix}_mm_p90": loc["all"]["p90_mm"],
        f"{prefix}_onset_mm_median": loc["onset"]["p50_mm"],
        f"{prefix}_onset_mm_p90": loc["onset"]["p90_mm"],
    }


def score_taxels(
    geometry: Geometry | None,
    truth: np.ndarray,
    truth_now: np.ndarray,
    taxel_scores: np.ndarray | None,
    region_scores: np.ndarray,
) -> dict[str, Any]:
    """A predictor's taxel-level metrics (the table's keys): per-taxel AUROC/AP (with ``taxel_scores``),
    localization from its taxels (``localization``, with ``taxel_scores``) and from its regions' centres
    (``region_localization``); the localizations need ``geometry`` (None: left out)."""
    m: dict[str, Any] = {}
    if taxel_scores is not None:
        tm = taxel_metrics(taxel_scores, truth)
        m.update(taxel_metrics=tm, taxel_auroc_macro=tm["auroc_macro"], taxel_ap_macro=tm["ap_macro"])
    if geometry is not None:
        if taxel_scores is not None:
            loc = localization(geometry, truth, truth_now, taxel_scores=taxel_scores)
            m.update(localization=loc, **flat(loc, "localization"))
        rloc = localization(geometry, truth, truth_now, region_scores=region_scores)
        m.update(region_localization=rloc, **flat(rloc, "region_localization"))
    return m


#: The taxel-level keys of a predictor's summary row (:func:`bodyschema.evaluate.scoring.summary`).
SUMMARY_KEYS: Sequence[str] = (
    "taxel_auroc_macro",
    "taxel_ap_macro",
    "localization_mm_median",
    "localization_mm_p90",
    "localization_onset_mm_median",
    "localization_onset_mm_p90",
    "region_localization_mm_median",
    "region_localization_mm_p90",
    "region_localization_onset_mm_median",
    "region_localization_onset_mm_p90",
    "localization_unavailable",
)

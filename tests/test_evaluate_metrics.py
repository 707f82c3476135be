"""Metrics of the evaluation stage against hand-computed values, plus property tests."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import average_precision_score, f1_score, roc_auc_score

from bodyschema.evaluate import metrics as mt

# ---------------------------------------------------------------------------------------------------
# AUROC and average precision


def test_auroc_hand_computed() -> None:
    # positives 0.35, 0.8; negatives 0.1, 0.4: pairs (pos > neg) = (0.35>0.1), (0.8>0.1), (0.8>0.4) = 3 of 4
    assert mt.auroc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == pytest.approx(0.75)
    # a tie between a positive and a negative counts one half
    assert mt.auroc([0.5, 0.5, 0.9], [0, 1, 1]) == pytest.approx((0.5 + 1.0) / 2)
    assert mt.auroc([0.2, 0.9], [0, 1]) == 1.0
    assert mt.auroc([0.9, 0.2], [0, 1]) == 0.0


def test_average_ranks_hand_computed() -> None:
    # 0.3 is rank 1; the two 0.5s span ranks 2-3 (2.5 each); 0.9 is rank 4
    assert mt.average_ranks(np.array([0.5, 0.3, 0.9, 0.5])).tolist() == [2.5, 1.0, 4.0, 2.5]


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from([-1.0, 0.0, 0.1, 0.5, 2.0]), min_size=1, max_size=50))
def test_average_ranks_match_scipy(values: list[float]) -> None:
    from scipy.stats import rankdata

    np.testing.assert_array_equal(mt.average_ranks(np.array(values)), rankdata(values))


def test_auroc_undefined_without_both_classes() -> None:
    assert mt.auroc([0.1, 0.2, 0.3], [0, 0, 0]) is None
    assert mt.auroc([0.1, 0.2], [1, 1]) is None


def test_average_precision_hand_computed() -> None:
    # ranked: 0.8 (+), 0.4 (-), 0.35 (+), 0.1 (-): recall steps 0.5 at P=1 and 0.5 at P=2/3
    assert mt.average_precision([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == pytest.approx(0.5 + 0.5 * 2 / 3)
    # tied scores form one threshold: {0.5: +, -} then 0.1 (+): R 0.5 at P 0.5, then R 1 at P 2/3
    assert mt.average_precision([0.5, 0.5, 0.1], [1, 0, 1]) == pytest.approx(0.5 * 0.5 + 0.5 * 2 / 3)
    assert mt.average_precision([0.3, 0.2], [0, 0]) is None


scores_labels = st.integers(2, 60).flatmap(
    lambda n: st.tuples(
        st.lists(st.sampled_from([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]), min_size=n, max_size=n),
        st.lists(st.integers(0, 1), min_size=n, max_size=n),
    )
)


@settings(max_examples=150, deadline=None)
@given(scores_labels)
def test_auroc_and_ap_match_scikit_learn(sl: tuple[list[float], list[int]]) -> None:
    s, y = np.array(sl[0]), np.array(sl[1])
    if 0 < y.sum() < y.size:
        assert mt.auroc(s, y) == pytest.approx(roc_auc_score(y, s), abs=1e-12)
        # reversing the scores mirrors the ROC curve
        assert mt.auroc(-s, y) == pytest.approx(1.0 - mt.auroc(s, y), abs=1e-12)
    else:
        assert mt.auroc(s, y) is None
    if y.sum() > 0:
        assert mt.average_precision(s, y) == pytest.approx(average_precision_score(y, s), abs=1e-12)


# ---------------------------------------------------------------------------------------------------
# F1 and the threshold


def test_f1_hand_computed() -> None:
    labels = np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0]])
    scores = np.array([[0.9, 0.6, 0.0], [0.2, 0.0, 0.0], [0.0, 0.7, 0.0], [0.8, 0.0, 0.0]])
    out = mt.f1_scores(scores, labels, 0.5)
    # region 1: TP 1 (row 0), FN 1 (row 1), FP 1 (row 3): F1 = 2/(2+1+1) = 0.5
    # region 2: TP 1 (row 2), FP 1 (row 0): F1 = 2/(2+1) = 2/3; region 3: no positives -> None
    assert out["per_region"][0] == pytest.approx(0.5)
    assert out["per_region"][1] == pytest.approx(2 / 3)
    assert out["per_region"][2] is None
    assert out["n_defined"] == 2
    assert out["macro"] == pytest.approx((0.5 + 2 / 3) / 2)
    # pooled: TP 2, FP 2, FN 1: 4 / (4 + 3) = 4/7
    assert out["micro"] == pytest.approx(4 / 7)
    assert out["micro"] == pytest.approx(f1_score(labels, scores > 0.5, average="micro"))


def test_touch_metrics_f1_at_per_region_thresholds() -> None:
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, (100, 42))
    # scores that rank perfectly but sit below 0.5: F1 at 0.5 is 0; at thresholds 0.2 per region, 1
    s = 0.1 + 0.2 * y
    names = [f"r{i}" for i in range(42)]
    out = mt.touch_metrics(s, y, names, thresholds=np.full(42, 0.2))
    assert out["f1_micro_at_0.5"] == 0.0
    assert out["f1_micro"] == pytest.approx(1.0) and out["f1_macro"] == pytest.approx(1.0)
    assert out["auroc_macro"] == pytest.approx(1.0)
    assert out["auroc_defined_regions"] == 42
    # one region's threshold above all its scores: that region alone loses its F1
    t = np.full(42, 0.2)
    t[5] = 0.9
    out = mt.touch_metrics(s, y, names, thresholds=t)
    assert out["per_region"][5]["f1_at_threshold"] == 0.0 and out["per_region"][5]["threshold"] == 0.9
    assert out["f1_macro"] == pytest.approx(41 / 42)


def test_onset_hits_hand_counted() -> None:
    # one trajectory of 8 records, region 1 (column 0): onsets at records 2 and 6; region 2: at 4
    actual = np.zeros((8, 42), dtype=int)
    actual[2:4, 0] = 1
    actual[6:8, 0] = 1
    actual[4:6, 1] = 1
    touched = np.zeros((8, 42), dtype=bool)
    touched[1, 0] = True  # one record early: a hit
    touched[7, 1] = True  # three records late: no hit for region 2
    out = mt.onset_hits(actual, touched, np.zeros(8))
    assert (out["n_onsets"], out["n_hit"]) == (3, 1)
    assert out["per_region"] == {1: [2, 1], 2: [1, 0]}
    assert out["rate"] == pytest.approx(1 / 3) and out["macro"] == pytest.approx(0.25)
    # a trajectory boundary between records 3 and 4: region 2 touching from a trajectory's first record
    # has no onset, and region 1's second onset is unchanged
    traj = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    out = mt.onset_hits(actual, touched, traj)
    assert out["per_region"] == {1: [2, 1]}


def test_touch_metrics_undefined_regions_are_null_and_left_out_of_macro() -> None:
    labels = np.zeros((6, 42))
    labels[:3, 0] = 1
    scores = np.zeros((6, 42))
    scores[:3, 0] = 0.9
    scores[3:, 0] = 0.2
    out = mt.touch_metrics(scores, labels, [f"r{i}" for i in range(42)])
    assert out["auroc_macro"] == 1.0
    assert out["auroc_defined_regions"] == 1
    assert out["per_region"][1]["auroc"] is None and out["per_region"][1]["ap"] is None
    assert out["f1_macro"] is None  # no thresholds given
    json.dumps(out, allow_nan=False)  # every number is finite or null


def test_macro_by_kind_hand_computed() -> None:
    """Per kind of region: the mean AP and AUROC of its regions with positives, and what they count."""
    from bodyschema import body

    labels = np.zeros((4, 42))
    scores = np.zeros((4, 42))
    labels[[0, 1], 0] = 1  # left index tip: ranked perfectly (AP 1, AUROC 1)
    scores[:, 0] = [0.9, 0.8, 0.1, 0.0]
    labels[[0], 5] = 1  # left palm 1: its positive ranked second of four (AP 1/2, AUROC 2/3)
    scores[:, 5] = [0.5, 0.7, 0.1, 0.0]
    labels[[2, 3], 26] = 1  # right palm 1: both positives ranked last (AP (1/3 + 2/4) / 2, AUROC 0)
    scores[:, 26] = [0.9, 0.8, 0.2, 0.1]
    table = mt.touch_metrics(scores, labels, body.REGION_NAMES)["per_region"]
    out = mt.macro_by_kind(table, [r.kind for r in body.REGIONS])
    assert body.REGIONS[5].kind == "palm" and body.REGIONS[26].kind == "palm"
    assert out["fingertip"] == {"auroc": 1.0, "ap": 1.0, "regions": 1, "positives": 2}
    assert out["palm"]["ap"] == pytest.approx((0.5 + (1 / 3 + 2 / 4) / 2) / 2)
    assert out["palm"]["auroc"] == pytest.approx((2 / 3 + 0.0) / 2)
    assert (out["palm"]["regions"], out["palm"]["positives"]) == (2, 3)
    assert out["forearm"] == {"auroc": None, "ap": None, "regions": 0, "positives": 0}
    with pytest.raises(mt.EvaluateError, match="kinds for 42 regions"):
        mt.macro_by_kind(table, ["palm"])


# ---------------------------------------------------------------------------------------------------
# MSE and joint errors


def test_mse_and_output_split() -> None:
    y = np.array([[0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    d = np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.0]])
    # squared errors: 0.25, 0, 0, 0, 0.25, 1 -> mean 1.5/6
    assert mt.mse(y, d) == pytest.approx(0.25)
    split = mt.output_mse(y, d, n_joint=2)
    assert split["joints"] == pytest.approx(0.5 / 4)
    assert split["touch"] == pytest.approx(1.0 / 2)
    with pytest.raises(mt.EvaluateError, match="shapes differ"):
        mt.mse(y, d[:, :2])


def test_joint_errors_hand_computed() -> None:
    q_true = np.zeros((2, 2))
    q_pred = np.array([[3.0, -1.0], [-4.0, 1.0]])
    out = mt.joint_errors(q_pred, q_true, ["a", "b"])
    assert out["mae_deg"] == {"a": 3.5, "b": 1.0}
    assert out["rmse_deg"]["a"] == pytest.approx(math.sqrt((9 + 16) / 2))
    assert out["rmse_deg"]["b"] == pytest.approx(1.0)
    assert out["mae_mean"] == pytest.approx(2.25)


# ---------------------------------------------------------------------------------------------------
# anticipation


def _sequence() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Four trajectories of 10 records, 100 ms apart, with known onsets and predicted onsets."""
    actual, pred, traj, t = [], [], [], []
    # A: actual touch from record 5; prediction > 0.5 from record 3 -> 200 ms early
    # B: actual from 4; prediction from 6 -> 200 ms late (-200)
    # C: actual from 6 to 7; never predicted
    # D: touching from record 0 (no onset); a second touch from 7 predicted from 5: but the first touch
    #    ends at 3, so the lead is bounded there: predicted run 2..9 -> followed back to 3 -> 400 ms
    spec = {
        "A": ([5, 6, 7, 8, 9], [3, 4, 5, 6, 7, 8, 9]),
        "B": ([4, 5, 6, 7], [6, 7]),
        "C": ([6, 7], []),
        "D": ([0, 1, 2, 7, 8, 9], list(range(2, 10))),
    }
    for k, (on, pon) in spec.items():
        a = np.zeros((10, 42))
        a[on, 3] = 1
        p = np.full((10, 42), 0.1)
        p[pon, 7] = 0.8
        actual.append(a)
        pred.append(p)
        traj += [k] * 10
        t.append(np.arange(10) * 0.1 + len(t) * 100.0)
    return np.vstack(actual), np.vstack(pred), np.array(traj), np.concatenate(t)


def test_anticipation_on_a_constructed_sequence() -> None:
    actual, pred, traj, t = _sequence()
    out = mt.touch_onset_leads(actual, pred, traj, t)
    assert out["leads_ms"] == pytest.approx([200.0, -200.0, 400.0])
    assert out["n_onsets"] == 4
    assert out["n_never_predicted"] == 1
    assert out["n_early"] == 2 and out["n_late"] == 1
    assert out["median_ms"] == pytest.approx(200.0)
    # percentiles of (-200, 200, 400), linear interpolation: 25th = 0, 75th = 300
    assert out["q25_ms"] == pytest.approx(0.0)
    assert out["q75_ms"] == pytest.approx(300.0)
    assert out["iqr_ms"] == pytest.approx(300.0)


def test_anticipation_does_not_cross_trajectories_and_handles_none() -> None:
    # trajectory X ends predicting touch; Y starts touching: no onset is observed in Y
    actual = np.zeros((6, 42))
    actual[3:, 0] = 1
    pred = np.zeros((6, 42))
    pred[:, 0] = 0.9
    traj = np.array(["X", "X", "X", "Y", "Y", "Y"])
    out = mt.touch_onset_leads(actual, pred, traj, np.arange(6) * 0.05)
    assert out["n_onsets"] == 0
    assert out["median_ms"] is None and out["iqr_ms"] is None
    with pytest.raises(mt.EvaluateError, match="one entry per record"):
        mt.touch_onset_leads(actual, pred, traj[:3], np.arange(6))


def test_runs_and_trajectory_blocks_hand_computed() -> None:
    assert mt.runs(np.array([1, 1, 0, 1, 0, 0, 1], dtype=bool)) == [(0, 2), (3, 4), (6, 7)]
    assert mt.runs(np.zeros(3, dtype=bool)) == [] and mt.runs(np.zeros(0, dtype=bool)) == []
    assert mt.trajectory_blocks(np.array([4, 4, 2, 2, 2, 4])) == [(0, 2), (2, 5), (5, 6)]
    assert mt.trajectory_blocks(np.array(["a"])) == [(0, 1)] and mt.trajectory_blocks(np.array([])) == []


# ---------------------------------------------------------------------------------------------------
# zero action, sanitising


def test_zero_action_metrics_hand_computed() -> None:
    actual = np.zeros((2, 42))
    actual[0, [0, 40]] = 1
    actual[1, 5] = 1
    scores = np.zeros((2, 42))
    scores[0, [0, 40]] = 0.7  # posture 0: all right
    scores[1, 6] = 0.6  # posture 1: region 6 instead of 5 (two wrong decisions)
    out = mt.zero_action_metrics(scores, actual)
    assert out["n_postures"] == 2
    assert out["region_accuracy"] == pytest.approx(1 - 2 / 84)
    assert out["exact_match"] == 0.5
    assert out["any_touch_hit_rate"] == 1.0
    assert out["touched_region_recall"] == pytest.approx(2 / 3)
    empty = mt.zero_action_metrics(np.zeros((0, 42)), np.zeros((0, 42)))
    assert empty["n_postures"] == 0 and empty["region_accuracy"] is None


def test_sanitize_makes_json_without_nan() -> None:
    obj = {
        "a": np.float32(0.5),
        "b": float("nan"),
        "c": [np.inf, 1, np.int64(3)],
        "d": np.array([1.0, np.nan]),
        "e": np.bool_(True),
        "f": None,
    }
    out = mt.sanitize(obj)
    assert out == {"a": 0.5, "b": None, "c": [None, 1, 3], "d": [1.0, None], "e": True, "f": None}
    json.dumps(out, allow_nan=False)


touch_sequences = st.integers(2, 40).flatmap(
    lambda n: st.tuples(
        st.lists(st.integers(0, 1), min_size=n, max_size=n),
        st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n),
        st.lists(st.integers(0, 2), min_size=n, max_size=n),
    )
)


@settings(max_examples=150, deadline=None)
@given(touch_sequences)
def test_anticipation_properties(seq: tuple[list[int], list[float], list[int]]) -> None:
    a, p, cut = (np.array(v) for v in seq)
    traj = np.cumsum(cut == 2)  # a new trajectory where cut == 2
    t = np.arange(a.size) * 0.02
    actual = np.zeros((a.size, 42))
    actual[:, 10] = a
    pred = np.zeros((a.size, 42))
    pred[:, 20] = p
    out = mt.touch_onset_leads(actual, pred, traj, t)
    # onsets: 0 -> 1 steps inside a trajectory
    onsets = int(np.sum((a[1:] == 1) & (a[:-1] == 0) & (traj[1:] == traj[:-1])))
    assert out["n_onsets"] == onsets == out["n_predicted"] + out["n_never_predicted"]
    assert out["n_early"] + out["n_late"] <= out["n_predicted"] == len(out["leads_ms"])
    # a lead never exceeds the trajectory's length; a perfect predictor has lead 0 everywhere
    assert all(abs(v) <= 1000 * t[-1] + 1e-9 for v in out["leads_ms"])
    perfect = mt.touch_onset_leads(actual, actual, traj, t)
    assert perfect["leads_ms"] == [0.0] * onsets and perfect["n_never_predicted"] == 0

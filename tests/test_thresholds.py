"""Per-region touch thresholds: the choice rule, and that no test pair ever takes part in it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bodyschema import body, dataset, model
from bodyschema.model.data import encode_dataset
from bodyschema.model.recipes import validation_mask
from bodyschema.model.thresholds import (
    GRID,
    choose_thresholds,
    f1_over_grid,
    macro_average_precision,
    onset_record_weights,
    touch_onsets,
)
from test_evaluate import synthetic_dataset


def test_each_region_gets_the_threshold_that_separates_it() -> None:
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, (300, body.N_REGIONS))
    # region r's positives score 0.305 + r/100, its negatives 0.1: any grid t in [0.1, 0.30 + r/100]
    # separates it perfectly; ties go to the one nearest 0.5
    r = np.arange(body.N_REGIONS)
    s = np.where(y > 0, 0.305 + r / 100.0, 0.1)
    t, info = choose_thresholds(s, y)
    np.testing.assert_allclose(t, np.minimum(0.5, 0.30 + r / 100.0))
    assert info["fallback_regions"] == []


def _slow_touches(n_touches: int = 20, hopeless: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Region 1 (column 0) touches for 6 records at a time, 10 records apart; the network is slow to
    believe each touch (0.2 on its first two records, 0.9 on the rest), and 100 untouched records, none
    near an onset, score 0.25. The first ``hopeless`` touches score 0 on their first two records and the
    one before."""
    per = 16
    y = np.zeros((n_touches * per, body.N_REGIONS), dtype=int)
    s = np.full(y.shape, 0.05)
    for k in range(n_touches):
        i = k * per + 8
        y[i : i + 6, 0] = 1
        s[i : i + 6, 0] = 0.9
        s[i : i + 2, 0] = 0.2
        if k < hopeless:
            s[i - 1 : i + 2, 0] = 0.0
        s[k * per : k * per + 5, 0] = 0.25  # early in the gap: never near an onset
    return s, y, np.repeat(np.arange(n_touches), per)


def test_the_threshold_catches_the_onsets_that_f1_alone_misses() -> None:
    s, y, traj = _slow_touches()
    assert (s[:, 0] == 0.25).sum() == 100
    # F1 alone: any t in [0.25, 0.9) gives TP 80, FN 40, FP 0 (F1 0.8), against 0.53 on [0.2, 0.25) and
    # 0.71 on [0.05, 0.2), so 0.5; it catches no onset (each onset's records -1 .. +1 score 0.05, 0.2, 0.2)
    t_f1, info_f1 = choose_thresholds(s, y)
    assert t_f1[0] == 0.5 and info_f1["onset_recall"] is None
    alone, _ = choose_thresholds(s, y, traj, onset_recall=None)
    assert alone[0] == 0.5
    # with the onsets: only t < 0.2 catches them; among those F1 is flat on [0.05, 0.2): nearest 0.5
    t, info = choose_thresholds(s, y, traj)
    assert t[0] == 0.19 and np.all(t[1:] == t_f1[1:])
    assert (info["onsets"], info["onsets_caught"], info["onset_short_regions"]) == (20, 20, [])
    tp = ((s[:, 0] > t[0]) & (y[:, 0] > 0)).sum()
    assert tp == 120


def test_where_no_threshold_catches_enough_onsets_it_catches_as_many_as_any() -> None:
    # 2 of 20 onsets score 0 near them: no threshold catches more than 90 %
    s, y, traj = _slow_touches(hopeless=2)
    t, info = choose_thresholds(s, y, traj)
    assert t[0] == 0.19 and info["onsets_caught"] == 18 and info["onset_short_regions"] == [1]
    # 1 of 20: 95 % is still within reach
    t, info = choose_thresholds(*_slow_touches(hopeless=1))
    assert t[0] == 0.19 and info["onsets_caught"] == 19 and info["onset_short_regions"] == []
    with pytest.raises(model.ModelError, match="onset recall"):
        choose_thresholds(s, y, traj, onset_recall=1.5)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(0, 40),
    st.integers(1, 6),
    st.integers(0, 3),
)
def test_touch_onsets_match_a_loop_over_records(seed: int, n: int, n_traj: int, window: int) -> None:
    rng = np.random.default_rng(seed)
    y = rng.random((n, 3)) < 0.4
    traj = np.sort(rng.integers(0, n_traj, n))
    region, near = touch_onsets(y, traj, window)
    want = []
    for i in range(1, n):
        for r in range(3):
            if traj[i] == traj[i - 1] and y[i, r] and not y[i - 1, r]:
                inside = [j for j in range(n) if traj[j] == traj[i]]
                rows = [min(max(j, inside[0]), inside[-1]) for j in range(i - window, i + window + 1)]
                want.append((r, rows))
    assert [(int(r), row.tolist()) for r, row in zip(region, near, strict=True)] == want
    assert near.shape == (len(want), 2 * window + 1)


def test_onset_weights_fall_on_the_touching_records_near_each_onset() -> None:
    # region 0: onsets at records 2 and 6 of trajectory 0; record 8 starts trajectory 1 touching (no
    # onset); region 1 never touches
    y = np.zeros((10, 2), dtype=bool)
    y[[2, 3, 4, 6, 8, 9], 0] = True
    traj = np.array([0] * 8 + [1] * 2)
    w = onset_record_weights(y, traj, 5.0)
    assert w.dtype == np.float32 and w.shape == y.shape
    # within one record of an onset and touching: 2, 3 (onset 2) and 6, 7 would be, but 7 is untouched
    assert np.flatnonzero(w[:, 0] == 5.0).tolist() == [2, 3, 6]
    assert (w[:, 1] == 1.0).all() and (w[~np.isin(np.arange(10), [2, 3, 6]), 0] == 1.0).all()


def test_macro_average_precision_leaves_out_regions_without_positives() -> None:
    # region 0: positives at ranks 2 and 4 of 4, AP = 1/2 * 1/2 + 1/2 * 2/4; region 1 ranked perfectly,
    # AP = 1; region 2: no positive, left out of the mean
    s = np.array([[0.9, 0.9, 0.5], [0.8, 0.8, 0.4], [0.7, 0.1, 0.3], [0.6, 0.2, 0.2]])
    y = np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0], [1, 0, 0]])
    assert macro_average_precision(s, y) == pytest.approx((0.25 + 0.25 + 1.0) / 2)
    assert np.isnan(macro_average_precision(s, np.zeros_like(y)))


def test_a_region_without_positives_takes_the_pooled_threshold() -> None:
    y = np.zeros((50, body.N_REGIONS), dtype=int)
    y[:20, 3] = 1
    s = np.where(y > 0, 0.7, 0.2)
    t, info = choose_thresholds(s, y)
    assert info["fallback_regions"] == [r + 1 for r in range(body.N_REGIONS) if r != 3]
    assert 0.2 <= info["fallback"] < 0.7 and np.all(t == t[3])
    t0, info0 = choose_thresholds(s, np.zeros_like(y))
    assert np.all(t0 == 0.5) and info0["fallback"] == 0.5


def test_f1_over_grid_matches_direct_counts() -> None:
    rng = np.random.default_rng(1)
    s, y = rng.random(400), rng.integers(0, 2, 400)
    f = f1_over_grid(s, y)
    for k in (0, 17, 50, 98):
        p = s > GRID[k]
        tp, fp, fn = (p & (y > 0)).sum(), (p & (y == 0)).sum(), (~p & (y > 0)).sum()
        assert f[k] == pytest.approx(2 * tp / (2 * tp + fp + fn))


@pytest.mark.parametrize("recipe", ["fast", "schema", "thesis"])
def test_thresholds_are_chosen_without_test_data(tmp_path, recipe) -> None:
    """Scramble every test pair (joints and touch) and train again: the stored thresholds must not move,
    and they must equal the choice rule applied to the pairs the recipe names (validation trajectories for
    ``fast`` and ``schema``, training pairs for ``thesis``), by the network that never trained on them
    (``schema``'s refit has: its thresholds are those of the early-stopped network)."""
    path = synthetic_dataset(tmp_path / "d.parquet", trajectories=16)
    df = dataset.load(path)
    scrambled = df.copy()
    test = scrambled["split"] == "test"
    rng = np.random.default_rng(5)
    cols = list(body.REGION_COLUMNS)
    scrambled.loc[test, cols] = rng.integers(0, 2, (int(test.sum()), len(cols))).astype(np.uint8)
    scrambled.loc[test, list(body.JOINT_NAMES)] = scrambled.loc[test, list(body.JOINT_NAMES)].to_numpy()[::-1]
    epochs = 20 if recipe == "thesis" else 4
    model.train(df, tmp_path / "a", recipe=recipe, epochs=epochs, progress=False)
    model.train(scrambled, tmp_path / "b", recipe=recipe, epochs=epochs, progress=False)
    a, b = model.load(tmp_path / "a"), model.load(tmp_path / "b")
    np.testing.assert_array_equal(a.thresholds, b.thresholds)
    th = a.config["touch_thresholds"]
    validated = recipe != "thesis"
    assert th["chosen_on"] == ("validation trajectories" if validated else "training pairs")
    pairs = dataset.learning_pairs(df)
    n_train = int((pairs.split == "train").sum())
    assert th["pairs"] == (a.config["summary"]["n_val"] if validated else n_train)
    chooser = a
    if recipe == "schema":  # the same run without the refit is the early-stopped network
        assert a.config["summary"]["refit_epochs"] == a.config["summary"]["best_epoch"] > 0
        model.train(df, tmp_path / "c", recipe=recipe, epochs=epochs, refit=False, progress=False)
        chooser = model.load(tmp_path / "c")
        assert not np.array_equal(chooser.network.weights[0], a.network.weights[0])
    # the stored values are the rule applied to exactly those pairs, by the trained network
    enc = encode_dataset(df, a.codec, dtype=a.dtype)
    rows = np.ones(len(enc.X_train), dtype=bool)
    if validated:
        hp = a.config["recipe"]["hyperparameters"]
        rows = validation_mask(
            enc.trajectory_train, enc.time_train, hp["val_fraction"], a.config["recipe"]["seed"]
        )
    assert int(rows.sum()) == th["pairs"]
    want, info = choose_thresholds(
        a.codec.touch(chooser.forward(enc.X_train[rows])),
        a.codec.touch(enc.Y_train[rows]),
        enc.trajectory_train[rows],
    )
    np.testing.assert_array_equal(a.thresholds, want)
    assert info["onsets"] > 0 and th["onsets"] == info["onsets"] and th["onset_recall"] == 0.95
    assert len(np.unique(a.thresholds)) > 1  # not one value for every region
    # and predict decides with them
    p = a.predict(pairs.q[:, :7], pairs.q[:, 7:], pairs.action[:, :7], pairs.action[:, 7:])
    np.testing.assert_array_equal(p.touched, p.touch > a.thresholds)

"""Per-region touch thresholds: the choice rule, and that no test pair ever takes part in it."""

from __future__ import annotations

import numpy as np
import pytest

from bodyschema import body, dataset, model
from bodyschema.model.data import encode_dataset
from bodyschema.model.recipes import validation_mask
from bodyschema.model.thresholds import GRID, choose_thresholds, f1_over_grid, macro_average_precision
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
    want, _ = choose_thresholds(
        a.codec.touch(chooser.forward(enc.X_train[rows])), a.codec.touch(enc.Y_train[rows])
    )
    np.testing.assert_array_equal(a.thresholds, want)
    assert len(np.unique(a.thresholds)) > 1  # not one value for every region
    # and predict decides with them
    p = a.predict(pairs.q[:, :7], pairs.q[:, 7:], pairs.action[:, :7], pairs.action[:, 7:])
    np.testing.assert_array_equal(p.touched, p.touch > a.thresholds)

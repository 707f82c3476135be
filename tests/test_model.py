"""The forward model: network formulas (eqs. 3.1-3.7), recipes, model files, prediction, real data."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import bodyschema
from bodyschema import body, dataset, model
from bodyschema.coding import NetworkCodec
from bodyschema.model import recipes
from bodyschema.model.network import Network, layer_biases, sigmoid_

# ---------------------------------------------------------------------------------------- data


def _frame(n_traj: int = 8, per: int = 30, seed: int = 0) -> pd.DataFrame:
    """Small dataset of the dataset stage's shape: minimum-jerk reaches from home to a goal posture;
    region 1 and region 27 are touched within 8 deg (2-norm over the joints) of the trajectory's goal."""
    rng = np.random.default_rng(seed)
    lo, hi = body.JOINT_LO, body.JOINT_HI
    frames = []
    for k in range(n_traj):
        goal = rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo))
        s = np.linspace(0.0, 1.0, per)[:, None]
        q = body.HOME_DEG + (goal - body.HOME_DEG) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        f = pd.DataFrame(q, columns=list(body.JOINT_NAMES))
        f.insert(0, "split", "test" if k >= n_traj - 2 else "train")
        f.insert(0, "trajectory", k)
        f.insert(0, "time", 100.0 * k + 0.2 * np.arange(per))
        near = np.linalg.norm(q - goal, axis=1) < 8.0
        for i, col in enumerate(body.REGION_COLUMNS):
            f[col] = (near & (i in (0, 26))).astype(np.uint8)
        frames.append(f)
    df = pd.concat(frames, ignore_index=True)
    df.attrs["bodyschema"] = {"source": "test"}
    return df


@pytest.fixture(scope="module")
def frame() -> pd.DataFrame:
    return _frame()


# ---------------------------------------------------------------------------------------- network


def test_forward_matches_eqs_3_1_to_3_3() -> None:
    # 2 inputs + bias -> 2 hidden -> 1 output (bias on the input layer only)
    V = np.array([[0.1, -0.2], [0.5, 0.3], [-0.4, 0.8]])  # rows: bias, x1, x2
    W = np.array([[1.5], [-2.0]])
    net = Network([V, W], layer_biases("input", 2))
    x = np.array([[1.0, 2.0]])
    f = lambda z: 1 / (1 + math.exp(-z))  # noqa: E731
    h1 = f(0.1 + 0.5 * 1 - 0.4 * 2)
    h2 = f(-0.2 + 0.3 * 1 + 0.8 * 2)
    assert net.forward(x)[0, 0] == pytest.approx(f(1.5 * h1 - 2.0 * h2), rel=1e-12)
    assert sigmoid_(np.array([0.0, 2.0]))[1] == pytest.approx(1 / (1 + math.exp(-2)))


@pytest.mark.parametrize("bias", ["input", "both", "none"])
def test_backward_is_the_delta_rule(bias: str) -> None:
    """grads = -dE/dW for E = 1/2 sum (d - y)^2, checked against central differences."""
    rng = np.random.RandomState(0)
    net = Network.uniform([4, 3, 2], bias, rng)
    x, d = rng.rand(5, 4), rng.rand(5, 2)

    def energy(n: Network) -> float:
        return 0.5 * float(np.sum((d - n.forward(x)) ** 2))

    acts = net.forward_all(x)
    y = acts[-1]
    delta = (d - y) * y * (1 - y)  # eq. 3.4
    grads = [np.zeros_like(w) for w in net.weights]
    net.backward(acts, delta, grads, [np.empty((5, 3))])
    for li, w in enumerate(net.weights):
        num = np.zeros_like(w)
        for idx in np.ndindex(w.shape):
            old = w[idx]
            w[idx] = old + 1e-6
            up = energy(net)
            w[idx] = old - 1e-6
            down = energy(net)
            w[idx] = old
            num[idx] = -(up - down) / 2e-6
        assert np.allclose(grads[li], num, atol=1e-7)
    assert [w.shape for w in net.weights] == {
        "input": [(5, 3), (3, 2)],
        "both": [(5, 3), (4, 2)],
        "none": [(4, 3), (3, 2)],
    }[bias]


def _blocked(rng: np.random.Generator) -> tuple[Network, Network, list[tuple[int, int, int, int]]]:
    """A network whose skip path is the codec's per-joint blocks (random weights in them), and the same
    weights as a full skip path."""
    blocks = NetworkCodec().joint_blocks()
    net = Network.glorot([490, 16, 322], "both", rng, dtype=np.float64, skip=True, skip_blocks=blocks)
    w = net.weights[-1]
    for r0, r1, c0, c1 in blocks:
        w[1 + r0 : 1 + r1, c0:c1] = rng.normal(size=(r1 - r0, c1 - c0))
    w[0] = rng.normal(size=322)
    return net, Network([v.copy() for v in net.weights], net.biases, skip=True), blocks


def test_a_skip_path_in_blocks_is_the_full_path_with_zeros_outside() -> None:
    rng = np.random.default_rng(4)
    net, full, blocks = _blocked(rng)
    x = rng.random((40, 490))
    np.testing.assert_allclose(net.forward(x), full.forward(x), rtol=1e-12)
    delta = rng.normal(size=(40, 322))
    g_blk, g_full = ([np.zeros_like(w) for w in net.weights] for _ in range(2))
    net.backward(net.forward_all(x), delta.copy(), g_blk, [np.empty((40, 16))])
    full.backward(full.forward_all(x), delta.copy(), g_full, [np.empty((40, 16))])
    inside = np.zeros((490, 322), dtype=bool)
    for r0, r1, c0, c1 in blocks:
        inside[r0:r1, c0:c1] = True
    np.testing.assert_allclose(g_blk[0], g_full[0], rtol=1e-12)
    skip_blk, skip_full = g_blk[1][1:491], g_full[1][1:491]
    np.testing.assert_allclose(skip_blk[inside], skip_full[inside], rtol=1e-12)
    assert not skip_blk[~inside].any()  # no gradient, so Adam leaves them at 0
    np.testing.assert_allclose(g_blk[1][491:], g_full[1][491:], rtol=1e-12)
    # the warm start: the full path's ridge fit, restricted to the blocks
    Y = rng.random((40, 322))
    recipes.ridge_output_layer(net, x, Y, 1e-3)
    recipes.ridge_output_layer(full, x, Y, 1e-3)
    assert not net.weights[1][1:491][~inside].any()
    np.testing.assert_array_equal(net.weights[1][1:491][inside], full.weights[1][1:491][inside])
    np.testing.assert_array_equal(net.weights[1][491:], full.weights[1][491:])
    assert net.copy().skip_blocks == net.astype(np.float32).skip_blocks == tuple(blocks)


def test_adam_updates_exactly_the_entries_a_gradient_reaches() -> None:
    """``gradient_support``: with per-joint skip blocks, the flattened weights' entries outside its runs
    and scattered indices are the skip rows outside the blocks, whose gradient is 0; every entry it
    names can have one. Without blocks every entry is named, in one run."""
    rng = np.random.default_rng(5)
    net, full, blocks = _blocked(rng)
    x = rng.random((40, 490))
    grads = [np.zeros_like(w) for w in net.weights]
    net.backward(net.forward_all(x), rng.normal(size=(40, 322)), grads, [np.empty((40, 16))])
    flat = np.concatenate([g.ravel() for g in grads])
    runs, scattered = recipes.gradient_support(net)
    in_runs = np.zeros(flat.size, dtype=bool)
    for r in runs:
        in_runs[r] = True
    assert not in_runs[scattered].any()  # each entry named once
    named = in_runs.copy()
    named[scattered] = True
    assert not flat[~named].any()  # nothing reachable is left out
    assert np.count_nonzero(flat[named]) == named.sum()  # every named entry has a gradient here
    n_blocks = sum((r1 - r0) * (c1 - c0) for r0, r1, c0, c1 in blocks)
    assert len(scattered) == n_blocks and (~named).sum() == 490 * 322 - n_blocks
    runs_full, scattered_full = recipes.gradient_support(full)
    assert runs_full == [slice(0, flat.size)] and len(scattered_full) == 0


def test_bad_skip_blocks_raise_model_error() -> None:
    rng = np.random.default_rng(0)
    net, full, _ = _blocked(rng)
    with pytest.raises(model.ModelError, match="nonzero weights outside"):
        Network(full.weights, full.biases, skip=True, skip_blocks=[(0, 20, 0, 20)])
    for bad, message in (
        ([(0, 491, 0, 20)], "r1 <= 490"),
        ([(5, 5, 0, 20)], "r0 < r1"),
        ([(0, 1)], "four"),
        ([(0, 20, 0, 20), (10, 30, 10, 30)], "overlaps"),
    ):
        with pytest.raises(model.ModelError, match=message):
            Network(net.weights, net.biases, skip=True, skip_blocks=bad)
    with pytest.raises(model.ModelError, match="need a skip path"):
        Network.glorot([490, 16, 322], "both", rng, skip=False, skip_blocks=[(0, 20, 0, 20)])


def test_minibatch_gathers_the_mirror_images() -> None:
    codec = NetworkCodec()
    rng = np.random.default_rng(2)
    X, Y = rng.random((5, 490)).astype(np.float32), rng.random((5, 322)).astype(np.float32)
    mirrored = codec.mirror_layout()
    picked = np.array([3, 7, 0, 9])  # pair 3, the image of pair 2, pair 0, the image of pair 4
    xb, yb = np.empty((4, 490), np.float32), np.empty((4, 322), np.float32)
    x, y, images = recipes.minibatch(X, Y, picked, xb, yb, mirrored)
    assert x is xb and y is yb and images.tolist() == [1, 3]
    inputs, outputs, _ = mirrored
    np.testing.assert_array_equal(x, np.stack([X[3], X[2, inputs], X[0], X[4, inputs]]))
    np.testing.assert_array_equal(y, np.stack([Y[3], Y[2, outputs], Y[0], Y[4, outputs]]))
    x, y, images = recipes.minibatch(X, Y, np.array([4, 1]), xb[:2], yb[:2])
    assert len(images) == 0 and np.array_equal(x, X[[4, 1]]) and np.array_equal(y, Y[[4, 1]])


def test_uniform_init_draws_like_the_thesis_code() -> None:
    net = Network.uniform([490, 50, 322], "input", np.random.RandomState(1))
    ref = np.random.RandomState(1)
    assert np.array_equal(net.weights[0], 2 * ref.random_sample((491, 50)) - 1)
    assert np.array_equal(net.weights[1], 2 * ref.random_sample((50, 322)) - 1)


# ---------------------------------------------------------------------------------------- arrays


def test_learning_arrays_encode_learning_pairs(frame: pd.DataFrame) -> None:
    (X_tr, Y_tr), (X_te, Y_te) = model.learning_arrays(frame)
    pairs = dataset.learning_pairs(frame)
    train = pairs.split == "train"
    assert X_tr.shape == (int(train.sum()), 490) and Y_tr.shape == (int(train.sum()), 322)
    assert X_te.shape == (int((~train).sum()), 490) and Y_te.shape[1] == 322
    codec = NetworkCodec()
    assert np.array_equal(X_tr, codec.encode_inputs(pairs.q[train], pairs.action[train]))
    assert np.array_equal(Y_te, codec.encode_targets(pairs.q_next[~train], pairs.touch[~train]))
    (_, Yg), _ = model.learning_arrays(frame, joint_target="gaussian")
    assert np.allclose(
        NetworkCodec(joint_target="gaussian").decode_joints(Yg), pairs.q_next[train], atol=1e-9
    )


def test_dataset_problems_raise_model_error(tmp_path: Path, frame: pd.DataFrame) -> None:
    with pytest.raises(model.ModelError, match="does not exist"):
        model.train(tmp_path / "nothing.parquet", tmp_path / "m", progress=False)
    holed = frame.copy()
    holed.loc[5, "right_elbow"] = np.nan
    with pytest.raises(model.ModelError, match=r"learning pair \d+ .* right_elbow"):
        model.train(holed, tmp_path / "m", progress=False)
    only_train = frame.assign(split="train")
    with pytest.raises(model.ModelError, match="0 test pairs"):
        model.train(only_train, tmp_path / "m", progress=False)


# ---------------------------------------------------------------------------------------- recipes


def _reference_thesis_loop(X: np.ndarray, Y: np.ndarray, epochs: int) -> list[np.ndarray]:
    """The thesis code's loop in plain form: ones column first, full-batch delta rule, alpha 0.001."""
    rs = np.random.RandomState(1)
    w0 = 2 * rs.random_sample((X.shape[1] + 1, 50)) - 1
    w1 = 2 * rs.random_sample((50, Y.shape[1])) - 1
    Xb = np.concatenate([np.ones((len(X), 1)), X], axis=1)
    for _ in range(epochs):
        h = 1 / (1 + np.exp(-Xb @ w0))
        y = 1 / (1 + np.exp(-h @ w1))
        d_out = (Y - y) * y * (1 - y)
        d_hid = d_out @ w1.T * h * (1 - h)
        w1 = w1 + 0.001 * h.T @ d_out
        w0 = w0 + 0.001 * Xb.T @ d_hid
    return [w0, w1]


def test_thesis_recipe_is_the_thesis_loop(tmp_path: Path, frame: pd.DataFrame) -> None:
    summary = model.train(frame, tmp_path / "thesis", recipe="thesis", epochs=4, progress=False)
    fm = model.load(tmp_path / "thesis")
    (X, Y), (X_te, Y_te) = model.learning_arrays(frame)
    ref = _reference_thesis_loop(X, Y, 4)
    for w, r in zip(fm.network.weights, ref, strict=True):
        assert np.allclose(w, r, rtol=1e-9, atol=1e-12)
    h = fm.history
    assert list(h["epoch"]) == [1, 2, 3, 4]
    # train MSE of epoch 1 is that of the initial weights (before the first update), as in the thesis code
    w_init = _reference_thesis_loop(X, Y, 0)
    init = Network(w_init, (True, False))
    assert h["train_mse"].iloc[0] == pytest.approx(float(np.mean((init.forward(X) - Y) ** 2)), rel=1e-10)
    final_test = float(np.mean((fm.forward(X_te) - Y_te) ** 2))
    assert h["test_mse"].iloc[-1] == pytest.approx(final_test, rel=1e-10)
    assert summary["test_mse"] == pytest.approx(final_test, rel=1e-10)
    assert summary["epochs"] == 4 and summary["recipe"] == "thesis"


def test_thesis_online_is_per_pair_delta_rule(tmp_path: Path, frame: pd.DataFrame) -> None:
    small = frame[frame["trajectory"].isin([0, 7])].iloc[np.r_[0:3, 30:33]]
    model.train(small, tmp_path / "online", recipe="thesis-online", epochs=1, shuffle=False, progress=False)
    fm = model.load(tmp_path / "online")
    (X, Y), _ = model.learning_arrays(small)
    w0, w1 = _reference_thesis_loop(X, Y, 0)
    for i in range(len(X)):  # one pair at a time, in order
        xb = np.r_[1.0, X[i]]
        h = 1 / (1 + np.exp(-xb @ w0))
        y = 1 / (1 + np.exp(-h @ w1))
        d_out = (Y[i] - y) * y * (1 - y)
        d_hid = (w1 @ d_out) * h * (1 - h)
        w1 = w1 + 0.001 * np.outer(h, d_out)
        w0 = w0 + 0.001 * np.outer(xb, d_hid)
    assert np.allclose(fm.network.weights[0], w0, rtol=1e-10, atol=1e-13)
    assert np.allclose(fm.network.weights[1], w1, rtol=1e-10, atol=1e-13)
    assert fm.config["recipe"]["hyperparameters"]["epochs"] == 1
    assert recipes.ONLINE_EPOCHS == 20


def test_fast_recipe_learns_and_stops_early(tmp_path: Path, frame: pd.DataFrame) -> None:
    summary = model.train(
        frame,
        tmp_path / "fast",
        recipe="fast",
        epochs=300,
        patience=5,
        lr=1e-2,
        batch_size=32,
        progress=False,
    )
    fm = model.load(tmp_path / "fast")
    h = fm.history
    assert set(h.columns) >= {"epoch", "train_mse", "val_mse", "test_mse", "wall_s"}
    assert summary["stopped_early"] and len(h) < 300
    assert summary["best_epoch"] == int(h["epoch"][h["val_mse"].idxmin()])
    assert fm.dtype == np.float32
    # without the ridge warm start the test MSE starts higher and falls by more than half
    cold = model.train(frame, tmp_path / "cold", recipe="fast", epochs=60, warm_start=None, progress=False)
    hc = model.load(tmp_path / "cold").history
    assert hc["test_mse"].min() < 0.5 * hc["test_mse"].iloc[0]
    assert h["test_mse"].iloc[0] < hc["test_mse"].iloc[0]
    assert summary["test_mse"] < cold["test_mse"] + 0.01
    assert summary["n_val"] > 0 and summary["n_fit"] + summary["n_val"] == summary["n_train"]


def test_fast_options_layers_bias_bce(tmp_path: Path, frame: pd.DataFrame) -> None:
    model.train(
        frame,
        tmp_path / "deep",
        recipe="fast",
        epochs=3,
        layers=(30, 20),
        bias="both",
        touch_loss="bce",
        progress=False,
    )
    fm = model.load(tmp_path / "deep")
    assert fm.network.sizes == [490, 30, 20, 322] and fm.network.biases == (True, True, True)
    assert fm.config["recipe"]["touch_loss"] == "bce"


def test_fast_recipe_can_stop_on_validation_ap(tmp_path: Path, frame: pd.DataFrame) -> None:
    summary = model.train(
        frame, tmp_path / "ap", recipe="fast", epochs=40, patience=3, touch_loss="bce", stop_on="ap",
        lr=1e-2, batch_size=32, progress=False,
    )  # fmt: skip
    h = model.load(tmp_path / "ap").history
    # the kept epoch is the one of the best validation AP (macro over the regions touched there), and the
    # run ended `patience` epochs after it or at the epoch cap
    best = int(h["epoch"][h["val_ap"].idxmax()])
    assert summary["best_epoch"] == best and summary["best_val_ap"] == pytest.approx(h["val_ap"].max())
    assert int(h["epoch"].iloc[-1]) in (best + 3, 40)
    assert ((h["val_ap"] >= 0) & (h["val_ap"] <= 1)).all()
    recipe = model.load(tmp_path / "ap").config["recipe"]
    assert recipe["hyperparameters"]["stop_on"] == recipe["train_kwargs"]["stop_on"] == "ap"
    assert summary["stopped_on"] == "ap"
    # no touch anywhere: AP is undefined, and the stop falls back to the recipe's loss
    untouched = frame.copy()
    untouched[list(body.REGION_COLUMNS)] = 0
    summary = model.train(
        untouched, tmp_path / "ap0", recipe="fast", epochs=5, touch_loss="bce", stop_on="ap", progress=False
    )
    assert summary["stopped_on"] == "loss" and "val_loss" in model.load(tmp_path / "ap0").history


def test_fast_can_weigh_the_touch_loss_at_onsets(tmp_path: Path, frame: pd.DataFrame) -> None:
    kw = dict(recipe="fast", epochs=3, touch_loss="bce", mirror=True, progress=False)
    model.train(frame, tmp_path / "plain", **kw)
    model.train(frame, tmp_path / "onsets", onset_weight=10.0, **kw)
    plain, weighted = model.load(tmp_path / "plain"), model.load(tmp_path / "onsets")
    assert plain.config["recipe"]["hyperparameters"]["onset_weight"] == 1.0
    assert weighted.config["recipe"]["hyperparameters"]["onset_weight"] == 10.0
    # the same first weights and minibatches, a different loss: a different network
    assert not np.array_equal(plain.network.weights[0], weighted.network.weights[0])
    with pytest.raises(model.ModelError, match="onset weight"):
        model.train(frame, tmp_path / "bad", onset_weight=0.0, **kw)
    with pytest.raises(model.ModelError, match="unknown setting"):
        model.train(frame, tmp_path / "bad", onset_weight=2.0, progress=False)  # the thesis recipe


def test_fast_drops_its_learning_rate_once_at_the_plateau(tmp_path: Path, frame: pd.DataFrame) -> None:
    weights: dict[int, np.ndarray] = {}

    def keep(epoch: int, net: Network, row: dict[str, float]) -> None:
        weights[epoch] = net.weights[0].copy()

    kw = dict(recipe="fast", epochs=40, patience=1, lr=1e-2, batch_size=32, touch_loss="bce", progress=False)
    summary = model.train(frame, tmp_path / "a", anneal=1e-6, callback=keep, **kw)
    h = model.load(tmp_path / "a").history.set_index("epoch")
    at = summary["annealed_after"]
    assert at is not None and at > summary["lr_epochs"]  # a plateau: patience 1 epoch past the best
    assert (h.loc[1:at, "lr"] == 1e-2).all() and np.allclose(h.loc[at + 1 :, "lr"], 1e-8)
    # on from the best weights before the plateau (at a rate this small they barely move), not the last
    best = summary["lr_epochs"]
    assert np.allclose(weights[at + 1], weights[best], atol=1e-5)
    assert not np.allclose(weights[at], weights[best], atol=1e-5)
    assert int(h.index[-1]) in (max(summary["best_epoch"], at) + recipes.ANNEAL_PATIENCE, 40)
    assert model.load(tmp_path / "a").config["recipe"]["hyperparameters"]["anneal"] == 1e-6
    # without it, the first plateau ends the run
    plain = model.train(frame, tmp_path / "b", **kw)
    assert plain["annealed_after"] is None and plain["annealed_epochs"] == 0
    assert plain["lr_epochs"] == plain["best_epoch"]
    for bad in (0.0, 1.0, "fast"):
        with pytest.raises(model.ModelError, match="anneal factor"):
            model.train(frame, tmp_path / "bad", anneal=bad, **kw)


def test_a_fixed_schedule_drops_the_rate_after_its_epochs(frame: pd.DataFrame) -> None:
    enc = model.data.encode_dataset(frame, NetworkCodec(), dtype=np.float32)
    kw = dict(epochs=4, val_fraction=0.0, patience=9, progress=False)
    fit = recipes.fit_fast(enc, anneal=0.5, anneal_after=3, **kw)
    lr = fit.history.set_index("epoch")["lr"]
    assert list(lr.loc[1:]) == [3e-3, 3e-3, 3e-3, 1.5e-3]
    assert fit.info["annealed_after"] == 3
    assert fit.info["lr_epochs"] + fit.info["annealed_epochs"] == fit.info["best_epoch"]
    # every epoch of a fixed schedule runs, even where the rate is too small to change the fit any more
    slow = recipes.fit_fast(enc, **{**kw, "epochs": 8}, anneal=1e-9, anneal_after=2)
    assert list(slow.history["epoch"]) == list(range(9))
    with pytest.raises(model.ModelError, match="anneal_after"):
        recipes.fit_fast(enc, anneal_after=3, **kw)


def test_schema_refits_on_the_schedule_its_early_stopped_run_annealed_on(
    tmp_path: Path, frame: pd.DataFrame
) -> None:
    # settings under which this small run's loss reaches a plateau and improves again after the drop
    kw = dict(epochs=40, patience=1, lr=3e-2, stop_on="loss", batch_size=32, progress=False)
    summary = model.train(frame, tmp_path / "s", recipe="schema", **kw)
    at_lr, annealed = summary["lr_epochs"], summary["annealed_epochs"]
    assert annealed > 0 and summary["annealed_after"] >= at_lr + 1
    assert summary["best_epoch"] == summary["annealed_after"] + annealed
    h = model.load(tmp_path / "s").history
    refit = h[h["stage"] == "refit"].set_index("epoch")["lr"].iloc[1:]
    assert summary["refit_epochs"] == at_lr + annealed == len(refit)
    np.testing.assert_allclose(refit, [3e-2] * at_lr + [3e-3] * annealed)


def test_validation_split_by_trajectory_or_time() -> None:
    traj = np.repeat(np.arange(10), 5)
    mask = recipes.validation_mask(traj, np.arange(50.0), 0.2, seed=1)
    held = np.unique(traj[mask])
    assert len(held) == 2 and all(mask[traj == t].all() for t in held)
    one = recipes.validation_mask(np.zeros(20, int), np.arange(20.0)[::-1], 0.25, seed=1)
    assert one.sum() == 5 and np.array_equal(np.flatnonzero(one), np.arange(5))  # the 5 latest rows


def test_bad_settings_raise_model_error(tmp_path: Path, frame: pd.DataFrame) -> None:
    for kw, msg in [
        ({"recipe": "sgd"}, "unknown recipe"),
        ({"bias": "hidden"}, "bias mode"),
        ({"touch_loss": "bce"}, "needs recipe 'fast'"),
        ({"momentun": 0.9}, "unknown setting"),
        ({"joint_target": "cosine"}, "joint target"),
        ({"epochs": 0}, "epochs >= 1"),
        ({"recipe": "fast", "stop_on": "auroc"}, "unknown stop_on"),
    ]:
        with pytest.raises(model.ModelError, match=msg):
            model.train(frame, tmp_path / "bad", progress=False, **kw)


def test_progress_bar_on_stderr(
    tmp_path: Path, frame: pd.DataFrame, capsys: pytest.CaptureFixture[str]
) -> None:
    model.train(frame, tmp_path / "p", epochs=2, progress=True)
    assert "train thesis" in capsys.readouterr().err
    model.train(frame, tmp_path / "q", epochs=2, progress=False)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------------------------------- files, predict


def test_schema_learns_from_mirror_images_and_a_per_joint_direct_path(
    tmp_path: Path, frame: pd.DataFrame
) -> None:
    summary = model.train(frame, tmp_path / "schema", recipe="schema", epochs=3, progress=False)
    fm = model.load(tmp_path / "schema")
    hyper = fm.config["recipe"]["hyperparameters"]
    assert hyper["mirror"] is True and hyper["skip"] == "joint"
    assert fm.network.sizes[1:-1] == [256, 128, 128] == hyper["layers"]  # three hidden layers by default
    # every fitting pair and its image; validation (and so the thresholds) on recorded pairs only
    assert (
        summary["n_mirrored"] == summary["n_fit"]
        and summary["n_fit"] + summary["n_val"] == summary["n_train"]
    )
    assert fm.config["touch_thresholds"]["pairs"] == summary["n_val"]
    assert fm.network.skip_blocks == tuple(NetworkCodec().joint_blocks())
    assert json.loads((tmp_path / "schema" / "model.json").read_text())["network"]["skip_blocks"][1] == [
        280,
        295,
        0,
        20,
    ]
    inside = np.zeros((490, 322), dtype=bool)
    for r0, r1, c0, c1 in fm.network.skip_blocks:
        inside[r0:r1, c0:c1] = True
    skip = fm.network.weights[-1][1:491]
    assert not skip[~inside].any() and skip[inside].any()  # trained inside its blocks only
    for w in fm.network.weights:  # no weight so small that its products with input codes are subnormal
        assert not np.any((w != 0) & (np.abs(w) < recipes.TINY_WEIGHT))
    plain = model.train(
        frame, tmp_path / "plain", recipe="schema", epochs=3, mirror=False, refit=False, progress=False
    )
    assert plain["n_mirrored"] == 0 and plain["n_fit"] == summary["n_fit"]
    # the refit: the chosen epochs again, from the same first weights, on the validation pairs too
    h = fm.history
    assert list(h["stage"].unique()) == ["select", "refit"]
    refit = h[h["stage"] == "refit"].set_index("epoch")
    assert summary["refit_epochs"] == summary["lr_epochs"] + summary["annealed_epochs"] == refit.index.max()
    # on the early-stopped run's schedule: its epochs at lr, then those after the drop
    lr = hyper["lr"]
    expected = np.where(refit.index[1:] <= summary["lr_epochs"], lr, lr * hyper["anneal"])
    np.testing.assert_allclose(refit["lr"].iloc[1:], expected)
    assert summary["refit_n_fit"] == summary["n_train"] == summary["refit_n_mirrored"]
    assert hyper["refit"] is True and plain["epochs"] == 3


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, frame: pd.DataFrame) -> Path:
    out = tmp_path_factory.mktemp("model") / "thesis"
    model.train(frame, out, recipe="thesis", epochs=30, progress=False)
    return out


def test_model_directory_contents(trained: Path, frame: pd.DataFrame) -> None:
    assert {p.name for p in trained.iterdir()} == {"model.json", "weights.npz", "history.csv"}
    doc = json.loads((trained / "model.json").read_text())
    assert doc["format"] == model.FORMAT and doc["version"] == model.VERSION
    assert doc["bodyschema_version"] == bodyschema.__version__
    assert doc["codec"]["joint_target"] == "sigmoid" and doc["codec"]["n_inputs"] == 490
    assert doc["recipe"]["name"] == "thesis" and doc["recipe"]["hyperparameters"]["alpha"] == 0.001
    assert doc["network"]["sizes"] == [490, 50, 322] and doc["network"]["layer_bias"] == [True, False]
    assert len(doc["dataset"]["fingerprint"]) == 64
    shifted = frame.assign(left_elbow=frame["left_elbow"] + 1.0)
    assert model.data.encode_dataset(shifted, NetworkCodec()).fingerprint != doc["dataset"]["fingerprint"]
    hist = pd.read_csv(trained / "history.csv")
    assert len(hist) == 30 and list(hist.columns[:3]) == ["epoch", "train_mse", "test_mse"]


def test_reloaded_model_predicts_identically(trained: Path, frame: pd.DataFrame, tmp_path: Path) -> None:
    fm = model.load(trained)
    pairs = dataset.learning_pairs(frame)
    q, a = pairs.q, pairs.action
    p1 = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:])
    # save again elsewhere and reload: identical predictions
    model.io.save(fm, tmp_path / "copy", {k: v for k, v in fm.config.items() if k in ("recipe", "dataset")})
    p2 = model.load(tmp_path / "copy").predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:])
    assert np.array_equal(p1.raw, p2.raw) and np.array_equal(p1.q_next, p2.q_next)
    assert (
        p1.q_next.shape == (len(q), 14) and p1.touch.shape == (len(q), 42) and p1.raw.shape == (len(q), 322)
    )
    assert np.array_equal(p1.raw, fm.forward(fm.encode(q, a)))
    assert np.array_equal(p1.q_next, fm.codec.decode_joints(p1.raw))
    assert np.array_equal(p1.touch, p1.raw[:, 280:])
    p32 = fm.astype(np.float32).predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:])
    assert p32.raw.dtype == np.float32 and np.allclose(p32.raw, p1.raw, atol=1e-5)
    lsq = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:], decoder="lsq")
    assert np.all((lsq.q_next >= body.JOINT_LO) & (lsq.q_next <= body.JOINT_HI))
    with pytest.raises(model.ModelError, match=r"\(N, 7\)"):
        fm.predict(q[:, :6], q[:, 7:], a[:, :7], a[:, 7:])
    with pytest.raises(model.ModelError, match="decoder"):
        fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:], decoder="median")


def test_predict_blocks_and_threads_do_not_change_results(trained: Path) -> None:
    fm = model.load(trained).astype(np.float32)
    rng = np.random.default_rng(5)
    n = 2 * 4096 + 17  # three blocks
    q = rng.uniform(body.JOINT_LO - 5, body.JOINT_HI + 5, size=(n, 14))  # some beyond the limits
    a = rng.uniform(-30, 30, size=(n, 14))
    one = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:], workers=1)
    two = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:], workers=2)
    assert np.array_equal(one.raw, two.raw) and np.array_equal(one.q_next, two.q_next)
    # a block of another size may take another BLAS kernel (a different order of the float32 sums): the
    # same outputs up to rounding, not to the bit
    head = fm.predict(q[:100, :7], q[:100, 7:], a[:100, :7], a[:100, 7:])
    np.testing.assert_allclose(head.raw, one.raw[:100], rtol=0, atol=1e-6)
    lo, hi = np.r_[body.JOINT_LO], np.r_[body.JOINT_HI]
    assert one.clipped["q"] == int(np.sum((q < lo) | (q > hi)))
    assert one.clipped["action"] == int(np.sum(np.abs(a) > 25))
    with pytest.raises(model.ModelError, match="NaN or infinite"):
        fm.predict(np.full((2, 7), np.nan), q[:2, 7:], a[:2, :7], a[:2, 7:])


def test_untrained_is_the_initial_draw(trained: Path, frame: pd.DataFrame, tmp_path: Path) -> None:
    fm = model.load(trained)
    net = model.untrained(fm)
    ref = np.random.RandomState(1)
    assert np.array_equal(net.weights[0], 2 * ref.random_sample((491, 50)) - 1)
    # a fast run with a vanishing learning rate keeps its initial draw
    model.train(frame, tmp_path / "f", recipe="fast", epochs=1, lr=1e-12, warm_start=None, progress=False)
    ff = model.load(tmp_path / "f")
    first = model.untrained(ff)
    assert first.dtype == np.float32 and first.sizes == ff.network.sizes
    for w0, w1 in zip(first.weights, ff.network.weights, strict=True):
        assert np.allclose(w0, w1, atol=recipes.TINY_WEIGHT)  # but for the tiny weights, flushed to 0


def test_bad_model_files_raise_model_error(trained: Path, tmp_path: Path) -> None:
    def copy(name: str) -> Path:
        dst = tmp_path / name
        shutil.copytree(trained, dst)
        return dst

    with pytest.raises(model.ModelError, match="not a directory"):
        model.load(tmp_path / "missing")
    bad = copy("corrupt-json")
    (bad / "model.json").write_text("{not json")
    with pytest.raises(model.ModelError, match=r"model\.json is not valid JSON"):
        model.load(bad)
    bad = copy("wrong-format")
    doc = json.loads((bad / "model.json").read_text())
    (bad / "model.json").write_text(json.dumps({**doc, "format": "keras"}))
    with pytest.raises(model.ModelError, match="format is 'keras'"):
        model.load(bad)
    bad = copy("old-version")
    (bad / "model.json").write_text(json.dumps({**doc, "version": 0}))
    with pytest.raises(model.ModelError, match="version 0"):
        model.load(bad)
    bad = copy("truncated")
    data = (bad / "weights.npz").read_bytes()
    (bad / "weights.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(model.ModelError, match=r"weights\.npz does not match the SHA-256"):
        model.load(bad)
    bad = copy("no-weights")
    (bad / "weights.npz").unlink()
    with pytest.raises(model.ModelError, match=r"weights\.npz is missing"):
        model.load(bad)
    bad = copy("shape")
    (bad / "model.json").write_text(
        json.dumps({**doc, "network": {**doc["network"], "sizes": [490, 40, 322]}})
    )
    with pytest.raises(model.ModelError, match="W0 has shape"):
        model.load(bad)
    net = doc["network"]
    broken = {
        "no-sizes": ({"network": {k: v for k, v in net.items() if k != "sizes"}}, "network.sizes is None"),
        "no-flags": (
            {"network": {k: v for k, v in net.items() if k != "layer_bias"}},
            "network.layer_bias is None",
        ),
        "short-sizes": ({"network": {**net, "sizes": [490]}}, "1 layer sizes and 2 bias flags"),
        "string-flags": ({"network": {**net, "layer_bias": "ab"}}, "network.layer_bias is 'ab'"),
        "thresholds-list": ({"touch_thresholds": [0.5] * 42}, "touch_thresholds is a list"),
        "decoder": ({"decoder": "median"}, "unknown decoder 'median'"),
        "activation": ({"network": {**net, "hidden_activation": "tanh"}}, "unknown hidden activation"),
        "blocks-no-skip": ({"network": {**net, "skip_blocks": [[0, 20, 0, 20]]}}, "need a skip path"),
        "blocks-dict": ({"network": {**net, "skip_blocks": {"r0": 0}}}, "skip_blocks is a dict"),
    }
    for name, (change, message) in broken.items():
        bad = copy(name)
        (bad / "model.json").write_text(json.dumps({**doc, **change}))
        with pytest.raises(model.ModelError, match=message) as err:
            model.load(bad)
        assert "model.json" in str(err.value), name


# ---------------------------------------------------------------------------------------- real data


@pytest.fixture(scope="module")
def real_dataset(real_recording: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("real") / "icubsim-2015.parquet"
    dataset.prepare(real_recording, out, every=5, progress=False)
    return out


def test_thesis_recipe_on_the_real_recording(real_dataset: Path, tmp_path: Path, measure) -> None:
    sig = model.train(real_dataset, tmp_path / "sigmoid", recipe="thesis", progress=False)
    gau = model.train(
        real_dataset, tmp_path / "gaussian", recipe="thesis", joint_target="gaussian", progress=False
    )
    (_, Y_tr), (_, Y_te) = model.learning_arrays(real_dataset)
    baseline = float(np.mean((Y_te - Y_tr.mean(axis=0)) ** 2))  # predict the training mean
    measure("model/real thesis test MSE per neuron (sigmoid targets)", sig["test_mse"])
    measure("model/real thesis train MSE per neuron (sigmoid targets)", sig["train_mse"])
    measure("model/real thesis test MSE per neuron (gaussian targets)", gau["test_mse"])
    measure("model/real thesis test joint MAE deg (sigmoid targets)", sig["test_joint_mae_deg"])
    measure("model/real thesis test joint MAE deg (gaussian targets)", gau["test_joint_mae_deg"])
    measure("model/real mean-predictor test MSE per neuron", baseline)
    assert sig["epochs"] == 301
    assert sig["test_mse"] < 0.7 * baseline
    hist = model.load(tmp_path / "sigmoid").history
    assert hist["train_mse"].iloc[-1] < 0.2 * hist["train_mse"].iloc[0]
    # Gaussian targets decode to clearly worse joint angles (thesis §4.2.1)
    assert gau["test_joint_mae_deg"] > 1.3 * sig["test_joint_mae_deg"]
    fast = model.train(real_dataset, tmp_path / "fast", recipe="fast", progress=False)
    measure("model/real fast test MSE per neuron", fast["test_mse"])
    measure("model/real fast test joint MAE deg", fast["test_joint_mae_deg"])
    assert fast["test_mse"] < sig["test_mse"]

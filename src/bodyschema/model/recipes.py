"""Training recipes: the thesis's full-batch gradient descent, its online form, and a fast one.

Every recipe logs, per epoch, the training and testing MSE per output neuron (eq. 4.2, averaged over rows
and the 322 output neurons) and the wall time (s) since the start of training, including the per-epoch
test evaluations. A tqdm bar on stderr shows progress unless ``progress=False``.

* ``thesis``: the thesis code's training loop. Weights from U(-1, 1) drawn with
  ``np.random.RandomState(seed)`` (input layer first, bias row first); each epoch one forward pass over the
  whole training set, the delta rule in batch form (eqs. 3.4-3.7 with the updates summed over all rows),
  ``W += alpha * sum_n h_n delta_n`` with ``alpha = 0.001``, 301 epochs, float64. As in the thesis code, the
  epoch's ``train_mse`` is that of the forward pass the update was computed from (before the update), and
  ``test_mse`` is measured after the update. ``momentum`` (default 0, as in the thesis) adds
  ``momentum * previous step`` to each step.
* ``thesis-online``: eqs. 3.4-3.7 applied one training pair at a time (the hidden deltas of eq. 3.6 use
  the weights before this pair's update), pairs in a fresh random order each epoch, ``alpha = 0.001``,
  float64, same initial weights as ``thesis``. One online epoch makes as many updates as there are pairs,
  so it needs far fewer epochs than the batch form; the default is :data:`ONLINE_EPOCHS` (20; one epoch
  over 12,800 pairs takes about 2.5 s here). ``train_mse`` is
  the mean of the per-pair errors seen during the epoch (each before its update).
* ``fast``: the same network (or ``layers=(h1, h2, ...)`` hidden layers), float32 numpy. Glorot-uniform
  initial weights, then (``warm_start="ridge"``, default) the output layer set by ridge regression of the
  target logits on the initial hidden activations (:func:`ridge_output_layer`; ``ridge = 1e-3``). Shuffled
  minibatches (``batch_size``; default ``min(128, max(8, n // 16))`` for n fitting pairs), Adam (``lr`` =
  3e-3, betas 0.9/0.999, eps 1e-8) on the MSE (or, with ``touch_loss="bce"``, binary cross-entropy on the 42
  touch outputs and a taxel codec's 736 more, the joint outputs keeping the squared error), early stopping
  on a validation split carved from the training pairs (whole trajectories when there are at least two, else
  the last ``val_fraction`` = 15 % of the training rows in time): training stops after ``patience`` = 10
  epochs without a better validation MSE (``stop_on="mse"``; or its own loss, ``"loss"``, or a better
  validation touch AP, ``"ap"``, macro over the regions touched there), at most 200 epochs, and keeps the
  best weights. With ``anneal`` (``schema``: 0.1), the first plateau does not end the run: the best weights
  come back and the learning rate drops to ``lr * anneal`` for a last stretch of epochs. ``train_mse`` is
  the mean over the epoch's minibatches, each before its update; ``wall_s`` includes the warm start. The
  history starts with epoch 0: the initial (warm-started) network, before any update.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from bodyschema import body
from bodyschema.coding import NetworkCodec
from bodyschema.model.data import Encoded
from bodyschema.model.network import CHUNK, ModelError, Network, blas_threads
from bodyschema.model.thresholds import macro_average_precision, onset_record_weights

RECIPES = ("thesis", "thesis-online", "fast", "schema")
TOUCH_LOSSES = ("mse", "bce")
#: What ``fast`` early-stops on: the validation MSE of all outputs, its own loss (:func:`objective`), or
#: the validation touch AP (macro over the regions touched there, :func:`.thresholds.macro_average_precision`;
#: higher is better, the stop criterion is its negative).
STOP_ON = ("mse", "loss", "ap")
#: ``fast``'s skip paths: none, every input to every output, or per joint (see :func:`fit_fast`).
SKIPS = (False, True, "joint")
#: Thesis recipe: epochs and learning rate (§4.2.2).
THESIS_EPOCHS = 301
THESIS_ALPHA = 0.001
#: Default epochs of ``thesis-online``: each makes one update per training pair.
ONLINE_EPOCHS = 20
#: ``fast`` defaults.
FAST_MAX_EPOCHS = 200
FAST_DEFAULTS: dict[str, Any] = {
    "lr": 3e-3,
    "batch_size": None,
    "patience": 10,
    "val_fraction": 0.15,
    "layers": None,
    "warm_start": "ridge",
    "ridge": 1e-3,
}
#: Most test pairs whose MSE a recipe logs per epoch (:func:`history_rows`): the history of a model trained
#: on a little experience and scored on a long run's test trajectories costs no more than its training.
HISTORY_TEST_PAIRS = 8000
#: ``schema`` defaults: what the measurements on simulated experience support (README, "The model"):
#: three logistic hidden layers (units per layer; chosen by validation AP on the reference run).
SCHEMA_DEFAULTS: dict[str, Any] = {
    "hidden": (256, 128, 128),
    "bias": "both",
    "touch_loss": "bce",
    "skip": "joint",
    "stop_on": "ap",
    "patience": 4,
    "mirror": True,
    "anneal": 0.1,
    "refit": True,
}
#: Epochs without a better criterion that end a run after its learning rate dropped (``anneal``).
ANNEAL_PATIENCE = 2
#: ``fast`` sets the weights below this magnitude to 0 once trained. Each changes a logit by less than
#: 1e-7 per input (input codes are at most 1), but its products with the smallest input codes (4e-31) are
#: subnormal floats, which the CPU computes several times slower: on the reference model, the per-joint
#: direct path took 3.6 us per record with them and 1.0 without (1,467 of its 9,800 weights).
TINY_WEIGHT = 1e-7
#: Targets are clipped to [RIDGE_CLIP, 1 - RIDGE_CLIP] before their logit in the ridge warm start.
RIDGE_CLIP = 0.02


@dataclass
class Fit:
    """A trained network with its per-epoch history and the recipe's settings."""

    network: Network
    history: pd.DataFrame
    hyperparameters: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    #: Training rows held out from the fit (validation), where the recipe has them: the touch thresholds
    #: are chosen on them (:mod:`bodyschema.model.thresholds`); None: on all training rows.
    held_out: np.ndarray | None = None
    #: The network whose outputs on ``held_out`` choose the thresholds, where it is not ``network``
    #: (``schema``'s refit has trained on those rows; the early-stopped network never saw them).
    chooser: Network | None = None


def squared_error_sum(out: np.ndarray, target: np.ndarray) -> float:
    """``sum (out - target)^2`` over all entries, in blocks (no large temporaries), as float64."""
    total = 0.0
    for s in range(0, len(out), CHUNK):
        d = out[s : s + CHUNK] - target[s : s + CHUNK]
        total += float(np.vdot(d, d))
    return total


def objective(out: np.ndarray, target: np.ndarray, n_joint: int, touch_loss: str) -> float:
    """The ``fast`` trainer's loss per output neuron, averaged over rows: the squared error on every
    output (``touch_loss="mse"``, eq. 4.2 up to the factor 1/2 of the gradient), or on the first
    ``n_joint`` (joint codes) beside the binary cross-entropy ``-[d ln y + (1 - d) ln(1 - y)]`` on the
    touch outputs (``"bce"``); y is clipped to [1e-7, 1 - 1e-7] inside the logarithms."""
    if touch_loss == "mse":
        return mse(out, target)
    total = 0.0
    for s in range(0, len(out), CHUNK):
        y, d = out[s : s + CHUNK].astype(np.float64), target[s : s + CHUNK].astype(np.float64)
        e = y[:, :n_joint] - d[:, :n_joint]
        yt = np.clip(y[:, n_joint:], 1e-7, 1.0 - 1e-7)
        dt = d[:, n_joint:]
        total += 0.5 * float(np.vdot(e, e)) - float(np.sum(dt * np.log(yt) + (1.0 - dt) * np.log1p(-yt)))
    return total / max(out.size, 1)


def mse(out: np.ndarray, target: np.ndarray) -> float:
    """MSE per output neuron (eq. 4.2, ``1/n sum_i (y_i - d_i)^2``), averaged over the rows."""
    return squared_error_sum(out, target) / max(out.size, 1)


def history_rows(n: int) -> np.ndarray:
    """Rows (of ``n`` test pairs) whose MSE the per-epoch history logs: all of them up to
    :data:`HISTORY_TEST_PAIRS`, else that many, evenly spaced. The history only monitors training (the
    weights never see the test pairs); a model's final test MSE is always over every test pair."""
    if n <= HISTORY_TEST_PAIRS:
        return np.arange(n)
    return np.linspace(0, n - 1, HISTORY_TEST_PAIRS).round().astype(np.intp)


class _Evaluator:
    """Test (or validation) MSE of a network, reusing one output buffer."""

    def __init__(self, X: np.ndarray, Y: np.ndarray, dtype: Any) -> None:
        self.X = np.ascontiguousarray(X, dtype=dtype)
        self.Y = np.ascontiguousarray(Y, dtype=dtype)
        self.out = np.empty(self.Y.shape, dtype=dtype)

    def __call__(self, net: Network) -> float:
        if not len(self.X):
            return float("nan")
        return mse(net.forward(self.X, out=self.out), self.Y)


def _bar(epochs: int, recipe: str, progress: bool) -> Any:
    return tqdm(
        total=epochs, desc=f"train {recipe}", unit="epoch", file=sys.stderr, disable=not progress, leave=False
    )


Callback = Callable[[int, Network, dict[str, float]], None]


def _log_epoch(
    rows: list[dict[str, float]],
    bar: Any,
    callback: Callback | None,
    net: Network,
    t0: float,
    **row: float,
) -> dict[str, float]:
    """Append one history row (``row`` plus ``wall_s``, s since ``t0``), call ``callback`` and advance
    the progress bar, which shows every ``*_mse`` of the row."""
    row["wall_s"] = time.perf_counter() - t0
    rows.append(row)
    if callback is not None:
        callback(int(row["epoch"]), net, row)
    bar.update(1)
    bar.set_postfix({k[: -len("_mse")]: f"{v:.4f}" for k, v in row.items() if k.endswith("_mse")})
    return row


def _sizes(enc: Encoded, hidden: int | Sequence[int]) -> list[int]:
    hs = [int(hidden)] if np.isscalar(hidden) else [int(h) for h in hidden]
    if not hs or min(hs) < 1:
        raise ModelError(f"expected hidden layer sizes >= 1; got {hidden!r}")
    return [enc.X_train.shape[1], *hs, enc.Y_train.shape[1]]


def _delta_rule(
    enc: Encoded, hidden: int | Sequence[int], bias: str, rng: np.random.RandomState, batch: int
) -> tuple[Network, np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray], list[np.ndarray], _Evaluator]:
    """What both thesis recipes start from (float64): the network with weights drawn from U(-1, 1) by
    ``rng``, the training arrays X and Y, activation and back-propagation buffers for ``batch`` rows at a
    time, zeroed gradient buffers (one per weight matrix) and the test evaluator."""
    sizes = _sizes(enc, hidden)
    net = Network.uniform(sizes, bias, rng)
    X = np.ascontiguousarray(enc.X_train, dtype=np.float64)
    Y = np.ascontiguousarray(enc.Y_train, dtype=np.float64)
    buffers = [np.empty((batch, k)) for k in sizes[1:]]
    scratch = [np.empty((batch, k)) for k in sizes[1:-1]]
    grads = [np.zeros_like(w) for w in net.weights]
    rows = history_rows(len(enc.X_test))
    return net, X, Y, buffers, scratch, grads, _Evaluator(enc.X_test[rows], enc.Y_test[rows], np.float64)


def fit_thesis(
    enc: Encoded,
    *,
    hidden: int = 50,
    seed: int = 1,
    epochs: int | None = None,
    bias: str = "input",
    progress: bool = True,
    alpha: float = THESIS_ALPHA,
    momentum: float = 0.0,
    callback: Callback | None = None,
) -> Fit:
    """The thesis's full-batch gradient descent (module docstring), float64."""
    epochs = THESIS_EPOCHS if epochs is None else int(epochs)
    net, X, Y, buffers, scratch, grads, test = _delta_rule(
        enc, hidden, bias, np.random.RandomState(seed), len(enc.X_train)
    )
    delta = np.empty_like(Y)
    one_minus = np.empty_like(Y)
    steps = [np.zeros_like(w) for w in net.weights]
    rows: list[dict[str, float]] = []
    t0 = time.perf_counter()
    with _bar(epochs, "thesis", progress) as bar:
        for epoch in range(1, epochs + 1):
            acts = net.forward_all(X, buffers)
            y = acts[-1]
            np.subtract(Y, y, out=delta)  # d - y
            train_mse = float(np.vdot(delta, delta)) / delta.size
            delta *= y
            np.subtract(1.0, y, out=one_minus)
            delta *= one_minus  # eq. 3.4: (d - y) f'
            net.backward(acts, delta, grads, scratch)
            for w, g, s in zip(net.weights, grads, steps, strict=True):
                s *= momentum
                s += alpha * g  # eqs. 3.5, 3.7 summed over the training set
                w += s
            _log_epoch(rows, bar, callback, net, t0, epoch=epoch, train_mse=train_mse, test_mse=test(net))
    return Fit(
        net,
        pd.DataFrame(rows),
        {"epochs": epochs, "alpha": alpha, "momentum": momentum, "init": "uniform(-1, 1), RandomState(seed)"},
    )


def fit_thesis_online(
    enc: Encoded,
    *,
    hidden: int = 50,
    seed: int = 1,
    epochs: int | None = None,
    bias: str = "input",
    progress: bool = True,
    alpha: float = THESIS_ALPHA,
    shuffle: bool = True,
    callback: Callback | None = None,
) -> Fit:
    """Per-pair online updates (eqs. 3.4-3.7), float64; see the module docstring."""
    epochs = ONLINE_EPOCHS if epochs is None else int(epochs)
    rng = np.random.RandomState(seed)
    net, X, Y, buffers, scratch, grads, test = _delta_rule(enc, hidden, bias, rng, 1)
    delta = np.empty((1, Y.shape[1]))
    rows: list[dict[str, float]] = []
    t0 = time.perf_counter()
    with _bar(epochs, "thesis-online", progress) as bar:
        for epoch in range(1, epochs + 1):
            order = rng.permutation(len(X)) if shuffle else np.arange(len(X))
            sq = 0.0
            for i in order:
                acts = net.forward_all(X[i : i + 1], buffers)
                y = acts[-1]
                np.subtract(Y[i : i + 1], y, out=delta)
                sq += float(np.vdot(delta, delta))
                delta *= y * (1.0 - y)
                net.backward(acts, delta, grads, scratch)
                for w, g in zip(net.weights, grads, strict=True):
                    g *= alpha
                    w += g
            _log_epoch(rows, bar, callback, net, t0, epoch=epoch, train_mse=sq / Y.size, test_mse=test(net))
    return Fit(
        net,
        pd.DataFrame(rows),
        {"epochs": epochs, "alpha": alpha, "shuffle": shuffle, "init": "uniform(-1, 1), RandomState(seed)"},
    )


def validation_mask(trajectory: np.ndarray, time_s: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Training rows held out for early stopping: whole trajectories if there are >= 2, else the last rows.

    ``fraction`` 0: none. With ``k`` training trajectories, ``max(1, round(fraction * k))`` of them (at
    most ``k - 1``), drawn with ``np.random.default_rng(seed)``; with one trajectory, the last
    ``fraction`` of its rows in time.
    """
    n = len(trajectory)
    if not 0.0 <= fraction < 1.0:
        raise ModelError(f"expected a validation fraction in [0, 1); got {fraction!r}")
    if fraction == 0.0:
        return np.zeros(n, dtype=bool)
    ids = pd.unique(np.asarray(trajectory))
    if len(ids) >= 2:
        k = min(len(ids) - 1, max(1, round(fraction * len(ids))))
        held = np.random.default_rng(seed).choice(ids, size=k, replace=False)
        return np.isin(trajectory, held)
    mask = np.zeros(n, dtype=bool)
    n_val = max(1, round(fraction * n)) if n >= 2 else 0
    mask[np.argsort(np.asarray(time_s), kind="stable")[n - n_val :]] = True
    return mask


def ridge_output_layer(net: Network, X: np.ndarray, Y: np.ndarray, ridge: float) -> None:
    """Set the last layer's weights by ridge regression of the target logits on the last hidden layer.

    ``H`` (N, q) = the last hidden activations of ``X`` (with a leading column of ones when that layer has
    a bias unit), ``Z = logit(clip(Y, c, 1 - c))`` with c = :data:`RIDGE_CLIP`, and
    ``W = (H^T H + ridge * N * I)^-1 H^T Z`` (float64): the least-squares output weights for the network's
    current hidden features, so that training starts from a good fit of the output layer. With a skip
    path, ``H = [1, x, h]``; restricted to blocks, the weights of ``x`` outside them are then set to 0: the
    full path's fit, restricted to the blocks, as a starting point that training then fits.
    """
    if len(X) == 0:
        return
    hidden = net.forward_all(X)[-2]
    # [1, x, h] in one float64 array, filled in place (no concatenated copies: a long run's is GBs)
    cols = int(net.biases[-1]) + (X.shape[1] if net.skip else 0) + hidden.shape[1]
    h = np.empty((len(X), cols))
    if net.biases[-1]:
        h[:, 0] = 1.0
    if net.skip:
        h[:, int(net.biases[-1]) : cols - hidden.shape[1]] = X
    h[:, cols - hidden.shape[1] :] = hidden
    del hidden
    # z = logit(y), in place
    z = np.array(Y, dtype=np.float64)  # a copy, whatever Y's type
    np.clip(z, RIDGE_CLIP, 1.0 - RIDGE_CLIP, out=z)
    z /= 1.0 - z
    np.log(z, out=z)
    a = h.T @ h + ridge * len(h) * np.eye(h.shape[1])
    net.weights[-1][...] = np.linalg.solve(a, h.T @ z)
    if net.skip_mask is not None:  # the full direct path's fit, restricted to the blocks
        b = int(net.biases[-1])
        net.weights[-1][b : b + net.n_skip][~net.skip_mask] = 0.0


def _number(value: Any, ok: Callable[[float], bool], expected: str) -> float:
    """A recipe setting as a finite float that passes ``ok``; else a :class:`ModelError` that names the
    value as given."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if not (np.isfinite(x) and ok(x)):
        raise ModelError(f"fast recipe: expected {expected}; got {value!r}")
    return x


#: Adam's moment decay rates (beta1, beta2) and its epsilon (Kingma and Ba, 2015).
ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8


def _adam_step(
    theta: np.ndarray, g: np.ndarray, m: np.ndarray, v: np.ndarray, u: np.ndarray, a_t: float, eps_t: float
) -> None:
    """One Adam update in place (Kingma and Ba, 2015): ``m <- b1 m + (1 - b1) g``,
    ``v <- b2 v + (1 - b2) g^2``, ``theta <- theta - a_t m / (sqrt(v) + eps_t)``, with the bias
    corrections folded into ``a_t = lr sqrt(c2) / c1`` and ``eps_t = eps sqrt(c2)`` (``c_i = 1 - b_i^t``
    at step t); ``u``: scratch."""
    beta1, beta2 = ADAM_BETAS
    m *= beta1
    np.multiply(g, 1.0 - beta1, out=u)
    m += u
    np.multiply(g, g, out=u)
    u *= 1.0 - beta2
    v *= beta2
    v += u
    np.sqrt(v, out=u)
    u += eps_t
    np.divide(m, u, out=u)
    u *= -a_t
    theta += u


def gradient_support(net: Network) -> tuple[list[slice], np.ndarray]:
    """The entries of ``net``'s weights, flattened in order (``np.concatenate([w.ravel() ...])``), that a
    gradient can reach: runs (slices), and the indices of scattered ones. Every entry is reachable, but
    with a per-joint skip path (``skip_blocks``) the output layer's skip rows outside the blocks, whose
    gradient is always 0 (:meth:`Network.backward`): the blocks' entries are the scattered ones."""
    total = sum(w.size for w in net.weights)
    if not net.skip or net.skip_blocks is None:
        return [slice(0, total)], np.zeros(0, dtype=np.intp)
    w = net.weights[-1]
    n_out = w.shape[1]
    first = total - w.size + int(net.biases[-1]) * n_out  # the first skip row's first entry
    cols = [(r, np.arange(c0, c1)) for r0, r1, c0, c1 in net.skip_blocks for r in range(r0, r1)]
    scattered = np.sort(np.concatenate([first + r * n_out + c for r, c in cols]))
    return [slice(0, first), slice(first + net.n_skip * n_out, total)], scattered


def fit_fast(
    enc: Encoded,
    *,
    hidden: int = 50,
    seed: int = 1,
    epochs: int | None = None,
    bias: str = "input",
    progress: bool = True,
    touch_loss: str = "mse",
    lr: float = FAST_DEFAULTS["lr"],
    batch_size: int | None = FAST_DEFAULTS["batch_size"],
    patience: int = FAST_DEFAULTS["patience"],
    val_fraction: float = FAST_DEFAULTS["val_fraction"],
    layers: Sequence[int] | None = None,
    warm_start: str | None = FAST_DEFAULTS["warm_start"],
    ridge: float = FAST_DEFAULTS["ridge"],
    skip: bool | str = False,
    activation: str = "logistic",
    stop_on: str = "mse",
    mirror: bool = False,
    callback: Callback | None = None,
    codec: NetworkCodec | None = None,
    onset_weight: float = 1.0,
    anneal: float | None = None,
    anneal_after: int | None = None,
) -> Fit:
    """Minibatch Adam with early stopping, float32 numpy; see the module docstring.

    ``skip``: False, True (a direct path from every input to every output) or ``"joint"`` (each joint's
    input codes to its own output code, :meth:`bodyschema.coding.NetworkCodec.joint_blocks` of ``codec``).
    ``mirror``: each epoch also goes through the mirror image of every fitting pair
    (:meth:`bodyschema.coding.NetworkCodec.mirror_layout` of ``codec``, default the thesis codec), whose
    touch outputs without an image are left out of the loss. Validation pairs are not mirrored.
    ``onset_weight``: the touch loss of a region on the first two records of each of its touches (its
    touching records within one record of the onset, where a decision catches it:
    :func:`bodyschema.model.thresholds.onset_record_weights`) counts ``onset_weight`` times (1: no
    weighting); on a mirror image, its image's.
    ``anneal`` (a factor in (0, 1); None: off): once the run reaches a plateau (``patience`` epochs
    without a better criterion), the best weights so far come back and training goes on at
    ``lr * anneal`` until :data:`ANNEAL_PATIENCE` epochs pass without a better one (a step decay of the
    learning rate at the plateau, once). ``anneal_after`` (an epoch count, with ``anneal``) fixes the
    schedule instead, as a refit needs it: ``lr`` for that many epochs, then ``lr * anneal``."""
    if touch_loss not in TOUCH_LOSSES:
        raise ModelError(f"unknown touch loss {touch_loss!r}; expected one of {TOUCH_LOSSES}")
    if stop_on not in STOP_ON:
        raise ModelError(f"fast recipe: unknown stop_on {stop_on!r}; expected one of {STOP_ON}")
    max_epochs = FAST_MAX_EPOCHS if epochs is None else int(epochs)
    patience = int(patience)
    if patience < 1 or max_epochs < 1 or not lr > 0:
        raise ModelError("fast recipe: expected patience, epochs >= 1 and lr > 0")
    w_onset = _number(onset_weight, lambda w: w > 0, "an onset weight > 0")
    if anneal is not None:
        anneal = _number(anneal, lambda f: 0.0 < f < 1.0, "an anneal factor in (0, 1) or None")
    if anneal_after is not None and (anneal is None or int(anneal_after) < 1):
        raise ModelError(
            f"fast recipe: anneal_after needs an anneal factor and >= 1 epochs; got {anneal_after!r}"
        )
    sizes = _sizes(enc, hidden if layers is None else layers)
    f32 = np.float32
    t0 = time.perf_counter()  # wall_s includes the warm start
    rng = np.random.default_rng(seed)
    val = validation_mask(enc.trajectory_train, enc.time_train, val_fraction, seed)
    Xf = np.ascontiguousarray(enc.X_train[~val], dtype=f32)
    Yf = np.ascontiguousarray(enc.Y_train[~val], dtype=f32)
    if skip not in SKIPS:
        raise ModelError(f"fast recipe: unknown skip {skip!r}; expected one of {SKIPS}")
    # the codec whose layout a per-joint skip path and mirror images are read from
    layout = _layout(codec, sizes[0], sizes[-1]) if skip == "joint" or mirror else None
    blocks = layout.joint_blocks() if layout is not None and skip == "joint" else None
    init = Network.glorot(
        sizes, bias, rng, dtype=f32, skip=bool(skip), hidden_activation=activation, skip_blocks=blocks
    )
    if warm_start == "ridge":
        ridge_output_layer(init, Xf, Yf, ridge)
    elif warm_start is not None:
        raise ModelError(f"fast recipe: unknown warm start {warm_start!r}; expected 'ridge' or None")
    # all weights (and their gradients, Adam moments) live in flat vectors: one update per step
    theta = np.concatenate([w.ravel() for w in init.weights])
    gflat, mflat, vflat, uflat = (np.zeros_like(theta) for _ in range(4))

    def views(flat: np.ndarray) -> list[np.ndarray]:
        out, at = [], 0
        for w in init.weights:
            out.append(flat[at : at + w.size].reshape(w.shape))
            at += w.size
        return out

    net = Network(views(theta), init.biases, init.skip, init.hidden_activation, init.skip_blocks)
    grads = views(gflat)
    # Adam updates only the entries a gradient reaches: runs of the flat vector, and scattered ones
    # (moments of their own); a per-joint skip path's rows outside its blocks never move
    runs, scattered = gradient_support(init)
    m_sc, v_sc, u_sc = (np.zeros(len(scattered), dtype=f32) for _ in range(3))
    validate = _Evaluator(enc.X_train[val], enc.Y_train[val], f32)
    logged = history_rows(len(enc.X_test))
    test = _Evaluator(enc.X_test[logged], enc.Y_test[logged], f32)
    n0, n_out = len(Xf), sizes[-1]
    # the touch outputs follow the joint codes: the 42 regions (what the AP criterion reads), then the
    # taxels of a codec that has them
    n_joint = codec.n_joint_out if codec is not None else n_out - body.N_REGIONS
    regions = slice(n_joint, n_joint + body.N_REGIONS)
    # rows n0..2 n0 - 1 of an epoch are the images of rows 0..n0 - 1 (gathered, never stored)
    n = 2 * n0 if mirror else n0
    mirrored = layout.mirror_layout() if layout is not None and mirror else None
    m_unknown = np.flatnonzero(~mirrored[2]) if mirrored is not None else np.zeros(0, dtype=np.intp)
    # the touch loss weights of the fit rows (None: all 1); an image's touch column j is its pair's w_image[j]
    weights = None
    if w_onset != 1.0:
        weights = onset_record_weights(Yf[:, n_joint:], enc.trajectory_train[~val], w_onset)
    w_image = mirrored[1][n_joint:] - n_joint if mirrored is not None else None
    if batch_size is None:
        batch_size = min(128, max(8, n // 16))
    batch_size = int(batch_size)
    if batch_size < 1:
        raise ModelError(f"fast recipe: expected batch_size >= 1; got {batch_size}")
    b = min(batch_size, n)
    # one minibatch gathered at a time (into buffers that stay in cache), not the whole shuffled epoch
    xb, yb = np.empty((b, Xf.shape[1]), dtype=f32), np.empty((b, Yf.shape[1]), dtype=f32)
    buffers = [np.empty((b, k), dtype=f32) for k in sizes[1:]]
    scratch = [np.empty((b, k), dtype=f32) for k in sizes[1:-1]]
    delta = np.empty((b, n_out), dtype=f32)
    tmp = np.empty((b, n_out), dtype=f32)
    beta1, beta2 = ADAM_BETAS
    step = 0
    # epoch 0: the network as initialised (after the warm start), before any update
    fit_eval = _Evaluator(Xf, Yf, f32)
    val0 = validate(net) if len(validate.X) else fit_eval(net)

    # without validation pairs (val_fraction 0) every criterion falls back to the training MSE; without
    # a touch among them (AP undefined), "ap" falls back to the loss
    val_touched = validate.Y[:, regions] > 0.5  # the validation region labels, for the AP
    stopped_on = stop_on if len(validate.X) else "mse"
    if stopped_on == "ap" and not val_touched.any():
        stopped_on = "loss"

    def criterion() -> tuple[float, dict[str, float]]:
        """The stop criterion (lower is better) on the validation outputs just computed, and what the
        history logs of it."""
        if stopped_on == "loss":
            loss = objective(validate.out, validate.Y, n_joint, touch_loss)
            return loss, {"val_loss": loss}
        ap = macro_average_precision(validate.out[:, regions], val_touched)
        return -ap, {"val_ap": ap}

    on_val = stopped_on != "mse"
    crit0, extra0 = criterion() if on_val else (val0, {})
    rows: list[dict[str, float]] = [
        {
            "epoch": 0,
            "train_mse": fit_eval(net),
            "val_mse": val0,
            **extra0,
            "test_mse": test(net),
            "wall_s": time.perf_counter() - t0,
        }
    ]
    del fit_eval
    best = (crit0, 0, net.copy())
    step_lr = lr  # the learning rate of this epoch's steps
    annealed_at: int | None = None  # the epoch after which the rate dropped (None: it has not)
    at_lr = 0  # the epochs at ``lr`` behind the weights trained on after the drop
    with _bar(max_epochs, "fast", progress) as bar:
        for epoch in range(1, max_epochs + 1):
            perm = rng.permutation(n)
            sq = 0.0
            for s in range(0, n, b):
                e = min(s + b, n)
                k = e - s
                # this minibatch's rows of the fit set (and of its images)
                x, target, images = minibatch(Xf, Yf, perm[s:e], xb[:k], yb[:k], mirrored)
                acts = net.forward_all(x, buffers)
                y = acts[-1]
                d = np.subtract(y, target, out=delta[:k])  # y - d: the gradient direction of the loss
                if len(images):
                    d[np.ix_(images, m_unknown)] = 0.0  # no image, no label: out of the loss
                sq += float(np.vdot(d, d))
                t = np.subtract(1.0, y, out=tmp[:k])
                t *= y
                if touch_loss == "bce":
                    d[:, :n_joint] *= t[:, :n_joint]  # BCE on a logistic unit: dL/dnet = y - d
                else:
                    d *= t
                if weights is not None:
                    w = weights[perm[s:e] % n0]
                    if len(images):
                        w[images] = w[images][:, w_image]
                    d[:, n_joint:] *= w
                d *= 1.0 / k
                net.backward(acts, d, grads, scratch)
                step += 1
                c1, c2 = 1.0 - beta1**step, 1.0 - beta2**step
                a_t, eps_t = step_lr * np.sqrt(c2) / c1, ADAM_EPS * np.sqrt(c2)
                for r in runs:
                    _adam_step(theta[r], gflat[r], mflat[r], vflat[r], uflat[r], a_t, eps_t)
                if len(scattered):
                    th = theta[scattered]
                    _adam_step(th, gflat[scattered], m_sc, v_sc, u_sc, a_t, eps_t)
                    theta[scattered] = th
            val_mse = validate(net) if len(validate.X) else sq / (n * n_out)
            crit, extra = criterion() if on_val else (val_mse, {})
            _log_epoch(
                rows,
                bar,
                callback,
                net,
                t0,
                epoch=epoch,
                train_mse=sq / (n * n_out),
                val_mse=val_mse,
                test_mse=test(net),
                lr=step_lr,
                **extra,
            )
            if crit < best[0]:
                best = (crit, epoch, net.copy())
            since = best[1] if annealed_at is None else max(best[1], annealed_at)
            plateau = anneal_after is None and epoch - since >= patience
            if anneal is not None and annealed_at is None and (plateau or epoch == anneal_after):
                annealed_at, step_lr, at_lr = epoch, lr * anneal, epoch
                if anneal_after is None:  # on from the best weights so far
                    at_lr = best[1]
                    for w, kept in zip(net.weights, best[2].weights, strict=True):
                        w[...] = kept
                continue
            # past the drop, a run stops on its own plateau sooner; a fixed schedule runs on to its end
            limit = ANNEAL_PATIENCE if annealed_at is not None and anneal_after is None else patience
            if epoch - since >= limit:
                break
    net = best[2]
    # the kept weights' epochs at lr and at lr * anneal
    if annealed_at is None or best[1] <= annealed_at:
        lr_epochs, annealed_epochs = best[1], 0
    else:
        lr_epochs, annealed_epochs = at_lr, best[1] - annealed_at
    for w in net.weights:  # flush the tiny weights (see TINY_WEIGHT)
        w[np.abs(w) < TINY_WEIGHT] = 0.0
    return Fit(
        net,
        pd.DataFrame(rows),
        {
            "max_epochs": max_epochs,
            "lr": lr,
            "batch_size": batch_size,
            "patience": patience,
            "val_fraction": val_fraction,
            "layers": list(sizes[1:-1]),
            "touch_loss": touch_loss,
            "optimizer": "adam(beta1=0.9, beta2=0.999, eps=1e-8)",
            "init": "glorot-uniform, default_rng(seed)",
            "warm_start": warm_start,
            "ridge": ridge,
            "skip": skip if isinstance(skip, str) else bool(skip),
            "activation": activation,
            "stop_on": stop_on,
            "mirror": bool(mirror),
            "onset_weight": w_onset,
            "anneal": anneal,
            "dtype": "float32",
        },
        {
            "best_epoch": best[1],
            **(
                {"best_val_ap": -float(best[0])}
                if stopped_on == "ap"
                else {"best_val_mse" if stopped_on == "mse" else "best_val_loss": float(best[0])}
            ),
            "stopped_on": stopped_on,
            "stopped_early": len(rows) - 1 < max_epochs,
            "annealed_after": annealed_at,
            "lr_epochs": int(lr_epochs),
            "annealed_epochs": int(annealed_epochs),
            "n_fit": int(n0),
            "n_mirrored": int(n - n0),
            "n_val": int(val.sum()),
        },
        held_out=val if val.any() else None,
    )


def minibatch(
    X: np.ndarray,
    Y: np.ndarray,
    picked: np.ndarray,
    xb: np.ndarray,
    yb: np.ndarray,
    mirrored: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``picked`` of the pairs ``(X, Y)`` gathered into ``xb``, ``yb`` (``len(picked)`` rows each).

    With ``mirrored`` (:meth:`bodyschema.coding.NetworkCodec.mirror_layout`), row ``i + len(X)`` stands
    for the mirror image of pair ``i``: inputs ``X[i, inputs]``, targets ``Y[i, outputs]``. Returns the
    inputs, the targets and the minibatch rows that are images (their targets are unknown where the
    layout's ``known`` is False)."""
    n0 = len(X)
    images = np.flatnonzero(picked >= n0) if mirrored is not None else np.zeros(0, dtype=np.intp)
    rows = picked % n0 if len(images) else picked
    x = np.take(X, rows, axis=0, out=xb)
    target = np.take(Y, rows, axis=0, out=yb)
    if len(images):
        inputs, outputs, _ = mirrored  # type: ignore[misc]
        x[images] = x[images][:, inputs]
        target[images] = target[images][:, outputs]
    return x, target, images


def _layout(codec: NetworkCodec | None, n_in: int, n_out: int) -> NetworkCodec:
    """``codec`` (None: the thesis codec), checked against the network's input and output sizes."""
    codec = NetworkCodec() if codec is None else codec
    if (codec.n_inputs, codec.n_outputs) != (n_in, n_out):
        raise ModelError(
            f"the codec lays out {codec.n_inputs} inputs and {codec.n_outputs} outputs; "
            f"the network has {n_in} and {n_out}"
        )
    return codec


def fit_schema(enc: Encoded, **kw: Any) -> Fit:
    """The ``schema`` recipe: :func:`fit_fast` with :data:`SCHEMA_DEFAULTS` (module docstring); any
    setting given overrides its default.

    ``refit`` (default True): once early stopping has chosen the epoch count E (the best validation AP;
    E1 epochs at ``lr`` and E2 at ``lr * anneal`` after the plateau, see :func:`fit_fast`), the network
    is trained again from the same initial weights on all the training trajectories, the validation
    ones too, for E epochs on that schedule (E1, then E2), and that network is the model. Its touch
    thresholds are still chosen on the validation trajectories, by the early-stopped network, which
    never saw them (:attr:`Fit.chooser`). The history is the early-stopping run's rows (``stage``
    "select"), then the refit's ("refit")."""
    settings = {**SCHEMA_DEFAULTS, **kw}
    refit = bool(settings.pop("refit"))
    first = fit_fast(enc, **settings)
    at_lr, annealed = int(first.info["lr_epochs"]), int(first.info["annealed_epochs"])
    epochs = at_lr + annealed
    if not refit or first.held_out is None or epochs == 0:
        first.hyperparameters["refit"] = False
        return first
    # all E epochs run (patience past them), none held out, on the kept weights' schedule; the kept
    # epoch is the last but for a training MSE that rose
    schedule = {"anneal_after": at_lr} if annealed else {"anneal": None}
    again = fit_fast(
        enc, **{**settings, "epochs": epochs, "patience": epochs + 1, "val_fraction": 0.0, **schedule}
    )
    history = pd.concat(
        [first.history.assign(stage="select"), again.history.assign(stage="refit")], ignore_index=True
    )
    info = {
        **first.info,
        "refit_epochs": epochs,
        "refit_n_fit": again.info["n_fit"],
        "refit_n_mirrored": again.info["n_mirrored"],
    }
    hyper = {**first.hyperparameters, "refit": True}
    return Fit(again.network, history, hyper, info, held_out=first.held_out, chooser=first.network)


def _limited(fit: Callable[..., Fit]) -> Callable[..., Fit]:
    def run(enc: Encoded, **kw: Any) -> Fit:
        with blas_threads():
            return fit(enc, **kw)

    run.__doc__ = fit.__doc__
    return run


#: The recipes, each run with BLAS limited to :data:`bodyschema.model.network.BLAS_THREADS` threads.
FITTERS: dict[str, Callable[..., Fit]] = {
    "thesis": _limited(fit_thesis),
    "thesis-online": _limited(fit_thesis_online),
    "fast": _limited(fit_fast),
    "schema": _limited(fit_schema),
}
#: Extra settings each recipe accepts through ``train(**kw)``.
RECIPE_SETTINGS: dict[str, tuple[str, ...]] = {
    "thesis": ("alpha", "momentum", "callback"),
    "thesis-online": ("alpha", "shuffle", "callback"),
    "fast": (
        "lr",
        "batch_size",
        "patience",
        "val_fraction",
        "layers",
        "warm_start",
        "ridge",
        "skip",
        "activation",
        "stop_on",
        "mirror",
        "onset_weight",
        "anneal",
        "callback",
    ),
}
RECIPE_SETTINGS["schema"] = (*RECIPE_SETTINGS["fast"], "refit")

"""Reference predictors that the forward model is compared with.

Each baseline maps the test records to a :class:`Predicted` (next joint state in deg and/or touch
probabilities); :func:`bodyschema.evaluate.core.score` turns any of them into the same metrics as the
model's.

* :func:`no_touch`: touch all zero; joints "no change", ``q_next = q`` (``q + action`` would be exact,
  since the action is defined as ``q_next - q``, thesis eq. 4.1).
* :func:`knn`: k-nearest neighbours (scikit-learn ``KNeighborsRegressor``) on the raw angles and actions
  (deg, standardised on train), averaging the neighbours' next state and touch.
* :func:`mlp`: scikit-learn ``MLPRegressor`` of the thesis shape (one hidden layer of 50 logistic units)
  on the same encoded arrays as the model, for a bounded number of epochs.
* :func:`oracle`: the simulator's geometric touch oracle on the true next posture, the upper bound for
  touch (``sim.touch_matrix(q_next)``); no joints.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

from bodyschema import body
from bodyschema.evaluate.metrics import EvaluateError

#: Neighbours of the k-NN baseline.
KNN_K = 10
#: Epoch cap of the scikit-learn MLP baseline (Adam, minibatch 200): bounded for time.
MLP_MAX_ITER = 40


@dataclass
class Predicted:
    """Predictions of some predictor on a set of records.

    ``q_next`` (N, 14) deg or ``None`` (no joint prediction); ``touch`` (N, 42) probabilities in [0, 1];
    ``raw`` (N, 322) network-code outputs when the predictor works in code space, else ``None``;
    ``train_touch`` the same predictor's touch on the training records (for the threshold choice) or
    ``None``; ``q_next_lsq`` a second decoding of the joints (least squares) where there is one.
    """

    q_next: np.ndarray | None
    touch: np.ndarray
    raw: np.ndarray | None = None
    train_touch: np.ndarray | None = None
    q_next_lsq: np.ndarray | None = None


def no_touch(q_test: np.ndarray, n_train: int = 0) -> Predicted:
    """All-zero touch; next joint state = current joint state (deg)."""
    n = len(q_test)
    return Predicted(
        q_next=np.asarray(q_test, dtype=np.float64).copy(),
        touch=np.zeros((n, body.N_REGIONS)),
        train_touch=np.zeros((n_train, body.N_REGIONS)),
    )


def knn(
    features_train: np.ndarray,
    q_next_train: np.ndarray,
    touch_train: np.ndarray,
    features_test: np.ndarray,
    *,
    k: int = KNN_K,
) -> Predicted:
    """k-NN regression of (q_next deg, touch) on standardised raw features (q and action, deg).

    Touch is the fraction of the ``k`` neighbours that touch each region, a probability in [0, 1]. The
    training-set touch (for the threshold choice) is leave-one-out: each training record's own entry is
    dropped from its ``k + 1`` neighbours.
    """
    scaler = StandardScaler().fit(features_train)
    ftr = scaler.transform(features_train)
    fte = scaler.transform(features_test)
    targets = np.hstack(
        [np.asarray(q_next_train, dtype=np.float64), np.asarray(touch_train, dtype=np.float64)]
    )
    k = max(1, min(k, len(ftr) - 1))
    reg = KNeighborsRegressor(n_neighbors=k).fit(ftr, targets)
    out = reg.predict(fte)
    # leave-one-out on train: the k+1 nearest include the record itself (distance 0)
    idx = reg.kneighbors(ftr, n_neighbors=min(k + 1, len(ftr)), return_distance=False)
    self_hit = idx == np.arange(len(ftr))[:, None]
    weights = (~self_hit).astype(np.float64)
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1.0)
    train_touch = np.einsum("nk,nkr->nr", weights, np.asarray(touch_train, dtype=np.float64)[idx])
    nq = np.shape(q_next_train)[1]  # 14 joints, then the 42 touch regions
    return Predicted(q_next=out[:, :nq], touch=np.clip(out[:, nq:], 0.0, 1.0), train_touch=train_touch)


def mlp(
    x_train: np.ndarray,
    y_train: np.ndarray,
    x_test: np.ndarray,
    *,
    hidden: int = 50,
    max_iter: int = MLP_MAX_ITER,
    seed: int = 1,
) -> tuple[np.ndarray, np.ndarray, dict[str, float | int]]:
    """scikit-learn ``MLPRegressor`` (``hidden`` logistic units, Adam, identity output) on encoded arrays.

    Returns the raw outputs on test and on train (both clipped to [0, 1], the range of every target
    code), and ``{"epochs": n_iter_, "final_loss": loss_}`` (sklearn's loss is half the squared error).
    """
    reg = MLPRegressor(
        hidden_layer_sizes=(hidden,),
        activation="logistic",
        solver="adam",
        max_iter=max_iter,
        random_state=seed,
        shuffle=True,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        reg.fit(np.asarray(x_train, dtype=np.float32), np.asarray(y_train, dtype=np.float32))
    test = np.clip(reg.predict(np.asarray(x_test, dtype=np.float32)), 0.0, 1.0)
    train = np.clip(reg.predict(np.asarray(x_train, dtype=np.float32)), 0.0, 1.0)
    return test, train, {"epochs": int(reg.n_iter_), "final_loss": float(reg.loss_)}


def oracle(q_next_test: np.ndarray) -> Predicted:
    """The simulator's geometric touch on the true next posture (deg); raises whatever the sim raises."""
    from bodyschema import sim

    touch = np.asarray(sim.touch_matrix(np.asarray(q_next_test, dtype=np.float64)), dtype=np.float64)
    want = (len(q_next_test), body.N_REGIONS)
    if touch.shape != want:
        raise EvaluateError(f"sim.touch_matrix returned shape {touch.shape}; expected {want}")
    return Predicted(q_next=None, touch=touch)

"""The thesis's forward model (ch. 3-4): a multilayer perceptron from population-coded joint angles and
actions to the next joint state and touch on 42 skin regions.

Network (Fig. 4.4): 490 inputs (+ a bias unit), 50 logistic hidden units, 322 logistic outputs
(14 x 20 joint codes, sigmoidal by default, then 42 touch). Recipes (:mod:`bodyschema.model.recipes`):
``thesis`` (the thesis code's full-batch gradient descent, 301 epochs, alpha 0.001), ``thesis-online``
(per-pair updates) and ``fast`` (minibatch Adam with early stopping).

    summary = train("dataset.parquet", "runs/thesis", recipe="thesis")
    model = load("runs/thesis")
    pred = model.predict(left_q, right_q, left_action, right_action)   # (N, 7) deg each
    pred.q_next, pred.touch, pred.raw                                   # (N, 14) deg, (N, 42), (N, 322)
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema._io import check_output, json_safe
from bodyschema.coding import CodingError, NetworkCodec
from bodyschema.model.data import Encoded, encode_dataset, learning_arrays
from bodyschema.model.forward import ForwardModel, Prediction
from bodyschema.model.io import FORMAT, VERSION, load, save
from bodyschema.model.network import BIAS_MODES, ModelError, Network
from bodyschema.model.recipes import (
    FITTERS,
    RECIPE_SETTINGS,
    RECIPES,
    SCHEMA_DEFAULTS,
    TOUCH_LOSSES,
    mse,
)
from bodyschema.model.thresholds import choose_thresholds

__all__ = [
    "BIAS_MODES",
    "FORMAT",
    "RECIPES",
    "VERSION",
    "Encoded",
    "ForwardModel",
    "ModelError",
    "Network",
    "Prediction",
    "learning_arrays",
    "load",
    "recipe_config",
    "train",
    "training_memory_gb",
    "untrained",
]

#: Peak memory of one training, in GB per hour of training experience at the default subsampling (every
#: 5th record), above :data:`TRAIN_BASE_GB`: ``schema`` peaked at 8.5 GB on 30 h. An estimate, for
#: deciding which trainings may run side by side (:mod:`bodyschema._parallel`).
TRAIN_GB_PER_HOUR = 0.3
#: The same for a model with taxel outputs (``taxels=True``; 1058 outputs instead of 322): ``schema`` with
#: them (and layers of 256, 256, 256) reached 6.8 GB on 15 h, in its ridge warm start.
TAXEL_GB_PER_HOUR = 0.45
#: A training process's memory before its data (the interpreter and the imports), in GB.
TRAIN_BASE_GB = 0.3


def training_memory_gb(hours: float, taxels: bool = False) -> float:
    """Estimated peak memory (GB) of training on ``hours`` h of experience:
    ``TRAIN_BASE_GB + TRAIN_GB_PER_HOUR * hours`` (``TAXEL_GB_PER_HOUR`` with ``taxels``)."""
    return TRAIN_BASE_GB + (TAXEL_GB_PER_HOUR if taxels else TRAIN_GB_PER_HOUR) * max(0.0, float(hours))


#: Settings of the codec that ``train(**kw)`` passes to :class:`bodyschema.coding.NetworkCodec`.
CODEC_SETTINGS = ("joint_neurons", "action_neurons", "action_range", "slope", "taxels")


def recipe_config(fm: ForwardModel) -> dict[str, Any]:
    """The training settings of a model: ``name`` (recipe), ``hidden``, ``seed``, ``bias``,
    ``joint_target``, ``touch_loss`` (from ``model.json``'s ``recipe`` section; defaults of the thesis) and
    ``touch_target`` (its ``dataset`` section; None: the dataset's own)."""
    cfg = fm.config or {}
    rec = cfg.get("recipe") if isinstance(cfg.get("recipe"), dict) else {}
    trained_on = cfg.get("dataset") if isinstance(cfg.get("dataset"), dict) else {}
    return {
        "name": rec.get("name", "thesis"),
        "hidden": rec.get("hidden", 50),
        "seed": int(rec.get("seed", 1)),
        "bias": rec.get("bias", "input"),
        "joint_target": rec.get("joint_target", fm.codec.joint_target),
        "touch_loss": rec.get("touch_loss", "mse"),
        "touch_target": trained_on.get("touch_target"),
    }


def untrained(fm: ForwardModel) -> Network:
    """The network of ``fm``'s recipe and seed as drawn before any training (thesis Fig. 5.1a).

    ``thesis``/``thesis-online``: U(-1, 1) from ``np.random.RandomState(seed)`` (float64); ``fast``:
    Glorot-uniform from ``np.random.default_rng(seed)`` (float32), before its ridge warm start (which
    already fits the output layer to the data). Layer sizes and bias units as in ``fm``.
    """
    rc = recipe_config(fm)
    net = fm.network
    if rc["name"] in ("fast", "schema"):
        return Network.glorot(
            net.sizes,
            rc["bias"],
            np.random.default_rng(rc["seed"]),
            dtype=np.float32,
            skip=net.skip,
            hidden_activation=net.hidden_activation,
            skip_blocks=net.skip_blocks,
        )
    return Network.uniform(fm.network.sizes, rc["bias"], np.random.RandomState(rc["seed"]))


def train(
    dataset: str | os.PathLike[str] | pd.DataFrame,
    out: str | os.PathLike[str],
    *,
    recipe: str = "thesis",
    hidden: int | Sequence[int] | None = None,
    seed: int = 1,
    epochs: int | None = None,
    bias: str | None = None,
    joint_target: str = "sigmoid",
    touch_loss: str | None = None,
    hours: float | None = None,
    progress: bool = True,
    overwrite: bool = True,
    **kw: Any,
) -> dict[str, Any]:
    """Train the forward model on ``dataset`` (Parquet path or DataFrame) and write it to directory ``out``.

    ``out`` may be missing, an empty folder or a model (replaced, atomically, only with ``overwrite``);
    anything else is refused before training (:func:`bodyschema._io.check_output`).

    ``recipe``: ``"thesis"``, ``"thesis-online"``, ``"fast"`` or ``"schema"`` (see
    :mod:`bodyschema.model.recipes`); ``epochs=None`` takes the recipe's default (301, 20, and at most 200
    with early stopping). ``hidden`` (units, or a list of them, one per layer; default 50, ``schema`` 256,
    128, 128), ``bias`` (``"input"``, the thesis's and the default; ``"both"``, ``schema``'s; or
    ``"none"``), ``touch_loss`` (``"mse"``, eq. 4.2, the default; ``"bce"``, ``schema``'s, for
    ``fast``/``schema`` only): None takes the recipe's default.
    ``joint_target``: ``"sigmoid"`` (thesis) or ``"gaussian"`` (Fig. 4.3a). ``hours``: train on the first
    ``hours`` h of the dataset's training experience only (:func:`bodyschema.model.data.experience_subset`;
    the test pairs stay all of the dataset's); None: all of it.
    Further settings: codec (``joint_neurons``, ``action_neurons``, ``action_range``, ``slope``, and
    ``taxels``: one more touch output per taxel, trained on a dataset prepared with ``--taxels``),
    ``touch_target`` (passed to :func:`bodyschema.dataset.learning_pairs`), and the recipe's own
    (thesis: ``alpha``, ``momentum``; thesis-online: ``alpha``, ``shuffle``; fast and schema: ``lr``,
    ``batch_size``, ``patience``, ``val_fraction``, ``layers``, ``warm_start``, ``ridge``, ``skip``,
    ``activation``, ``stop_on``, ``mirror``, ``onset_weight``, ``anneal``; any:
    ``callback(epoch, network, row)``, called after every epoch).

    After training, per-region touch thresholds are chosen (:mod:`bodyschema.model.thresholds`: F1-best
    among those that catch 95 % of the region's touch onsets) on the recipe's validation trajectories, or
    on the training pairs where it has none, and stored in the model.

    Returns a summary: recipe, epochs run, final ``train_mse`` and ``test_mse`` (MSE per output neuron,
    eq. 4.2), the test joint error in deg (the model's decoder), wall time in s, sizes and the model path.
    """
    check_output(out, "model", overwrite=overwrite)
    if recipe not in RECIPES:
        raise ModelError(f"unknown recipe {recipe!r}; expected one of {RECIPES}")
    given = {
        "recipe": recipe,
        "hidden": hidden,
        "seed": seed,
        "epochs": epochs,
        "bias": bias,
        "joint_target": joint_target,
        "touch_loss": touch_loss,
        "hours": hours,
        **{k: v for k, v in kw.items() if k != "callback"},
    }
    own = SCHEMA_DEFAULTS if recipe == "schema" else {}
    hidden = own.get("hidden", 50) if hidden is None else hidden
    bias = own.get("bias", "input") if bias is None else bias
    touch_loss = own.get("touch_loss", "mse") if touch_loss is None else touch_loss
    if touch_loss not in TOUCH_LOSSES:
        raise ModelError(f"unknown touch loss {touch_loss!r}; expected one of {TOUCH_LOSSES}")
    if touch_loss != "mse" and recipe not in ("fast", "schema"):
        raise ModelError(
            f"recipe {recipe!r} uses the thesis's MSE (eq. 4.2); touch_loss='bce' needs recipe 'fast' or "
            "'schema'"
        )
    if bias not in BIAS_MODES:
        raise ModelError(f"unknown bias mode {bias!r}; expected one of {BIAS_MODES}")
    if epochs is not None and int(epochs) < 1:
        raise ModelError(f"expected epochs >= 1; got {epochs}")
    codec_kw = {k: kw.pop(k) for k in CODEC_SETTINGS if k in kw}
    touch_target = kw.pop("touch_target", None)
    unknown = sorted(set(kw) - set(RECIPE_SETTINGS[recipe]))
    if unknown:
        raise ModelError(
            f"recipe {recipe!r} got unknown setting(s) {unknown}; it accepts "
            f"{sorted(RECIPE_SETTINGS[recipe])} and the codec settings {list(CODEC_SETTINGS)}"
        )
    try:
        codec = NetworkCodec(joint_target=joint_target, **codec_kw)
    except (CodingError, TypeError) as exc:
        raise ModelError(f"bad codec settings: {exc}") from exc
    dtype = np.float32 if recipe == "fast" else np.float64
    # schema trains in float32 on the float64 codes (rounded): kept as float32, half the memory
    store = np.float32 if recipe == "schema" else dtype
    t0 = time.perf_counter()
    enc = encode_dataset(dataset, codec, dtype=dtype, touch_target=touch_target, hours=hours, store=store)
    encode_s = time.perf_counter() - t0
    fit_kw: dict[str, Any] = {
        "hidden": hidden,
        "seed": seed,
        "epochs": epochs,
        "bias": bias,
        "progress": progress,
    }
    if recipe in ("fast", "schema"):
        fit_kw["touch_loss"] = touch_loss
        fit_kw["codec"] = codec
    fit = FITTERS[recipe](enc, **fit_kw, **kw)
    train_s = time.perf_counter() - t0 - encode_s
    decoder = "weighted" if recipe == "schema" else "thesis"
    rows = np.arange(len(enc.X_train)) if fit.held_out is None else np.flatnonzero(fit.held_out)
    fm = ForwardModel(fit.network, codec, history=fit.history, decoder=decoder)
    chooser = fm if fit.chooser is None else ForwardModel(fit.chooser, codec, decoder=decoder)
    thresholds, th_info = choose_thresholds(
        codec.touch(chooser.forward(enc.X_train[rows])),
        codec.touch(enc.Y_train[rows]),
        enc.trajectory_train[rows],
    )
    fm.thresholds = thresholds
    raw_test = fm.forward(enc.X_test)
    test_mse = mse(raw_test, enc.Y_test.astype(fm.dtype, copy=False))
    q_true = np.clip(enc.q_next_test, codec.joint_out.lo, codec.joint_out.hi)
    q_pred = codec.decode_joints(raw_test, decoder)
    last = fit.history.iloc[-1]
    summary = {
        "recipe": recipe,
        "path": str(Path(out)),
        "epochs": int(fit.history["epoch"].iloc[-1]),
        "train_mse": float(last["train_mse"]),
        "test_mse": float(test_mse),
        "test_joint_mae_deg": float(np.mean(np.abs(q_pred - q_true))),
        "decoder": decoder,
        "n_train": len(enc.X_train),
        "n_test": len(enc.X_test),
        "train_hours": enc.train_hours,
        "encode_s": encode_s,
        "train_s": train_s,
        **{k: json_safe(v) for k, v in fit.info.items()},
    }
    config = {
        "recipe": {
            "name": recipe,
            "hidden": json_safe(hidden),
            "seed": int(seed),
            "bias": bias,
            "joint_target": joint_target,
            "touch_loss": touch_loss,
            "hyperparameters": json_safe(fit.hyperparameters),
            # the call that made this model: model.train(dataset, out, **train_kwargs) makes it again
            "train_kwargs": json_safe(given),
        },
        "decoder": decoder,
        "touch_thresholds": {
            "values": [float(t) for t in thresholds],
            "chosen_on": "validation trajectories" if fit.held_out is not None else "training pairs",
            "pairs": len(rows),
            "rule": (
                "per region, the threshold of 0.01..0.99 that maximises F1 of p > t (ties: nearest 0.5) "
                "among those that catch onset_recall of its touch onsets within one record (or as many "
                "as any threshold catches)"
            ),
            **json_safe(th_info),
        },
        "dataset": {
            "fingerprint": enc.fingerprint,
            "source": enc.source,
            "touch_target": touch_target,
            "n_train": len(enc.X_train),
            "n_test": len(enc.X_test),
            "train_hours": enc.train_hours,
            "step_s": enc.step_s,
            "clipped": enc.clipped,
            "attrs": json_safe(enc.attrs),
        },
        "summary": json_safe(summary),
    }
    save(fm, out, config, overwrite=overwrite)
    return summary

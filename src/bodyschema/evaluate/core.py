"""``evaluate()``: every metric, figure and the HTML report of one trained forward model.

Data flow: the dataset's learning pairs (``bodyschema.dataset.learning_pairs``: the posture ``q`` and
action at record t, the next posture ``q_next`` and touch at record t+1) are split by their ``split``
column; the model predicts the test pairs (and the training pairs, for the threshold choice and for
Fig. 5.3); the metrics of :mod:`bodyschema.evaluate.metrics` compare them with the targets; baselines
(:mod:`bodyschema.evaluate.baselines`) get the same metrics.

Choices where the thesis is silent:

* Encoded targets use the model's own codec (``model.codec``), so a Gaussian-target model is scored
  against Gaussian codes; MSE per output neuron is eq. 4.2 averaged over neurons and test records.
* The best touch threshold is one threshold shared by the 42 regions, maximising micro F1 on the
  *training* records, then applied to test.
* Fig. 4.6 shows the test record whose next left shoulder pitch is closest to the thesis's example
  (-60.9 deg); Figs. 5.1 and 5.2 a touching test record in the middle of its touch; Fig. 5.5 a touching
  test posture (preferring left fingers on the right forearm, the thesis's example) with action = 0.
* Without ``variants``, the variants of Figs. 4.3/4.5 are trained here with the main model's recipe,
  hidden size and seed, for ``variant_epochs`` epochs (default :data:`VARIANT_EPOCHS`), into
  ``out_dir/variants/``; their cost is recorded under ``variants`` in metrics.json.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from bodyschema import __version__, body
from bodyschema._io import write_json
from bodyschema.errors import BodyschemaError
from bodyschema.evaluate import baselines as bl
from bodyschema.evaluate import figures as fg
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.evaluate.report import write_report
from bodyschema.model import recipe_config

METRICS_FORMAT = "bodyschema-metrics"
METRICS_VERSION = 1
#: Epochs of each variant model trained by evaluate() itself (when no ``variants`` are given).
VARIANT_EPOCHS = 100
#: The variants of Figs. 4.3 and 4.5 and the training options that make them.
VARIANT_OPTIONS: dict[str, dict[str, str]] = {
    "gaussian": {"joint_target": "gaussian"},
    "bias_both": {"bias": "both"},
    "bias_none": {"bias": "none"},
}
#: Touching test postures rendered by the simulator.
N_RENDERS = 3
#: Trajectories shown in Fig. 5.4 (the thesis shows 7).
FIG54_TRAJECTORIES = 7
#: Thesis Fig. 4.6's example target of the first DoF, deg.
FIG46_EXAMPLE_DEG = -60.9
#: Touch columns (0-based) of the left fingertips and of the right forearm: Fig. 5.5's preferred posture.
_LEFT_FINGERTIPS = [r.number - 1 for r in body.REGIONS if r.arm == "left" and r.kind == "fingertip"]
_RIGHT_FOREARM = [r.number - 1 for r in body.REGIONS if r.arm == "right" and r.kind == "forearm"]

FIGURES: dict[str, tuple[str, str]] = {
    "fig4_3": (
        "fig4_3_mse_joint_targets.png",
        "Fig. 4.3: training and testing MSE, Gaussian vs sigmoidal joint targets",
    ),
    "fig4_5": (
        "fig4_5_mse_bias_variants.png",
        "Fig. 4.5: MSE of the bias variants (both layers, none) vs input-only",
    ),
    "fig4_6": (
        "fig4_6_first_dof_population.png",
        "Fig. 4.6: first DoF's 20 output neurons vs encoded target",
    ),
    "fig5_1": (
        "fig5_1_last_dof_before_after.png",
        "Fig. 5.1: last DoF's outputs vs target before and after training",
    ),
    "fig5_2": (
        "fig5_2_touch_before_after.png",
        "Fig. 5.2: 42 touch outputs vs targets before and after training",
    ),
    "fig5_3": (
        "fig5_3_mean_touch_per_region.png",
        "Fig. 5.3: mean touch activation per region, dataset vs predicted",
    ),
    "fig5_4": (
        "fig5_4_touch_over_time.png",
        "Fig. 5.4: mean touch activation over time, actual vs predicted",
    ),
    "fig5_5": (
        "fig5_5_zero_action_touch.png",
        "Fig. 5.5: touch predicted with zero action in a touching posture",
    ),
    "skin_map": ("skin_map.png", "Skin map: touch rate per region, actual vs predicted (test records)"),
}


# ---------------------------------------------------------------------------------------------------
# loading


def _load_model(path: str | os.PathLike[str]) -> Any:
    from bodyschema import model

    try:
        return model.load(path)
    except (BodyschemaError, OSError) as exc:
        raise EvaluateError(f"cannot load the model at {path}: {exc}") from exc


def _history(fm: Any) -> pd.DataFrame | None:
    hist = fm.history
    if {"epoch", "train_mse"} <= set(hist.columns) and len(hist):
        return hist
    return None


class _Data:
    """The learning pairs of a dataset, split into train and test (all angles deg, times s)."""

    def __init__(self, df: pd.DataFrame, path: str, touch_target: str | None = None) -> None:
        from bodyschema import dataset

        self.df = df
        p = dataset.learning_pairs(df, touch_target=touch_target)
        self.q = np.asarray(p.q, dtype=np.float64)
        self.action = np.asarray(p.action, dtype=np.float64)
        self.q_next = np.asarray(p.q_next, dtype=np.float64)
        self.touch = np.asarray(p.touch, dtype=np.float64)
        self.touch_now = np.asarray(p.touch_now, dtype=np.float64)
        self.split = np.asarray(p.split).astype(str)
        self.trajectory = np.asarray(p.trajectory)
        self.time = np.asarray(p.time, dtype=np.float64)
        self.train = np.flatnonzero(self.split == "train")
        self.test = np.flatnonzero(self.split == "test")
        if self.test.size == 0:
            raise EvaluateError(
                f"{path}: the dataset has no test records (column 'split' == 'test'); expected some"
            )
        if self.train.size == 0:
            raise EvaluateError(
                f"{path}: the dataset has no training records (column 'split' == 'train'); expected some"
            )


def _predict(fm: Any, q: np.ndarray, action: np.ndarray, decoder: str) -> Any:
    """``fm.predict`` of (N, 14) angles and actions (deg), split into the two arms."""
    n = len(body.ARM_JOINT_KINDS)
    return fm.predict(q[:, :n], q[:, n:], action[:, :n], action[:, n:], decoder=decoder)


def _model_predictions(fm: Any, data: _Data) -> tuple[Any, Any, Any]:
    """A model's predictions of the test pairs (``"thesis"`` and ``"lsq"`` decoders) and of the training
    pairs (``"thesis"``: their touch picks the threshold)."""
    te, tr = data.test, data.train
    return (
        _predict(fm, data.q[te], data.action[te], "thesis"),
        _predict(fm, data.q[te], data.action[te], "lsq"),
        _predict(fm, data.q[tr], data.action[tr], "thesis"),
    )


def _predicted(p_test: Any, p_lsq: Any, p_train: Any) -> bl.Predicted:
    """The predictions of :func:`_model_predictions` as one :class:`bl.Predicted`."""
    return bl.Predicted(
        q_next=np.asarray(p_test.q_next, dtype=np.float64),
        touch=np.asarray(p_test.touch, dtype=np.float64),
        raw=np.asarray(p_test.raw, dtype=np.float64),
        train_touch=np.asarray(p_train.touch, dtype=np.float64),
        q_next_lsq=np.asarray(p_lsq.q_next, dtype=np.float64),
    )


# ---------------------------------------------------------------------------------------------------
# scoring any predictor the same way


def score(
    pred: bl.Predicted,
    data: _Data,
    codec: Any,
    y_test: np.ndarray | None,
) -> dict[str, Any]:
    """Every headline metric of one predictor on the test pairs (see module docstring)."""
    te = data.test
    out: dict[str, Any] = {"available": True, "reason": None}
    raw = pred.raw
    if raw is None and pred.q_next is not None and codec is not None:
        raw = codec.encode_targets(pred.q_next, np.clip(pred.touch, 0.0, 1.0))
    if raw is not None and y_test is not None:
        # the output code is the joint codes, then the 42 touch outputs
        n_joint = codec.n_joint_out if codec is not None else raw.shape[1] - body.N_REGIONS
        out["test_mse"] = mt.output_mse(raw, y_test, n_joint)
    else:
        out["test_mse"] = {"all": None, "joints": None, "touch": mt.mse(pred.touch, data.touch[te])}
    if pred.q_next is not None:
        je = mt.joint_errors(pred.q_next, data.q_next[te], body.JOINT_NAMES)
        out["joint_rmse_deg_mean"] = je["rmse_mean"]
        out["joint_mae_deg_mean"] = je["mae_mean"]
        out["joints"] = je
    else:
        out["joint_rmse_deg_mean"] = out["joint_mae_deg_mean"] = None
        out["joints"] = None
    if pred.q_next_lsq is not None:
        je = mt.joint_errors(pred.q_next_lsq, data.q_next[te], body.JOINT_NAMES)
        out["joints_lsq"] = je
        out["joint_rmse_deg_mean_lsq"] = je["rmse_mean"]
    tm = mt.touch_metrics(
        pred.touch,
        data.touch[te],
        body.REGION_NAMES,
        train_scores=pred.train_touch,
        train_labels=data.touch[data.train] if pred.train_touch is not None else None,
    )
    out["touch"] = tm
    for key in (
        "auroc_macro",
        "ap_macro",
        "f1_micro_at_0.5",
        "f1_macro_at_0.5",
        "f1_micro_at_best",
        "f1_macro_at_best",
        "best_threshold_from_train",
    ):
        out[f"touch_{key}"] = tm[key]
    out["anticipation"] = mt.touch_onset_leads(data.touch[te], pred.touch, data.trajectory[te], data.time[te])
    return out


def _unavailable(reason: str) -> dict[str, Any]:
    return {"available": False, "reason": reason}


def _summary(entry: Mapping[str, Any]) -> dict[str, Any]:
    """The headline numbers of a scored predictor (for the comparison table)."""
    if not entry.get("available", False):
        return {"available": False, "reason": entry.get("reason")}
    ant = entry.get("anticipation") or {}
    keys = (
        "joint_rmse_deg_mean",
        "joint_mae_deg_mean",
        "joint_rmse_deg_mean_lsq",
        "touch_auroc_macro",
        "touch_ap_macro",
        "touch_f1_micro_at_0.5",
        "touch_f1_macro_at_0.5",
        "touch_f1_micro_at_best",
        "touch_f1_macro_at_best",
        "touch_best_threshold_from_train",
    )
    out = {"available": True, "reason": None, "test_mse": entry.get("test_mse")}
    out.update({k: entry.get(k) for k in keys})
    out["anticipation_ms_median"] = ant.get("median_ms")
    out["notes"] = entry.get("notes")
    out["seconds"] = entry.get("seconds")
    return out


# ---------------------------------------------------------------------------------------------------
# helpers for picking example records


def _touch_run_middles(touching: np.ndarray, trajectory: np.ndarray) -> list[int]:
    """Index of the middle record of each run of touching records (runs do not cross trajectories)."""
    return [
        lo + (start + stop - 1) // 2
        for lo, hi in mt.trajectory_blocks(trajectory)
        for start, stop in mt.runs(touching[lo:hi])
    ]


def untrained_network(fm: Any) -> Any:
    """The network of ``fm``'s recipe and seed before any training update (thesis Fig. 5.1a):
    :func:`bodyschema.model.untrained`."""
    from bodyschema import model

    return model.untrained(fm)


def _untrained_outputs(fm: Any, x: np.ndarray) -> tuple[np.ndarray | None, str | None]:
    """Raw outputs of :func:`untrained_network` on encoded inputs ``x``, or (None, the reason)."""
    try:
        net = untrained_network(fm)
        return np.asarray(net.forward(np.asarray(x, dtype=net.dtype)), dtype=np.float64), None
    except BodyschemaError as exc:  # e.g. a network that does not fit its recorded recipe
        return None, f"untrained network failed: {type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------------------------------------
# the evaluation


def evaluate(
    model_path: str | os.PathLike[str],
    dataset_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    variants: Mapping[str, str | os.PathLike[str]] | None = None,
    baselines: bool = True,
    render: bool = True,
    progress: bool = True,
    others: Mapping[str, str | os.PathLike[str]] | None = None,
    train_variants: bool = True,
    variant_epochs: int | None = VARIANT_EPOCHS,
    mlp_max_iter: int = bl.MLP_MAX_ITER,
) -> dict[str, Any]:
    """Evaluate the model at ``model_path`` on the dataset at ``dataset_path``; write into ``out_dir``
    ``metrics.json``, the figures (PNG) and a self-contained ``report.html``. Returns the metrics.

    ``variants``: name -> model directory of the variant models whose histories Figs. 4.3 and 4.5 plot
    (``gaussian``, ``bias_both``, ``bias_none``). Without it, and with ``train_variants``, they are
    trained here (main model's recipe, ``variant_epochs`` epochs); with ``train_variants=False`` the
    figures say "variants not trained". ``others``: name -> model directory of further models scored
    beside the main one (e.g. the ``fast`` recipe). ``baselines``: score the no-touch, k-NN,
    scikit-learn MLP and simulator-oracle baselines. ``render``: render touching test postures with the
    simulator. What another stage cannot provide (the simulator or its renderer, a variant or further
    model that cannot be loaded or trained, a figure that cannot be drawn) is recorded as unavailable with
    its reason (exception type and message) instead of stopping the evaluation; errors of the main model
    and dataset are raised as :class:`EvaluateError`.
    """
    from bodyschema import dataset

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timing: dict[str, float] = {}
    unavailable: dict[str, str] = {}
    steps = [
        "load",
        "predict",
        "metrics",
        "untrained",
        "variants",
        "others",
        "baselines",
        "figures",
        "renders",
        "report",
    ]
    bar = tqdm(total=len(steps), desc="evaluate", disable=not progress, unit="step")

    def step(name: str, fn: Callable[[], Any]) -> Any:
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            return fn()
        finally:
            timing[name] = round(time.perf_counter() - t0, 3)
            bar.update(1)

    # -- load
    def _load() -> tuple[Any, _Data, Any]:
        if not Path(model_path).exists():
            raise EvaluateError(
                f"model {model_path} does not exist; expected a model directory from model.train"
            )
        if not Path(dataset_path).exists():
            raise EvaluateError(
                f"dataset {dataset_path} does not exist; expected a Parquet file from dataset.prepare"
            )
        fm = _load_model(model_path)
        try:
            df = dataset.load(dataset_path)
        except BodyschemaError as exc:
            raise EvaluateError(f"cannot load the dataset at {dataset_path}: {exc}") from exc
        return fm, _Data(df, str(dataset_path), recipe_config(fm)["touch_target"]), fm.codec

    try:
        fm, data, codec = step("load", _load)
        te, tr = data.test, data.train

        # -- predict
        def _pred() -> tuple[Any, Any, Any, np.ndarray]:
            y_test = codec.encode_targets(data.q_next[te], data.touch[te])
            return (*_model_predictions(fm, data), y_test)

        p_test, p_lsq, p_train, y_test = step("predict", _pred)
        touch_test = np.asarray(p_test.touch, dtype=np.float64)
        touch_train = np.asarray(p_train.touch, dtype=np.float64)

        # -- metrics of the main model
        def _metrics() -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
            main = score(_predicted(p_test, p_lsq, p_train), data, codec, y_test)
            y_train = codec.encode_targets(data.q_next[tr], data.touch[tr])
            main["train_mse"] = mt.output_mse(
                np.asarray(p_train.raw, dtype=np.float64), y_train, codec.n_joint_out
            )
            # zero action at touching test postures (Fig. 5.5, measured): pair indices, predicted touch
            idx = te[data.touch_now[te].max(axis=1) > 0.5]
            zero_touch = np.zeros((0, body.N_REGIONS))
            if idx.size:
                pz = _predict(fm, data.q[idx], np.zeros_like(data.action[idx]), "thesis")
                zero_touch = np.asarray(pz.touch, dtype=np.float64)
            main["zero_action"] = mt.zero_action_metrics(zero_touch, data.touch_now[idx])
            return main, idx, zero_touch

        main, zero_idx, zero_touch = step("metrics", _metrics)

        # -- the untrained network for Figs. 5.1 / 5.2
        ex_candidates = _touch_run_middles(data.touch[te].max(axis=1) > 0.5, data.trajectory[te])
        ex = ex_candidates[len(ex_candidates) // 2] if ex_candidates else 0  # index into te
        x_ex = codec.encode_inputs(data.q[te][ex : ex + 1], data.action[te][ex : ex + 1])
        before, why = step("untrained", lambda: _untrained_outputs(fm, x_ex))
        if before is None:
            unavailable["untrained_network"] = why or "unavailable"

        # -- variants (Figs. 4.3, 4.5)
        variant_info: dict[str, Any] = {}
        histories: dict[str, pd.DataFrame | None] = {}

        def _variants() -> None:
            cfg = recipe_config(fm)
            given = dict(variants or {})
            for name, opts in VARIANT_OPTIONS.items():
                if name in given:
                    try:
                        vm = _load_model(given[name])
                        histories[name] = _history(vm)
                        variant_info[name] = {"source": "given", "path": str(given[name])}
                    except EvaluateError as exc:
                        histories[name] = None
                        variant_info[name] = {
                            "source": "given",
                            "path": str(given[name]),
                            "error": f"{type(exc).__name__}: {exc}",
                        }
                elif variants is None and train_variants:
                    variant_info[name] = _train_variant(
                        cfg, name, opts, dataset_path, out, variant_epochs, progress
                    )
                    path = variant_info[name].get("path")
                    histories[name] = (
                        _history(_load_model(path)) if variant_info[name].get("trained") else None
                    )
                else:
                    histories[name] = None
                    variant_info[name] = {"source": None, "error": "variants not trained"}
                h = histories.get(name)
                if h is not None:
                    variant_info[name].update(
                        epochs=int(h["epoch"].iloc[-1]),
                        final_train_mse=mt.finite_or_none(h["train_mse"].iloc[-1]),
                        final_test_mse=mt.finite_or_none(h["test_mse"].iloc[-1]) if "test_mse" in h else None,
                    )

        step("variants", _variants)

        # -- other models (e.g. the fast recipe)
        other_scores: dict[str, Any] = {}

        def _others() -> None:
            for name, path in (others or {}).items():
                try:
                    om = _load_model(path)
                    y_other = om.codec.encode_targets(data.q_next[te], data.touch[te])
                    entry = score(_predicted(*_model_predictions(om, data)), data, om.codec, y_other)
                except BodyschemaError as exc:  # a model that cannot be loaded or does not fit the data
                    other_scores[name] = _unavailable(f"{type(exc).__name__}: {exc}")
                    continue
                entry["path"] = str(path)
                entry["recipe"] = recipe_config(om)["name"]
                other_scores[name] = entry

        step("others", _others)

        # -- baselines
        base_scores: dict[str, Any] = {}
        if baselines:
            step("baselines", lambda: base_scores.update(_baselines(fm, data, codec, y_test, mlp_max_iter)))
        else:
            step("baselines", lambda: None)

        # -- figures
        figs: dict[str, str | None] = {}
        step(
            "figures",
            lambda: figs.update(
                _figures(
                    out,
                    fm,
                    data,
                    codec,
                    (zero_idx, zero_touch),
                    p_test,
                    p_lsq,
                    touch_train,
                    y_test,
                    ex,
                    before,
                    histories,
                    unavailable,
                )
            ),
        )

        # -- renders
        renders: list[dict[str, Any]] = []
        if render:
            step("renders", lambda: renders.extend(_renders(out, data, unavailable)))
        else:
            unavailable["renders"] = "rendering switched off (render=False)"
            step("renders", lambda: None)

        # -- assemble
        rc = recipe_config(fm)
        metrics: dict[str, Any] = {
            "format": METRICS_FORMAT,
            "version": METRICS_VERSION,
            "bodyschema_version": __version__,
            "model": {"path": str(model_path), "recipe": rc["name"], "settings": rc},
            "dataset": {
                "path": str(dataset_path),
                "records": len(data.df),
                "pairs": len(data.q),
                "train_pairs": int(tr.size),
                "test_pairs": int(te.size),
                "test_trajectories": len(np.unique(data.trajectory[te])),
                "test_touching_pairs": int((data.touch[te].max(axis=1) > 0.5).sum()),
            },
            "test_mse": main["test_mse"],
            "train_mse": main["train_mse"],
            "history_final_test_mse": _final(fm, "test_mse"),
            "joint_rmse_deg": {**main["joints"]["rmse_deg"], "mean": main["joints"]["rmse_mean"]},
            "joint_mae_deg": {**main["joints"]["mae_deg"], "mean": main["joints"]["mae_mean"]},
            "joint_rmse_deg_lsq": {**main["joints_lsq"]["rmse_deg"], "mean": main["joints_lsq"]["rmse_mean"]},
            "joint_mae_deg_lsq": {**main["joints_lsq"]["mae_deg"], "mean": main["joints_lsq"]["mae_mean"]},
            "touch_auroc_macro": main["touch_auroc_macro"],
            "touch_auroc_defined_regions": main["touch"]["auroc_defined_regions"],
            "touch_ap_macro": main["touch_ap_macro"],
            "touch_f1_macro": main["touch_f1_macro_at_0.5"],
            "touch_f1_micro": main["touch_f1_micro_at_0.5"],
            "touch_f1_macro_best": main["touch_f1_macro_at_best"],
            "touch_f1_micro_best": main["touch_f1_micro_at_best"],
            "touch_best_threshold_from_train": main["touch_best_threshold_from_train"],
            "touch_f1_defined_regions": main["touch"]["f1_defined_regions"],
            "touch_per_region": main["touch"]["per_region"],
            "anticipation_ms_median": main["anticipation"]["median_ms"],
            "anticipation": main["anticipation"],
            "anticipation_at_best_threshold": mt.touch_onset_leads(
                data.touch[te],
                touch_test,
                data.trajectory[te],
                data.time[te],
                threshold=main["touch_best_threshold_from_train"] or 0.5,
            ),
            "zero_action": main["zero_action"],
            "zero_action_postures": len(zero_idx),
            "baselines": {k: _summary(v) for k, v in base_scores.items()},
            "others": {
                k: {**_summary(v), "recipe": v.get("recipe"), "path": v.get("path")}
                for k, v in other_scores.items()
            },
            "variants": variant_info,
            "figures": figs,
            "renders": renders,
            "unavailable": unavailable,
            "notes": [
                "test_mse: eq. 4.2, mean squared error per output neuron over the test pairs, targets "
                "encoded with the model's codec",
                "joint errors: decoded next joint angles (deg); 'thesis' decoder (eqs. 4.3-4.4) and 'lsq'",
                "touch F1 at 0.5 and at the best threshold: one threshold for all regions, chosen to "
                "maximise micro F1 on the training pairs, applied to the test pairs",
                "macro AUROC/AP/F1: mean over the regions with at least one positive test pair "
                "(count in *_defined_regions); undefined per-region values are null",
                "anticipation: ms by which the predicted any-region touch (max prob > 0.5) began before each "
                "actual onset in a test trajectory; negative = late; never-predicted onsets counted apart",
                "zero action: predictions with action = 0 at touching test postures, against the posture's "
                "own touch",
            ],
        }
        metrics["timing_s"] = timing
        metrics = mt.sanitize(metrics)
        bar.set_postfix_str("report")
        t0 = time.perf_counter()
        metrics["timing_s"]["before_report"] = round(t0 - t_start, 3)
        write_report(out / "report.html", metrics, out, FIGURES)
        metrics["timing_s"]["report"] = round(time.perf_counter() - t0, 3)
        metrics["timing_s"]["total"] = round(time.perf_counter() - t_start, 3)
        write_json(out / "metrics.json", metrics)
        bar.update(1)
        return metrics
    finally:
        bar.close()


def _final(fm: Any, col: str) -> float | None:
    h = _history(fm)
    if h is None or col not in h:
        return None
    return mt.finite_or_none(h[col].iloc[-1])


def _train_variant(
    cfg: Mapping[str, Any],
    name: str,
    opts: Mapping[str, str],
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
) -> dict[str, Any]:
    """Train one variant with the main model's recipe, hidden size and seed; record its cost (s)."""
    from bodyschema import model

    path = out / "variants" / name
    kw: dict[str, Any] = {
        "recipe": cfg["name"],
        "hidden": cfg["hidden"],
        "seed": cfg["seed"],
        "epochs": epochs,
        "progress": progress,
        "bias": cfg["bias"],
        "joint_target": cfg["joint_target"],
    }
    if cfg["name"] == "fast":
        kw["touch_loss"] = cfg["touch_loss"]
    if cfg.get("touch_target"):
        kw["touch_target"] = cfg["touch_target"]
    kw.update(opts)
    t0 = time.perf_counter()
    try:
        model.train(dataset_path, path, **kw)
    except BodyschemaError as exc:  # a variant that cannot be trained leaves its panel empty
        return {
            "source": "trained",
            "trained": False,
            "path": str(path),
            "error": f"{type(exc).__name__}: {exc}",
        }
    return {
        "source": "trained",
        "trained": True,
        "path": str(path),
        "options": dict(opts),
        "recipe": kw["recipe"],
        "requested_epochs": epochs,
        "seconds": round(time.perf_counter() - t0, 2),
    }


def _baselines(fm: Any, data: _Data, codec: Any, y_test: np.ndarray, mlp_max_iter: int) -> dict[str, Any]:
    te, tr = data.test, data.train
    res: dict[str, Any] = {}

    t0 = time.perf_counter()
    res["no_touch"] = score(bl.no_touch(data.q[te], len(tr)), data, codec, y_test)
    res["no_touch"]["notes"] = "touch all 0; joints: no change (q_next = q)"
    res["no_touch"]["seconds"] = round(time.perf_counter() - t0, 3)

    t0 = time.perf_counter()
    feats = np.hstack([data.q, data.action])
    res["knn"] = score(
        bl.knn(feats[tr], data.q_next[tr], data.touch[tr], feats[te], k=bl.KNN_K), data, codec, y_test
    )
    res["knn"]["notes"] = f"k = {bl.KNN_K} on standardised q and action (deg); train touch leave-one-out"
    res["knn"]["seconds"] = round(time.perf_counter() - t0, 3)

    t0 = time.perf_counter()
    x_tr = codec.encode_inputs(data.q[tr], data.action[tr], np.float32)
    y_tr = codec.encode_targets(data.q_next[tr], data.touch[tr], np.float32)
    x_te = codec.encode_inputs(data.q[te], data.action[te], np.float32)
    hidden = recipe_config(fm)["hidden"]
    hidden = int(hidden if np.isscalar(hidden) else hidden[0])
    raw_te, raw_tr, info = bl.mlp(x_tr, y_tr, x_te, hidden=hidden, max_iter=mlp_max_iter)
    pred = bl.Predicted(
        q_next=codec.decode_joints(raw_te, "thesis"),
        touch=codec.touch(raw_te),
        raw=raw_te,
        train_touch=codec.touch(raw_tr),
        q_next_lsq=codec.decode_joints(raw_te, "lsq"),
    )
    res["sklearn_mlp"] = score(pred, data, codec, y_test)
    res["sklearn_mlp"]["notes"] = (
        f"MLPRegressor({hidden}, logistic, adam), {info['epochs']} epochs (cap {mlp_max_iter}), "
        "outputs clipped to [0, 1]"
    )
    res["sklearn_mlp"]["seconds"] = round(time.perf_counter() - t0, 3)

    t0 = time.perf_counter()
    try:
        res["sim_oracle"] = score(bl.oracle(data.q_next[te]), data, codec, y_test)
        res["sim_oracle"]["notes"] = "sim.touch_matrix on the true next posture: touch only"
    except Exception as exc:  # the simulator is optional for the evaluation
        res["sim_oracle"] = _unavailable(f"simulator oracle failed: {type(exc).__name__}: {exc}")
    res["sim_oracle"]["seconds"] = round(time.perf_counter() - t0, 3)
    return res


def _figures(
    out: Path,
    fm: Any,
    data: _Data,
    codec: Any,
    zero_action: tuple[np.ndarray, np.ndarray],
    p_test: Any,
    p_lsq: Any,
    touch_train: np.ndarray,
    y_test: np.ndarray,
    ex: int,
    before: np.ndarray | None,
    histories: Mapping[str, pd.DataFrame | None],
    unavailable: dict[str, str],
) -> dict[str, str | None]:
    """Draw every figure of :data:`FIGURES` into ``out``; ``y_test`` (N_test, 322) are the encoded
    targets, ``ex`` the example test pair of Figs. 5.1/5.2, ``zero_action`` (pair indices, touch predicted
    with action = 0) those of Fig. 5.5. A figure that fails is None, its reason kept
    in ``unavailable``."""
    te, tr = data.test, data.train
    figs: dict[str, str | None] = {}
    raw = np.asarray(p_test.raw, dtype=np.float64)
    nj = codec.joint_out.n
    y_test_row = y_test[ex]
    main_hist = _history(fm)
    rc = recipe_config(fm)
    main_target, main_bias = rc["joint_target"], rc["bias"]

    def fname(key: str) -> Path:
        return out / FIGURES[key][0]

    def safe(key: str, fn: Callable[[], Any]) -> None:
        try:
            fn()
            figs[key] = FIGURES[key][0]
        except Exception as exc:  # a figure that cannot be drawn is reported, not fatal
            figs[key] = None
            unavailable[key] = f"{type(exc).__name__}: {exc}"

    missing = "variants not trained"
    sig = main_hist if main_target == "sigmoid" else None
    gau = histories.get("gaussian") if main_target == "sigmoid" else main_hist
    safe(
        "fig4_3",
        lambda: fg.fig_learning_curves(
            [
                ("(a) Gaussian joint targets", gau, missing),
                ("(b) sigmoidal joint targets", sig, "no history"),
            ],
            fname("fig4_3"),
            title=f"MSE per output neuron over epochs ({rc['name']} recipe)",
        ),
    )
    safe(
        "fig4_5",
        lambda: fg.fig_learning_curves(
            [
                ("(a) bias in input and hidden layer", histories.get("bias_both"), missing),
                ("(b) no bias", histories.get("bias_none"), missing),
                (f"(c) bias: {main_bias} (this model)", main_hist, "no history"),
            ],
            fname("fig4_5"),
            title="Bias variants: MSE per output neuron over epochs",
        ),
    )

    # Fig. 4.6: first DoF, the test record nearest the thesis example angle
    j0 = 0
    r46 = int(np.argmin(np.abs(data.q_next[te][:, j0] - FIG46_EXAMPLE_DEG)))
    safe(
        "fig4_6",
        lambda: fg.fig_joint_population(
            raw[r46, j0 * nj : (j0 + 1) * nj],
            y_test[r46, j0 * nj : (j0 + 1) * nj],
            codec.joint_out.centres[j0],
            fname("fig4_6"),
            joint=body.JOINT_NAMES[j0],
            true_deg=float(data.q_next[te][r46, j0]),
            decoded_deg={"thesis": float(p_test.q_next[r46, j0]), "lsq": float(p_lsq.q_next[r46, j0])},
            title=f"first DoF ({body.JOINT_NAMES[j0]}), test pair {r46}: "
            f"outputs vs {main_target}-encoded target",
        ),
    )

    # Fig. 5.1: last DoF before/after
    jl = len(body.JOINTS) - 1
    sl = slice(jl * nj, (jl + 1) * nj)
    safe(
        "fig5_1",
        lambda: fg.fig_before_after_population(
            None if before is None else before[0, sl],
            raw[ex, sl],
            y_test_row[sl],
            list(range(jl * nj + 1, (jl + 1) * nj + 1)),
            fname("fig5_1"),
            joint=f"last DoF ({body.JOINT_NAMES[jl]}), test pair {ex}",
            missing_before=unavailable.get("untrained_network", "untrained network not available"),
        ),
    )
    n_j = codec.n_joint_out
    safe(
        "fig5_2",
        lambda: fg.fig_touch_outputs(
            [
                ("(a) before training (untrained network)", None if before is None else before[0, n_j:]),
                ("(b) after training", raw[ex, n_j:]),
            ],
            y_test_row[n_j:],
            fname("fig5_2"),
            title=f"Touch outputs vs targets, test pair {ex}",
            missing=unavailable.get("untrained_network", "untrained network not available"),
        ),
    )

    # Fig. 5.3: mean per region over all pairs (train + test), as the thesis did
    allidx = np.r_[tr, te]
    pred_all = np.vstack([touch_train, np.asarray(p_test.touch, dtype=np.float64)])
    safe(
        "fig5_3",
        lambda: fg.fig_mean_touch(
            data.touch[allidx].mean(axis=0),
            pred_all.mean(axis=0),
            fname("fig5_3"),
            title=f"Mean touch activation per region over all {allidx.size} pairs (train + test)",
        ),
    )

    # Fig. 5.4: several consecutive test trajectories, concatenated
    traj_te = data.trajectory[te]
    order = list(dict.fromkeys(traj_te.tolist()))
    touching_trajs = [t for t in order if data.touch[te][traj_te == t].max() > 0.5]
    chosen = (touching_trajs or order)[:FIG54_TRAJECTORIES]
    chosen = [t for t in order if t in set(chosen)]

    def _f54() -> None:
        xs, a, p, bounds = [], [], [], []
        offset = 0.0
        for t in chosen:
            m = traj_te == t
            tt = data.time[te][m]
            xs.append(tt - tt[0] + offset)
            a.append(data.touch[te][m].mean(axis=1))
            p.append(np.asarray(p_test.touch)[m].mean(axis=1))
            offset = xs[-1][-1] + (tt[1] - tt[0] if len(tt) > 1 else 0.1)
            bounds.append(offset)
        fg.fig_touch_over_time(
            np.concatenate(xs),
            np.concatenate(a),
            np.concatenate(p),
            bounds[:-1],
            fname("fig5_4"),
            title=f"{len(chosen)} test trajectories ({', '.join(map(str, chosen))}), concatenated "
            "(dotted: trajectory boundaries)",
        )

    safe("fig5_4", _f54)

    # Fig. 5.5: zero action at a touching posture
    def _f55() -> None:
        zi, zt = zero_action
        if len(zi) == 0:
            raise EvaluateError("no touching test posture")
        actual = data.touch_now[zi]
        both = actual[:, _LEFT_FINGERTIPS].max(axis=1) * actual[:, _RIGHT_FOREARM].max(axis=1)
        pref = np.flatnonzero(both > 0.5)
        cand = pref if pref.size else np.arange(len(zi))
        k = int(cand[len(cand) // 2])
        fg.fig_touch_outputs(
            [("touch predicted from the posture with action = 0", zt[k])],
            actual[k],
            fname("fig5_5"),
            title=f"Zero action in a touching posture (pair {int(zi[k])})",
        )

    safe("fig5_5", _f55)
    safe(
        "skin_map",
        lambda: fg.fig_skin_map(
            data.touch[te].mean(axis=0),
            np.asarray(p_test.touch, dtype=np.float64).mean(axis=0),
            fname("skin_map"),
            title="Touch rate per region on the test pairs: "
            "actual (fraction touching) vs predicted (mean probability)",
        ),
    )
    return figs


def _renders(out: Path, data: _Data, unavailable: dict[str, str]) -> list[dict[str, Any]]:
    """Render up to :data:`N_RENDERS` touching test postures (different trajectories) with ``sim.render``."""
    te = data.test
    touching = data.touch_now[te].max(axis=1) > 0.5
    mids = _touch_run_middles(touching, data.trajectory[te])
    seen: set[Any] = set()
    picks = []
    for m in mids:
        t = data.trajectory[te][m]
        if t not in seen:
            seen.add(t)
            picks.append(m)
    picks = picks[:N_RENDERS]
    if not picks:
        unavailable["renders"] = "no touching test posture to render"
        return []
    try:
        from bodyschema import sim
    except Exception as exc:
        unavailable["renders"] = f"simulator unavailable: {type(exc).__name__}: {exc}"
        return []
    done = []
    for i, m in enumerate(picks):
        q = data.q[te][m]
        path = out / f"render_{i + 1}.png"
        regions = [body.REGION_NAMES[j] for j in np.flatnonzero(data.touch_now[te][m] > 0.5)]
        try:
            sim.render(q[:7], q[7:], path, width=480, height=360)
        except Exception as exc:  # no renderer: recorded, not raised
            unavailable["renders"] = f"sim.render failed: {type(exc).__name__}: {exc}"
            break
        done.append(
            {
                "file": path.name,
                "pair": int(te[m]),
                "trajectory": str(data.trajectory[te][m]),
                "touching_regions": regions,
                "q_deg": [round(float(v), 2) for v in q],
            }
        )
    return done


def load_metrics(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a ``metrics.json`` written by :func:`evaluate`; a wrong file is an :class:`EvaluateError`."""
    p = Path(path)
    try:
        obj = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise EvaluateError(
            f"{p}: cannot read metrics JSON ({exc}); expected a metrics.json from evaluate"
        ) from exc
    if not isinstance(obj, dict) or obj.get("format") != METRICS_FORMAT:
        raise EvaluateError(f"{p}: not a bodyschema metrics file (expected format {METRICS_FORMAT!r})")
    return obj

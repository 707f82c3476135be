"""``evaluate()``: every predictor scored one way, the thesis's figures and the HTML report.

Data flow: the dataset's learning pairs (``bodyschema.dataset.learning_pairs``: the posture ``q`` and
action at record t, the next posture ``q_next`` and touch at record t+1) are split by their ``split``
column. Every predictor (:mod:`bodyschema.evaluate.predictors`: the main model, further models, the
baselines and the simulator's oracle) goes through the one scoring function, :func:`score`, on the test
pairs; the summary table in the report and ``metrics.json``'s ``predictors`` come from its results, with
the best predictor marked (:func:`best_predictor`). The steps of :func:`evaluate`, in order:

1. :func:`load_inputs`: the main model and the dataset's pairs;
2. :func:`make_predictors`: the main model, further models, baselines (fitted on the training pairs);
3. :func:`score_all`: :func:`score` of each; :func:`best_predictor`;
4. :func:`main_details`: what only the main model gets (train MSE, touch from posture alone);
5. :func:`variant_histories`: the learning curves of Figs. 4.3 and 4.5;
6. :func:`bodyschema.evaluate.curve.experience_curve`: models retrained on less experience, if asked;
7. :func:`generalisation`: models scored on further datasets (e.g. a recording with another seed);
8. figures, renders, ``metrics.json`` and ``report.html``.

Choices where the thesis is silent:

* Encoded targets use each model's own codec, so a Gaussian-target model is scored against Gaussian codes;
  MSE per output neuron is eq. 4.2 averaged over neurons and test pairs. Baselines without an output
  code are scored against the main model's codec (their joints and touch encoded by it).
* Touch decisions use each predictor's own per-region thresholds, chosen on training data only (a
  model's stored ones; a baseline's on the training pairs); F1 at 0.5 is shown beside them.
* The best predictor: the oracle aside, the one with the best mean rank over next-joint RMSE, touch
  AUROC, AP and F1 at its own thresholds (a missing value ranks last); ties go to the lower RMSE.
* Fig. 4.6 shows the test pair whose next left shoulder pitch is closest to the thesis's example
  (-60.9 deg); Figs. 5.1 and 5.2 a touching test pair in the middle of its touch; Fig. 5.5 a touching
  test posture (preferring left fingers on the right forearm, the thesis's example) with action = 0.
* Without ``variants``, the variants of Figs. 4.3/4.5 are trained here with the main model's recipe,
  hidden size and seed, for ``variant_epochs`` epochs (default :data:`VARIANT_EPOCHS`), into
  ``out_dir/variants/``; their cost is recorded under ``variants`` in metrics.json.
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from bodyschema import __version__, body
from bodyschema._io import write_json
from bodyschema.coding import DECODERS
from bodyschema.errors import BodyschemaError
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate import predictors as pr
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.evaluate.report import write_report
from bodyschema.model import recipe_config
from bodyschema.model.data import training_hours

T = TypeVar("T")

METRICS_FORMAT = "bodyschema-metrics"
METRICS_VERSION = 2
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
#: The headline numbers of the summary table: key, label, whether higher is better.
HEADLINE: tuple[tuple[str, str, bool], ...] = (
    ("joint_rmse_deg_mean", "next-joint RMSE (deg)", False),
    ("touch_auroc_macro", "touch AUROC macro", True),
    ("touch_ap_macro", "touch AP macro", True),
    ("touch_f1_macro", "touch F1 macro @own thresholds", True),
)

FIGURES: dict[str, tuple[str, str]] = {
    "experience": (
        "experience_curve.png",
        "Experience curve: test metrics against hours of training experience (same test trajectories)",
    ),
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
# 1. loading


def load_model(path: str | os.PathLike[str]) -> Any:
    """A model directory as a :class:`bodyschema.model.ForwardModel`; any failure is an
    :class:`EvaluateError` naming the path."""
    from bodyschema import model

    if not Path(path).exists():
        raise EvaluateError(f"model {path} does not exist; expected a model directory from model.train")
    try:
        return model.load(path)
    except (BodyschemaError, OSError) as exc:
        raise EvaluateError(f"cannot load the model at {path}: {exc}") from exc


def _history(fm: Any) -> pd.DataFrame | None:
    hist = fm.history
    if {"epoch", "train_mse"} <= set(hist.columns) and len(hist):
        return hist
    return None


class Data:
    """The learning pairs of a dataset, split into train and test (all angles deg, times s)."""

    def __init__(self, df: pd.DataFrame, path: str, touch_target: str | None = None) -> None:
        from bodyschema import dataset

        self.df = df
        self.path = path
        #: The touch target the pairs are labelled with (``dataset.TOUCH_TARGETS``; None: the dataset's own).
        self.touch_target = touch_target
        p = dataset.learning_pairs(df, touch_target=touch_target)
        self.q = np.asarray(p.q, dtype=np.float64)
        self.action = np.asarray(p.action, dtype=np.float64)
        self.q_next = np.asarray(p.q_next, dtype=np.float64)
        self.touch = np.asarray(p.touch, dtype=np.float64)
        self.touch_now = np.asarray(p.touch_now, dtype=np.float64)
        self.split = np.asarray(p.split).astype(str)
        self.trajectory = np.asarray(p.trajectory)
        self.time = np.asarray(p.time, dtype=np.float64)
        meta = df.attrs.get("bodyschema") or {}
        #: The simulator's hand geometry that labelled a simulated dataset (``sim.HANDS``); None for a
        #: real recording (and datasets prepared before it was recorded).
        self.hands: str | None = meta.get("hands") if isinstance(meta, dict) else None
        self.train = np.flatnonzero(self.split == "train")
        self.test = np.flatnonzero(self.split == "test")
        for name, idx in (("test", self.test), ("training", self.train)):
            if idx.size == 0:
                raise EvaluateError(
                    f"{path}: the dataset has no {name} records (column 'split' == "
                    f"'{'test' if name == 'test' else 'train'}'); expected some"
                )

    @classmethod
    def load(cls, path: str | os.PathLike[str], touch_target: str | None = None) -> Data:
        """The dataset at ``path``; a missing or bad file is an :class:`EvaluateError` naming it."""
        from bodyschema import dataset

        if not Path(path).exists():
            raise EvaluateError(
                f"dataset {path} does not exist; expected a Parquet file from dataset.prepare"
            )
        try:
            df = dataset.load(path)
        except BodyschemaError as exc:
            raise EvaluateError(f"cannot load the dataset at {path}: {exc}") from exc
        return cls(df, str(path), touch_target)


def load_inputs(model_path: str | os.PathLike[str], dataset_path: str | os.PathLike[str]) -> tuple[Any, Data]:
    """The main model and the dataset's pairs (with the touch target the model was trained on)."""
    fm = load_model(model_path)
    return fm, Data.load(dataset_path, recipe_config(fm)["touch_target"])


# ---------------------------------------------------------------------------------------------------
# 2. the predictors


def _safely(name: str, make: Callable[[], T], unavailable: dict[str, str]) -> T | None:
    """``make()``, or None with the reason recorded under ``name`` when another stage cannot provide it
    (an optional predictor, or its scores)."""
    try:
        return make()
    except Exception as exc:  # an optional predictor (simulator, further model) is reported, not fatal
        unavailable[name] = f"{type(exc).__name__}: {exc}"
        return None


def make_predictors(
    main: tuple[str, Any, Any],
    others: Mapping[str, str | os.PathLike[str]],
    data: Data,
    *,
    baselines: bool,
    mlp_max_iter: int,
    unavailable: dict[str, str],
) -> list[pr.Predictor]:
    """The main model (``(name, ForwardModel, path)``), the further models, and with ``baselines`` the
    no-change, k-NN, scikit-learn MLP and oracle predictors (fitted on ``data``'s training pairs)."""
    name, fm, path = main
    out: list[pr.Predictor | None] = [pr.ModelPredictor(name, fm, path)]
    for other, opath in others.items():
        out.append(
            _safely(
                other,
                lambda opath=opath, other=other: pr.ModelPredictor(other, load_model(opath), opath),
                unavailable,
            )
        )
    if baselines:
        tr = data.train
        hidden = recipe_config(fm)["hidden"]
        hidden = int(hidden if np.isscalar(hidden) else hidden[0])
        q, a, qn, t, traj = data.q[tr], data.action[tr], data.q_next[tr], data.touch[tr], data.trajectory[tr]
        out.append(pr.NoChange())
        out.append(_safely("knn", lambda: pr.KNearest(q, a, qn, t, trajectory=traj), unavailable))
        out.append(
            _safely(
                "sklearn_mlp",
                lambda: pr.SklearnMLP(
                    fm.codec, q, a, qn, t, hidden=hidden, max_iter=mlp_max_iter, trajectory=traj
                ),
                unavailable,
            )
        )
        out.append(pr.Oracle(data.hands))
    return [p for p in out if p is not None]


def score_all(
    predictors: Sequence[pr.Predictor], data: Data, codec: Any, unavailable: dict[str, str]
) -> list[Scored]:
    """:func:`score` of each predictor; the first (the main model) must score, any other that fails
    (the oracle without a simulator, say) is recorded in ``unavailable`` with its reason."""
    out = [score(predictors[0], data, codec)]
    for p in predictors[1:]:
        s = _safely(p.name, lambda p=p: score(p, data, codec), unavailable)
        if s is not None:
            out.append(s)
    return out


# ---------------------------------------------------------------------------------------------------
# 3. scoring: one function for every predictor


@dataclass
class Scored:
    """A predictor's scores on one dataset's test pairs and its test outputs (for the figures)."""

    predictor: pr.Predictor
    metrics: dict[str, Any]
    outputs: pr.Outputs


def _joint_entry(q_pred: np.ndarray, q_true: np.ndarray) -> dict[str, Any]:
    return mt.joint_errors(q_pred, q_true, body.JOINT_NAMES)


def score(predictor: pr.Predictor, data: Data, codec: Any) -> Scored:
    """Every headline metric of ``predictor`` on ``data``'s test pairs: the one scoring path.

    ``codec``: the output codec that predictors without an output code of their own are encoded with for
    the MSE (eq. 4.2). Metrics: ``test_mse`` (all, joints, touch), next-joint RMSE and MAE (deg; the
    predictor's own decoding, and each decoding it offers), touch AUROC/AP/F1 (:func:`mt.touch_metrics`,
    F1 at 0.5 and at the predictor's thresholds), touch onsets predicted per region within one record
    (:func:`mt.onset_hits`), and the anticipation of touch onsets (:func:`mt.touch_onset_leads`, on the
    predictor's decisions).
    """
    te = data.test
    t0 = time.perf_counter()
    out = predictor.predict(data.q[te], data.action[te])
    predict_s = time.perf_counter() - t0
    own = predictor.codec if predictor.codec is not None else codec
    raw = out.raw
    if raw is None and out.q_next is not None and own is not None:
        raw = own.encode_targets(out.q_next, np.clip(out.touch, 0.0, 1.0))
    m: dict[str, Any] = {"name": predictor.name, **predictor.describe(), "available": True}
    if raw is not None and own is not None:
        m["test_mse"] = mt.output_mse(
            raw, own.encode_targets(data.q_next[te], data.touch[te]), own.n_joint_out
        )
    else:
        m["test_mse"] = {"all": None, "joints": None, "touch": mt.mse(out.touch, data.touch[te])}
    m["joints"] = None if out.q_next is None else _joint_entry(out.q_next, data.q_next[te])
    m["joint_rmse_deg_mean"] = None if out.q_next is None else m["joints"]["rmse_mean"]
    m["joint_mae_deg_mean"] = None if out.q_next is None else m["joints"]["mae_mean"]
    m["decodings"] = {d: _joint_entry(q, data.q_next[te]) for d, q in out.decodings.items()}
    for d, je in m["decodings"].items():
        m[f"joint_rmse_deg_mean_{d}"] = je["rmse_mean"]
    tm = mt.touch_metrics(out.touch, data.touch[te], body.REGION_NAMES, thresholds=predictor.thresholds)
    m["touch"] = tm
    for key in ("auroc_macro", "ap_macro", "f1_micro_at_0.5", "f1_macro_at_0.5", "f1_micro", "f1_macro"):
        m[f"touch_{key}"] = tm[key]
    m["thresholds"] = [float(t) for t in predictor.thresholds]
    m["onsets"] = mt.onset_hits(data.touch[te], out.touched, data.trajectory[te])
    m["onset_rate"] = m["onsets"]["rate"]
    m["anticipation"] = mt.touch_onset_leads(
        data.touch[te], out.touched.astype(np.float64), data.trajectory[te], data.time[te]
    )
    m["anticipation_ms_median"] = m["anticipation"]["median_ms"]
    m["predict_s"] = round(predict_s, 3)
    return Scored(predictor, m, out)


def unavailable_entry(name: str, reason: str) -> dict[str, Any]:
    return {"name": name, "available": False, "reason": reason}


def best_predictor(entries: Mapping[str, Mapping[str, Any]]) -> str | None:
    """The name of the best predictor (module docstring: best mean rank over :data:`HEADLINE`, the oracle
    and unavailable ones aside; ties to the lower RMSE); None if there is none."""
    names = [n for n, e in entries.items() if e.get("available") and e.get("kind") != "oracle"]
    if not names:
        return None
    ranks = np.zeros(len(names))
    for key, _label, higher in HEADLINE:
        vals = np.array([np.nan if entries[n].get(key) is None else float(entries[n][key]) for n in names])
        keyed = np.where(np.isnan(vals), np.inf, -vals if higher else vals)
        ranks += pd.Series(keyed).rank(method="min").to_numpy()
    rmse = [entries[n].get("joint_rmse_deg_mean") for n in names]
    order = sorted(range(len(names)), key=lambda i: (ranks[i], np.inf if rmse[i] is None else rmse[i]))
    return names[order[0]]


def summary(m: Mapping[str, Any]) -> dict[str, Any]:
    """The table row of a scored predictor: headline numbers, without per-joint and per-region detail."""
    if not m.get("available", False):
        return dict(m)
    keep = (
        "name", "kind", "recipe", "path", "notes", "decoder", "thresholds_chosen_on", "available", "test_mse",
        "joint_rmse_deg_mean", "joint_mae_deg_mean", *(f"joint_rmse_deg_mean_{d}" for d in DECODERS),
        "touch_auroc_macro", "touch_ap_macro", "touch_f1_macro_at_0.5", "touch_f1_micro_at_0.5",
        "touch_f1_macro", "touch_f1_micro", "onset_rate", "anticipation_ms_median", "fit_s", "predict_s",
    )  # fmt: skip
    out = {k: m.get(k) for k in keep if k in m}
    o = m.get("onsets") or {}
    out.update(onsets=o.get("n_onsets"), onsets_hit=o.get("n_hit"), onset_rate_macro=o.get("macro"))
    return out


# ---------------------------------------------------------------------------------------------------
# 4. what only the main model gets


def main_details(fm: Any, data: Data, scored: Scored) -> dict[str, Any]:
    """Training MSE (eq. 4.2 on the training pairs), and touch predicted from the posture alone (action
    = 0) at every touching test posture, against that posture's own touch (thesis Fig. 5.5, measured;
    at the model's thresholds)."""
    tr, te = data.train, data.test
    main = scored.predictor
    assert isinstance(main, pr.ModelPredictor)  # make_predictors puts the main model first
    p_train = main.predict(data.q[tr], data.action[tr], decodings=False)  # its raw code and touch only
    y_train = fm.codec.encode_targets(data.q_next[tr], data.touch[tr])
    idx = te[data.touch_now[te].max(axis=1) > 0.5]
    zero_touch = np.zeros((0, body.N_REGIONS))
    if idx.size:
        zero_touch = main.predict(data.q[idx], np.zeros_like(data.action[idx]), decodings=False).touch
    return {
        "train_mse": mt.output_mse(p_train.raw, y_train, fm.codec.n_joint_out),
        "train_touch": p_train.touch,
        "zero_idx": idx,
        "zero_touch": zero_touch,
        "zero_action": mt.zero_action_metrics(
            (zero_touch > scored.predictor.thresholds).astype(np.float64), data.touch_now[idx]
        ),
    }


# ---------------------------------------------------------------------------------------------------
# 5. variants (Figs. 4.3, 4.5)


def variant_histories(
    fm: Any,
    variants: Mapping[str, str | os.PathLike[str]] | None,
    train_variants: bool,
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
    workers: int = 1,
    hours: float = 0.0,
) -> tuple[dict[str, pd.DataFrame | None], dict[str, Any]]:
    """The training histories of the variant models and what is known of each: given ones are read,
    missing ones trained here (when ``variants`` is None and ``train_variants``; side by side on
    ``workers`` processes, without progress bars, when more than one: the same models; ``hours``: the
    dataset's training experience, h, that each sees, for the memory estimate) or left empty."""
    from bodyschema import model
    from bodyschema._parallel import Job, run_jobs

    cfg = recipe_config(fm)
    given = dict(variants or {})
    histories: dict[str, pd.DataFrame | None] = {}
    info: dict[str, Any] = {}
    train_here = variants is None and train_variants
    if train_here:
        side = workers > 1
        jobs = [
            Job(
                name,
                functools.partial(
                    _train_variant, cfg, name, opts, dataset_path, out, epochs, progress and not side
                ),
                model.training_memory_gb(hours),
            )
            for name, opts in VARIANT_OPTIONS.items()
        ]
        run_jobs(jobs, workers)
        trained = {name: _read_variant_info(out, name) for name in VARIANT_OPTIONS}
    for name in VARIANT_OPTIONS:
        histories[name] = None
        if name in given:
            info[name] = {"source": "given", "path": str(given[name])}
            try:
                histories[name] = _history(load_model(given[name]))
            except EvaluateError as exc:
                info[name]["error"] = f"{type(exc).__name__}: {exc}"
        elif train_here:
            info[name] = trained[name]
            if info[name].get("trained"):
                histories[name] = _history(load_model(info[name]["path"]))
        else:
            info[name] = {"source": None, "error": "variants not trained"}
        h = histories[name]
        if h is not None:
            info[name].update(
                epochs=int(h["epoch"].iloc[-1]),
                final_train_mse=mt.finite_or_none(h["train_mse"].iloc[-1]),
                final_test_mse=mt.finite_or_none(h["test_mse"].iloc[-1]) if "test_mse" in h else None,
            )
    return histories, info


def _train_variant(
    cfg: Mapping[str, Any],
    name: str,
    opts: Mapping[str, str],
    dataset_path: str | os.PathLike[str],
    out: Path,
    epochs: int | None,
    progress: bool,
) -> None:
    """Train one variant with the main model's recipe, hidden size and seed into ``out/variants/NAME``;
    what became of it (its cost in s, or why it could not be trained) into ``out/variants/NAME.json``
    (:func:`_read_variant_info`): a job of :func:`bodyschema._parallel.run_jobs`, which keeps no result."""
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
    info: dict[str, Any] = {"source": "trained", "path": str(path)}
    t0 = time.perf_counter()
    try:
        model.train(dataset_path, path, **kw)
    except BodyschemaError as exc:  # a variant that cannot be trained leaves its panel empty
        info.update(trained=False, error=f"{type(exc).__name__}: {exc}")
    else:
        info.update(
            trained=True,
            options=dict(opts),
            recipe=kw["recipe"],
            requested_epochs=epochs,
            seconds=round(time.perf_counter() - t0, 2),
        )
    write_json(out / "variants" / f"{name}.json", info)


def _read_variant_info(out: Path, name: str) -> dict[str, Any]:
    """What :func:`_train_variant` recorded of variant ``name``."""
    return json.loads((out / "variants" / f"{name}.json").read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------------------------
# 7. generalisation: the models on further datasets


def generalisation(
    scored: Sequence[Scored],
    datasets: Mapping[str, str | os.PathLike[str]],
    codec: Any,
    touch_target: str | None = None,
) -> dict[str, Any]:
    """Each model of ``scored`` through :func:`score` on each further dataset's test pairs (label -> path;
    e.g. a recording simulated with another seed, none of whose trajectories any model saw), labelled
    with ``touch_target`` (the main model's, as the main dataset is; None: each dataset's own)."""
    out: dict[str, Any] = {}
    models = [s.predictor for s in scored if s.predictor.kind == "model"]
    for label, path in datasets.items():
        d = Data.load(path, touch_target)
        out[label] = {
            "path": str(path),
            "test_pairs": int(d.test.size),
            "test_trajectories": len(np.unique(d.trajectory[d.test])),
            "predictors": {p.name: summary(score(p, d, codec).metrics) for p in models},
        }
    return out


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


class _Steps:
    """Runs named steps with a progress bar and records each one's wall time (s)."""

    def __init__(self, names: Sequence[str], progress: bool) -> None:
        self.timing: dict[str, float] = {}
        self.bar = tqdm(total=len(names), desc="evaluate", disable=not progress, unit="step")

    def __call__(self, name: str, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        self.bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            return fn(*args, **kw)
        finally:
            self.timing[name] = round(time.perf_counter() - t0, 3)
            self.bar.update(1)


def evaluate(
    model_path: str | os.PathLike[str],
    dataset_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    variants: Mapping[str, str | os.PathLike[str]] | None = None,
    baselines: bool = True,
    render: bool = True,
    figures: bool = True,
    progress: bool = True,
    others: Mapping[str, str | os.PathLike[str]] | None = None,
    train_variants: bool = True,
    variant_epochs: int | None = VARIANT_EPOCHS,
    mlp_max_iter: int = pr.MLP_MAX_ITER,
    name: str | None = None,
    curve: Mapping[str, Sequence[float]] | None = None,
    further: Mapping[str, str | os.PathLike[str]] | None = None,
    workers: int = 1,
) -> dict[str, Any]:
    """Evaluate the model at ``model_path`` on the dataset at ``dataset_path``; write into ``out_dir``
    ``metrics.json``, the figures (PNG) and a self-contained ``report.html``. Returns the metrics.

    ``name``: the main model's name in the table (default: its recipe). ``others``: name -> model
    directory of further models scored beside it. ``baselines``: also score no change, k-NN, the
    scikit-learn MLP and the simulator's oracle. ``variants``: name -> model directory of the variant
    models whose histories Figs. 4.3 and 4.5 plot (``gaussian``, ``bias_both``, ``bias_none``); without
    it, and with ``train_variants``, they are trained here (``variant_epochs`` epochs; side by side on
    ``workers`` processes, the same models for any number). ``curve``: model
    name (main or other) -> hours of training experience at which to retrain its recipe for the experience
    curve (:mod:`bodyschema.evaluate.curve`; the model itself is the curve's point at its own experience),
    its retrainings run on ``workers`` processes side by side (the same points for any number).
    ``further``: label -> dataset on whose test pairs every model is scored too. ``render``: render
    touching test postures with the simulator. ``figures``: draw the figures (off: the report has the
    tables and metrics only, as for a sweep's trials, whose figures are the sweep's own). What another
    stage cannot provide (the simulator, a model that cannot be loaded, a figure that cannot be drawn) is
    recorded as unavailable with its reason; errors of the main model and dataset are raised as
    :class:`EvaluateError`.
    """
    t_start = time.perf_counter()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise EvaluateError(f"expected workers to be an integer >= 1; got {workers!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    unavailable: dict[str, str] = {}
    run = _Steps(
        [
            "load",
            "predictors",
            "score",
            "main",
            "variants",
            "curve",
            "further",
            "figures",
            "renders",
            "report",
        ],
        progress,
    )
    try:
        fm, data = run("load", load_inputs, model_path, dataset_path)
        main_name = name or recipe_config(fm)["name"]
        others = dict(others or {})
        preds = run(
            "predictors",
            make_predictors,
            (main_name, fm, model_path),
            others,
            data,
            baselines=baselines,
            mlp_max_iter=mlp_max_iter,
            unavailable=unavailable,
        )
        scored: list[Scored] = run("score", score_all, preds, data, fm.codec, unavailable)
        entries = {s.predictor.name: s.metrics for s in scored}
        expected = [*others, *(("no_change", "knn", "sklearn_mlp", "oracle") if baselines else ())]
        for missing in [n for n in expected if n not in entries]:
            entries[missing] = unavailable_entry(missing, unavailable.pop(missing, "not scored"))
        main = scored[0]
        details = run("main", main_details, fm, data, main)
        histories, variant_info = run(
            "variants",
            variant_histories,
            fm,
            variants,
            train_variants,
            dataset_path,
            out,
            variant_epochs,
            progress,
            workers,
            training_hours(data.df),
        )
        curve_rows: list[dict[str, Any]] = []
        if curve:
            from bodyschema.evaluate.curve import experience_curve

            models = {s.predictor.name: s for s in scored if s.predictor.kind == "model"}
            curve_rows = run(
                "curve", experience_curve, models, curve, data, dataset_path, out, progress, workers
            )
        further_scores = (
            run("further", generalisation, scored, further, fm.codec, data.touch_target) if further else {}
        )
        figs: dict[str, str | None] = {}
        if figures:
            figs = run(
                "figures",
                _figures,
                out,
                fm,
                data,
                main.outputs,
                details,
                histories,
                unavailable,
                curve_rows,
                entries,
            )
        else:
            unavailable["figures"] = "figures switched off (figures=False)"
        renders: list[dict[str, Any]] = []
        if render:
            renders = run("renders", _renders, out, data, unavailable)
        else:
            unavailable["renders"] = "rendering switched off (render=False)"
        metrics = _assemble(
            model_path,
            dataset_path,
            fm,
            data,
            main,
            entries,
            details,
            variant_info,
            curve_rows,
            further_scores,
        )
        metrics.update(figures=figs, renders=renders, unavailable=unavailable, timing_s=run.timing)
        metrics = mt.sanitize(metrics)
        t0 = time.perf_counter()
        metrics["timing_s"]["before_report"] = round(t0 - t_start, 3)
        write_report(out / "report.html", metrics, out, FIGURES)
        metrics["timing_s"]["report"] = round(time.perf_counter() - t0, 3)
        metrics["timing_s"]["total"] = round(time.perf_counter() - t_start, 3)
        write_json(out / "metrics.json", metrics)
        run.bar.update(1)
        return metrics
    finally:
        run.bar.close()


def _assemble(
    model_path: Any,
    dataset_path: Any,
    fm: Any,
    data: Data,
    main: Scored,
    entries: Mapping[str, Mapping[str, Any]],
    details: Mapping[str, Any],
    variant_info: Mapping[str, Any],
    curve_rows: Sequence[Mapping[str, Any]],
    further_scores: Mapping[str, Any],
) -> dict[str, Any]:
    """metrics.json's content: the table of every predictor, the main model's details, the rest."""
    te, tr = data.test, data.train
    rc = recipe_config(fm)
    mm = main.metrics
    return {
        "format": METRICS_FORMAT,
        "version": METRICS_VERSION,
        "bodyschema_version": __version__,
        "model": {"path": str(model_path), "name": main.predictor.name, "recipe": rc["name"], "settings": rc},
        "dataset": {
            "path": str(dataset_path),
            "records": len(data.df),
            "pairs": len(data.q),
            "train_pairs": int(tr.size),
            "test_pairs": int(te.size),
            "test_trajectories": len(np.unique(data.trajectory[te])),
            "test_touching_pairs": int((data.touch[te].max(axis=1) > 0.5).sum()),
        },
        "predictors": {n: summary(e) for n, e in entries.items()},
        "best": best_predictor(entries),
        "best_rule": "the oracle aside, the best mean rank over "
        + ", ".join(label for _k, label, _h in HEADLINE)
        + "; ties to the lower RMSE",
        # the main model in detail
        "test_mse": mm["test_mse"],
        "train_mse": details["train_mse"],
        "history_final_test_mse": _final(fm, "test_mse"),
        "joint_rmse_deg": {**mm["joints"]["rmse_deg"], "mean": mm["joints"]["rmse_mean"]},
        "joint_mae_deg": {**mm["joints"]["mae_deg"], "mean": mm["joints"]["mae_mean"]},
        "joint_errors_by_decoder": mm["decodings"],
        "touch_auroc_macro": mm["touch_auroc_macro"],
        "touch_auroc_defined_regions": mm["touch"]["auroc_defined_regions"],
        "touch_ap_macro": mm["touch_ap_macro"],
        "touch_f1_macro": mm["touch_f1_macro"],
        "touch_f1_micro": mm["touch_f1_micro"],
        "touch_f1_macro_at_0.5": mm["touch_f1_macro_at_0.5"],
        "touch_f1_micro_at_0.5": mm["touch_f1_micro_at_0.5"],
        "touch_f1_defined_regions": mm["touch"]["f1_defined_regions"],
        "touch_thresholds": mm["thresholds"],
        "touch_per_region": mm["touch"]["per_region"],
        "onsets": mm["onsets"],
        "anticipation_ms_median": mm["anticipation"]["median_ms"],
        "anticipation": mm["anticipation"],
        "zero_action": details["zero_action"],
        "zero_action_postures": len(details["zero_idx"]),
        "variants": dict(variant_info),
        "curve": list(curve_rows),
        "further": dict(further_scores),
        "notes": [
            "test_mse: eq. 4.2, mean squared error per output neuron over the test pairs, targets "
            "encoded with the model's codec",
            "joint errors: decoded next joint angles (deg), each predictor's own decoding; models also "
            "show the 'thesis' (eqs. 4.3-4.4) and 'lsq' decoders",
            "touch decisions: each predictor's own per-region thresholds, chosen on training data only "
            "(models: validation trajectories or training pairs, stored in the model); F1 at 0.5 beside",
            "macro AUROC/AP/F1: mean over the regions with at least one positive test pair "
            "(count in *_defined_regions); undefined per-region values are null",
            "onsets: per region, a 0 -> 1 step of the actual touch inside a test trajectory; predicted "
            "when the predictor's decision is set within one record of it",
            "anticipation: ms by which the predicted any-region touch began before each actual onset in a "
            "test trajectory; negative = late; never-predicted onsets counted apart",
            "zero action: predictions with action = 0 at touching test postures, against the posture's "
            "own touch",
        ],
    }


def _final(fm: Any, col: str) -> float | None:
    h = _history(fm)
    if h is None or col not in h:
        return None
    return mt.finite_or_none(h[col].iloc[-1])


def _figures(
    out: Path,
    fm: Any,
    data: Data,
    outputs: pr.Outputs,
    details: Mapping[str, Any],
    histories: Mapping[str, pd.DataFrame | None],
    unavailable: dict[str, str],
    curve_rows: Sequence[Mapping[str, Any]],
    entries: Mapping[str, Mapping[str, Any]],
) -> dict[str, str | None]:
    """Draw every figure of :data:`FIGURES` into ``out`` from the main model's test ``outputs`` and
    ``details`` (:func:`main_details`); the example test pair of Figs. 5.1/5.2 is a touching one in the
    middle of its touch. A figure that fails is None, its reason kept in ``unavailable``."""
    from bodyschema.evaluate import figures as fg  # matplotlib: imported only when figures are drawn

    te, tr = data.test, data.train
    codec = fm.codec
    figs: dict[str, str | None] = {}
    raw = np.asarray(outputs.raw, dtype=np.float64)
    y_test = codec.encode_targets(data.q_next[te], data.touch[te])
    candidates = _touch_run_middles(data.touch[te].max(axis=1) > 0.5, data.trajectory[te])
    ex = candidates[len(candidates) // 2] if candidates else 0  # index into te
    before, why = _untrained_outputs(
        fm, codec.encode_inputs(data.q[te][ex : ex + 1], data.action[te][ex : ex + 1])
    )
    if before is None:
        unavailable["untrained_network"] = why or "unavailable"
    touch_train = details["train_touch"]
    zero_action = (details["zero_idx"], details["zero_touch"])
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

    if curve_rows:
        refs = {n: entries[n] for n in ("no_change", "knn", "oracle") if entries.get(n, {}).get("available")}
        safe("experience", lambda: fg.fig_experience_curve(curve_rows, refs, fname("experience")))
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
            decoded_deg={d: float(q[r46, j0]) for d, q in outputs.decodings.items()},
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
    pred_all = np.vstack([touch_train, outputs.touch])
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
            p.append(outputs.touch[m].mean(axis=1))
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
            outputs.touch.mean(axis=0),
            fname("skin_map"),
            title="Touch rate per region on the test pairs: "
            "actual (fraction touching) vs predicted (mean probability)",
        ),
    )
    return figs


def _renders(out: Path, data: Data, unavailable: dict[str, str]) -> list[dict[str, Any]]:
    """Render up to :data:`N_RENDERS` touching test postures (different trajectories) with ``sim.render``,
    each with every hand geometry (``sim.HANDS``; the dataset's own first): ``render_{i}_{hands}.png``."""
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
    own = data.hands if data.hands in sim.HANDS else sim.DEFAULT_HANDS
    hand_models = [own, *(h for h in sim.HANDS if h != own)]
    done = []
    for i, m in enumerate(picks):
        q = data.q[te][m]
        regions = [body.REGION_NAMES[j] for j in np.flatnonzero(data.touch_now[te][m] > 0.5)]
        for hands in hand_models:
            path = out / f"render_{i + 1}_{hands}.png"
            try:
                sim.render(q[:7], q[7:], path, width=480, height=360, hands=hands)
            except Exception as exc:  # no renderer: recorded, not raised
                unavailable["renders"] = f"sim.render failed: {type(exc).__name__}: {exc}"
                return done
            done.append(
                {
                    "file": path.name,
                    "pair": int(te[m]),
                    "trajectory": str(data.trajectory[te][m]),
                    "hands": hands,
                    "dataset_hands": hands == own,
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

"""``evaluate()``: one evaluation's steps, in order, each from the module that does it.

Data flow: the dataset's learning pairs (``bodyschema.dataset.learning_pairs``: the posture ``q`` and
action at record t, the next posture ``q_next`` and touch at record t+1) are split by their ``split``
column. Every predictor (:mod:`bodyschema.evaluate.predictors`: the main model, further models, the
baselines and the simulator's oracle) goes through the one scoring function,
:func:`bodyschema.evaluate.scoring.score`, on the test pairs; the summary table in the report and
``metrics.json``'s ``predictors`` come from its results, with the best predictor marked. The steps of
:func:`evaluate`, in order:

1. :func:`bodyschema.evaluate.loading.load_inputs`: the main model and the dataset's pairs;
2. :func:`bodyschema.evaluate.predictors.make_predictors`: the main model, further models, baselines
   (fitted on the training pairs);
3. :func:`bodyschema.evaluate.scoring.score_all`: the score of each, into the table
   (:func:`bodyschema.evaluate.scoring.table`); the best (:func:`bodyschema.evaluate.scoring.best_predictor`);
4. :func:`bodyschema.evaluate.scoring.main_details`: what only the main model gets (train MSE, touch from
   posture alone);
5. :func:`bodyschema.evaluate.variants.variant_histories`: the learning curves of Figs. 4.3 and 4.5;
6. :func:`bodyschema.evaluate.curve.experience_curve`: models retrained on less experience, if asked;
7. :func:`bodyschema.evaluate.scoring.generalisation`: models scored on further datasets (e.g. a
   recording with another seed);
8. figures and renders (:mod:`bodyschema.evaluate.figures_run`), ``metrics.json``
   (:mod:`bodyschema.evaluate.metrics_file`) and ``report.html`` (:mod:`bodyschema.evaluate.report`).

Without ``variants``, the variants of Figs. 4.3/4.5 are trained here with the main model's recipe, hidden
size and seed, for ``variant_epochs`` epochs (default :data:`bodyschema.evaluate.variants.VARIANT_EPOCHS`),
into ``out_dir/variants/``; their cost is recorded under ``variants`` in metrics.json.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from bodyschema._io import write_json
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate import predictors as pr
from bodyschema.evaluate import scoring
from bodyschema.evaluate.curve import experience_curve
from bodyschema.evaluate.figures_run import FIGURES, draw_figures, render_postures
from bodyschema.evaluate.loading import Data, load_inputs
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.evaluate.metrics_file import assemble
from bodyschema.evaluate.report import write_report
from bodyschema.evaluate.variants import VARIANT_EPOCHS, variant_histories
from bodyschema.model import recipe_config
from bodyschema.model.data import training_hours

#: The steps of :func:`evaluate`, as its progress bar counts them.
STEPS = (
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
)
#: The baselines scored with ``baselines=True``, by table name.
BASELINES = ("no_change", "knn", "sklearn_mlp", "oracle")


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
    oracles: Mapping[str, str | os.PathLike[str]] | None = None,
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
    ``further``: label -> dataset on whose test pairs every model is scored too. ``oracles``: name ->
    body of further geometric oracles (:func:`~bodyschema.evaluate.predictors.oracle_of`: a URDF file
    such as a calibrated one, or a simulated recording, whose true body it then uses). ``render``: render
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
    run = _Steps(STEPS, progress)
    try:
        fm, data = run("load", load_inputs, model_path, dataset_path)
        others = dict(others or {})
        preds = run(
            "predictors", pr.make_predictors, (name or recipe_config(fm)["name"], fm, model_path), others,
            data, baselines=baselines, mlp_max_iter=mlp_max_iter, unavailable=unavailable, oracles=oracles,
        )  # fmt: skip
        scored: list[scoring.Scored] = run("score", scoring.score_all, preds, data, fm.codec, unavailable)
        names = [*others, *(BASELINES if baselines else ()), *(oracles or {})]
        entries = scoring.table(scored, names, unavailable)
        main = scored[0]
        details = run("main", scoring.main_details, fm, data, main)
        histories, variant_info = run(
            "variants", variant_histories, fm, variants, train_variants, dataset_path, out,
            variant_epochs, progress, workers, training_hours(data.df),
        )  # fmt: skip
        curve_rows = _curve(run, scored, curve, data, dataset_path, out, progress, workers)
        further_scores = (
            run("further", scoring.generalisation, scored, further, fm.codec, data.touch_target)
            if further
            else {}
        )
        figs, renders = _draw(
            run, out, fm, data, scored, details, histories, curve_rows, entries, unavailable,
            figures=figures, render=render,
        )  # fmt: skip
        metrics = assemble(
            model_path, dataset_path, fm, data, main, entries, details, variant_info, curve_rows,
            further_scores,
        )  # fmt: skip
        metrics.update(figures=figs, renders=renders, unavailable=unavailable, timing_s=run.timing)
        metrics = mt.sanitize(metrics)
        _write(out, metrics, t_start)
        run.bar.update(1)
        return metrics
    finally:
        run.bar.close()


def _curve(
    run: _Steps,
    scored: Sequence[scoring.Scored],
    curve: Mapping[str, Sequence[float]] | None,
    data: Data,
    dataset_path: str | os.PathLike[str],
    out: Path,
    progress: bool,
    workers: int,
) -> list[dict[str, Any]]:
    """Step 6: the experience curve's points (:func:`experience_curve`) of the scored models named in
    ``curve`` (name -> hours, h); none without ``curve``."""
    if not curve:
        return []
    models = {s.predictor.name: s for s in scored if s.predictor.kind == "model"}
    return run("curve", experience_curve, models, curve, data, dataset_path, out, progress, workers)


def _draw(
    run: _Steps,
    out: Path,
    fm: Any,
    data: Data,
    scored: Sequence[scoring.Scored],
    details: Mapping[str, Any],
    histories: Mapping[str, Any],
    curve_rows: Sequence[Mapping[str, Any]],
    entries: Mapping[str, Mapping[str, Any]],
    unavailable: dict[str, str],
    *,
    figures: bool,
    render: bool,
) -> tuple[dict[str, str | None], list[dict[str, Any]]]:
    """Step 8's pictures: the figures (:func:`draw_figures`, with ``figures``) and the simulator's renders
    (:func:`render_postures`, with ``render``); a step switched off is recorded in ``unavailable``."""
    figs: dict[str, str | None] = {}
    if figures:
        figs = run(
            "figures", draw_figures, out, fm, data, scored[0].outputs, details, histories, unavailable,
            curve_rows, entries, scored,
        )  # fmt: skip
    else:
        unavailable["figures"] = "figures switched off (figures=False)"
    renders: list[dict[str, Any]] = []
    if render:
        renders = run("renders", render_postures, out, data, unavailable)
    else:
        unavailable["renders"] = "rendering switched off (render=False)"
    return figs, renders


def _write(out: Path, metrics: dict[str, Any], t_start: float) -> None:
    """Write ``report.html`` and then ``metrics.json`` into ``out``, adding to ``metrics["timing_s"]`` the
    seconds (since ``t_start``, :func:`time.perf_counter`) before the report, of the report, and in all."""
    t0 = time.perf_counter()
    metrics["timing_s"]["before_report"] = round(t0 - t_start, 3)
    write_report(out / "report.html", metrics, out, FIGURES)
    metrics["timing_s"]["report"] = round(time.perf_counter() - t0, 3)
    metrics["timing_s"]["total"] = round(time.perf_counter() - t_start, 3)
    write_json(out / "metrics.json", metrics)

"""The chain's steps (simulate, prepare, train, evaluate), and the two runs made of them: the demo and
a sweep's trial.

Each ``add_*`` function adds one step of its stage to a :class:`~bodyschema.pipeline.steps.Plan`, with
the settings that key it (only those that change its output: a simulation's worker count does not) and
the stage's function as its ``make``. The demo and every sweep trial are plans of these steps, run by
:func:`bodyschema.pipeline.steps.run`: one rule of reuse, one hashing, and one place to add a step.
"""

from __future__ import annotations

import functools
import math
import numbers
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from bodyschema.pipeline import defaults as st
from bodyschema.pipeline.settings import of_stage
from bodyschema.pipeline.steps import PipelineError, Plan, Step, run

# ---------------------------------------------------------------------------------------------------
# the stages, as a step's ``make`` (module-level, so that they pickle)


def _simulate(
    out: Path, inputs: Mapping[str, Path], *, progress: bool, workers: int = 1, body_error: str | None = None,
    body_seed: int | None = None, **kw: Any,
) -> None:  # fmt: skip
    from bodyschema import sim
    from bodyschema.sim.body_error import parse_spec

    true_body = (
        None if body_error is None else parse_spec(body_error, kw["seed"] if body_seed is None else body_seed)
    )
    sim.simulate(out, **kw, workers=workers, progress=progress, true_body=true_body)


def _prepare(out: Path, inputs: Mapping[str, Path], *, progress: bool, **kw: Any) -> None:
    from bodyschema import dataset

    dataset.prepare(inputs["recording"], out, **kw, progress=progress)


def _train(out: Path, inputs: Mapping[str, Path], *, progress: bool, **kw: Any) -> dict[str, Any]:
    from bodyschema import model

    return model.train(inputs["dataset"], out, **kw, progress=progress)


def _evaluate(
    out: Path, inputs: Mapping[str, Path], *, progress: bool, workers: int = 1, **kw: Any
) -> dict[str, Any]:
    """``evaluate`` of the input ``model`` on the input ``dataset``; inputs ``other:NAME``,
    ``variant:NAME`` and ``further:LABEL`` are its ``others``, ``variants`` and ``further``."""
    from bodyschema import evaluate

    def role(prefix: str) -> dict[str, Path] | None:
        found = {r.split(":", 1)[1]: p for r, p in inputs.items() if r.startswith(prefix)}
        return found or None

    return evaluate.evaluate(
        inputs["model"], inputs["dataset"], out, others=role("other:"), variants=role("variant:"),
        further=role("further:"), workers=workers, progress=progress, **kw,
    )  # fmt: skip


def _calibrate(out: Path, inputs: Mapping[str, Path], *, progress: bool, **kw: Any) -> dict[str, Any]:
    from bodyschema.calibrate.run import calibrate

    return calibrate(inputs["recording"], out, overwrite=True, **kw)


def add_simulate(
    plan: Plan, name: str, what: str, path: Path, /, *, seed: int, hands: str = "urdf", workers: int = 1,
    trajectories: int | None = None, hours: float | None = None, body_error: str | None = None,
    body_seed: int | None = None, skin: str | None = None,
) -> Step:  # fmt: skip
    """A simulate step: ``trajectories`` or ``hours`` of double touch, ``seed``, ``hands``, ``skin``
    (:data:`bodyschema.sim.skin.SKINS`, default the one of ``hands``) and, when given, a true body
    (``body_error``, a SPEC of :mod:`bodyschema.sim.body_error`, and ``body_seed``, default ``seed``);
    ``workers`` (processes) does not change the recording."""
    from bodyschema.sim.skin import default_skin

    size = {"hours": hours} if trajectories is None else {"trajectories": trajectories}
    body_kw = {"body_error": body_error, "body_seed": body_seed}
    kw = {
        **size, "seed": seed, "hands": hands, "skin_mode": skin or default_skin(hands),
        **{k: v for k, v in body_kw.items() if v is not None},
    }  # fmt: skip
    return plan.add(
        name, "simulate", what, path, "recording", kw, functools.partial(_simulate, workers=workers)
    )


def add_prepare(
    plan: Plan, name: str, what: str, path: Path, recording: str, /, *, every: int, seed: int,
    touch_target: str = "next", taxels: bool = False,
) -> Step:  # fmt: skip
    """A prepare step of the step ``recording``'s output: every ``every``-th record, split ``seed``;
    ``taxels``: keep the per-taxel bits too (``prepare --taxels``)."""
    kw = {"every": every, "seed": seed, "touch_target": touch_target, **({"taxels": True} if taxels else {})}
    return plan.add(name, "prepare", what, path, "dataset", kw, _prepare, {"recording": recording})


def add_train(plan: Plan, name: str, what: str, path: Path, dataset: str, /, **kw: Any) -> Step:
    """A train step on the step ``dataset``'s output; ``kw``: :func:`bodyschema.model.train`'s settings
    (those given as None are its defaults, and left out of the key) and ``group``/``memory_gb``."""
    run_kw = {k: kw.pop(k) for k in ("group", "memory_gb") if k in kw}
    kw = {k: v for k, v in kw.items() if v is not None}
    return plan.add(name, "train", what, path, "model", kw, _train, {"dataset": dataset}, **run_kw)


def add_evaluate(
    plan: Plan, name: str, what: str, path: Path, inputs: Mapping[str, str], /, *, workers: int = 1, **kw: Any
) -> Step:
    """An evaluate step (:func:`_evaluate`'s input roles); ``kw``: :func:`bodyschema.evaluate.evaluate`'s
    settings; ``workers`` does not change the report."""
    make = functools.partial(_evaluate, workers=workers)
    return plan.add(name, "evaluate", what, path, "report", kw, make, inputs)


def add_calibrate(plan: Plan, name: str, what: str, path: Path, recording: str, /, **kw: Any) -> Step:
    """A calibrate step of the step ``recording``'s output; ``kw``:
    :func:`bodyschema.calibrate.run.calibrate`'s settings."""
    return plan.add(name, "calibrate", what, path, "calibration", kw, _calibrate, {"recording": recording})


# ---------------------------------------------------------------------------------------------------
# the demo


def _say(msg: str) -> None:
    print(f"[bodyschema] {msg}", file=sys.stderr, flush=True)


def _size_text(size: Mapping[str, Any]) -> str:
    return f"{size['hours']:g} h" if "hours" in size else f"{size['trajectories']} trajectories"


def demo_plan(
    out: Path,
    *,
    hours: float | None = None,
    trajectories: int | None = None,
    workers: int = 2,
    epochs: int | None = None,
    variants: bool = True,
    curve: bool = True,
    further_hours: float | None = None,
    calibration: bool = True,
) -> Plan:
    """The demo's steps (:func:`run_demo`) into ``out``."""
    from bodyschema import model, sim
    from bodyschema.sim.skin import default_skin

    if hours is None and trajectories is None:
        hours = st.DEMO_HOURS
    size = {"hours": hours} if trajectories is None else {"trajectories": trajectories}
    models = out / "models"
    plan = Plan()
    what = f"simulate {_size_text(size)} with {workers} workers"
    add_simulate(plan, "simulate", what, out / "recording", seed=0, workers=workers, **size)
    # the URDF hands feel with the taxels: the dataset keeps them, and a taxel model learns them
    taxels = default_skin("urdf") == "taxel"
    add_prepare(plan, "prepare", "prepare the dataset", out / "dataset.parquet", "simulate",
                every=st.DEMO_EVERY, seed=0, taxels=taxels)  # fmt: skip
    total_h = hours if trajectories is None else trajectories * sim.record.MEAN_TRAJECTORY_S / 3600.0
    one_hour = {"recipe": "thesis", "hours": st.THESIS_HOURS}
    # independent of each other: they run side by side, the longest (schema, on all of it) first
    trainings: dict[str, dict[str, Any]] = {
        "schema": {"recipe": "schema"},
        **({st.TAXEL_MODEL: {"recipe": "schema", "taxels": True}} if taxels else {}),
        "thesis": one_hour,
        **(
            {n: {**one_hour, **kw, "epochs": st.VARIANT_EPOCHS} for n, kw in st.DEMO_VARIANTS.items()}
            if variants
            else {}
        ),
        "fast": {**one_hour, "recipe": "fast"},
    }
    for name, kw in trainings.items():
        kw = {**kw, "epochs": epochs if epochs is not None else kw.get("epochs")}
        of = _size_text(kw) if "hours" in kw else "all"
        memory = model.training_memory_gb(min(kw.get("hours") or total_h, total_h), bool(kw.get("taxels")))
        add_train(
            plan, f"train {name}", f"train {name} ({kw['recipe']} recipe, {of} of it)", models / name,
            "prepare", **kw, group="train", memory_gb=memory,
        )  # fmt: skip
    fh = further_hours if further_hours is not None else max(0.25, round(total_h / 10.0, 2))
    what = f"simulate a further {fh:g} h with seed 1 (never trained on)"
    add_simulate(plan, "further simulate", what, out / "further" / "recording", seed=1, hours=fh,
                 workers=workers)  # fmt: skip
    add_prepare(plan, "further prepare", "prepare the further dataset", out / "further" / "dataset.parquet",
                "further simulate", every=st.DEMO_EVERY, seed=1, taxels=taxels)  # fmt: skip
    taxel_model = (st.TAXEL_MODEL,) if taxels else ()
    names = ("schema", *taxel_model, "fast", *(st.DEMO_VARIANTS if variants else ()))
    inputs = {
        "model": "train thesis",
        "dataset": "prepare",
        **{f"other:{n}": f"train {n}" for n in names},
        **({f"variant:{n}": f"train {n}" for n in st.DEMO_VARIANTS} if variants else {}),
        f"further:seed 1, {fh:g} h": "further prepare",
    }
    curve_hours = st.demo_curve(total_h, taxels) if curve else None
    what = "evaluate every model and baseline in one table" + (", with the experience curve" if curve else "")
    add_evaluate(plan, "evaluate", what, out / "report", inputs, workers=workers, name="thesis",
                 train_variants=variants, curve=curve_hours)  # fmt: skip
    if calibration:
        n = (
            st.DEMO_CALIBRATION["trajectories"]
            if trajectories is None
            else max(trajectories, st.TINY_CALIBRATION)
        )
        cal = {k: v for k, v in st.DEMO_CALIBRATION.items() if k != "trajectories"}
        what = f"simulate {n} trajectories of a body that differs from the model ({cal['body_error']})"
        add_simulate(plan, "calibration simulate", what, out / "calibration" / "recording", trajectories=n,
                     workers=workers, **cal)  # fmt: skip
        what = "calibrate that body from its self-touches"
        add_calibrate(plan, "calibrate", what, out / "calibration" / "result", "calibration simulate",
                      prior=True, curve=curve)  # fmt: skip
    return plan


def run_demo(
    out: str | os.PathLike[str],
    *,
    hours: float | None = None,
    trajectories: int | None = None,
    workers: int | None = None,
    epochs: int | None = None,
    variants: bool = True,
    curve: bool = True,
    further_hours: float | None = None,
    progress: bool = True,
    calibration: bool = True,
) -> tuple[Path, dict[str, Any]]:
    """Run the whole chain into ``out``; return the path of the HTML report and its ``metrics.json``.

    1. simulate ``hours`` of double touch (default :data:`~.settings.DEMO_HOURS`; or ``trajectories``),
       seed 0;
    2. prepare the dataset (every 5th record, the thesis default);
    3. train ``schema`` on all of the run's experience; the ``thesis`` recipe on the thesis's one hour of
       experience (:data:`~.settings.THESIS_HOURS`), and with ``variants`` its Gaussian-target and bias
       variants (Figs. 4.3, 4.5; :data:`~.settings.VARIANT_EPOCHS` epochs); ``fast`` on the same hour;
    4. simulate and prepare a further recording with another seed (``further_hours``, default a tenth of
       the run, at least 0.25 h), none of whose trajectories any model sees;
    5. evaluate: every model and baseline scored in one table, the experience curve (``curve``: schema
       and thesis retrained on less experience, :func:`~.settings.demo_curve`), the models on the
       further recording;
    6. with ``calibration``: simulate a body that differs from the model
       (:data:`~.defaults.DEMO_CALIBRATION`) and calibrate it from its self-touches (``dh`` on both arms,
       with the prior; with ``curve``, the calibration curve).

    ``workers`` (default 2, or one per CPU if fewer): the simulator's processes, and how many of the
    independent trainings (step 3, and the curve's in step 5) run side by side, without progress bars;
    the results are the same for any number. A rerun resumes (:mod:`~bodyschema.pipeline.steps`): the
    steps whose outputs are whole and were made with the same settings are kept. ``epochs`` overrides
    every recipe's epoch count (for tiny runs).
    """
    from bodyschema import evaluate

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise PipelineError(f"{out}: expected a run folder (or nothing) there, found a file")
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(2, os.cpu_count() or 1)
    plan = demo_plan(
        out, hours=hours, trajectories=trajectories, workers=workers, epochs=epochs, variants=variants,
        curve=curve, further_hours=further_hours, calibration=calibration,
    )  # fmt: skip
    t0 = time.perf_counter()
    where, results = run(plan, out, workers=workers, progress=progress, say=_say)
    if calibration:
        _say_calibration(where["calibrate"])
    _say(f"demo finished in {time.perf_counter() - t0:.1f} s")
    report = where["evaluate"]
    metrics = results.get("evaluate") or evaluate.load_metrics(report / "metrics.json")
    return report / "report.html", metrics


def _say_calibration(folder: Path) -> None:
    import json

    doc = json.loads((folder / "calibration.json").read_text(encoding="utf-8"))
    ho = doc["held_out_contact_distance"]
    line = (
        f"calibration: {doc['touches']['used']} touches; held-out contact distance "
        f"{ho['before']['rms_mm']:.2f} -> {ho['after']['rms_mm']:.2f} mm RMS"
    )
    if "against_truth" in doc:
        b, a = (doc["against_truth"][k]["touch_region"]["rms_mm"] for k in ("before", "after"))
        line += f"; touch-region error {b:.2f} -> {a:.2f} mm RMS"
    if "bound" in doc:  # a calibration of an earlier release has none
        line += f" (the noise alone is expected to leave {doc['bound']['touch_region_rms_mm']:.2f})"
    _say(f"{line} ({folder / 'report.html'})")


# ---------------------------------------------------------------------------------------------------
# a sweep's trial


def inputs_plan(root: Path, settings: Mapping[str, Any], dataset: bool = True) -> Plan:
    """The recording (``recordings/KEY``, KEY the first 16 hex digits of the step's key) and dataset
    (``datasets/KEY.parquet``) of a sweep trial's ``settings`` under ``root``: shared by every trial of
    the same simulator and dataset settings."""
    sim_kw = of_stage(dict(settings), "simulate", st.SIM_DEFAULTS)
    prep_kw = of_stage(dict(settings), "prepare", st.PREPARE_DEFAULTS)
    plan = Plan()
    sim_args = {"trajectories": sim_kw["trajectories"], "seed": sim_kw["sim_seed"], "hands": sim_kw["hands"]}
    sim_args.update({k: sim_kw[k] for k in ("body_error", "body_seed", "skin") if k in sim_kw})
    key = plan.key("simulate", sim_args)[:16]
    add_simulate(plan, "simulate", "simulate", root / "recordings" / key, **sim_args)
    if not dataset:
        return plan
    from bodyschema.sim.skin import default_skin

    prep_args = {
        "every": prep_kw["every"],
        "seed": prep_kw["split_seed"],
        "touch_target": prep_kw["touch_target"],
    }
    # a recording on the taxel skin keeps its taxels (a trial's model may learn them: ``taxels``); the
    # setting is named only then, as the step's key names it (:func:`add_prepare`)
    if sim_args.get("skin", default_skin(sim_args["hands"])) == "taxel":
        prep_args["taxels"] = True
    key = plan.key("prepare", prep_args, {"recording": "simulate"})[:16]
    add_prepare(plan, "prepare", "prepare", root / "datasets" / f"{key}.parquet", "simulate", **prep_args)
    return plan


def shared_inputs(root: str | os.PathLike[str], settings: Mapping[str, Any]) -> tuple[Path, Path]:
    """Make (or find) the recording and dataset of :func:`inputs_plan`; return their paths."""
    where, _ = run(inputs_plan(Path(root), settings), root, progress=False)
    return where["simulate"], where["prepare"]


def is_calibration(settings: Mapping[str, Any]) -> bool:
    """Whether a trial's ``settings`` make it a calibration trial (a ``calibrate_*`` setting named)."""
    return bool(of_stage(dict(settings), "calibrate"))


def trial_plan(root: Path, tid: str, settings: Mapping[str, Any]) -> Plan:
    """A sweep trial's steps under ``root``: its inputs (:func:`inputs_plan`), its model
    (``trials/ID/model``) and its report (``trials/ID/report``; no baselines, renders or figures). A
    calibration trial (:func:`is_calibration`): its recording and its calibration
    (``trials/ID/calibration``, without the calibration curve); it may not name training settings."""
    tdir = root / "trials" / tid
    if is_calibration(settings):
        other = sorted({*of_stage(dict(settings), "train"), *of_stage(dict(settings), "prepare")})
        if other:
            raise PipelineError(
                f"trial {tid}: a calibration trial (calibrate_* settings) takes simulator settings only, "
                f"not {other}"
            )
        cal = of_stage(dict(settings), "calibrate", st.CALIBRATE_DEFAULTS)
        plan = inputs_plan(root, settings, dataset=False)
        kw = {
            "params": cal["calibrate_params"], "select": cal["calibrate_select"],
            "prior": cal["calibrate_prior"], "seed": cal["calibrate_seed"],
            "touches": cal.get("calibrate_touches"), "curve": False,
        }  # fmt: skip
        add_calibrate(plan, "calibrate", "calibrate", tdir / "calibration", "simulate", **kw)
        return plan
    plan = inputs_plan(root, settings)
    add_train(plan, "train", "train", tdir / "model", "prepare", **of_stage(dict(settings), "train"))
    add_evaluate(
        plan, "evaluate", "evaluate", tdir / "report", {"model": "train", "dataset": "prepare"},
        baselines=False, render=False, figures=False, train_variants=False,
    )  # fmt: skip
    return plan


def metric_values(metrics: Mapping[str, Any]) -> dict[str, float]:
    """The :data:`~.settings.METRICS` of a ``metrics.json``: from the main model's row of ``predictors``
    (by ``model.name``; the only row if there is one; else the top level), NaN where a value is missing;
    ``test_mse`` is the MSE of all outputs when it is given per output group."""
    preds = metrics.get("predictors")
    preds = preds if isinstance(preds, Mapping) else {}
    model = metrics.get("model")
    name = model.get("name") if isinstance(model, Mapping) else None
    if name in preds:
        row = preds[name]
    elif len(preds) == 1:
        row = next(iter(preds.values()))
    else:
        row = metrics
    out = {}
    for col, key in st.METRICS.items():
        v = row.get(key, metrics.get(key)) if isinstance(row, Mapping) else None
        if isinstance(v, Mapping):
            v = v.get("all")
        out[col] = float(v) if isinstance(v, numbers.Real) and not isinstance(v, bool) else math.nan
    return out


def calibration_values(folder: Path) -> dict[str, float]:
    """The :data:`~.defaults.CALIBRATION_METRICS` of a calibration folder's ``calibration.json``, NaN
    where one is missing."""
    import json

    doc = json.loads((Path(folder) / "calibration.json").read_text(encoding="utf-8"))
    out = {}
    for col, path in st.CALIBRATION_METRICS.items():
        v: Any = doc
        for k in path:
            v = v.get(k) if isinstance(v, Mapping) else None
        out[col] = float(v) if isinstance(v, numbers.Real) and not isinstance(v, bool) else math.nan
    return out


def _cell(v: Any) -> Any:
    """A settings value as a table cell: a list of hidden sizes as ``"32x16"``."""
    return "x".join(str(x) for x in v) if isinstance(v, list) else v


def run_trial(
    trial: Mapping[str, Any], root: str | os.PathLike[str], on_start: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run one sweep trial (``{"id", "settings"}``; :func:`trial_plan`) under ``root``, reusing what is
    made; return its result row: ``trial`` (id), its settings, :data:`~.settings.METRICS`,
    ``train_hours``, ``epochs_run`` and ``wall_s`` (s); for a calibration trial, its settings,
    :data:`~.defaults.CALIBRATION_METRICS` and ``wall_s``. ``on_start(trial_id)`` is called first, where
    the trial runs (for instrumentation)."""
    from bodyschema import evaluate, model

    t0 = time.perf_counter()
    tid, settings = trial["id"], dict(trial["settings"])
    if on_start is not None:
        on_start(tid)
    where, results = run(trial_plan(Path(root), tid, settings), root, progress=False)
    if is_calibration(settings):
        return {
            "trial": tid,
            **{k: _cell(v) for k, v in settings.items()},
            **calibration_values(where["calibrate"]),
            "wall_s": round(time.perf_counter() - t0, 3),
        }
    summary = results.get("train") or model.load(where["train"]).config.get("summary", {})
    metrics = results.get("evaluate") or evaluate.load_metrics(where["evaluate"] / "metrics.json")
    return {
        "trial": tid,
        **{k: _cell(v) for k, v in settings.items()},
        **metric_values(metrics),
        "train_hours": float(summary.get("train_hours", math.nan)),
        "epochs_run": int(summary.get("epochs", 0)),
        "wall_s": round(time.perf_counter() - t0, 3),
    }

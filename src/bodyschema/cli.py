"""``bodyschema``: the command-line face of the pipeline.

Each sub-command is a thin wrapper over one stage's Python API::

    bodyschema simulate -o RECORDING      -> bodyschema.sim.simulate
    bodyschema validate RECORDING         -> bodyschema.sim.validate.hand_contact_agreement
    bodyschema prepare RECORDING -o DATA  -> bodyschema.dataset.prepare
    bodyschema inspect PATH               -> bodyschema.dataset.inspect_path
    bodyschema train DATA -o MODEL        -> bodyschema.model.train
    bodyschema evaluate MODEL DATA -o DIR -> bodyschema.evaluate.evaluate
    bodyschema sweep SPEC -o DIR          -> bodyschema.sweep.sweep (Ray Tune)
    bodyschema demo [-o runs/demo]        -> all of the above, in order

Stages are imported lazily, so ``bodyschema --help`` starts fast. Errors raised on purpose by a stage
(:class:`bodyschema.BodyschemaError`) are printed as one line, ``bodyschema: error: ...``, with exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bodyschema import __version__
from bodyschema.errors import BodyschemaError

#: Demo scale: hours of simulated self-touch (``--hours``; ``--trajectories`` instead for tiny runs). The
#: default is enough for the ``schema`` model to beat every baseline, within the demo's 10 min (README).
DEMO_HOURS = 4.0
#: The thesis's own experience (h): the thesis recipes and ``fast`` train on this much in the demo.
THESIS_HOURS = 1.0
#: Epochs of the demo's thesis variants (Figs. 4.3, 4.5): the first third of the thesis's 301, as
#: ``evaluate`` trains them itself; they show where each variant's curve is headed, at a third of the cost.
VARIANT_EPOCHS = 100
#: Experience-curve points (h) below the run's own experience, and the largest for the thesis recipe: one
#: point below its hour (it gains nothing from more: AP 0.14, 0.13, 0.08 at 0.25, 0.5, 1 h in the reference
#: run), since each costs 301 full-batch epochs (the 0.5 h one took 36 s of a 10 min demo).
CURVE_HOURS = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
THESIS_CURVE_MAX_HOURS = 0.25
#: Every how many skin events the demo's datasets keep one (``prepare --every``).
DEMO_EVERY = 5
#: Joint-target and bias variants that the demo trains for thesis Figs. 4.3 and 4.5.
DEMO_VARIANTS: dict[str, dict[str, str]] = {
    "gaussian": {"joint_target": "gaussian"},
    "bias_both": {"bias": "both"},
    "bias_none": {"bias": "none"},
}


#: The commands that write an output, and what they write; each refuses to replace it without --overwrite.
OUTPUT_COMMANDS = {
    "simulate": "recording",
    "prepare": "dataset",
    "train": "model",
    "evaluate": "report",
}


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, default=str)
    sys.stdout.write("\n")


def _say(msg: str) -> None:
    print(f"[bodyschema] {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------------
# sub-commands


def cmd_simulate(args: argparse.Namespace) -> int:
    from bodyschema import sim

    run: Callable[..., dict] = sim.simulate
    if args.ray is not None:
        if args.workers != 1:
            raise sim.SimError("give --ray or --workers, not both (Ray runs one task per free CPU)")
        from bodyschema.sim import cluster

        run = functools.partial(cluster.simulate_on_ray, args.ray or None)

    manifest = run(
        args.output,
        trajectories=args.trajectories,
        hours=args.hours,
        seed=args.seed,
        workers=args.workers,
        model=args.model,
        float_style=args.float_style,
        progress=not args.quiet,
        overwrite=args.overwrite,
        hands=args.hands,
    )
    trajs = manifest.get("trajectories", [])
    robot_s = sum(t["end"] - t["start"] for t in trajs)
    _say(f"wrote {len(trajs)} trajectories ({robot_s:.0f} s of robot time) to {args.output}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from bodyschema.sim import SimError
    from bodyschema.sim.validate import hand_contact_agreement

    if not args.tolerance >= 0:  # also NaN
        raise SimError(f"--tolerance: expected a distance >= 0 in mm, got {args.tolerance}")
    _print_json(
        hand_contact_agreement(
            args.recording,
            tolerance=args.tolerance / 1000.0,
            hands=args.hands,
            model=args.model,
            regions=True,
        )
    )
    return 0


def cmd_prepare(args: argparse.Namespace) -> int:
    from bodyschema import dataset

    folders = {
        k: v for k, v in (("left", args.left), ("right", args.right), ("skin", args.skin)) if v is not None
    }
    meta = dataset.prepare(
        args.recording,
        args.output,
        every=args.every,
        seed=args.seed,
        skip_bad=args.skip_bad,
        stamp=args.stamp,
        touch_target=args.touch_target,
        folders=folders or None,
        progress=not args.quiet,
        max_staleness_s=None if args.max_staleness is None else args.max_staleness / 1000.0,
        overwrite=args.overwrite,
    )
    print("\n".join(dataset.summary(meta, args.output)))
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from bodyschema import dataset

    _print_json(
        dataset.inspect_path(args.path, stamp=args.stamp, skip_bad=args.skip_bad, progress=not args.quiet)
    )
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from bodyschema import model

    summary = model.train(
        args.dataset,
        args.output,
        recipe=args.recipe,
        hidden=args.hidden,
        seed=args.seed,
        epochs=args.epochs,
        bias=args.bias,
        joint_target=args.joint_target,
        touch_loss=args.touch_loss,
        hours=args.hours,
        progress=not args.quiet,
        overwrite=args.overwrite,
        **({"mirror": False} if args.no_mirror else {}),
        **({"anneal": None} if args.no_anneal else {}),
        **({"onset_weight": args.onset_weight} if args.onset_weight is not None else {}),
    )
    _print_json(summary)
    return 0


def _hidden_sizes(text: str) -> int | list[int]:
    """``--hidden``: one number of hidden units (``256``) or one per layer, comma-separated (``256,128``)."""
    try:
        units = [int(u) for u in text.split(",")]
    except ValueError:
        units = []
    if not units or min(units) < 1:
        raise argparse.ArgumentTypeError(
            f"expected hidden units >= 1: one number, or one per layer separated by commas (256,128); "
            f"got {text!r}"
        )
    return units[0] if len(units) == 1 else units


def _pairs(values: Sequence[str] | None, what: str) -> dict[str, str]:
    """``NAME=VALUE`` options as a dict; a malformed one is a :class:`BodyschemaError` naming it."""
    out = {}
    for v in values or ():
        name, sep, value = v.partition("=")
        if not sep or not name or not value:
            raise BodyschemaError(f"{what}: expected NAME=VALUE, got {v!r}")
        out[name] = value
    return out


def _curve(values: Sequence[str] | None) -> dict[str, list[float]]:
    """``--curve NAME=H,H,...`` options: model name -> hours of training experience."""
    out = {}
    for name, hours in _pairs(values, "--curve").items():
        try:
            out[name] = [float(h) for h in hours.split(",")]
        except ValueError:
            raise BodyschemaError(f"--curve {name}={hours}: expected hours like 0.25,0.5,1") from None
    return out


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bodyschema import evaluate
    from bodyschema.evaluate.report import text_table

    metrics = evaluate.evaluate(
        args.model,
        args.dataset,
        args.output,
        name=args.name,
        others=_pairs(args.compare, "--compare"),
        variants=_pairs(args.variant, "--variant") or None,
        curve=_curve(args.curve) or None,
        further=_pairs(args.further, "--further") or None,
        baselines=not args.no_baselines,
        render=not args.no_render,
        figures=not args.no_figures,
        train_variants=not args.no_variants,
        workers=args.workers,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    print(text_table(metrics))
    _say(f"report: {Path(args.output) / 'report.html'}")
    return 0


def _demo_curve(hours: float) -> dict[str, list[float]]:
    """Experience-curve points (h) of the demo: :data:`CURVE_HOURS` below the run's own experience for
    ``schema``, and up to :data:`THESIS_CURVE_MAX_HOURS` for the thesis recipe (whose full-batch epochs
    grow with the data)."""
    return {
        "schema": [h for h in CURVE_HOURS if h < hours],
        "thesis": [h for h in CURVE_HOURS if h < hours and h <= THESIS_CURVE_MAX_HOURS],
    }


def _size_text(size: dict[str, Any]) -> str:
    return f"{size['hours']:g} h" if "hours" in size else f"{size['trajectories']} trajectories"


@dataclasses.dataclass(frozen=True)
class _Step:
    """One demo step: ``fn`` makes ``path`` (an output of ``kind``) from ``settings``. Consecutive steps of
    one ``group`` are independent of each other and may run side by side; their ``fn`` is then picklable
    and takes ``progress=False`` (a :func:`functools.partial` of a stage's function), and ``memory_gb`` is
    its estimated peak memory in GB."""

    key: str
    what: str
    path: Path
    kind: str
    settings: dict[str, Any]
    fn: Callable[..., Any]
    group: str | None = None
    memory_gb: float = 0.0


class _DemoSteps:
    """The demo's steps, each skipped when its output is whole and was made with the same settings
    (``out/demo-steps.json`` records what each finished step made, written atomically after each). A
    group of independent steps runs on ``workers`` processes (:func:`bodyschema._parallel.run_jobs`)."""

    def __init__(self, out: Path, workers: int = 1) -> None:
        from bodyschema._io import write_json

        self.workers, self._write = workers, write_json
        self.log = out / "demo-steps.json"
        try:
            done = json.loads(self.log.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            done = {}
        # a log that is not an object of steps (edited, or another file) means nothing was done: all rerun
        self.done: dict[str, Any] = done if isinstance(done, dict) else {}
        self.steps: list[_Step] = []

    def add(
        self,
        key: str,
        what: str,
        path: Path,
        kind: str,
        settings: dict[str, Any],
        fn: Callable[..., Any],
        **kw: Any,
    ):
        self.steps.append(_Step(key, what, path, kind, settings, fn, **kw))

    def _signature(self, step: _Step) -> Any:
        return json.loads(json.dumps(step.settings, default=str))

    def _finished(self, i: int, seconds: float) -> None:
        """Record step ``i`` (from 1) as done."""
        step = self.steps[i - 1]
        self.done[step.key] = self._signature(step)
        self._write(self.log, self.done)
        _say(f"step {i}/{len(self.steps)} done in {seconds:.1f} s")

    def run(self) -> None:
        from bodyschema._io import is_complete
        from bodyschema._parallel import Job, run_jobs

        t_all = time.perf_counter()
        n = len(self.steps)
        todo: list[tuple[int, _Step]] = []
        for i, step in enumerate(self.steps, 1):
            if self.done.get(step.key) == self._signature(step) and is_complete(step.path, step.kind):
                _say(f"step {i}/{n}: {step.what}: already done, kept")
            else:
                todo.append((i, step))
        while todo:
            i, step = todo[0]
            k = 1  # the steps to run now: this one and the rest of its group that follow it
            while step.group is not None and k < len(todo) and todo[k][1].group == step.group:
                k += 1
            batch, todo = (todo[:k], todo[k:]) if self.workers > 1 else (todo[:1], todo[1:])
            if len(batch) == 1:
                _say(f"step {i}/{n}: {step.what}")
                t0 = time.perf_counter()
                step.fn()
                self._finished(i, time.perf_counter() - t0)
                continue
            for j, s in batch:
                _say(f"step {j}/{n}: {s.what}")
            which = ", ".join(str(j) for j, _ in batch)
            _say(f"steps {which} run side by side on {self.workers} processes")
            t0 = time.perf_counter()
            jobs = [Job(str(j), functools.partial(s.fn, progress=False), s.memory_gb) for j, s in batch]
            run_jobs(jobs, self.workers, lambda job, sec: self._finished(int(job.name), sec))
            _say(f"steps {which} done in {time.perf_counter() - t0:.1f} s")
        _say(f"demo finished in {time.perf_counter() - t_all:.1f} s")


def cmd_sweep(args: argparse.Namespace) -> int:
    from bodyschema import sweep

    result = sweep.sweep(
        args.spec, args.output, address=args.ray, max_concurrent=args.max_concurrent, progress=not args.quiet
    )
    done = f"{result['ran']} run, {result['skipped']} already done"
    _say(f"{result['trials']} trials ({done}): results in {result['results']}")
    return 0


def run_demo(
    out: Path,
    *,
    hours: float | None = None,
    trajectories: int | None = None,
    workers: int | None = None,
    epochs: int | None = None,
    variants: bool = True,
    curve: bool = True,
    further_hours: float | None = None,
    progress: bool = True,
) -> Path:
    """Run the whole chain into ``out`` and return the path of the HTML report.

    1. simulate ``hours`` of double touch (default :data:`DEMO_HOURS`; or ``trajectories``), seed 0;
    2. prepare the dataset (every 5th record, the thesis default);
    3. train ``schema`` on all of the run's experience; the ``thesis`` recipe on the thesis's one hour of
       experience (:data:`THESIS_HOURS`), and with ``variants`` its Gaussian-target and bias variants
       (Figs. 4.3, 4.5; :data:`VARIANT_EPOCHS` epochs); ``fast`` on the same hour;
    4. simulate and prepare a further recording with another seed (``further_hours``, default a tenth of
       the run, at least 0.25 h), none of whose trajectories any model sees;
    5. evaluate: every model and baseline scored in one table, the experience curve (``curve``: schema
       and thesis retrained on less experience, :func:`_demo_curve`), the models on the further recording.

    ``workers`` (default 2, or one per CPU if fewer): the simulator's processes, and how many of the
    independent trainings (step 3, and the curve's in step 5) run side by side, without progress bars;
    the results are the same for any number.

    A rerun resumes: steps whose outputs are whole and were made with the same settings are kept.
    ``epochs`` overrides every recipe's epoch count (for tiny runs).
    """
    from bodyschema import dataset, evaluate, model, sim
    from bodyschema.evaluate.report import text_table

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if hours is None and trajectories is None:
        hours = DEMO_HOURS
    workers = workers or min(2, os.cpu_count() or 1)
    recording, data, models = out / "recording", out / "dataset.parquet", out / "models"
    size = {"hours": hours} if trajectories is None else {"trajectories": trajectories}
    steps = _DemoSteps(out, workers)

    def add_recording(
        prefix: str, what: str, rec: Path, prepared: Path, sim_kw: dict[str, Any], seed: int, after: Any
    ) -> None:
        """The steps that simulate ``rec`` (``sim_kw``, ``seed``) and prepare it into ``prepared``."""
        steps.add(
            f"{prefix}simulate",
            what,
            rec,
            "recording",
            {**sim_kw, "seed": seed},
            lambda: sim.simulate(rec, **sim_kw, seed=seed, workers=workers, progress=progress),
        )
        steps.add(
            f"{prefix}prepare",
            f"prepare the {prefix}dataset",
            prepared,
            "dataset",
            {"every": DEMO_EVERY, "seed": seed, "after": after},
            lambda: dataset.prepare(rec, prepared, every=DEMO_EVERY, seed=seed, progress=progress),
        )

    add_recording("", f"simulate {_size_text(size)} with {workers} workers", recording, data, size, 0, size)
    total_h = hours if trajectories is None else trajectories * sim.record.MEAN_TRAJECTORY_S / 3600.0
    one_hour = {"recipe": "thesis", "hours": THESIS_HOURS}
    # independent of each other: they run side by side, the longest (schema, on all of it) first
    trainings: dict[str, dict[str, Any]] = {
        "schema": {"recipe": "schema"},
        "thesis": one_hour,
        **(
            {n: {**one_hour, **kw, "epochs": VARIANT_EPOCHS} for n, kw in DEMO_VARIANTS.items()}
            if variants
            else {}
        ),
        "fast": {**one_hour, "recipe": "fast"},
    }
    for name, kw in trainings.items():
        kw = {**kw, "epochs": epochs if epochs is not None else kw.get("epochs")}
        steps.add(
            f"train {name}",
            f"train {name} ({kw['recipe']} recipe, {_size_text(kw) if 'hours' in kw else 'all'} of it)",
            models / name,
            "model",
            {**kw, "after": size},
            functools.partial(model.train, data, models / name, progress=progress, **kw),
            group="train",
            memory_gb=model.training_memory_gb(min(kw.get("hours") or total_h, total_h)),
        )
    fh = further_hours if further_hours is not None else max(0.25, round(total_h / 10.0, 2))
    further_rec, further_data = out / "further" / "recording", out / "further" / "dataset.parquet"
    what = f"simulate a further {fh:g} h with seed 1 (never trained on)"
    add_recording("further ", what, further_rec, further_data, {"hours": fh}, 1, fh)
    report_dir = out / "report"
    variant_dirs = {name: models / name for name in DEMO_VARIANTS} if variants else None
    others = {n: models / n for n in ("schema", "fast", *(variant_dirs or {}))}
    curve_hours = _demo_curve(total_h) if curve else None
    result: dict[str, Any] = {}
    steps.add(
        "evaluate",
        "evaluate every model and baseline in one table" + (", with the experience curve" if curve else ""),
        report_dir,
        "report",
        {"curve": curve_hours, "after": [size, trainings, fh, epochs]},
        lambda: result.update(
            evaluate.evaluate(
                models / "thesis",
                data,
                report_dir,
                name="thesis",
                variants=variant_dirs,
                train_variants=variants,
                others=others,
                curve=curve_hours,
                further={f"seed 1, {fh:g} h": further_data},
                workers=workers,
                progress=progress,
            )
        ),
    )
    steps.run()
    if not result:
        result.update(evaluate.load_metrics(report_dir / "metrics.json"))
    print(text_table(result))
    return report_dir / "report.html"


def cmd_demo(args: argparse.Namespace) -> int:
    report = run_demo(
        args.output,
        hours=args.hours,
        trajectories=args.trajectories,
        workers=args.workers,
        epochs=args.epochs,
        variants=not args.no_variants,
        curve=not args.no_curve,
        further_hours=args.further_hours,
        progress=not args.quiet,
    )
    print(f"report: {report}")
    return 0


# ---------------------------------------------------------------------------------------------------
# parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="bodyschema",
        description="An iCub body schema learnt from self-touch (Metohajrová 2016, and beyond).",
    )
    p.add_argument("--version", action="version", version=f"bodyschema {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_: str) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.set_defaults(func=func)
        sp.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
        if name in OUTPUT_COMMANDS:
            sp.add_argument(
                "--overwrite",
                action="store_true",
                help=f"replace an existing {OUTPUT_COMMANDS[name]} at the output path (atomically)",
            )
        return sp

    sp = add("simulate", cmd_simulate, "simulate double-touch trajectories into a recording folder")
    sp.add_argument("-o", "--output", type=Path, required=True, help="recording folder to write")
    size = sp.add_mutually_exclusive_group()
    size.add_argument("--trajectories", type=int, help="number of trajectories (default 200, ~1 h)")
    size.add_argument(
        "--hours", type=float, help="hours of robot time instead: the fewest trajectories that reach it"
    )
    sp.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sp.add_argument("--workers", type=int, default=1, help="worker processes; output is the same for any N")
    sp.add_argument("--model", default="iCubGazeboV2_5", help="icub-models robot name")
    sp.add_argument(
        "--float-style", choices=("yarp3", "yarp2"), default="yarp3", help="float format in dumps"
    )
    sp.add_argument(
        "--hands", choices=("urdf", "icub_sim"), default="urdf", help="hand geometry (default: urdf)"
    )
    sp.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the trajectories as Ray tasks: on the cluster at ADDRESS ('auto': this node's), or without "
        "ADDRESS on an embedded local Ray; same output as --workers (needs the extra bodyschema[ray])",
    )

    sp = add(
        "validate",
        cmd_validate,
        "print (JSON) how the simulator's hand-hand contact agrees with an iCub_SIM recording's",
    )
    sp.add_argument("recording", type=Path, help="recording folder (dumper layout)")
    sp.add_argument(
        "--hands", choices=("urdf", "icub_sim"), default="urdf", help="hand geometry (default: urdf)"
    )
    sp.add_argument(
        "--tolerance", type=float, default=0.0, help="contact tolerance in mm (default 0: penetration)"
    )
    sp.add_argument("--model", default="iCubGazeboV2_5", help="icub-models robot name")

    sp = add("prepare", cmd_prepare, "turn a recording folder (dumper layout) into a Parquet dataset")
    sp.add_argument("recording", type=Path, help="recording folder")
    sp.add_argument("-o", "--output", type=Path, required=True, help="Parquet file to write")
    sp.add_argument("--every", type=int, default=5, help="keep every k-th merged record (thesis: 5)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the train/test split by trajectory")
    sp.add_argument(
        "--skip-bad",
        action="store_true",
        help="skip and count bad lines, and drop stale events even when they are more than 1%%",
    )
    sp.add_argument(
        "--max-staleness",
        type=float,
        metavar="MS",
        help="pair a skin event only with arm states at most MS ms older (default: 5x the median period)",
    )
    sp.add_argument("--stamp", choices=("tx", "rx"), help="which stamp is the time (default: rx if present)")
    sp.add_argument(
        "--touch-target",
        choices=("next", "current"),
        default="next",
        help="touch target at t+1 (thesis text) or at t (thesis code)",
    )
    sp.add_argument("--left", help="left-arm port folder (default joints_leftArm)")
    sp.add_argument("--right", help="right-arm port folder (default joints_rightArm)")
    sp.add_argument("--skin", help="skin-events port folder (default skin_events)")

    sp = add(
        "inspect", cmd_inspect, "print a JSON summary of a dump folder or file, a recording or a dataset"
    )
    sp.add_argument("path", type=Path)
    sp.add_argument("--stamp", choices=("tx", "rx"))
    sp.add_argument("--skip-bad", action="store_true")

    sp = add("train", cmd_train, "train the forward model on a dataset")
    sp.add_argument("dataset", type=Path, help="Parquet dataset from 'prepare'")
    sp.add_argument("-o", "--output", type=Path, required=True, help="model directory to write")
    sp.add_argument("--recipe", choices=("thesis", "thesis-online", "fast", "schema"), default="thesis")
    sp.add_argument(
        "--hidden",
        type=_hidden_sizes,
        help="hidden units, or one number per layer separated by commas (default: the recipe's; thesis 50, "
        "schema 256,128,128)",
    )
    sp.add_argument("--seed", type=int, default=1, help="weight seed (thesis: 1)")
    sp.add_argument("--epochs", type=int, help="epochs (default: the recipe's own)")
    sp.add_argument(
        "--bias", choices=("input", "both", "none"), help="bias units (default: the recipe's; thesis input)"
    )
    sp.add_argument("--joint-target", choices=("sigmoid", "gaussian"), default="sigmoid")
    sp.add_argument(
        "--touch-loss", choices=("mse", "bce"), help="loss on touch outputs (default: thesis mse, schema bce)"
    )
    sp.add_argument(
        "--hours", type=float, help="train on the first H hours of the dataset's training experience only"
    )
    sp.add_argument(
        "--no-mirror",
        action="store_true",
        help="train on the recorded pairs only (schema also trains on their mirror images by default)",
    )
    sp.add_argument(
        "--no-anneal",
        action="store_true",
        help="schema: keep the learning rate to the end (by default it drops to a tenth at the plateau)",
    )
    sp.add_argument(
        "--onset-weight",
        type=float,
        metavar="W",
        help="fast/schema: weigh the touch loss on the first two records of each touch W times (default 1)",
    )

    sp = add("evaluate", cmd_evaluate, "write metrics.json, figures and report.html for a model")
    sp.add_argument("model", type=Path)
    sp.add_argument("dataset", type=Path)
    sp.add_argument("-o", "--output", type=Path, required=True, help="report folder")
    sp.add_argument(
        "--variant",
        action="append",
        metavar="NAME=MODEL",
        help="variant model for Figs. 4.3/4.5 (gaussian=, bias_both=, bias_none=); repeatable",
    )
    sp.add_argument("--name", help="the model's name in the table (default: its recipe)")
    sp.add_argument(
        "--compare",
        action="append",
        metavar="NAME=MODEL",
        help="a further model scored beside it; repeatable",
    )
    sp.add_argument(
        "--curve",
        action="append",
        metavar="NAME=H,H,...",
        help="experience curve: retrain model NAME's recipe on the first H hours of training experience",
    )
    sp.add_argument(
        "--further",
        action="append",
        metavar="LABEL=DATA",
        help="a further dataset (e.g. another seed's recording) on whose test pairs every model is scored",
    )
    sp.add_argument("--no-baselines", action="store_true", help="skip the baselines")
    sp.add_argument("--no-render", action="store_true", help="skip rendered postures")
    sp.add_argument("--no-figures", action="store_true", help="skip the figures (metrics and tables only)")
    sp.add_argument(
        "--no-variants",
        action="store_true",
        help="do not train the thesis variants of Figs. 4.3/4.5 (those given with --variant are scored)",
    )
    sp.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes for the variants' and the curve's trainings, side by side; same results for any N",
    )

    sp = add("sweep", cmd_sweep, "run a sweep of simulate-prepare-train-evaluate trials (Ray Tune)")
    sp.add_argument("spec", type=Path, help="sweep spec (TOML: [fixed], [grid], [random], samples)")
    sp.add_argument("-o", "--output", type=Path, required=True, help="sweep folder (rerun to resume)")
    sp.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="Ray cluster to run on ('auto': this node's; default: an embedded local Ray)",
    )
    sp.add_argument("--max-concurrent", type=int, help="trials at a time (default: one per free CPU)")

    sp = add("demo", cmd_demo, "run the whole chain (simulate, prepare, train, evaluate)")
    sp.add_argument("-o", "--output", type=Path, default=Path("runs/demo"), help="output folder")
    size = sp.add_mutually_exclusive_group()
    size.add_argument("--hours", type=float, help=f"hours of simulated experience (default {DEMO_HOURS:g})")
    size.add_argument("--trajectories", type=int, help="a number of trajectories instead (tiny runs)")
    sp.add_argument("--further-hours", type=float, help="hours of the further recording (seed 1)")
    sp.add_argument("--no-curve", action="store_true", help="skip the experience curve")
    sp.add_argument(
        "--workers",
        type=int,
        help="processes for the simulator and for the trainings side by side (default: 2); same results",
    )
    sp.add_argument("--epochs", type=int, help="override every recipe's epochs (for quick runs)")
    sp.add_argument("--no-variants", action="store_true", help="skip the variant models of Figs. 4.3/4.5")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BodyschemaError as exc:
        print(f"bodyschema: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bodyschema: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (``bodyschema inspect X | head``): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

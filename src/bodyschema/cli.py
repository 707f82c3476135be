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

#: Demo scale. The default demo runs the simulator at thesis scale (200 trajectories, ~60 min of robot
#: time); ``--trajectories`` makes it smaller.
DEMO_TRAJECTORIES = 200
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
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    _print_json(summary)
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bodyschema import evaluate

    variants = dict(v.split("=", 1) for v in args.variant) if args.variant else None
    metrics = evaluate.evaluate(
        args.model,
        args.dataset,
        args.output,
        variants=variants,
        baselines=not args.no_baselines,
        render=not args.no_render,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    _say(f"report: {Path(args.output) / 'report.html'}")
    _print_json({k: metrics[k] for k in ("test_mse", "touch_auroc_macro", "touch_f1_macro") if k in metrics})
    return 0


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
    trajectories: int = DEMO_TRAJECTORIES,
    workers: int | None = None,
    epochs: int | None = None,
    variants: bool = True,
    progress: bool = True,
) -> Path:
    """Run the whole chain into ``out`` and return the path of the HTML report.

    1. simulate ``trajectories`` double-touch trajectories (default: thesis scale, 200);
    2. prepare the dataset (every 5th record, the thesis default);
    3. train the ``thesis`` and ``fast`` recipes (and, with ``variants``, the Gaussian-target and
       bias variants of the thesis recipe for Figs. 4.3 and 4.5);
    4. evaluate the thesis model, with the fast model's numbers beside it.

    ``epochs`` overrides every recipe's epoch count (for tiny runs).
    """
    from bodyschema import dataset, evaluate, model, sim

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(2, os.cpu_count() or 1)
    recording, data, models = out / "recording", out / "dataset.parquet", out / "models"
    steps: list[tuple[str, Callable[[], Any]]] = [
        (
            f"simulate {trajectories} trajectories with {workers} workers",
            lambda: sim.simulate(
                recording, trajectories=trajectories, seed=0, workers=workers, progress=progress
            ),
        ),
        ("prepare the dataset", lambda: dataset.prepare(recording, data, every=5, seed=0, progress=progress)),
        (
            "train the thesis recipe",
            lambda: model.train(data, models / "thesis", recipe="thesis", epochs=epochs, progress=progress),
        ),
        (
            "train the fast recipe",
            lambda: model.train(data, models / "fast", recipe="fast", epochs=epochs, progress=progress),
        ),
    ]
    if variants:
        for name, kw in DEMO_VARIANTS.items():
            steps.append(
                (
                    f"train the thesis recipe, variant {name}",
                    lambda name=name, kw=kw: model.train(
                        data, models / name, recipe="thesis", epochs=epochs, progress=progress, **kw
                    ),
                )
            )
    report_dir = out / "report"
    variant_dirs = {name: models / name for name in DEMO_VARIANTS} if variants else None
    steps.append(
        (
            "evaluate",
            lambda: evaluate.evaluate(
                models / "thesis",
                data,
                report_dir,
                variants=variant_dirs,
                train_variants=variants,
                # scored in the same table: decoded angles show what per-neuron MSE hides
                others={"fast": models / "fast", **(variant_dirs or {})},
                progress=progress,
            ),
        )
    )
    t_all = time.perf_counter()
    for i, (what, step) in enumerate(steps, 1):
        _say(f"step {i}/{len(steps)}: {what}")
        t0 = time.perf_counter()
        step()
        _say(f"step {i}/{len(steps)} done in {time.perf_counter() - t0:.1f} s")
    _say(f"demo finished in {time.perf_counter() - t_all:.1f} s")
    return report_dir / "report.html"


def cmd_demo(args: argparse.Namespace) -> int:
    report = run_demo(
        args.output,
        trajectories=args.trajectories,
        workers=args.workers,
        epochs=args.epochs,
        variants=not args.no_variants,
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
    sp.add_argument("--recipe", choices=("thesis", "thesis-online", "fast"), default="thesis")
    sp.add_argument("--hidden", type=int, default=50, help="hidden units (thesis: 50)")
    sp.add_argument("--seed", type=int, default=1, help="weight seed (thesis: 1)")
    sp.add_argument("--epochs", type=int, help="epochs (default: the recipe's own)")
    sp.add_argument("--bias", choices=("input", "both", "none"), default="input", help="bias units")
    sp.add_argument("--joint-target", choices=("sigmoid", "gaussian"), default="sigmoid")
    sp.add_argument("--touch-loss", choices=("mse", "bce"), default="mse", help="loss on touch outputs")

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
    sp.add_argument("--no-baselines", action="store_true", help="skip the baselines")
    sp.add_argument("--no-render", action="store_true", help="skip rendered postures")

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
    sp.add_argument(
        "--trajectories", type=int, default=DEMO_TRAJECTORIES, help=f"default {DEMO_TRAJECTORIES}"
    )
    sp.add_argument("--workers", type=int, help="simulator workers (default: 2)")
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

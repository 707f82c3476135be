"""``bodyschema``: the command-line face of the pipeline.

Each sub-command is a thin wrapper over one stage's Python API::

    bodyschema simulate -o RECORDING      -> bodyschema.sim.simulate
    bodyschema validate RECORDING         -> bodyschema.sim.validate.hand_contact_agreement
    bodyschema prepare RECORDING -o DATA  -> bodyschema.dataset.prepare
    bodyschema inspect PATH               -> bodyschema.dataset.inspect_path
    bodyschema train DATA -o MODEL        -> bodyschema.model.train
    bodyschema evaluate MODEL DATA -o DIR -> bodyschema.evaluate.evaluate
    bodyschema sweep SPEC -o DIR          -> bodyschema.sweep.sweep (Ray Tune)
    bodyschema play RECORDING             -> bodyschema.robot.play (YARP)
    bodyschema live MODEL                 -> bodyschema.robot.live (YARP)
    bodyschema demo [-o runs/demo]        -> bodyschema.pipeline.run_demo (all of the above)

Stages are imported lazily, so ``bodyschema --help`` starts fast. Errors raised on purpose by a stage
(:class:`bodyschema.BodyschemaError`) are printed as one line, ``bodyschema: error: ...``, with exit status 2.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bodyschema import __version__
from bodyschema.errors import BodyschemaError
from bodyschema.pipeline.defaults import DEMO_HOURS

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


def _robot(args: argparse.Namespace) -> str:
    """The simulator's robot: ``--urdf FILE`` (a path ending in ``.urdf``), else ``--model NAME``."""
    if args.urdf is None:
        return args.model
    if args.urdf.suffix != ".urdf":
        raise BodyschemaError(f"--urdf {args.urdf}: expected a file ending in .urdf")
    return str(args.urdf)


def cmd_simulate(args: argparse.Namespace) -> int:
    from bodyschema import sim

    run: Callable[..., dict] = sim.simulate
    if args.ray is not None:
        if args.workers != 1:
            raise sim.SimError("give --ray or --workers, not both (Ray runs one task per free CPU)")
        from bodyschema.sim import cluster

        run = functools.partial(cluster.simulate_on_ray, args.ray or None)

    true_body = None
    if args.body_error is not None:
        true_body = sim.body_error.parse_spec(
            args.body_error, args.seed if args.body_seed is None else args.body_seed
        )
    elif args.body_seed is not None:
        raise sim.SimError("--body-seed needs --body-error")
    manifest = run(
        args.output,
        trajectories=args.trajectories,
        hours=args.hours,
        seed=args.seed,
        workers=args.workers,
        model=_robot(args),
        float_style=args.float_style,
        progress=not args.quiet,
        overwrite=args.overwrite,
        hands=args.hands,
        true_body=true_body,
        skin_mode=args.skin,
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
            model=_robot(args),
            regions=True,
        )
    )
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from bodyschema.calibrate.run import calibrate

    doc = calibrate(
        args.recording,
        args.output,
        params=args.params,
        arm=args.arm,
        prior=args.prior,
        touches=args.touches,
        select=args.select,
        measure=args.measure,
        point_mm=args.point_noise,
        joint_deg=args.joint_noise,
        seed=args.seed,
        restarts=args.restarts,
        check=args.check,
        holdout=args.holdout,
        curve=not args.no_curve,
        overwrite=args.overwrite,
        every_line=args.every_line,
        fit_episodes=args.fit_episodes,
        frames=args.frames,
        bounds=args.bounds,
        urdf=args.urdf,
        skin_depth=args.skin_depth,
        skin_surface=args.skin_surface,
        min_taxels=args.min_taxels,
    )
    ho = doc["held_out_contact_distance"]
    obs = doc["observability"]
    _say(
        f"calibrated {obs['observable']} of {obs['parameters']} free directions from "
        f"{doc['touches']['used']} touches; held-out contact distance "
        f"{ho['before']['rms_mm']:.2f} -> {ho['after']['rms_mm']:.2f} mm RMS"
    )
    if doc["skin_depths"]:
        depths = doc["skin_depths"]
        _say("skin depth " + ", ".join(f"{p['name']} {p['value']:.2f} ± {p['se']:.2f} mm" for p in depths))
    expected = f"the noise alone is expected to leave {doc['bound']['touch_region_rms_mm']:.2f}"
    if "against_truth" in doc:
        b, a = doc["against_truth"]["before"], doc["against_truth"]["after"]
        _say(
            f"touch-region error {b['touch_region']['rms_mm']:.2f} -> "
            f"{a['touch_region']['rms_mm']:.2f} mm RMS ({expected})"
        )
        _say(
            f"workspace error in the forearm / hand frame {a['workspace']['forearm']['rms_mm']:.2f} / "
            f"{a['workspace']['hand']['rms_mm']:.2f} mm RMS (expected from the noise and the unobserved "
            f"directions: {_workspace_bound(doc)})"
        )
    else:
        _say(f"touch-region error: {expected} mm RMS (no simulated truth to measure it)")
        _say(
            "workspace error in the forearm / hand frame: the noise and the unobserved directions are "
            f"expected to leave {_workspace_bound(doc)}"
        )
    _say(f"wrote {args.output}/calibration.json, calibrated.urdf and report.html")
    return 0


def _workspace_bound(doc: dict) -> str:
    w = doc["bound"]["workspace_rms_mm"]
    return f"{w['forearm']:.2f} / {w['hand']:.2f} mm RMS"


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
        taxels=args.taxels,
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
        **({"taxels": True} if args.taxels else {}),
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
        oracles=_pairs(args.oracle, "--oracle") or None,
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


def cmd_sweep(args: argparse.Namespace) -> int:
    from bodyschema import sweep

    result = sweep.sweep(
        args.spec, args.output, address=args.ray, max_concurrent=args.max_concurrent, progress=not args.quiet
    )
    done = f"{result['ran']} run, {result['skipped']} already done"
    _say(f"{result['trials']} trials ({done}): results in {result['results']}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from bodyschema.evaluate.report import text_table
    from bodyschema.pipeline import run_demo

    report, metrics = run_demo(
        args.output,
        hours=args.hours,
        trajectories=args.trajectories,
        workers=args.workers,
        epochs=args.epochs,
        variants=not args.no_variants,
        curve=not args.no_curve,
        further_hours=args.further_hours,
        progress=not args.quiet,
        calibration=not args.no_calibration,
    )
    print(text_table(metrics))
    print(f"report: {report}")
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    from bodyschema.robot import RobotError, play, redump

    say = None if args.quiet else _say
    if args.dump is not None:
        if args.port or args.readers:
            raise RobotError(
                "--dump plays on the recorded port names to its own dumpers: no --port or --readers"
            )
        report = redump(
            args.recording,
            args.dump,
            speed=args.speed,
            streams=args.stream,
            seconds=args.seconds,
            wait_s=args.wait,
            say=say,
        )
    else:
        report = play(
            args.recording,
            speed=args.speed,
            ports=_pairs(args.port, "--port"),
            streams=args.stream,
            seconds=args.seconds,
            readers=args.readers,
            wait_s=args.wait,
            say=say,
        )
    for line in report.summary():
        _say(line)
    return 0


def cmd_live(args: argparse.Namespace) -> int:
    from bodyschema.robot import live

    inputs = {k: v for k, v in (("left", args.left), ("right", args.right), ("skin", args.skin)) if v}
    report = live(
        args.model,
        inputs=inputs,
        prefix=args.prefix,
        step_s=args.step,
        duration_s=args.duration,
        max_predictions=args.predictions,
        view=None if args.quiet else sys.stdout,
        say=_say,
    )
    _say(report.summary())
    if args.report is not None:
        from bodyschema._io import write_json

        write_json(args.report, report.as_dict())
    return 0


# ---------------------------------------------------------------------------------------------------
# parser


def _add_robot(sp: argparse.ArgumentParser) -> None:
    """``--model NAME`` or ``--urdf FILE``: the robot the simulator builds (:func:`_robot`)."""
    robot = sp.add_mutually_exclusive_group()
    robot.add_argument("--model", default="iCubGazeboV2_5", help="icub-models robot name")
    robot.add_argument(
        "--urdf",
        type=Path,
        help="an iCub URDF file instead (e.g. a calibrated model); meshes as package://iCub/",
    )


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
    _add_robot(sp)
    sp.add_argument(
        "--float-style", choices=("yarp3", "yarp2"), default="yarp3", help="float format in dumps"
    )
    sp.add_argument(
        "--hands", choices=("urdf", "icub_sim"), default="urdf", help="hand geometry (default: urdf)"
    )
    sp.add_argument(
        "--skin",
        choices=("taxel", "region"),  # bodyschema.sim.skin.SKINS, without importing the simulator
        help="what the skin reports: 'taxel', the real skin's single taxels, each event's CoP and centre "
        "from the active taxels (default with --hands urdf); 'region', iCub_SIM's whole regions with the "
        "exact contact point (default, and the only choice, with --hands icub_sim)",
    )
    sp.add_argument(
        "--body-error",
        metavar="SPEC",
        help="a true body that differs from the model: 'default' (joint offsets ±2 deg, link lengths ±5 mm, "
        "link angles ±1 deg), 'offsets', or KIND=SIZE items such as offsets=1,lengths=3; the encoders report "
        "the nominal convention, the manifest the drawn body",
    )
    sp.add_argument("--body-seed", type=int, metavar="N", help="seed of the drawn body (default: --seed)")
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
    _add_robot(sp)

    sp = add("calibrate", cmd_calibrate, "calibrate both arms' kinematics from a recording's self-touches")
    sp.add_argument("recording", type=Path, help="recording folder (dumper layout)")
    sp.add_argument("-o", "--output", type=Path, required=True, help="calibration folder to write")
    sp.add_argument(
        "--params",
        choices=("offsets", "dh", "all"),
        default="dh",
        help="what is fitted: joint offsets, a minimal set per joint, or that and the skin frames",
    )
    sp.add_argument(
        "--arm", choices=("left", "right", "both"), default="both", help="arms fitted (default both)"
    )
    sp.add_argument(
        "--prior", action="store_true", help="a Gaussian prior at the nominal body (build tolerance)"
    )
    sp.add_argument("--touches", type=int, help="touches used (default: the whole fit pool)")
    sp.add_argument(
        "--urdf", type=Path, help="the nominal body: an iCub URDF file (default: the recording's model)"
    )
    sp.add_argument(
        "--bounds",
        type=float,
        metavar="K",
        help="each parameter within K times the perturbation's size of nominal (trust-region reflective)",
    )
    sp.add_argument(
        "--select", choices=("random", "informative"), default="random", help="how touches are chosen"
    )
    sp.add_argument(
        "--measure",
        choices=("ideal", "skin"),
        default="ideal",
        help="contact points: the contact point (ideal) or where the skin reports it",
    )
    sp.add_argument(
        "--skin-depth",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also fit the skin's depth beneath the surface that touches (default: with --measure skin)",
    )
    sp.add_argument(
        "--skin-surface",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="move each skin point along its normal onto its link's collision surface in the nominal "
        "model (default: with --measure skin on the model's link frames)",
    )
    sp.add_argument(
        "--min-taxels",
        type=int,
        metavar="N",
        help="with --measure skin, drop the touches where either skin lists fewer than N taxels, too few "
        "to surround the contact (default 3; 0: no check)",
    )
    sp.add_argument(
        "--point-noise", type=float, default=1.0, metavar="MM", help="noise per axis of a point (mm)"
    )
    sp.add_argument("--joint-noise", type=float, default=0.05, metavar="DEG", help="noise per joint (deg)")
    sp.add_argument(
        "--check", type=Path, help="a recording of the same body to hold out (default: a time split)"
    )
    sp.add_argument("--holdout", type=float, default=0.3, help="share of touches held out (default 0.3)")
    sp.add_argument(
        "--fit-episodes", type=int, metavar="K", help="fit on the first K self-touches, check on the rest"
    )
    sp.add_argument("--every-line", action="store_true", help="every closing skin line is an observation")
    sp.add_argument(
        "--frames",
        choices=("link", "dh"),
        help="frames of the dumps' CoPs (default: link for a simulated recording, else the DH frames)",
    )
    sp.add_argument("--restarts", type=int, default=3, help="fits from perturbed starts (default 3)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the noise, the selection and the restarts")
    sp.add_argument("--no-curve", action="store_true", help="skip the calibration curve")
    sp.add_argument("--overwrite", action="store_true", help="replace an existing calibration folder")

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
    sp.add_argument(
        "--taxels",
        action="store_true",
        help="keep which of the hands' and forearms' 736 taxels each record's event lists, beside the 42 "
        "regions (bit-packed, 92 bytes a record)",
    )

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
        "--taxels",
        action="store_true",
        help="a touch output per taxel of the hands and forearms beside the 42 regions (a dataset from "
        "'prepare --taxels')",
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
    sp.add_argument(
        "--oracle",
        action="append",
        metavar="NAME=BODY",
        help="a further geometric oracle on BODY: a URDF file (e.g. a calibrated one) or a simulated "
        "recording (the body that made it, its true body included)",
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

    sp = add("play", cmd_play, "write a recording's streams to YARP ports with their own timing (YARP)")
    sp.add_argument("recording", type=Path, help="recording folder (dumper layout)")
    sp.add_argument("--speed", type=float, default=1.0, help="times the recorded rate (default 1)")
    sp.add_argument("--seconds", type=float, help="play the first seconds of robot time only")
    sp.add_argument(
        "--port",
        action="append",
        metavar="STREAM=PORT",
        help="write stream folder STREAM on PORT (default: the port its info.log names); repeatable",
    )
    sp.add_argument(
        "--stream",
        action="append",
        choices=("joints_leftArm", "joints_rightArm", "joints_torso", "skin_events"),
        help="play this stream folder only; repeatable (default: every one the recording has)",
    )
    sp.add_argument(
        "--readers", type=int, default=0, help="first wait until every port has this many readers"
    )
    sp.add_argument("--wait", type=float, default=30.0, help="longest wait for the readers, s (default 30)")
    sp.add_argument(
        "--dump",
        type=Path,
        metavar="DIR",
        help="record the played streams with YARP's own yarpdatadumper into the new folder DIR",
    )

    sp = add("live", cmd_live, "run a forward model on the robot's YARP ports (YARP)")
    sp.add_argument("model", type=Path, help="model folder")
    sp.add_argument("--left", help="left arm state port (default /icub/left_arm/state:o)")
    sp.add_argument("--right", help="right arm state port (default /icub/right_arm/state:o)")
    sp.add_argument("--skin", help="skin events port (default /skinManager/skin_events:o)")
    sp.add_argument(
        "--prefix", default="/bodyschema", help="prefix of live's own ports (default /bodyschema)"
    )
    sp.add_argument("--step", type=float, help="the action's record step, s (default: the model's own)")
    sp.add_argument("--duration", type=float, help="stop after this many seconds")
    sp.add_argument("--predictions", type=int, help="stop after this many predictions")
    sp.add_argument("--report", type=Path, help="write the counts and the latency as JSON to this file")

    sp = add("demo", cmd_demo, "run the whole chain (simulate, prepare, train, evaluate, calibrate)")
    sp.add_argument("-o", "--output", type=Path, default=Path("runs/demo"), help="output folder")
    size = sp.add_mutually_exclusive_group()
    size.add_argument("--hours", type=float, help=f"hours of simulated experience (default {DEMO_HOURS:g})")
    size.add_argument("--trajectories", type=int, help="a number of trajectories instead (tiny runs)")
    sp.add_argument("--further-hours", type=float, help="hours of the further recording (seed 1)")
    sp.add_argument("--no-curve", action="store_true", help="skip the experience curve")
    sp.add_argument(
        "--no-calibration",
        action="store_true",
        help="skip the calibration of a perturbed body from self-touch",
    )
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

"""The CLI: every command parses, errors are one clear line, and the whole chain runs end to end."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bodyschema import body, cli
from bodyschema.model import recipes
from bodyschema.pipeline.defaults import DEMO_VARIANTS, TAXEL_MODEL


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bodyschema", *args], capture_output=True, text=True, cwd=cwd, check=False
    )


def _commands() -> list[str]:
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


def test_the_commands_are_the_documented_ones() -> None:
    want = {"simulate", "prepare", "inspect", "validate", "calibrate", "train", "evaluate", "sweep", "demo"}
    want |= {"play", "live"}
    assert set(_commands()) == want


@pytest.mark.parametrize("command", _commands())
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    assert f"usage: bodyschema {command}" in capsys.readouterr().out


def test_hidden_takes_one_size_or_one_per_layer(capsys: pytest.CaptureFixture) -> None:
    parser = cli.build_parser()
    train = ["train", "d.parquet", "-o", "m", "--hidden"]
    assert parser.parse_args([*train, "64"]).hidden == 64
    assert parser.parse_args([*train, "256,128,128"]).hidden == [256, 128, 128]
    for bad in ("0", "256,", "a,b", "64,-1"):
        with pytest.raises(SystemExit):
            parser.parse_args([*train, bad])
        assert "--hidden: expected hidden units >= 1" in capsys.readouterr().err


def test_missing_input_is_one_clear_error(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_recording"
    res = _run("prepare", str(missing), "-o", str(tmp_path / "d.parquet"), "-q")
    assert res.returncode == 2
    assert res.stderr.startswith("bodyschema: error:")
    assert str(missing) in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "d.parquet").exists()


def test_a_closed_pipe_is_not_an_error(tmp_path: Path) -> None:
    from bodyschema import yarp

    t = 1.0 + 0.05 * np.arange(200)
    port = yarp.DEFAULT_PORTS["skin_events"]
    yarp.write_skin_dump(tmp_path / "skin", np.arange(len(t)), t, t + 0.001, [[]] * len(t), port=port)
    proc = subprocess.Popen(
        [sys.executable, "-m", "bodyschema", "inspect", str(tmp_path / "skin"), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader goes away before the summary is written, as `| head -0` does
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0
    assert "Traceback" not in err


def test_inspect_real_skin_dump_prints_json(real_recording: Path) -> None:
    res = _run("inspect", str(real_recording / "skin_events"), "-q")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    with open(real_recording / "skin_events" / "data.log", encoding="utf-8") as fh:
        lines = [ln for ln in fh.read().splitlines() if ln.strip()]
    assert summary["lines"] == len(lines)
    # the library's summary (checked against an independent tally in test_dataset), as JSON
    from bodyschema import dataset

    library = json.loads(json.dumps(dataset.inspect_path(real_recording / "skin_events", progress=False)))
    assert summary == library and sum(summary["region_counts"].values()) > 0


def _finite_or_null(obj: object) -> bool:
    if isinstance(obj, dict):
        return all(_finite_or_null(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite_or_null(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


@pytest.mark.slow
def test_demo_chain_end_to_end(tmp_path: Path) -> None:
    """``bodyschema demo`` at tiny scale: every artefact exists and every metric is finite."""
    out = tmp_path / "demo"
    res = _run("demo", "-o", str(out), "--trajectories", "4", "--workers", "2", "--epochs", "3", "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    report = out / "report" / "report.html"
    assert f"report: {report}" in res.stdout
    # the seven trainings ran side by side on the two workers
    assert "steps 3, 4, 5, 6, 7, 8, 9 run side by side on 2 processes" in res.stderr
    for port in ("joints_leftArm", "joints_rightArm", "skin_events"):
        assert (out / "recording" / port / "data.log").stat().st_size > 0
        assert (out / "recording" / port / "info.log").is_file()
    manifest = json.loads((out / "recording" / "manifest.json").read_text())
    assert len(manifest["trajectories"]) == 4
    df = pd.read_parquet(out / "dataset.parquet")
    assert list(df.columns[3:17]) == list(body.JOINT_NAMES)
    assert set(df["trajectory"]) == {0, 1, 2, 3}
    for name in ("thesis", "fast", "schema", TAXEL_MODEL, *DEMO_VARIANTS):
        assert (out / "models" / name / "model.json").is_file()
        assert (out / "models" / name / "history.csv").is_file()
    metrics = json.loads((out / "report" / "metrics.json").read_text())
    for key in ("test_mse", "joint_rmse_deg", "touch_auroc_macro", "touch_f1_macro"):
        assert key in metrics
    assert "anticipation_ms_median" in metrics
    names = {"thesis", "schema", TAXEL_MODEL, "fast", "no_change", "knn", "oracle"}
    assert names <= set(metrics["predictors"])
    # the skin is the taxels: the taxel model, k-NN and the oracle localize touches by them, the rest by
    # their regions' centres
    for name in (TAXEL_MODEL, "knn", "oracle"):
        assert metrics["taxel_level"][name]["taxels"]["n_touched"] > 0, name
    assert "taxels" not in metrics["taxel_level"]["schema"]
    assert metrics["figures"]["localization"] == "localization.png"
    assert metrics["best"] in metrics["predictors"]
    assert set(metrics["further"]) == {"seed 1, 0.25 h"}
    # the calibration step: a perturbed body, calibrated from its self-touches
    cal = json.loads((out / "calibration" / "result" / "calibration.json").read_text())
    assert cal["settings"]["prior"] and "against_truth" in cal
    assert "[bodyschema] calibration: " in res.stderr
    # the summary table is printed, the best row marked
    assert f"{metrics['best']} *" in res.stdout and "no_change" in res.stdout
    # schema trained on its mirror images; --no-mirror leaves them out, and is refused by the thesis recipe
    schema = json.loads((out / "models" / "schema" / "model.json").read_text())["summary"]
    assert schema["n_mirrored"] == schema["n_fit"] > 0
    data, plain = str(out / "dataset.parquet"), str(tmp_path / "plain")
    res = _run(
        "train", data, "-o", plain, "--recipe", "schema", "--epochs", "2", "--no-mirror", "--onset-weight",
        "5", "--no-anneal", "-q",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads(res.stdout)["n_mirrored"] == 0
    hyper = json.loads((tmp_path / "plain" / "model.json").read_text())["recipe"]["hyperparameters"]
    assert hyper["onset_weight"] == 5.0 and hyper["anneal"] is None
    demo_schema = json.loads((out / "models" / "schema" / "model.json").read_text())["recipe"]
    assert demo_schema["hyperparameters"]["anneal"] == recipes.SCHEMA_DEFAULTS["anneal"]
    res = _run("train", data, "-o", str(tmp_path / "t"), "--recipe", "thesis", "--no-mirror", "-q")
    assert res.returncode == 2 and "mirror" in res.stderr and "Traceback" not in res.stderr
    # a rerun keeps every finished step; with the report gone, it redoes only the evaluation
    res = _run("demo", "-o", str(out), "--trajectories", "4", "--workers", "2", "--epochs", "3", "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stderr.count("already done, kept") == len(
        json.loads((out / "steps.json").read_text())["outputs"]
    )
    (out / "report" / "metrics.json").unlink()
    res = _run("demo", "-o", str(out), "--trajectories", "4", "--workers", "2", "--epochs", "3", "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    redone = [ln for ln in res.stderr.splitlines() if ln.startswith("[bodyschema] step") and "done in" in ln]
    assert len(redone) == 1 and (out / "report" / "metrics.json").is_file()
    metrics = json.loads((out / "report" / "metrics.json").read_text())  # the redone evaluation's
    assert metrics["best"] in metrics["predictors"]
    assert _finite_or_null(metrics)
    assert math.isfinite(metrics["test_mse"]["all"])
    html = report.read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") >= 8
    assert len(list((out / "report").glob("*.png"))) >= 8

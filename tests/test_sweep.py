"""Ray: ``simulate --ray`` against ``--workers``, and sweeps (rows, resume, a killed worker, bad specs).

The Ray tests share one local Ray (``num_cpus=2``) started here; trials are tiny (4 trajectories, the
``fast`` recipe for 2 epochs)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pandas as pd
import pytest

from bodyschema import sweep
from bodyschema.cli import main

SPEC = """\
max_failures = 2

[fixed]
recipe = "fast"
epochs = 2
trajectories = 4

[grid]
hidden = [8, 16]
seed = [1, 2]
"""


@pytest.fixture(scope="module")
def local_ray() -> Iterator[object]:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_ray_is_byte_identical_to_workers(local_ray: object, tmp_path: Path) -> None:
    args = ["simulate", "--trajectories", "20", "--seed", "3", "-q"]
    assert main([*args, "-o", str(tmp_path / "ray"), "--ray"]) == 0
    assert main([*args, "-o", str(tmp_path / "pool"), "--workers", "2"]) == 0
    on_ray, pooled = _files(tmp_path / "ray"), _files(tmp_path / "pool")
    assert set(on_ray) >= {"manifest.json", "skin_events/data.log", "joints_leftArm/data.log"}
    assert on_ray.keys() == pooled.keys()
    for name in pooled:
        assert on_ray[name] == pooled[name], name


def test_simulate_on_an_embedded_ray_is_byte_identical_to_workers(tmp_path: Path) -> None:
    """The command as a user runs it: a fresh process that starts its own Ray (and forks the processes
    that write the arm dumps before it does)."""
    pytest.importorskip("ray")
    args = ["simulate", "--trajectories", "6", "--seed", "3", "-q"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    cmd = [sys.executable, "-m", "bodyschema", *args, "-o", str(tmp_path / "ray"), "--ray"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert main([*args, "-o", str(tmp_path / "pool"), "--workers", "2"]) == 0
    on_ray, pooled = _files(tmp_path / "ray"), _files(tmp_path / "pool")
    assert on_ray.keys() == pooled.keys() and "joints_rightArm/data.log" in on_ray
    for name in pooled:
        assert on_ray[name] == pooled[name], name


def _killer(markers: Path, victim: str) -> Callable[[str], None]:
    """A trial start hook that ends the worker process of trial ``victim`` the first time (no marker)."""

    def on_start(tid: str) -> None:
        marker = markers / tid
        if tid == victim and not marker.exists():
            marker.touch()
            os._exit(3)  # the worker dies, as on a lost node: no exception, no cleanup

    return on_start


@pytest.fixture(scope="module")
def swept(local_ray: object, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A 4-trial sweep whose first trial kills its worker once."""
    base = tmp_path_factory.mktemp("sweep")
    spec = base / "spec.toml"
    spec.write_text(SPEC)
    victim = sweep.load_spec(spec).trials[0]["id"]
    markers = base / "markers"
    markers.mkdir()
    out = base / "out"
    result = sweep.sweep(spec, out, on_start=_killer(markers, victim), progress=False)
    return {"spec": spec, "out": out, "result": result, "victim": victim, "markers": markers}


def test_sweep_gives_a_row_per_trial(swept: dict) -> None:
    out = swept["out"]
    df = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    assert len(df) == len(csv) == 4
    assert swept["result"] == {**swept["result"], "trials": 4, "ran": 4, "skipped": 0, "failed": []}
    assert sorted(zip(df["hidden"], df["seed"], strict=True)) == [(8, 1), (8, 2), (16, 1), (16, 2)]
    for col in (*sweep.METRICS, "wall_s", "train_hours"):
        assert df[col].notna().all(), col
    assert ((df["touch_auroc"] >= 0) & (df["touch_auroc"] <= 1)).all()
    assert (df["joint_rmse_deg"] > 0).all() and (df["wall_s"] > 0).all()
    # one recording and one dataset for the four trials: the same simulator settings
    assert len([p for p in (out / "recordings").iterdir() if not p.name.startswith(".")]) == 1
    assert len(list((out / "datasets").glob("*.parquet"))) == 1
    assert {p.name for p in (out / "figures").iterdir()} == {f"{m}.png" for m in sweep.METRICS}
    # a trial's own report has its metrics and no figures: the sweep draws them, across trials
    for trial in (out / "trials").iterdir():
        report = trial / "report"
        assert not list(report.glob("*.png"))
        metrics = json.loads((report / "metrics.json").read_text())
        assert "figures switched off" in metrics["unavailable"]["figures"]
        assert (report / "report.html").stat().st_size > 0


def test_sweep_retries_a_trial_whose_worker_died(swept: dict) -> None:
    assert (swept["markers"] / swept["victim"]).exists()  # the worker was killed once
    df = pd.read_parquet(swept["out"] / "results.parquet")
    assert swept["victim"] in set(df["trial"])  # and the trial ran again, to its end


def test_sweep_rerun_adds_no_row_and_trains_nothing(swept: dict, capsys: pytest.CaptureFixture) -> None:
    out = swept["out"]
    trials = sorted((out / "trials").iterdir())
    stamps = {p: (p / "model" / "weights.npz").stat().st_mtime_ns for p in trials}
    assert main(["sweep", str(swept["spec"]), "-o", str(out), "-q"]) == 0
    assert "4 trials (0 run, 4 already done)" in capsys.readouterr().err
    assert len(pd.read_parquet(out / "results.parquet")) == 4
    assert {p: (p / "model" / "weights.npz").stat().st_mtime_ns for p in trials} == stamps


@pytest.mark.parametrize(
    ("text", "key", "line"),
    [
        (SPEC + "hiddne = [4]\n", "grid.hiddne", 11),
        (SPEC.replace("seed = [1, 2]", "seed = []"), "grid.seed", 10),
        (SPEC.replace("hidden = [8, 16]", "hidden = [8, -16]"), "grid.hidden", 9),
        (SPEC.replace("epochs = 2", "epochs = 2\nhidden_units = 3"), "fixed.hidden_units", 6),
        ("shards = 3\n" + SPEC, "shards", 1),
        (SPEC.replace("[grid]", "[grid]\nalpha = [0.1]"), "grid.alpha", 9),  # not a setting of 'fast'
        (SPEC.replace("epochs = 2", "epochs = 2\naction_range = 25"), "fixed.action_range", 6),
        (SPEC.replace("epochs = 2", "epochs = 2\naction_range = [25, -25]"), "fixed.action_range", 6),
        (SPEC + "[random]\naction_range = { uniform = [10, 30] }\n", "random.action_range", 12),
    ],
)
def test_bad_spec_is_refused_before_any_trial(tmp_path: Path, text: str, key: str, line: int) -> None:
    pytest.importorskip("ray")
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    with pytest.raises(sweep.SweepError) as err:
        sweep.sweep(spec, tmp_path / "out", progress=False)
    assert f"{spec}: line {line}: {key}:" in str(err.value)
    assert not (tmp_path / "out").exists()  # refused before anything was written or run


def test_an_action_range_is_a_pair_of_angles(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace("[grid]", "[grid]\naction_range = [[-25, 25], [-10, 10]]"))
    got = sorted(t["settings"]["action_range"][1] for t in sweep.load_spec(spec).trials)
    assert got == [10] * 4 + [25] * 4


def test_a_spec_that_is_not_utf8_is_refused_by_byte(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_bytes(SPEC.encode() + b"# caf\xe9\n")
    with pytest.raises(sweep.SweepError, match=rf"{spec}: byte {len(SPEC) + 5} is not UTF-8"):
        sweep.load_spec(spec)


def test_random_samples_are_the_same_on_every_load(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text("samples = 3\n" + SPEC + "[random]\nlr = { log_uniform = [1e-4, 1e-2] }\n")
    a, b = sweep.load_spec(spec), sweep.load_spec(spec)
    assert len(a.trials) == 12 and [t["id"] for t in a.trials] == [t["id"] for t in b.trials]
    lrs = [t["settings"]["lr"] for t in a.trials]
    assert all(1e-4 <= x <= 1e-2 for x in lrs) and len(set(lrs)) == 12
    assert a.swept == ["hidden", "seed", "lr"]


def test_metric_values_read_the_main_model_row() -> None:
    metrics = {
        "model": {"name": "fast"},
        "predictors": {
            "fast": {"test_mse": {"all": 0.5}, "joint_rmse_deg_mean": 3.0, "touch_auroc_macro": 0.9},
            "other": {"test_mse": {"all": 9.0}, "joint_rmse_deg_mean": 9.0, "touch_auroc_macro": 0.1},
        },
    }
    got = sweep.metric_values(metrics)
    assert got["test_mse"] == 0.5 and got["joint_rmse_deg"] == 3.0 and got["touch_auroc"] == 0.9
    assert got["touch_ap"] != got["touch_ap"]  # missing: NaN


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_without_ray_one_line_names_the_extra(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails, as without the extra
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    argv = {
        "simulate": ["simulate", "-o", str(tmp_path / "rec"), "--trajectories", "2", "--ray", "-q"],
        "sweep": ["sweep", str(spec), "-o", str(tmp_path / "out"), "-q"],
    }[command]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'bodyschema[ray]'" in err[0], err
    assert not (tmp_path / "rec").exists() and not (tmp_path / "out").exists()


def test_readme_spec_example_loads(tmp_path: Path) -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Running on a cluster", 1)[1]
    example = section.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = tmp_path / "experience.toml"
    spec.write_text(example)
    s = sweep.load_spec(spec)
    assert len(s.trials) == 4 * 3 * 3 * 2  # hours x hidden x seed x samples
    assert s.swept == ["hours", "hidden", "seed", "lr"] and s.max_failures == 2


CALIBRATION_SPEC = """\
[fixed]
trajectories = 30
body_error = "default"
body_seed = 3
calibrate_prior = true
calibrate_touches = 15
[grid]
calibrate_select = ["random", "informative"]
"""


def test_a_calibration_sweep(local_ray: object, tmp_path: Path) -> None:
    spec = tmp_path / "cal.toml"
    spec.write_text(CALIBRATION_SPEC)
    out = tmp_path / "out"
    result = sweep.sweep(spec, out, progress=False)
    assert result["ran"] == 2 and result["failed"] == []
    df = pd.read_parquet(out / "results.parquet")
    assert sorted(df["calibrate_select"]) == ["informative", "random"]
    for col in (
        "contact_distance_mm", "touch_region_mm", "touch_region_bound_mm", "workspace_forearm_mm",
        "workspace_forearm_bound_mm", "fit_s",
    ):  # fmt: skip
        assert df[col].notna().all() and (df[col] > 0).all(), col
    # one recording for both trials, no dataset, and the calibration's figures
    assert len([p for p in (out / "recordings").iterdir() if not p.name.startswith(".")]) == 1
    assert not (out / "datasets").exists()
    assert {"contact_distance_mm.png", "touch_region_mm.png"} <= {p.name for p in (out / "figures").iterdir()}
    bad = tmp_path / "bad.toml"
    bad.write_text(CALIBRATION_SPEC.replace("[grid]", 'recipe = "fast"\n[grid]'))
    with pytest.raises(sweep.SweepError, match=r"bad\.toml.*recipe.*calibration trial"):
        sweep.load_spec(bad)

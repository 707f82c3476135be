"""Outputs are never replaced by surprise, and a killed command leaves no trap.

Every command refuses an output path that holds another kind of thing, replaces its own kind only with
``--overwrite`` and then atomically; a command killed (SIGKILL) at a random moment leaves the previous
output whole (or none), never one that a later step accepts, and a rerun needs no clean-up.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bodyschema import _io, cli, dataset

# small runs: 2 simulated trajectories, every record, a fast model of 2 epochs, no baselines or renders
SIM = ("--trajectories", "2", "--seed", "3", "--workers", "1")
PREP = ("--every", "1")
TRAIN = ("--recipe", "fast", "--epochs", "2", "--hidden", "8")
EVAL = ("--no-baselines", "--no-render")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bodyschema", *args, "-q"], capture_output=True, text=True, check=False
    )


def _ok(*args: str) -> float:
    """Run a command that must succeed; return its wall time (s)."""
    t0 = time.perf_counter()
    res = _run(*args)
    assert res.returncode == 0, res.stderr[-2000:]
    return time.perf_counter() - t0


_SECONDS: dict[str, float] = {}


@pytest.fixture(scope="module")
def chain(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A complete tiny chain: recording, dataset, model, report (the wall time of each in _SECONDS)."""
    root = tmp_path_factory.mktemp("chain")
    paths = {k: root / k for k in ("recording", "dataset.parquet", "model", "report")}
    _SECONDS["simulate"] = _ok("simulate", "-o", str(paths["recording"]), *SIM)
    _SECONDS["prepare"] = _ok("prepare", str(paths["recording"]), "-o", str(paths["dataset.parquet"]), *PREP)
    _SECONDS["train"] = _ok("train", str(paths["dataset.parquet"]), "-o", str(paths["model"]), *TRAIN)
    _SECONDS["evaluate"] = _ok(
        "evaluate", str(paths["model"]), str(paths["dataset.parquet"]), "-o", str(paths["report"]), *EVAL
    )
    return paths


def test_each_output_carries_its_kind(chain: dict[str, Path], tmp_path: Path) -> None:
    kinds = {"recording": "recording", "dataset.parquet": "dataset", "model": "model", "report": "report"}
    for key, kind in kinds.items():
        assert _io.kind_of(chain[key]) == kind and _io.is_complete(chain[key], kind)
        for other in set(_io.KINDS) - {kind}:
            assert not _io.is_complete(chain[key], other)
    marker = json.loads((chain["report"] / _io.REPORT_MARKER).read_text())
    assert "metrics.json" in marker["files"] and "report.html" in marker["files"]
    assert _io.kind_of(tmp_path / "none") == "missing" and _io.kind_of(tmp_path) == "empty"
    (tmp_path / "x.txt").write_text("x")
    assert _io.kind_of(tmp_path / "x.txt") == "other" and _io.kind_of(tmp_path) == "other"
    # paths recorded while the report was written under its temporary name name the report itself
    text = (chain["report"] / "metrics.json").read_text() + (chain["report"] / "report.html").read_text()
    assert ".tmp" not in text.replace(".tmp_", "")


def test_evaluate_trains_the_variants_unless_told_not_to(chain: dict[str, Path], tmp_path: Path) -> None:
    trained = json.loads((chain["report"] / "metrics.json").read_text())["variants"]
    assert {v["source"] for v in trained.values()} == {"trained"}
    assert (chain["report"] / "variants").is_dir()
    out = tmp_path / "report"
    _ok(
        "evaluate", str(chain["model"]), str(chain["dataset.parquet"]), "-o", str(out), *EVAL, "--no-variants"
    )
    skipped = json.loads((out / "metrics.json").read_text())["variants"]
    assert set(skipped) == set(trained)
    assert all(v == {"source": None, "error": "variants not trained"} for v in skipped.values())
    assert not (out / "variants").exists()


def test_commands_refuse_another_kind_of_output(chain: dict[str, Path], capsys) -> None:
    model_json = chain["model"] / "model.json"
    before = model_json.read_bytes()
    cases = [
        ("prepare", str(chain["recording"]), "-o", str(model_json)),  # the case of the report
        ("simulate", "-o", str(chain["model"]), *SIM),  # a recording into a model folder
        ("train", str(chain["dataset.parquet"]), "-o", str(chain["recording"]), *TRAIN),
        ("evaluate", str(chain["model"]), str(chain["dataset.parquet"]), "-o", str(chain["model"]), *EVAL),
        ("prepare", str(chain["recording"]), "-o", str(chain["report"])),
    ]
    errors = []
    for args in cases:
        for extra in ((), ("--overwrite",)):  # --overwrite replaces only the command's own kind
            code = cli.main([*args, *extra, "-q"])
            line = capsys.readouterr().err.strip()
            assert code == 2, (args, line)
            assert line.startswith("bodyschema: error: ") and "\n" not in line, line
            assert "holds a" in line and "not replaced" in line, line
            errors.append(line)
    assert model_json.read_bytes() == before and _io.is_complete(chain["model"], "model")
    assert not (chain["model"] / "manifest.json").exists()
    assert "file (" in errors[0] and f"bodyschema model in {chain['model']}" in errors[0]  # what is there
    assert "holds a bodyschema model folder" in errors[2]
    assert "holds a bodyschema recording folder" in errors[4]


def test_own_kind_needs_overwrite_and_is_replaced_whole(chain: dict[str, Path], tmp_path: Path) -> None:
    data = tmp_path / "d.parquet"
    _ok("prepare", str(chain["recording"]), "-o", str(data), *PREP)
    before = data.read_bytes()
    res = _run("prepare", str(chain["recording"]), "-o", str(data), "--every", "2")
    assert res.returncode == 2 and "--overwrite" in res.stderr and data.read_bytes() == before
    # a failing replacement keeps the old output whole
    bad = tmp_path / "bad"
    (bad / "skin_events").mkdir(parents=True)
    res = _run("prepare", str(bad), "-o", str(data), "--overwrite")
    assert res.returncode == 2 and data.read_bytes() == before
    _ok("prepare", str(chain["recording"]), "-o", str(data), "--every", "2", "--overwrite")
    assert dataset.load(data).attrs["bodyschema"]["every"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "d.parquet"]  # no temporaries left


def test_stale_temporaries_are_cleaned_and_a_set_aside_output_comes_back(tmp_path: Path) -> None:
    target = tmp_path / "rec"
    dead = 2**22 + 12345  # above Linux's default pid_max: no such process
    (tmp_path / f".rec.{dead}.abc.tmp").mkdir()
    (tmp_path / f".rec.{dead}.abc.tmp" / "half").write_text("x")
    (tmp_path / f".rec.{os.getpid()}.mine.tmp").mkdir()  # this process's own: left alone
    (tmp_path / f".other.{dead}.tmp").write_text("not ours")
    (tmp_path / f".rec.{dead}.old").mkdir()  # a swap killed between its two renames
    (tmp_path / f".rec.{dead}.old" / "manifest.json").write_text('{"trajectories": []}')
    _io.clean_stale(target)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f".other.{dead}.tmp", f".rec.{os.getpid()}.mine.tmp", "rec"]
    assert _io.kind_of(target) == "recording"
    with _io.output_dir(target, "recording", overwrite=True) as tmp:
        (tmp / "manifest.json").write_text('{"trajectories": [1]}')
    assert json.loads((target / "manifest.json").read_text()) == {"trajectories": [1]}
    with pytest.raises(RuntimeError), _io.output_dir(target, "recording", overwrite=True) as tmp:
        (tmp / "manifest.json").write_text("half")
        raise RuntimeError("failed while writing")
    assert json.loads((target / "manifest.json").read_text()) == {"trajectories": [1]}
    with pytest.raises(_io.OutputError, match="--overwrite"):
        _io.check_output(target, "recording", overwrite=False)


# ------------------------------------------------------------------------------------------ kills


def _killed(args: list[str], at_s: float) -> bool:
    """Start ``bodyschema ARGS`` in its own session, SIGKILL it (and anything it started) after ``at_s``
    seconds unless it ended before; return whether it was killed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "bodyschema", *args, "-q"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        proc.wait(timeout=at_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    return proc.returncode == -signal.SIGKILL


def _snapshot(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def kill_round(kind: str, args: list[str], out: Path, at_s: float) -> bool:
    """Kill one run of a command that replaces a complete output ``out`` after ``at_s`` s; what is left
    must be the old output, byte for byte, or a whole new one (anything else fails). Returns whether the
    run was killed (else it ended first)."""
    before = _snapshot(out)
    killed = _killed([*args, "--overwrite"], at_s)
    assert _io.is_complete(out, kind), f"{out} is not a whole {kind} after a kill at {at_s:.2f} s"
    after = _snapshot(out)
    if after != before:  # a whole new output has every file
        assert set(after) >= {k for k in before if "variants" not in k}
    return killed


@pytest.mark.slow
@pytest.mark.parametrize("command", ["simulate", "prepare", "train", "evaluate"])
def test_sigkill_at_random_moments_leaves_no_trap(
    chain: dict[str, Path], tmp_path: Path, command: str
) -> None:
    kind = {"simulate": "recording", "prepare": "dataset", "train": "model", "evaluate": "report"}[command]
    src = {"simulate": "recording", "prepare": "dataset.parquet", "train": "model", "evaluate": "report"}[
        command
    ]
    out = tmp_path / src
    args = {
        "simulate": ["simulate", "-o", str(out), *SIM],
        "prepare": ["prepare", str(chain["recording"]), "-o", str(out), *PREP],
        "train": ["train", str(chain["dataset.parquet"]), "-o", str(out), *TRAIN],
        "evaluate": ["evaluate", str(chain["model"]), str(chain["dataset.parquet"]), "-o", str(out), *EVAL],
    }[command]
    shutil.copytree(chain[src], out) if chain[src].is_dir() else shutil.copy(chain[src], out)  # previous
    full = _SECONDS[command]  # how long a whole run took
    rng = np.random.default_rng(sum(map(ord, command)))
    killed = [kill_round(kind, args, out, float(rng.uniform(0.1, 1.0) * full)) for _ in range(2)]
    _ok(*args, "--overwrite")  # a rerun after the kills needs no clean-up
    assert _io.is_complete(out, kind)
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(f".{out.name}.")]  # none left
    # a first run killed before it completes leaves nothing that a later step accepts
    fresh = tmp_path / ("fresh" + out.suffix)
    killed.append(
        _killed([fresh.as_posix() if a == str(out) else a for a in args], float(rng.uniform(0.1, 0.9) * full))
    )
    assert not fresh.exists() or _io.is_complete(fresh, kind)
    assert any(killed), "no run was killed: every one ended before its kill time"

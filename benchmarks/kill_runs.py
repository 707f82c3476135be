"""Kill each command at random moments and count what it leaves (not part of ``make bench``: minutes).

For each of ``simulate``, ``prepare``, ``train`` and ``evaluate`` on a tiny run (2 trajectories, every
record, a 2-epoch ``fast`` model, no baselines or renders): N times, a run that replaces a complete
output with ``--overwrite`` is sent SIGKILL after a uniform random fraction (0-1) of a whole run's wall
time, and the output is classed as the previous one (byte for byte), a whole new one, missing, or
broken (there but not whole by :func:`bodyschema._io.is_complete`; then the next step's loader is tried:
a broken output that it accepts is the failure this counts). N more times, a first run (no previous
output) is killed the same way. Then a rerun must succeed without clean-up and leave no temporaries.

Usage: ``python benchmarks/kill_runs.py [N]`` (default 20); prints JSON.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bodyschema import _io, dataset, evaluate, model
from bodyschema.dataset import read_manifest
from bodyschema.errors import BodyschemaError

KINDS = {"simulate": "recording", "prepare": "dataset", "train": "model", "evaluate": "report"}
NAMES = {"simulate": "recording", "prepare": "data.parquet", "train": "model", "evaluate": "report"}


def _args(command: str, root: Path, out: Path) -> list[str]:
    return {
        "simulate": ["simulate", "-o", str(out), "--trajectories", "2", "--seed", "3", "--workers", "1"],
        "prepare": ["prepare", str(root / "recording"), "-o", str(out), "--every", "1"],
        "train": ["train", str(root / "data.parquet"), "-o", str(out), "--recipe", "fast", "--epochs", "2"],
        "evaluate": [
            "evaluate",
            str(root / "model"),
            str(root / "data.parquet"),
            "-o",
            str(out),
            "--no-baselines",
            "--no-render",
        ],
    }[command]


def _run(args: list[str], kill_after: float | None = None) -> tuple[int | None, float]:
    """Run ``bodyschema ARGS -q`` in its own session; SIGKILL the session after ``kill_after`` s."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "bodyschema", *args, "-q"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        code = proc.wait(timeout=kill_after)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        code = None
    return code, time.perf_counter() - t0


def _snapshot(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _accepted(kind: str, path: Path) -> bool:
    """Whether the next step's loader takes ``path`` without an error."""
    try:
        if kind == "recording":
            read_manifest(path)
            dataset.prepare(path, path.parent / ".probe.parquet", progress=False)
        elif kind == "dataset":
            dataset.load(path)
        elif kind == "model":
            model.load(path)
        else:
            evaluate.load_metrics(path / "metrics.json")
    except (BodyschemaError, OSError):
        return False
    finally:
        (path.parent / ".probe.parquet").unlink(missing_ok=True)
    return True


def _state(kind: str, out: Path, before: dict[str, bytes] | None) -> str:
    if not out.exists():
        return "missing"
    if not _io.is_complete(out, kind):
        return "broken_accepted" if _accepted(kind, out) else "broken_refused"
    if before is not None and _snapshot(out) == before:
        return "previous"
    return "new"


def run(n: int = 20) -> list[dict]:
    rng = np.random.default_rng(20)
    results = []
    with tempfile.TemporaryDirectory(prefix="kill_runs_") as tmp:
        root = Path(tmp)
        seconds = {}
        for command in KINDS:  # the chain each command reads from, and its full wall time
            code, seconds[command] = _run(_args(command, root, root / NAMES[command]))
            assert code == 0, f"{command} failed"
        for command, kind in KINDS.items():
            work = root / f"work_{command}"
            work.mkdir()
            out = work / NAMES[command]
            args = _args(command, root, out)
            counts: dict[str, int] = {}
            first: dict[str, int] = {}
            for _ in range(n):
                src = root / NAMES[command]
                shutil.copytree(src, out, dirs_exist_ok=True) if src.is_dir() else shutil.copy(src, out)
                before = _snapshot(out)
                _run([*args, "--overwrite"], float(rng.uniform(0, 1) * seconds[command]))
                s = _state(kind, out, before)
                counts[s] = counts.get(s, 0) + 1
            for i in range(n):
                fresh = work / f"fresh{i}{out.suffix}"
                _run(
                    [str(fresh) if a == str(out) else a for a in args],
                    float(rng.uniform(0, 1) * seconds[command]),
                )
                s = _state(kind, fresh, None)
                first[s] = first.get(s, 0) + 1
            code, _ = _run([*args, "--overwrite"])
            leftovers = [p.name for p in work.iterdir() if p.name.startswith(f".{out.name}.")]
            results.append(
                {
                    "name": f"SIGKILL {command} at random moments",
                    "kills_replacing": n,
                    "left_replacing": counts,
                    "kills_first_run": n,
                    "left_first_run": first,
                    "broken_accepted": counts.get("broken_accepted", 0) + first.get("broken_accepted", 0),
                    "rerun_ok": code == 0 and _io.is_complete(out, kind),
                    "leftover_temporaries_after_rerun": len(leftovers),
                    "full_run_s": round(seconds[command], 2),
                    "target": "0 broken outputs accepted; rerun works",
                    "meets_target": code == 0
                    and not leftovers
                    and counts.get("broken_accepted", 0) + first.get("broken_accepted", 0) == 0,
                }
            )
    return results


if __name__ == "__main__":
    print(json.dumps(run(int(sys.argv[1]) if len(sys.argv) > 1 else 20), indent=2))

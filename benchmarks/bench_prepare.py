"""Benchmark: ``dataset.prepare`` (and ``inspect``) of a synthetic recording of 1 h, or of H hours.

The recording is written with the package's own dump writers (YARP 3 float style) into a temporary
folder, one hour at a time (appended, so that writing 50 h needs the memory of one): two arm streams
at 50 Hz (180 000 lines per hour each, 16 values in deg, two stamps), a skin stream at 20 Hz (72 000
lines per hour, the simulator's rate; about half carry 1-4 contacts with 12-taxel hand patches, fake
taxels and other skin parts, as iCub_SIM writes them) and a manifest of 20 s trajectories. ``prepare``
then runs in a fresh subprocess, which reports its wall time and peak resident memory (``VmHWM``,
Linux); with ``--inspect``, so does ``inspect`` of the whole recording.

Targets: 1 h: <= 10 s and <= 1024 MB; 50 h (``--hours 50``): <= 600 s and <= 4096 MB for prepare and
for inspect. ``make bench`` runs the 1 h case; ``python benchmarks/bench_prepare.py --hours 50 --inspect``
the load test (about 9 GB of dumps on disk while it runs, removed after). Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bodyschema import body, yarp
from bodyschema._io import write_json
from bodyschema.yarp import Contact

DURATION_S = 3600.0
ARM_HZ = 50.0
SKIN_HZ = 20.0
TRAJECTORY_S = 20.0
TARGET_S = 10.0
TARGET_MB = 1024.0
#: Targets of the load test (``--hours 50``): prepare and inspect, each.
LOAD_HOURS = 50.0
LOAD_TARGET_S = 600.0
LOAD_TARGET_MB = 4096.0
CHUNK_S = 3600.0


def _append(src: Path, dst: Path) -> None:
    """Append ``src/data.log`` to ``dst/data.log`` and take ``src``'s info.log."""
    dst.mkdir(parents=True, exist_ok=True)
    with open(dst / "data.log", "ab") as out, open(src / "data.log", "rb") as fh:
        shutil.copyfileobj(fh, out, 1 << 20)
    shutil.copyfile(src / "info.log", dst / "info.log")


def _skin_events(rng: np.random.Generator, n: int, cid: int) -> list[tuple[Contact, ...]]:
    """``n`` skin lines: about half with 1-4 contacts (hand patches, fake taxels, torso, forearm)."""
    events: list[tuple[Contact, ...]] = []
    kinds = [
        (4, 6, 4, "hand"),
        (3, 6, 1, "fake"),
        (1, 2, 7, "torso"),
        (4, 4, 5, "forearm"),
        (3, 6, 1, "hand"),
    ]
    for _ in range(n):
        contacts = []
        k = int(rng.integers(1, 5)) if rng.random() < 0.5 else 0
        for _ in range(k):
            bp, link, sp, kind = kinds[int(rng.integers(len(kinds)))]
            if kind == "hand":
                f = int(rng.integers(0, 5))
                taxels = tuple(range(12 * f, 12 * f + 12))
            elif kind == "forearm":
                m = int(rng.integers(0, 30))
                taxels = tuple(12 * m + s for s in range(12) if s not in (6, 10))
            elif kind == "torso":
                taxels = tuple(int(x) for x in rng.integers(0, 400, 4))
            else:
                taxels = (body.FAKE_TAXEL,)
            v = rng.normal(0, 1, 15) * np.repeat([0.05, 100.0, 2.0, 0.05, 1.0], 3)
            contacts.append(
                Contact(
                    cid,
                    bp,
                    link,
                    sp,
                    tuple(v[0:3]),
                    tuple(v[3:6]),
                    tuple(v[6:9]),
                    tuple(v[9:12]),
                    tuple(v[12:15]),
                    taxels,
                    float(abs(rng.normal(200, 80))),
                )
            )
            cid += 1
        events.append(tuple(contacts))
    return events


def build_recording(folder: Path, duration_s: float = DURATION_S, seed: int = 0) -> dict[str, int]:
    """Write a synthetic recording of ``duration_s`` seconds into ``folder``, an hour at a time; return
    its line counts. Arm joints follow slow sines of 15 deg about the middle of their ranges."""
    rng = np.random.default_rng(seed)
    centre = np.concatenate([[(lo + hi) / 2 for lo, hi in body.ARM_LIMITS_DEG], np.full(9, 20.0)])
    arms = {
        name: (phase, rng.uniform(0.05, 0.3, 16))
        for name, phase in (("joints_leftArm", 0.0), ("joints_rightArm", 1.3))
    }
    n_arm, n_skin = int(duration_s * ARM_HZ), int(duration_s * SKIN_HZ)
    t_end = n_arm / ARM_HZ + 2e-3
    counts = {"joints_leftArm": n_arm, "joints_rightArm": n_arm, "skin_events": n_skin}
    cid = 0
    scratch = folder / ".chunk"
    for c0 in np.arange(0.0, duration_s, CHUNK_S):
        c1 = min(c0 + CHUNK_S, duration_s)
        for name, (phase, freq) in arms.items():
            i = np.arange(round(float(c0) * ARM_HZ), round(float(c1) * ARM_HZ))
            t = i / ARM_HZ + rng.uniform(0, 2e-3, len(i))
            values = centre + 15.0 * np.sin(np.outer(t, freq) + phase) + rng.normal(0, 0.01, (len(i), 16))
            events = [
                (0.0, yarp.DEFAULT_PORTS[name], "connected"),
                (t_end, yarp.DEFAULT_PORTS[name], "disconnected"),
            ]
            yarp.write_vector_dump(
                scratch / name, i, t, t + 5e-4, values, port=yarp.DEFAULT_PORTS[name], info_events=events
            )
            _append(scratch / name, folder / name)
        i = np.arange(round(float(c0) * SKIN_HZ), round(float(c1) * SKIN_HZ))
        t = i / SKIN_HZ + 0.011
        events = _skin_events(rng, len(i), cid)
        cid += sum(len(e) for e in events)
        port = yarp.DEFAULT_PORTS["skin_events"]
        yarp.write_skin_dump(
            scratch / "skin_events",
            i + 10_000,
            t,
            t + 3e-3,
            events,
            port=port,
            info_events=[(0.0, port, "connected"), (t_end, port, "disconnected")],
        )
        _append(scratch / "skin_events", folder / "skin_events")
    shutil.rmtree(scratch)
    starts = np.arange(0.0, duration_s, TRAJECTORY_S)
    write_json(
        folder / "manifest.json",
        {
            "seed": seed,
            "model": "synthetic",
            "trajectories": [
                {
                    "id": i,
                    "start": float(s),
                    "end": float(min(s + TRAJECTORY_S, duration_s) - 1e-3),
                    "touching_arm": "left" if i % 2 else "right",
                    "target_region": 17,
                    "touched_regions": [],
                }
                for i, s in enumerate(starts)
            ],
        },
    )
    return counts


# Peak memory is the child's VmHWM (the high-water mark of its own address space since exec): unlike
# ru_maxrss, it does not inherit the resident size of the process that forked it.
_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from bodyschema import dataset
t1 = time.perf_counter()
if sys.argv[1] == "prepare":
    meta = dataset.prepare(sys.argv[2], sys.argv[3], progress=False)
    extra = {"records": meta["records"], "skin_lines": meta["skin_lines"]}
else:
    out = dataset.inspect_path(sys.argv[2], progress=False)
    extra = {"ports": sorted(out["ports"])}
t2 = time.perf_counter()
with open("/proc/self/status") as fh:
    hwm_kb = next(int(ln.split()[1]) for ln in fh if ln.startswith("VmHWM:"))
print(json.dumps({"seconds": t2 - t1, "import_s": t1 - t0, "maxrss_kb": hwm_kb, **extra}))
"""


def _child(*args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _result(name: str, child: dict, target_s: float, target_mb: float, **extra: object) -> dict:
    peak_mb = child["maxrss_kb"] / 1024.0
    return {
        "name": name,
        "seconds": round(child["seconds"], 3),
        "peak_mb": round(peak_mb, 1),
        "target": f"<={target_s:g} s, <={target_mb:g} MB",
        "ratio_to_target_s": round(child["seconds"] / target_s, 3),
        "ratio_to_target_mb": round(peak_mb / target_mb, 3),
        "meets_target": child["seconds"] <= target_s and peak_mb <= target_mb,
        "import_s": round(child["import_s"], 3),
        **extra,
        **{k: v for k, v in child.items() if k not in ("seconds", "maxrss_kb", "import_s")},
    }


def run(hours: float = DURATION_S / 3600.0, inspect: bool = False) -> list[dict]:
    """Build the recording of ``hours`` h, time ``prepare`` (and ``inspect``) in a subprocess each, and
    report seconds and peak MB against the 1 h or the load-test targets."""
    load = hours > 1.0
    target_s, target_mb = (LOAD_TARGET_S, LOAD_TARGET_MB) if load else (TARGET_S, TARGET_MB)
    with tempfile.TemporaryDirectory(prefix="bench_prepare_") as tmp:
        rec = Path(tmp) / "recording"
        t0 = time.perf_counter()
        counts = build_recording(rec, hours * 3600.0)
        build_s = time.perf_counter() - t0
        size_mb = sum(p.stat().st_size for p in rec.rglob("*.log")) / 2**20
        info = {
            "hours": hours,
            "lines": counts,
            "recording_mb": round(size_mb, 1),
            "build_s": round(build_s, 1),
        }
        results = [
            _result(
                f"prepare {hours:g} h recording",
                _child("prepare", str(rec), str(Path(tmp) / "data.parquet")),
                target_s,
                target_mb,
                **info,
            )
        ]
        if inspect:
            results.append(
                _result(
                    f"inspect {hours:g} h recording", _child("inspect", str(rec)), target_s, target_mb, **info
                )
            )
    return results


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--hours", type=float, default=DURATION_S / 3600.0, help="recording length (h), default 1"
    )
    ap.add_argument("--inspect", action="store_true", help="also time inspect of the recording")
    a = ap.parse_args()
    print(json.dumps(run(a.hours, a.inspect), indent=2))

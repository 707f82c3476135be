"""Benchmark: ``dataset.prepare`` of a synthetic 1-hour recording.

The recording is written with the package's own dump writers (YARP 3 float style) into a temporary
folder: two arm streams at 50 Hz (180 000 lines each, 16 values in deg, two stamps), a skin stream at
20 Hz (72 000 lines; about half carry 1-4 contacts with 12-taxel hand patches, fake taxels and other skin
parts, as iCub_SIM writes them) and a manifest of 20 s trajectories. ``prepare`` then runs in a fresh
subprocess, which reports its wall time and peak resident memory (``VmHWM``, Linux).

Target: <= 10 s and <= 1024 MB. Run ``python benchmarks/bench_prepare.py`` (prints JSON) or via
``benchmarks/run.py``.
"""

from __future__ import annotations

import json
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


def build_recording(folder: Path, duration_s: float = DURATION_S, seed: int = 0) -> dict[str, int]:
    """Write a synthetic recording of ``duration_s`` seconds into ``folder``; return its line counts."""
    rng = np.random.default_rng(seed)
    counts: dict[str, int] = {}
    for name, phase in (("joints_leftArm", 0.0), ("joints_rightArm", 1.3)):
        n = int(duration_s * ARM_HZ)
        t = np.arange(n) / ARM_HZ + rng.uniform(0, 2e-3, n)
        freq = rng.uniform(0.05, 0.3, 16)
        values = 30.0 * np.sin(np.outer(t, freq) + phase) + rng.normal(0, 0.01, (n, 16))
        yarp.write_vector_dump(
            folder / name, np.arange(n), t, t + 5e-4, values, port=yarp.DEFAULT_PORTS[name]
        )
        counts[name] = n
    n = int(duration_s * SKIN_HZ)
    t = np.arange(n) / SKIN_HZ + 0.011
    events: list[tuple[Contact, ...]] = []
    cid = 0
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
    yarp.write_skin_dump(
        folder / "skin_events",
        np.arange(n) + 10_000,
        t,
        t + 3e-3,
        events,
        port=yarp.DEFAULT_PORTS["skin_events"],
    )
    counts["skin_events"] = n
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
meta = dataset.prepare(sys.argv[1], sys.argv[2], progress=False)
t2 = time.perf_counter()
with open("/proc/self/status") as fh:
    hwm_kb = next(int(ln.split()[1]) for ln in fh if ln.startswith("VmHWM:"))
print(json.dumps({"seconds": t2 - t1, "import_s": t1 - t0, "records": meta["records"], "maxrss_kb": hwm_kb}))
"""


def run() -> dict:
    """Build the 1-hour recording, time ``prepare`` in a subprocess and report seconds and peak MB."""
    with tempfile.TemporaryDirectory(prefix="bench_prepare_") as tmp:
        rec = Path(tmp) / "recording"
        t0 = time.perf_counter()
        counts = build_recording(rec)
        build_s = time.perf_counter() - t0
        size_mb = sum(p.stat().st_size for p in rec.rglob("*.log")) / 2**20
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, str(rec), str(Path(tmp) / "data.parquet")],
            check=True,
            capture_output=True,
            text=True,
        )
        child = json.loads(out.stdout.strip().splitlines()[-1])
    peak_mb = child["maxrss_kb"] / 1024.0
    return {
        "name": "prepare 1 h recording",
        "seconds": round(child["seconds"], 3),
        "peak_mb": round(peak_mb, 1),
        "target": "<=10 s, <=1024 MB",
        "ratio_to_target_s": round(child["seconds"] / TARGET_S, 3),
        "ratio_to_target_mb": round(peak_mb / TARGET_MB, 3),
        "meets_target": child["seconds"] <= TARGET_S and peak_mb <= TARGET_MB,
        "lines": counts,
        "recording_mb": round(size_mb, 1),
        "records": child["records"],
        "import_s": round(child["import_s"], 3),
        "build_s": round(build_s, 1),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))

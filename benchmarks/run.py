"""Run every benchmark (``benchmarks/bench_*.py``) and print their results.

Each benchmark module exposes ``run()`` returning one result dict or a list of them, and prints them
as JSON when run as a script. Every module runs in a process of its own, so that no benchmark's memory
or threads colour another's numbers. A result names
what it measured, the numbers, the target and, where there is one, the peer measured in the same run and
the ratio against it. Results are printed as a table and written to ``runs/bench.json``.

Usage: ``make bench`` or ``python benchmarks/run.py [NAME ...]`` (e.g. ``prepare sim model``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from bodyschema._io import json_safe, write_json

HERE = Path(__file__).resolve().parent


def _run_module(path: Path) -> list[dict]:
    """Run one benchmark script in its own process; its stdout is its result as JSON."""
    res = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"exit status {res.returncode}: {res.stderr.strip()[-2000:]}")
    out = json.loads(res.stdout)
    return out if isinstance(out, list) else [out]


def main(names: list[str]) -> int:
    files = sorted(HERE.glob("bench_*.py"))
    if names:
        files = [f for f in files if f.stem.removeprefix("bench_") in names]
    results: list[dict] = []
    failed = 0
    for path in files:
        print(f"== {path.stem}", flush=True)
        t0 = time.perf_counter()
        try:
            out = _run_module(path)
        except Exception as exc:  # a broken benchmark is reported, and the others still run
            failed += 1
            out = [{"name": path.stem, "error": f"{type(exc).__name__}: {exc}"}]
        for r in out:
            r.setdefault("benchmark", path.stem)
            results.append(r)
            print(json.dumps(r, default=str), flush=True)
        print(f"   ({time.perf_counter() - t0:.1f} s)", flush=True)
    out_path = Path("runs") / "bench.json"
    out_path.parent.mkdir(exist_ok=True)
    write_json(out_path, json_safe(results))  # temp file, then rename
    print(f"\nwrote {out_path}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

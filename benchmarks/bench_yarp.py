"""YARP itself against bodyschema: ``play`` into YARP's own ``yarpdatadumper``, and ``live``'s latency.

Needs the extra (``make yarp``); without it every record says so (``skipped``). Everything runs against a
private ``yarpserver`` on 127.0.0.1 (:class:`bodyschema.robot.LocalServer`) on this host.

Recording: ``sim.simulate`` of ``minutes`` of robot time (default 10.5, seed 3, taxel skin, 2 workers).

* ``play_dump_<speed>x`` (speeds 10 and 1): :func:`bodyschema.robot.redump` plays every stream into one
  ``yarpdatadumper`` each (``--txTime --rxTime``). Counted on both sides: the messages play wrote and the
  lines each dumper wrote; target 0 lost. ``prepare --stamp tx`` of the dumps (with the recording's
  ``manifest.json``, which holds the trajectories and is no stream) against the same of the original:
  every record, label and time equal (the simulator's tx is already what a YARP 3 envelope carries:
  15 significant digits, :func:`bodyschema.yarp.envelope_times`). The transport delay is each
  line's rx (the dumper's clock) minus the moment play began its write (this host's clock); play's lag
  is how late each write began against its schedule.
* ``live_latency``: a ``schema`` model (the recipe's network; trained for one epoch on the recording,
  since the latency depends on the network's size, not on how well it learnt), ``bodyschema live`` in
  its own process, and this process writing both arms' states at 100 Hz each (the recording's states,
  envelope = the write's time) and reading ``/bodyschema/prediction:o``. Reported: live's own latency
  (from the state's read to the prediction's write, its ``--report``), target median <= 2 ms and p99 <= 10
  ms; the end-to-end latency (this process's write to its read of the prediction, two transports and
  the 0.1 ms poll of this reader included); and the peer: ``ForwardModel.predict`` of one record in this
  process (median of 2,000 calls), the arithmetic live cannot avoid.

``run()`` returns the list of records; run as a script to print them as JSON
(``python benchmarks/bench_yarp.py [--minutes M]``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from bodyschema import dataset, model
from bodyschema import yarp as dumps
from bodyschema.sim import simulate

ENVELOPE_S = 1e-5
STREAMS = ("joints_leftArm", "joints_rightArm", "skin_events")


def _stats(x: np.ndarray) -> dict:
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)), "max": float(np.max(x))}


def _rx(folder: Path) -> np.ndarray:
    if folder.name == "skin_events":
        return dumps.read_skin_dump(folder).rx
    return dumps.read_vector_dump(folder).rx


def play_dump(rec: Path, root: Path, speed: float) -> dict:
    """One ``play_dump`` record (module docstring)."""
    from bodyschema.robot import redump

    out = root / f"dump_{speed:g}x"
    report = redump(rec, out, speed=speed)
    shutil.copy(rec / "manifest.json", out / "manifest.json")
    lines = {s: len((out / s / "data.log").read_text().splitlines()) for s in report.messages}
    original = {s: len((rec / s / "data.log").read_text().splitlines()) for s in report.messages}
    delay = np.concatenate([(_rx(out / s) - report.sent[s]) * 1e3 for s in report.messages])
    dataset.prepare(rec, root / f"a_{speed:g}.parquet", stamp="tx", progress=False)
    dataset.prepare(out, root / f"b_{speed:g}.parquet", stamp="tx", progress=False)
    a, b = dataset.load(root / f"a_{speed:g}.parquet"), dataset.load(root / f"b_{speed:g}.parquet")
    same = len(a) == len(b)
    if same:
        try:
            pd.testing.assert_frame_equal(a, b)
        except AssertionError:
            same = False
    dt = float(np.abs(a["time"].to_numpy() - b["time"].to_numpy()).max()) if len(a) == len(b) else None
    lost = {s: report.messages[s] - lines[s] for s in report.messages}
    return {
        "name": f"play_dump_{speed:g}x",
        "robot_s": report.robot_s,
        "wall_s": report.wall_s,
        "messages_written": report.messages,
        "lines_dumped": lines,
        "lines_recorded": original,
        "lost": lost,
        "records": len(a),
        "records_and_labels_equal": same,
        "record_time_max_diff_s": dt,
        "transport_delay_ms": _stats(delay),
        "play_lag_ms": _stats(report.lag_ms),
        "target": "0 messages lost; every record and label equal",
        "ok": bool(same and not any(lost.values()) and sum(lines.values()) == sum(original.values())
                   and dt is not None and dt <= ENVELOPE_S),
    }  # fmt: skip


def live_latency(rec: Path, root: Path, srv, seconds: float = 30.0) -> dict:
    """The ``live_latency`` record (module docstring)."""
    import yarp

    from bodyschema.robot import prediction_fields

    data = root / "live.parquet"
    dataset.prepare(rec, data, progress=False)
    mdir = root / "schema"
    model.train(data, mdir, recipe="schema", epochs=1, progress=False, refit=False)
    fm = model.load(mdir)
    left = dumps.read_vector_dump(rec / "joints_leftArm").values
    right = dumps.read_vector_dump(rec / "joints_rightArm").values
    n = min(len(left), len(right))
    # the peer: one record through predict, in this process
    one = []
    for i in range(2000):
        k = i % (n - 1)
        q = np.concatenate([left[k, :7], right[k, :7]])[None]
        a = np.concatenate([left[k + 1, :7], right[k + 1, :7]])[None] - q
        t0 = time.perf_counter()
        fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:], workers=1)
        one.append((time.perf_counter() - t0) * 1e3)
    report_path = root / "live.json"
    args = ["--left", "/bench/left:o", "--right", "/bench/right:o", "--skin", "/bench/skin:o"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "bodyschema", "live", str(mdir), "-q", *args, "--report", str(report_path)],
        env=srv.env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    yarp.Network.init()
    ports = {k: yarp.BufferedPortBottle() for k in ("left", "right")}
    reader = yarp.BufferedPortBottle()
    e2e: list[float] = []
    written = 0
    try:
        for k, p in ports.items():
            p.open(f"/bench/{k}:o")
        reader.open("/bench/prediction:i")
        reader.setStrict()
        deadline = time.monotonic() + 60
        while not (all(p.getOutputCount() for p in ports.values()) and yarp.Network.exists(
                "/bodyschema/prediction:o", True)):  # fmt: skip
            if time.monotonic() > deadline:
                raise RuntimeError("live did not connect within 60 s")
            time.sleep(0.05)
        yarp.Network.connect("/bodyschema/prediction:o", "/bench/prediction:i")
        stamp = yarp.Stamp()
        period = 0.01
        start = time.perf_counter()
        k = 0
        while time.perf_counter() - start < seconds:
            due = start + k * period
            while time.perf_counter() < due:
                b = reader.read(False)
                if b is None:
                    time.sleep(0.0001)
                    continue
                reader.getEnvelope(stamp)
                e2e.append((yarp.now() - stamp.getTime()) * 1e3)
                prediction_fields(b)
            for arm, values in (("left", left), ("right", right)):
                b = ports[arm].prepare()
                b.clear()
                for v in values[k % n].tolist():
                    b.addFloat64(v)
                ports[arm].setEnvelope(yarp.Stamp(k, yarp.now()))
                ports[arm].write(True)
                written += 1
            k += 1
        time.sleep(0.5)
        while (b := reader.read(False)) is not None:
            reader.getEnvelope(stamp)
            e2e.append((yarp.now() - stamp.getTime()) * 1e3)
    finally:
        for p in (*ports.values(), reader):
            p.close()
        yarp.Network.fini()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(60)
    rep = json.loads(report_path.read_text())
    lat = rep["latency_ms"]
    return {
        "name": "live_latency",
        "input_hz_per_arm": 1 / period,
        "states_written": written,
        "predictions": rep["predictions"],
        "predictions_read": len(e2e),
        "live_latency_ms": lat,
        "end_to_end_ms": _stats(np.asarray(e2e)),
        "peer_predict_one_record_ms": _stats(np.asarray(one)),
        "live_median_vs_peer": lat["median"] / float(np.median(one)),
        "target": "live latency median <= 2 ms, p99 <= 10 ms",
        "ok": bool(lat["median"] <= 2.0 and lat["p99"] <= 10.0),
        "live_stderr_tail": err.strip().splitlines()[-1:] if err else [],
    }


def run(minutes: float = 10.5, parts: tuple[str, ...] = ("play", "live")) -> list[dict]:
    """The records of ``parts`` (``play``: both speeds; ``live``) on one recording of ``minutes``."""
    names = [
        n for p in parts for n in (("play_dump_10x", "play_dump_1x") if p == "play" else ("live_latency",))
    ]
    from bodyschema.robot import INSTALL_HINT, LocalServer, RobotError, yarp_module

    try:
        yarp_module()  # YARP quiet on stdout, where this benchmark's JSON goes
    except RobotError:
        return [{"name": n, "skipped": INSTALL_HINT} for n in names]

    out: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_yarp_") as tmp, LocalServer() as srv:
        root = Path(tmp)
        rec = root / "rec"
        simulate(rec, hours=minutes / 60, seed=3, workers=2, progress=False)
        jobs = [
            (f"play_dump_{s:g}x", lambda s=s: play_dump(rec, root, s)) for s in (10.0, 1.0) if "play" in parts
        ]
        if "live" in parts:
            jobs.append(("live_latency", lambda: live_latency(rec, root, srv)))
        for name, job in jobs:
            try:
                out.append(job())
            except Exception as exc:  # one broken part is reported; the others still run
                out.append({"name": name, "error": f"{type(exc).__name__}: {exc}"})
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.5)
    ap.add_argument("--parts", default="play,live", help="comma-separated: play, live")
    a = ap.parse_args()
    print(json.dumps(run(a.minutes, tuple(a.parts.split(","))), default=str))

"""YARP itself against bodyschema: ``play`` -> YARP's ``yarpdatadumper`` -> ``prepare``, and ``live`` on
the ports.

These tests need the extra (``make yarp``); without it the module is skipped with one line naming it.
Every test talks to a private ``yarpserver`` on 127.0.0.1 (:class:`bodyschema.robot.LocalServer`).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bodyschema.robot import INSTALL_HINT

os.environ.setdefault("YARP_QUIET", "1")  # as bodyschema.robot sets it: YARP's warnings, not its info
yarp = pytest.importorskip("yarp", reason=INSTALL_HINT)

from bodyschema import (  # noqa: E402
    dataset,
    model,
    robot,
)
from bodyschema import yarp as dumps  # noqa: E402
from bodyschema.robot import LocalServer, RobotError, play, prediction_fields  # noqa: E402

ARM_PORTS = {
    "joints_leftArm": "/icubSim/left_arm/state:o",
    "joints_rightArm": "/icubSim/right_arm/state:o",
    "skin_events": "/icubSim/skinManager/skin_events:o",
}
#: live against a batched offline predict (float32 sums in another order): deg, and touch probability.
LIVE_Q_DEG = 1e-4
LIVE_P = 1e-5
#: YARP 3 sends an envelope's time as text with 15 significant digits: 10 us at a Unix time (~1.4e9 s).
ENVELOPE_S = 1e-5


@pytest.fixture(scope="module")
def server():
    with LocalServer() as srv:
        yield srv


def _wait_for(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.05)


def _payloads(path: Path) -> list[str]:
    """Each data.log line's payload (everything after ``seq tx rx``)."""
    return [line.split(" ", 3)[3] if line.count(" ") >= 3 else "" for line in path.read_text().splitlines()]


def _same_dataset(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Every record and label equal; the record times (the skin events' tx) within the envelope's
    precision (a YARP 2 recording's microseconds, carried by YARP 3)."""
    assert len(a) == len(b)
    assert np.abs(a["time"].to_numpy() - b["time"].to_numpy()).max() <= ENVELOPE_S
    pd.testing.assert_frame_equal(a.drop(columns="time"), b.drop(columns="time"))


def _prepared(rec: Path, out: Path) -> pd.DataFrame:
    dataset.prepare(rec, out, stamp="tx", progress=False)
    return dataset.load(out)


@pytest.mark.parametrize("speed", [20.0])
def test_play_dump_prepare_equals_the_original(server, taxel_run, tmp_path, speed, measure):
    """play -> yarpdatadumper -> prepare gives the original's dataset, record for record; no message is
    lost; and YARP's dumper writes every payload byte for byte as bodyschema's writer does."""
    redump = tmp_path / "redump"
    report = robot.redump(taxel_run, redump, speed=speed)
    shutil.copy(taxel_run / "manifest.json", redump / "manifest.json")  # trajectories, not a stream
    for s in ("joints_leftArm", "joints_rightArm", "skin_events"):
        original = (taxel_run / s / "data.log").read_text().splitlines()
        dumped = (redump / s / "data.log").read_text().splitlines()
        assert report.messages[s] == len(original) == len(dumped), s
        # the envelopes come through: seq and tx as recorded (the simulator's tx is YARP 3's grid)
        for x, y in zip(original, dumped, strict=True):
            assert x.split(" ", 2)[:2] == y.split(" ", 2)[:2]
        assert _payloads(taxel_run / s / "data.log") == _payloads(redump / s / "data.log"), s
        info = dumps.read_info(redump / s)
        assert info.stamps == ("tx", "rx") and info.port == ARM_PORTS[s]
        rx = (
            dumps.read_vector_dump(redump / s).rx
            if s != "skin_events"
            else dumps.read_skin_dump(redump / s).rx
        )
        delay_ms = (rx - report.sent[s]) * 1e3
        assert np.all(delay_ms >= 0)  # one host's clock: no message arrives before its write began
        measure(
            f"play {speed:g}x -> yarpdatadumper, {s}: transport delay median / max (ms)",
            f"{np.median(delay_ms):.2f} / {delay_ms.max():.2f}",
        )
    a = _prepared(taxel_run, tmp_path / "a.parquet")
    b = _prepared(redump, tmp_path / "b.parquet")
    pd.testing.assert_frame_equal(a, b)
    assert len(a) > 100 and a[list(a.columns[a.columns.str.startswith("touch_")])].to_numpy().any()


def test_real_recording_through_yarp(server, real_recording, tmp_path):
    """The 2015 iCub_SIM recording (YARP 2 floats, torso stream, real skinManager events) through play and
    YARP's own dumper: every message arrives, every value reads back the same and the dataset is equal."""
    redump = tmp_path / "redump"
    report = robot.redump(real_recording, redump, speed=10.0)
    for s in ("joints_leftArm", "joints_rightArm", "joints_torso", "skin_events"):
        assert report.messages[s] == len((redump / s / "data.log").read_text().splitlines()), s
    for s in ("joints_leftArm", "joints_rightArm", "joints_torso"):
        a, b = dumps.read_vector_dump(real_recording / s), dumps.read_vector_dump(redump / s)
        assert np.array_equal(a.values, b.values) and np.array_equal(a.seq, b.seq)
        assert np.abs(a.tx - b.tx).max() <= ENVELOPE_S
    a, b = dumps.read_skin_dump(real_recording / "skin_events"), dumps.read_skin_dump(redump / "skin_events")
    assert a.events == b.events and np.abs(a.tx - b.tx).max() <= ENVELOPE_S
    _same_dataset(
        _prepared(real_recording, tmp_path / "a.parquet"), _prepared(redump, tmp_path / "b.parquet")
    )


def test_arm_states_read_as_vectors(server, taxel_run):
    """An arm state on the wire is a yarp::sig::Vector: a Vector port reads it, 16 values as recorded."""
    yarp.Network.init()
    reader = yarp.BufferedPortVector()
    assert reader.open("/test/vector:i")
    reader.setStrict()
    result: dict[str, object] = {}
    player = threading.Thread(
        target=lambda: result.update(
            r=play(taxel_run, speed=10.0, streams=["joints_leftArm"], seconds=2.0, readers=1, wait_s=20)
        )
    )
    try:
        player.start()
        _wait_for(lambda: yarp.Network.exists("/icubSim/left_arm/state:o", True), 20, "play's port")
        assert yarp.Network.connect("/icubSim/left_arm/state:o", "/test/vector:i")
        got = []
        while len(got) < 5:
            v = reader.read(True)
            got.append([v[i] for i in range(v.size())])
        player.join(60)
    finally:
        reader.close()
        yarp.Network.fini()
    recorded = dumps.read_vector_dump(taxel_run / "joints_leftArm").values
    assert all(len(v) == 16 for v in got)
    assert np.array_equal(np.asarray(got), recorded[: len(got)])


def test_play_refuses_what_it_cannot_play(server, tmp_path, taxel_run):
    with pytest.raises(RobotError, match="not a recording folder"):
        play(tmp_path / "nothing")
    with pytest.raises(RobotError, match="positive factor"):
        play(taxel_run, speed=0)
    with pytest.raises(RobotError, match="has no stream"):
        play(taxel_run, streams=["joints_head"])
    with pytest.raises(RobotError, match="fewer than 1 reader"):
        play(taxel_run, streams=["skin_events"], readers=1, wait_s=0.2)


@pytest.mark.parametrize("conf", ["none", "dead"])
def test_no_name_server_is_one_clear_error(tmp_path, taxel_run, conf):
    """No name server configured (YARP would go on with anonymous ports), or one that does not answer."""
    if conf == "dead":
        (tmp_path / "_dead.conf").write_text("127.0.0.1 1 yarp\n")  # nothing listens on port 1
    env = {**os.environ, "YARP_CONFIG_HOME": str(tmp_path), "YARP_NAMESPACE": f"/{conf}"}
    res = subprocess.run(
        [sys.executable, "-m", "bodyschema", "play", str(taxel_run), "--seconds", "1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert res.returncode == 2
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("bodyschema: error: no YARP name server") and f"/{conf}" in last, res.stderr


# ------------------------------------------------------------------------------------------------- live


@pytest.fixture(scope="module")
def small_model(taxel_run, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("live")
    data = root / "data.parquet"
    dataset.prepare(taxel_run, data, progress=False)
    out = root / "model"
    model.train(data, out, recipe="schema", epochs=2, progress=False, refit=False)
    return out


def _live(srv: LocalServer, model_dir: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "bodyschema", "live", str(model_dir), "-q", *args],
        env=srv.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop(proc: subprocess.Popen[str], timeout_s: float = 30.0) -> str:
    """Ctrl-C (SIGINT) to a running ``live``, and its stderr once it has ended; killed, and the test
    failed, if it has not ended within ``timeout_s``."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"live did not stop within {timeout_s:g} s of SIGINT: {err[-2000:]}")
    return err


def test_live_predicts_as_offline_predict(server, small_model, taxel_run, measure):
    """play -> live -> a reader: every prediction is the offline predict of its inputs, and its inputs
    are the recorded states."""
    fm = model.load(small_model)
    proc = _live(
        server,
        small_model,
        "--left",
        ARM_PORTS["joints_leftArm"],
        "--right",
        ARM_PORTS["joints_rightArm"],
        "--skin",
        ARM_PORTS["skin_events"],
        "--prefix",
        "/live1",
        "--duration",
        "60",
    )
    yarp.Network.init()
    reader = yarp.BufferedPortBottle()
    reader.setStrict()
    assert reader.open("/test/pred:i")
    got: list[dict] = []
    envelopes: list[tuple[int, float]] = []
    try:
        _wait_for(lambda: yarp.Network.exists("/live1/prediction:o", True), 30, "live's port")
        assert yarp.Network.connect("/live1/prediction:o", "/test/pred:i")
        report = play(taxel_run, speed=10.0, streams=list(ARM_PORTS), seconds=30.0, readers=1, wait_s=30)
        stamp = yarp.Stamp()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            b = reader.read(False)
            if b is None:
                time.sleep(0.01)
                continue
            reader.getEnvelope(stamp)
            envelopes.append((stamp.getCount(), stamp.getTime()))
            got.append(prediction_fields(b))
    finally:
        reader.close()
        yarp.Network.fini()
        err = _stop(proc)
    assert report.messages["joints_leftArm"] > 100
    assert len(got) > 100, err
    read = re.search(r"(\d+) predictions from \d+ left and \d+ right states, (\d+) skin events", err)
    assert read is not None and int(read[1]) == len(got) and int(read[2]) > 0, err
    q = np.stack([g["q"] for g in got])
    a = np.stack([g["action"] for g in got])
    live_q = np.stack([g["q_next"] for g in got])
    live_touch = np.stack([g["touch"] for g in got])
    # one record at a time, as live predicts: bit for bit
    for i in range(0, len(got), 25):
        one = fm.predict(q[i : i + 1, :7], q[i : i + 1, 7:], a[i : i + 1, :7], a[i : i + 1, 7:])
        assert np.array_equal(one.q_next[0], live_q[i]) and np.array_equal(one.touch[0], live_touch[i])
        assert got[i]["touched"].tolist() == (np.flatnonzero(one.touched[0]) + 1).tolist()
    # in one batch: the float32 sums run in another order (BLAS blocks), within the stated tolerance
    offline = fm.predict(q[:, :7], q[:, 7:], a[:, :7], a[:, 7:])
    np.testing.assert_allclose(live_q, offline.q_next, rtol=0, atol=LIVE_Q_DEG)
    np.testing.assert_allclose(live_touch, offline.touch, rtol=0, atol=LIVE_P)
    measure(
        "live against batched offline predict: max |q_next| (deg) / max |touch| difference",
        f"{np.abs(live_q - offline.q_next).max():.1e} / {np.abs(live_touch - offline.touch).max():.1e}",
    )
    # inputs: the triggering arm's state is a recorded one, with its recorded envelope
    rec = {s: dumps.read_vector_dump(taxel_run / s) for s in ("joints_leftArm", "joints_rightArm")}
    for g, (seq, t) in zip(got[:200], envelopes[:200], strict=False):
        d = rec["joints_leftArm" if g["arm"] == "left" else "joints_rightArm"]
        i = int(np.flatnonzero(d.seq == seq)[0])
        assert d.tx[i] == pytest.approx(t, abs=ENVELOPE_S)
        half = slice(0, 7) if g["arm"] == "left" else slice(7, 14)
        assert np.array_equal(g["q"][half], d.values[i, :7])


def test_live_survives_a_lost_port_and_a_malformed_bottle(server, small_model):
    """A source that goes and comes back is reported and reconnected; a bottle that is no arm state is
    counted and skipped."""
    proc = _live(
        server,
        small_model,
        "--left",
        "/test/left:o",
        "--right",
        "/test/right:o",
        "--skin",
        "/test/skin:o",
        "--prefix",
        "/live2",
    )
    yarp.Network.init()
    ports = {k: yarp.BufferedPortBottle() for k in ("left", "right")}
    try:
        for k, p in ports.items():
            assert p.open(f"/test/{k}:o")
        _wait_for(lambda: all(p.getOutputCount() == 1 for p in ports.values()), 20, "live to connect")

        def send(k: str, n: int, t0: float, bad: bool = False) -> None:
            for i in range(n):
                b = ports[k].prepare()
                b.clear()
                if bad:
                    b.addString("not a state")
                else:
                    for v in (-30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0, *([10.0] * 9)):
                        b.addFloat64(v + 0.01 * i)
                ports[k].setEnvelope(yarp.Stamp(i, t0 + 0.01 * i))
                ports[k].write(True)
                time.sleep(0.01)

        send("left", 50, 100.0)
        send("right", 50, 100.0)
        send("left", 1, 101.0, bad=True)
        ports["left"].close()
        time.sleep(1.5)
        ports["left"] = yarp.BufferedPortBottle()
        assert ports["left"].open("/test/left:o")
        _wait_for(lambda: ports["left"].getOutputCount() == 1, 10, "live to reconnect")
        send("left", 50, 101.0)
        time.sleep(0.3)
    finally:
        for p in ports.values():
            p.close()
        yarp.Network.fini()
    err = _stop(proc)
    assert proc.returncode == 0, err
    assert "lost /test/left:o" in err and err.count("connected /test/left:o") == 2, err
    assert "1 malformed bottles skipped" in err, err
    assert "stopped by SIGINT" in err, err  # the signal sets a flag that the loop reads
    assert "no message on /test/skin:o" not in err  # never connected: reported as waiting, not stopped

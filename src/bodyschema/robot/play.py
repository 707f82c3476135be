"""``bodyschema play``: a recording's streams written to YARP ports with their own timing, as
``yarpdataplayer`` does.

Streams. The recording's dump folders that a robot streams: ``joints_leftArm``, ``joints_rightArm``,
``joints_torso`` (when present) and ``skin_events`` (:data:`STREAMS`). Each is written on the port its
``info.log`` names as the dumper's source (``/icubSim/left_arm/state:o`` ...), else on
:data:`bodyschema.yarp.DEFAULT_PORTS`'s name, unless ``ports`` names another.

Messages. An arm or torso state is a Bottle of float64 values: the wire form of a ``yarp::sig::Vector``
(YARP sends a Bottle of one type as a homogeneous list), so a Vector reader reads it. A skin event is a
``skinContactList`` Bottle, ``((id bodyPart link skinPart) (CoP) (F) (M) (geoCenter) (normal)
(taxels) pressure)`` per contact, with the ids and taxel ids int32 and the rest float64. Each message
carries its recorded envelope, ``Stamp(seq, tx)`` (the dump's one stamp where it has only one). The
values are the dump's doubles as :mod:`bodyschema.yarp` reads them.

Timing. Message ``i`` of any stream is written at wall time ``w_0 + (t_i - t_0) / speed``: ``t_i`` is
its sender stamp (tx, else the one stamp), ``t_0`` the first over all streams, ``w_0`` the wall time of
the start. The streams are merged by ``t_i`` (ties in stream order) and read block by block, so a long
recording plays in constant memory. Writes are strict (``BufferedPort.write(True)``): a message is
never replaced by the next one before it is sent. How far each write lags its schedule is reported.

Readers. With ``readers`` > 0, play first waits (up to ``wait_s``) until every port has that many
connections, so that a dumper or ``bodyschema live`` started beside it misses nothing.
"""

from __future__ import annotations

import heapq
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema import yarp as dumps
from bodyschema.robot.ports import Dumpers, RobotError, network

__all__ = ["STREAMS", "PlayReport", "play", "redump", "streams_of"]

#: The dump folders a robot streams, in the order their messages go out at equal stamps.
STREAMS = ("joints_leftArm", "joints_rightArm", "joints_torso", "skin_events")
#: Seconds the dumpers are given after the last message before they are stopped.
DRAIN_S = 0.5


@dataclass
class PlayReport:
    """What :func:`play` wrote: per stream its port and number of ``messages``, the wall time (s, Unix)
    at which each write began in ``sent`` (for transport delays), and ``lag_ms`` (how late each write
    began against its schedule, ms); ``wall_s`` the whole play, ``speed`` its factor."""

    ports: dict[str, str]
    messages: dict[str, int]
    sent: dict[str, np.ndarray]
    lag_ms: np.ndarray
    wall_s: float
    speed: float
    robot_s: float = 0.0
    stamps: dict[str, str] = field(default_factory=dict)

    def summary(self) -> list[str]:
        """Lines for the terminal: messages per port, the robot time played, the lag behind schedule."""
        lines = [
            f"{name}: {self.messages[name]} messages on {port} ({self.stamps.get(name, 'tx')} stamps)"
            for name, port in self.ports.items()
        ]
        lag = self.lag_ms
        lines.append(
            f"played {self.robot_s:.1f} s of robot time in {self.wall_s:.1f} s (speed {self.speed:g}x); "
            + (
                f"behind schedule: median {np.median(lag):.2f} ms, p99 {np.percentile(lag, 99):.2f} ms, "
                f"max {lag.max():.2f} ms"
                if len(lag)
                else "no message"
            )
        )
        return lines


def streams_of(recording: str | os.PathLike[str]) -> dict[str, Path]:
    """The stream folders of a recording (those of :data:`STREAMS` that hold a ``data.log``)."""
    rec = Path(recording)
    if not rec.is_dir():
        raise RobotError(f"{rec}: not a recording folder (expected folders {', '.join(STREAMS)})")
    found = {name: rec / name for name in STREAMS if (rec / name / "data.log").is_file()}
    if not found:
        raise RobotError(f"{rec}: no stream folder with a data.log (expected some of {', '.join(STREAMS)})")
    return found


def _selected(recording: str | os.PathLike[str], streams: list[str] | None) -> dict[str, Path]:
    """The stream folders of ``recording`` that ``streams`` names (None: all), or :class:`RobotError`
    naming a stream it does not have."""
    folders = streams_of(recording)
    if streams is None:
        return folders
    missing = sorted(set(streams) - set(folders))
    if missing:
        raise RobotError(f"{recording} has no stream {missing}: it has {list(folders)}")
    return {s: f for s, f in folders.items() if s in streams}


def _sender_time(d: dumps.VectorDump | dumps.SkinDump) -> tuple[np.ndarray, str]:
    return (d.tx, "tx") if d.tx is not None else (d.time(), d.stamps[0])


def _vector_messages(folder: Path) -> Iterator[tuple[float, int, tuple[float, ...]]]:
    for d in dumps.iter_vector_dump(folder):
        t, _ = _sender_time(d)
        yield from zip(t.tolist(), d.seq.tolist(), (tuple(r) for r in d.values.tolist()), strict=True)


def _skin_messages(folder: Path) -> Iterator[tuple[float, int, str]]:
    for d in dumps.iter_skin_dump(folder):
        t, _ = _sender_time(d)
        text = dumps.skin_lines(d.seq, None, t, d.events, float_style="yarp3", folder=folder).text
        payloads = [line.split(" ", 2)[2] for line in text.split("\n")[:-1]]
        yield from zip(t.tolist(), d.seq.tolist(), payloads, strict=True)


def _stamp_name(folder: Path) -> str:
    info = dumps.read_info(folder) if (folder / "info.log").is_file() else None
    if info is not None and info.stamps:
        return "tx" if "tx" in info.stamps else info.stamps[0]
    return "tx"


def _port_name(name: str, folder: Path) -> str:
    if (folder / "info.log").is_file():
        info = dumps.read_info(folder)
        if info.port:
            return info.port
    return dumps.DEFAULT_PORTS[name]


def play(
    recording: str | os.PathLike[str],
    *,
    speed: float = 1.0,
    ports: dict[str, str] | None = None,
    streams: list[str] | None = None,
    seconds: float | None = None,
    readers: int = 0,
    wait_s: float = 30.0,
    say: Callable[[str], None] | None = None,
) -> PlayReport:
    """Write ``recording``'s streams to YARP ports at ``speed`` times their recorded rate (see the module
    docstring); ``ports`` maps a stream folder to a port name; ``streams`` picks some of the stream
    folders (default: all); ``seconds`` plays the first seconds of robot time only (default: all).
    Needs YARP's name server."""
    if not (speed > 0 and np.isfinite(speed)):
        raise RobotError(f"speed={speed}: expected a positive factor (1 = the recorded rate)")
    folders = _selected(recording, streams)
    ports = dict(ports or {})
    unknown = sorted(set(ports) - set(folders))
    if unknown:
        raise RobotError(f"--port names {unknown}, which {recording} does not have: it has {list(folders)}")
    names = {s: ports.get(s) or _port_name(s, f) for s, f in folders.items()}
    stamps = {s: _stamp_name(f) for s, f in folders.items()}
    order = list(folders)
    with network() as yarp:
        opened: dict[str, Any] = {}
        try:
            for s in order:
                p = yarp.BufferedPortBottle()
                if not p.open(names[s]):
                    raise RobotError(f"cannot open port {names[s]} for {folders[s]}: is it in use?")
                opened[s] = p
            _wait_readers(opened, names, readers, wait_s, say)
            return _play(yarp, opened, folders, names, stamps, order, speed, seconds)
        finally:
            for p in opened.values():
                p.waitForWrite()
                p.close()


def redump(
    recording: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    speed: float = 1.0,
    streams: list[str] | None = None,
    seconds: float | None = None,
    wait_s: float = 30.0,
    say: Callable[[str], None] | None = None,
) -> PlayReport:
    """:func:`play` ``recording`` into YARP's own ``yarpdatadumper`` (:class:`~.ports.Dumpers`, one per
    stream, ``--txTime --rxTime``), which writes ``out/<stream>/``: the recording as the robot's tools
    record it. ``out`` must not exist yet. Needs YARP's name server."""
    out = Path(out)
    if out.exists():
        raise RobotError(f"{out} exists; expected a new folder for the dumps")
    names = {s: _port_name(s, f) for s, f in _selected(recording, streams).items()}
    result: dict[str, Any] = {}

    def run() -> None:
        try:
            result["report"] = play(
                recording,
                speed=speed,
                streams=list(names),
                seconds=seconds,
                readers=1,
                wait_s=wait_s,
                say=say,
            )
        except BaseException as exc:  # raised again in the caller's thread
            result["error"] = exc

    with Dumpers(out, names) as dumpers:
        player = threading.Thread(target=run, name="bodyschema-play")
        player.start()
        try:
            dumpers.connect(wait_s)
        finally:
            player.join()
        if "error" in result:
            raise result["error"]
        time.sleep(DRAIN_S)  # the dumpers write what they received
    return result["report"]


def _wait_readers(
    opened: dict[str, Any],
    names: dict[str, str],
    readers: int,
    wait_s: float,
    say: Callable[[str], None] | None,
) -> None:
    if readers <= 0:
        return
    if say:
        say(f"waiting up to {wait_s:g} s for {readers} reader(s) on each of {', '.join(names.values())}")
    deadline = time.monotonic() + wait_s
    while True:
        short = [names[s] for s, p in opened.items() if p.getOutputCount() < readers]
        if not short:
            return
        if time.monotonic() > deadline:
            raise RobotError(f"after {wait_s:g} s these ports have fewer than {readers} reader(s): {short}")
        time.sleep(0.02)


def _play(
    yarp: Any,
    opened: dict[str, Any],
    folders: dict[str, Path],
    names: dict[str, str],
    stamps: dict[str, str],
    order: list[str],
    speed: float,
    seconds: float | None,
) -> PlayReport:
    def tagged(k: int, s: str) -> Iterator[tuple[float, int, int, Any]]:
        gen = _skin_messages(folders[s]) if s == "skin_events" else _vector_messages(folders[s])
        for t, seq, payload in gen:
            yield t, k, seq, payload

    merged = heapq.merge(*(tagged(k, s) for k, s in enumerate(order)), key=lambda m: (m[0], m[1]))
    counts = dict.fromkeys(order, 0)
    sent: dict[str, list[float]] = {s: [] for s in order}
    lag: list[float] = []
    t0 = w0 = None
    t_last = 0.0
    for t, k, seq, payload in merged:
        s = order[k]
        if t0 is None:
            t0, w0 = t, time.perf_counter()
        if seconds is not None and t - t0 > seconds:
            break
        due = w0 + (t - t0) / speed
        ahead = due - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
        port = opened[s]
        b = port.prepare()
        b.clear()
        if isinstance(payload, str):
            b.fromString(payload)
        else:
            for v in payload:
                b.addFloat64(v)
        port.setEnvelope(yarp.Stamp(int(seq), float(t)))
        sent[s].append(time.time())
        lag.append(max(0.0, (time.perf_counter() - due) * 1e3))
        port.write(True)
        counts[s] += 1
        t_last = t
    wall = 0.0 if w0 is None else time.perf_counter() - w0
    return PlayReport(
        ports={s: names[s] for s in order},
        messages=counts,
        sent={s: np.asarray(v) for s, v in sent.items()},
        lag_ms=np.asarray(lag),
        wall_s=wall,
        speed=speed,
        robot_s=0.0 if t0 is None else t_last - t0,
        stamps=stamps,
    )

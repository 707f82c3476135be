"""``bodyschema live MODEL``: the forward model on the robot's ports.

Inputs. Both arms' state ports (default ``/icub/left_arm/state:o`` and ``/icub/right_arm/state:o``:
Vectors whose first 7 values are the arm's joints in deg, :data:`bodyschema.body.JOINT_NAMES` order)
and the skin's (``/skinManager/skin_events:o``: a ``skinContactList``). live opens its own input ports
(``PREFIX/left_arm:i``, ``PREFIX/right_arm:i``, ``PREFIX/skin:i``) and connects them from those, over
TCP. Every :data:`CHECK_S` it checks each connection: a source that has gone is reported and connected
again when it comes back; a stream that stops for :data:`STALL_S` is reported once.

The prediction. On every new arm state (either arm), once both arms have one:

* ``q_t``: the new state and the other arm's latest, deg (14 values, left arm first);
* ``a_t = q_t - q_{t-s}``: the action, the joint change over one record step ``s`` (the model's own,
  ``model.json``'s ``dataset.step_s``, else ``step_s``). ``q_{t-s}`` holds each arm's latest state at or
  before ``t - s`` by envelope time (the sender's clock; the arrival time when a message has none). The
  model was trained on ``a_t = q_{t+1} - q_t`` (eq. 4.1); live cannot see the next command, so it takes
  the last step's motion as the next one's;
* the model's :meth:`~bodyschema.model.ForwardModel.predict` on that one record: ``q_next`` (deg), the
  42 touch probabilities and the regions it decides touched (probability above their thresholds).

The output. ``PREFIX/prediction:o`` (default ``/bodyschema/prediction:o``) carries one Bottle per
prediction, with the envelope of the arm state that triggered it::

    (q_next v1 ... v14) (touch p1 ... p42) (touched r ...) (q v1 ... v14) (action v1 ... v14) (arm left)

floats as float64, region numbers (1..42, thesis Table B.1) as int32, ``arm`` the arm whose state
triggered it. The view shows each region's predicted probability beside the skin's touch, the rates and
the latency: from the state's read to the prediction's write, ms. A bottle that is no arm state (fewer
than 7 numbers) or no ``skinContactList`` is counted and skipped.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bodyschema import body
from bodyschema import yarp as dumps
from bodyschema.model import ForwardModel, load
from bodyschema.robot.ports import RobotError, network

__all__ = ["DEFAULT_INPUTS", "LiveReport", "live", "prediction_fields"]

#: The iCub's own port names.
DEFAULT_INPUTS = {
    "left": "/icub/left_arm/state:o",
    "right": "/icub/right_arm/state:o",
    "skin": "/skinManager/skin_events:o",
}
LOCAL_NAMES = {"left": "left_arm:i", "right": "right_arm:i", "skin": "skin:i"}
#: Seconds between checks of the input connections.
CHECK_S = 0.5
#: Seconds without a message after which a connected stream is reported as stopped.
STALL_S = 2.0
#: Seconds the loop sleeps when no port has a message.
IDLE_S = 0.0002
#: Seconds between redraws of the view.
VIEW_S = 0.5
#: States kept per arm to find the state one step back (a few seconds at 100 Hz).
HISTORY = 1024
ARM_JOINTS = len(body.ARM_JOINT_KINDS)


@dataclass
class LiveReport:
    """What :func:`live` did: ``predictions`` made, ``states`` and ``skin`` messages read, ``malformed``
    bottles skipped per input, ``waiting`` states with no state one step back yet, and ``latency_ms``
    (read to write) of each prediction."""

    predictions: int = 0
    states: dict[str, int] = field(default_factory=lambda: {"left": 0, "right": 0})
    skin: int = 0
    malformed: dict[str, int] = field(default_factory=lambda: {"left": 0, "right": 0, "skin": 0})
    waiting: int = 0
    latency_ms: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """The report as JSON-ready values, with the latency's median, 99th percentile and maximum."""
        lat = np.asarray(self.latency_ms)
        stats = (
            {"median": float(np.median(lat)), "p99": float(np.percentile(lat, 99)), "max": float(lat.max())}
            if len(lat)
            else None
        )
        return {
            "predictions": self.predictions,
            "states": self.states,
            "skin": self.skin,
            "malformed": self.malformed,
            "waiting": self.waiting,
            "latency_ms": stats,
            "events": self.events,
        }

    def summary(self) -> str:
        lat = np.asarray(self.latency_ms)
        tail = (
            f"latency median {np.median(lat):.3f} ms, p99 {np.percentile(lat, 99):.3f} ms"
            if len(lat)
            else "no latency"
        )
        bad = sum(self.malformed.values())
        return (
            f"{self.predictions} predictions from {self.states['left']} left and {self.states['right']} "
            f"right states, {self.skin} skin events; {tail}; {bad} malformed bottles skipped"
        )


def prediction_fields(bottle: Any) -> dict[str, Any]:
    """The prediction bottle's fields (``q_next``, ``touch``, ``q``, ``action``: float64 arrays;
    ``touched``: int array of region numbers; ``arm``: str), read by a consumer of the port."""
    out: dict[str, Any] = {}
    for i in range(bottle.size()):
        lst = bottle.get(i).asList()
        key = lst.get(0).asString()
        if key == "arm":
            out[key] = lst.get(1).asString()
        elif key == "touched":
            out[key] = np.array([lst.get(j).asInt32() for j in range(1, lst.size())], dtype=np.int64)
        else:
            out[key] = np.array([lst.get(j).asFloat64() for j in range(1, lst.size())], dtype=np.float64)
    return out


class _Arm:
    """One arm's recent states: envelope times (s) and joints (deg)."""

    def __init__(self) -> None:
        self.t: deque[float] = deque(maxlen=HISTORY)
        self.q: deque[np.ndarray] = deque(maxlen=HISTORY)

    def add(self, t: float, q: np.ndarray) -> None:
        if self.t and t < self.t[-1]:  # a sender restarted (or a replay began again): start afresh
            self.t.clear()
            self.q.clear()
        self.t.append(t)
        self.q.append(q)

    def at(self, t: float) -> np.ndarray | None:
        """The latest state at or before ``t``, or None when every state is later."""
        if not self.t or self.t[0] > t:
            return None
        for i in range(len(self.t) - 1, -1, -1):  # from the newest: a step back is a few states back
            if self.t[i] <= t:
                return self.q[i]
        return None  # pragma: no cover - the first state is at or before t


def _arm_state(b: Any) -> np.ndarray | None:
    if b.size() < ARM_JOINTS:
        return None
    out = np.empty(ARM_JOINTS)
    for i in range(ARM_JOINTS):
        v = b.get(i)
        if not (v.isFloat64() or v.isInt32()):
            return None
        out[i] = v.asFloat64()
    return out if np.isfinite(out).all() else None


def _touched_regions(b: Any) -> set[int] | None:
    try:
        contacts = dumps.parse_skin_payload(b.toString())
    except dumps.YarpError:
        return None
    regions: set[int] = set()
    for c in contacts:
        if c.taxels:
            r = body.region_numbers(c.skin_part, np.asarray(c.taxels))
            regions.update(int(x) for x in r[r > 0])
    return regions


def _step_of(model: ForwardModel, step_s: float | None, path: Path) -> float:
    if step_s is not None:
        if not step_s > 0:
            raise RobotError(f"--step {step_s}: expected a positive record step in s")
        return float(step_s)
    got = (model.config or {}).get("dataset", {}).get("step_s")
    if got is None:
        raise RobotError(
            f"model {path} does not record its dataset's record step (trained by an older bodyschema); "
            "give it with --step S (s)"
        )
    return float(got)


class _View:
    """The terminal view: regions with a predicted or felt touch, the rates and the latency."""

    def __init__(self, out: TextIO, model: ForwardModel) -> None:
        self.out, self.model = out, model
        self.tty = out.isatty()
        self.last = time.perf_counter()
        self.counts = (0, 0)

    def draw(self, rep: LiveReport, touch: np.ndarray | None, felt: set[int], inputs: dict[str, str]) -> None:
        now = time.perf_counter()
        if now - self.last < (VIEW_S if self.tty else 5.0):
            return
        states = sum(rep.states.values())
        rate_s = (states - self.counts[0]) / (now - self.last)
        rate_p = (rep.predictions - self.counts[1]) / (now - self.last)
        self.last, self.counts = now, (states, rep.predictions)
        lat = np.asarray(rep.latency_ms[-1000:])
        lat_text = f"{np.median(lat):.2f} / {np.percentile(lat, 99):.2f} ms" if len(lat) else "-"
        lines = [
            f"bodyschema live: {rate_s:.0f} states/s, {rate_p:.0f} predictions/s, latency median / p99 "
            f"{lat_text}, malformed {sum(rep.malformed.values())}"
        ]
        if self.tty:
            lines.append(f"inputs: {', '.join(inputs.values())}")
            lines.append(f"{'region':<26} {'predicted':>9}  touched  felt")
            shown = set(felt)
            if touch is not None:
                shown |= {int(r) + 1 for r in np.flatnonzero(touch > 0.05)}
            thr = self.model.thresholds
            for r in sorted(shown):
                p = float(touch[r - 1]) if touch is not None else float("nan")
                dec = "yes" if touch is not None and p > thr[r - 1] else ""
                lines.append(
                    f"{body.REGION_NAMES[r - 1]:<26} {p:>9.3f}  {dec:<7}  {'yes' if r in felt else ''}"
                )
            lines.extend(rep.events[-3:])  # the latest connection events, which the redraw would hide
            self.out.write("\x1b[H\x1b[J" + "\n".join(lines) + "\n")
        else:
            self.out.write(lines[0] + "\n")
        self.out.flush()


def _write_prediction(port: Any, envelope: Any, pred: Any, q: np.ndarray, a: np.ndarray, arm: str) -> None:
    """One prediction bottle (module docstring): its lists in their order, then ``(arm NAME)``."""
    b = port.prepare()
    b.clear()
    fields = (
        ("q_next", pred.q_next[0], "addFloat64"),
        ("touch", pred.touch[0], "addFloat64"),
        ("touched", np.flatnonzero(pred.touched[0]) + 1, "addInt32"),
        ("q", q, "addFloat64"),
        ("action", a, "addFloat64"),
    )
    for key, values, add in fields:
        lst = b.addList()
        lst.addString(key)
        put = getattr(lst, add)
        for v in values.tolist():
            put(v)
    lst = b.addList()
    lst.addString("arm")
    lst.addString(arm)
    port.setEnvelope(envelope)
    port.write(True)


def live(
    model_path: str | os.PathLike[str],
    *,
    inputs: dict[str, str] | None = None,
    prefix: str = "/bodyschema",
    step_s: float | None = None,
    duration_s: float | None = None,
    max_predictions: int | None = None,
    view: TextIO | None = sys.stdout,
    say: Callable[[str], None] | None = None,
) -> LiveReport:
    """Run the model on the ports (module docstring) until ``duration_s`` has passed, ``max_predictions``
    are made, or Ctrl-C (SIGINT) or SIGTERM; ``view`` None shows nothing. Needs YARP's name server.

    In the main thread the two signals only set a flag that the loop reads between messages (and are
    given back their handlers after), so that a stop never lands inside a YARP call."""
    path = Path(model_path)
    model = load(path)
    step = _step_of(model, step_s, path)
    src = {**DEFAULT_INPUTS, **(inputs or {})}
    rep = LiveReport()

    def note(msg: str) -> None:
        rep.events.append(msg)
        if say:
            say(msg)

    with network() as yarp:
        ports: dict[str, Any] = {}
        try:
            for k, local in LOCAL_NAMES.items():
                ports[k] = yarp.BufferedPortBottle()
                ports[k].setStrict()
                if not ports[k].open(f"{prefix}/{local}"):
                    raise RobotError(f"cannot open port {prefix}/{local}: is another live running?")
            out = yarp.BufferedPortBottle()
            ports["out"] = out
            if not out.open(f"{prefix}/prediction:o"):
                raise RobotError(f"cannot open port {prefix}/prediction:o: is another live running?")
            with _stop_signals() as stop:
                limits = (duration_s, max_predictions)
                _loop(yarp, model, ports, src, prefix, step, rep, *limits, view, note, stop)
        except KeyboardInterrupt:
            note("interrupted")
        finally:
            for p in ports.values():
                p.interrupt()
                p.close()
    return rep


@contextlib.contextmanager
def _stop_signals() -> Iterator[list[str]]:
    """A list that SIGINT and SIGTERM append their names to, for the ``with`` block (in the main thread;
    elsewhere the list stays empty and Ctrl-C raises ``KeyboardInterrupt`` as usual)."""
    stop: list[str] = []
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signal.Signals(signum).name)

    before = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def _loop(
    yarp: Any,
    model: ForwardModel,
    ports: dict[str, Any],
    src: dict[str, str],
    prefix: str,
    step: float,
    rep: LiveReport,
    duration_s: float | None,
    max_predictions: int | None,
    view: TextIO | None,
    note: Callable[[str], None],
    stop: list[str],
) -> None:
    arms = {"left": _Arm(), "right": _Arm()}
    dst = {k: f"{prefix}/{v}" for k, v in LOCAL_NAMES.items()}
    connected = dict.fromkeys(src, False)
    last_msg = dict.fromkeys(src, time.monotonic())
    stalled = dict.fromkeys(src, False)
    felt: set[int] = set()
    touch: np.ndarray | None = None
    shown = _View(view, model) if view is not None else None
    envelope = yarp.Stamp()
    start = time.monotonic()
    next_check = start
    out = ports["out"]
    while True:
        if stop:
            note(f"stopped by {stop[0]}")
            return
        now = time.monotonic()
        if duration_s is not None and now - start >= duration_s:
            return
        if max_predictions is not None and rep.predictions >= max_predictions:
            return
        if now >= next_check:
            next_check = now + CHECK_S
            for k in src:
                _check(yarp, k, src[k], dst[k], connected, last_msg, stalled, now, note)
        busy = False
        b = ports["skin"].read(False)
        if b is not None:
            busy = True
            last_msg["skin"] = time.monotonic()
            regions = _touched_regions(b)
            if regions is None:
                rep.malformed["skin"] += 1
            else:
                rep.skin += 1
                felt = regions
        for arm in ("left", "right"):
            b = ports[arm].read(False)
            if b is None:
                continue
            t_read = time.perf_counter()
            busy = True
            last_msg[arm] = time.monotonic()
            q = _arm_state(b)
            if q is None:
                rep.malformed[arm] += 1
                continue
            rep.states[arm] += 1
            ports[arm].getEnvelope(envelope)
            t = envelope.getTime() if envelope.isValid() else yarp.now()
            arms[arm].add(t, q)
            now_q = [arms[a].q[-1] if arms[a].q else None for a in ("left", "right")]
            back = [arms[a].at(t - step) for a in ("left", "right")]
            if any(x is None for x in now_q + back):
                rep.waiting += 1
                continue
            qt = np.concatenate(now_q)
            at = qt - np.concatenate(back)
            pred = model.predict(qt[None, :7], qt[None, 7:], at[None, :7], at[None, 7:], workers=1)
            _write_prediction(out, envelope, pred, qt, at, arm)
            rep.latency_ms.append((time.perf_counter() - t_read) * 1e3)
            rep.predictions += 1
            touch = pred.touch[0]
        if shown is not None:
            shown.draw(rep, touch, felt, src)
        if not busy:
            time.sleep(IDLE_S)


def _check(
    yarp: Any,
    k: str,
    src: str,
    dst: str,
    connected: dict[str, bool],
    last_msg: dict[str, float],
    stalled: dict[str, bool],
    now: float,
    note: Callable[[str], None],
) -> None:
    """Connect ``src`` to ``dst`` when it (re)appears; report a lost source or a stopped stream once."""
    is_on = bool(yarp.Network.isConnected(src, dst))
    if not is_on:
        if connected[k]:
            note(f"lost {src}; waiting for it to come back")
            connected[k] = False
        if yarp.Network.exists(src, True) and yarp.Network.connect(src, dst, "tcp", True):
            note(f"connected {src} -> {dst}")
            connected[k] = True
            last_msg[k] = now
            stalled[k] = False
        return
    connected[k] = True
    if now - last_msg[k] > STALL_S:
        if not stalled[k]:
            note(f"no message on {src} for {now - last_msg[k]:.1f} s")
            stalled[k] = True
    elif stalled[k]:
        note(f"{src} streams again")
        stalled[k] = False

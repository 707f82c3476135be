"""Run the double-touch simulator and record it as YARP dumps (the iCub_SIM dumper layout).

Output folder: ``joints_leftArm/``, ``joints_rightArm/`` (arm state: 7 arm joints + 9 hand joints, deg;
the hand joints are constant over a trajectory: the touching hand's pointing posture
:data:`.hand.POINTING_HAND_DEG`, the target hand's open :data:`.hand.DEFAULT_HAND_DEG`),
``skin_events/`` (``skinContactList``; a line for every sample, empty when nothing touches), with the
taxel skin also ``skin_truth/`` (the same lines' exact contacts, :data:`TRUTH_FOLDER`), each with
``data.log`` and ``info.log``, and ``manifest.json``.

Sampling (thesis §4.1): each arm's state every 10-30 ms (uniform, independently per arm), skin events
every 30-70 ms; every stream has its own ``seq`` (from 0) and tx/rx stamps (s): rx = tx + a latency of
0.2-3 ms, but never before the previous message's rx, as on one connection (:func:`receive_stamps`).
With YARP 3 floats (``float_style="yarp3"``) the tx column holds what a YARP 3 envelope carries, the
send time to 15 significant digits (:func:`bodyschema.yarp.envelope_times`: 10 us), as YARP's own
dumper writes it; with ``"yarp2"`` the microseconds, as YARP 2 kept them.
Time runs continuously across trajectories from ``EPOCH`` (s, the dump clock). Trajectory ``i`` uses
the RNG ``SeedSequence(seed, spawn_key=(i,))`` (the i-th child of ``SeedSequence(seed).spawn``), so a
run's output depends on the seed only, whatever the number of workers.

Memory: trajectories are run and written :data:`WRITE_BATCH` at a time (:class:`_Recorder`), the next
batch running while one is written, so a run of a hundred hours needs no more memory than one of an
hour.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing as mp
import multiprocessing.pool
import numbers
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema import body, yarp
from bodyschema._io import write_json
from bodyschema.sim import behaviour, hand, skin
from bodyschema.sim.body_error import BodyError
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import ARMS, DEFAULT_MODEL, get_model

#: Start of the dump clock (s since the Unix epoch): 2015-12-13 09:46:40 UTC.
EPOCH = 1450000000.0
#: Interval (s) between an arm's state samples, uniform.
ARM_DT = (0.010, 0.030)
#: Interval (s) between skin event samples, uniform.
SKIN_DT = (0.030, 0.070)
#: Latency rx - tx (s) of every sample, uniform.
LATENCY = (0.0002, 0.003)
#: Trajectories a worker process takes at a time.
CHUNKSIZE = 2
#: Trajectories run and then written to the dumps at a time (their samples are then dropped): a run's
#: memory stays that of one batch, whatever its length.
WRITE_BATCH = 64
#: Processes that write the two arm dumps, beside the skin dump written by the calling process, when the
#: trajectories run elsewhere (``simulate --ray``): as the ``workers`` pool does otherwise.
WRITE_PROCESSES = 2
#: Mean trajectory duration (s) of the behaviour, measured on 1,000 trajectories; ``simulate(hours=H)``
#: sizes its first batch by it (the run itself stops on the measured durations, not on this estimate).
MEAN_TRAJECTORY_S = 18.1
#: The ports the dumps name in their ``info.log``, per dump folder.
PORTS = {
    "joints_leftArm": "/icubSim/left_arm/state:o",
    "joints_rightArm": "/icubSim/right_arm/state:o",
    "skin_events": "/icubSim/skinManager/skin_events:o",
}
#: The ground-truth dump of a taxel-skin run (``skin_truth/``): at each skin sample, a contact per skin
#: part in contact with its exact point as CoP (:func:`.skin.feel_taxels`). No robot has this port; the
#: calibration's ``ideal`` measurement reads it.
TRUTH_FOLDER = "skin_truth"
TRUTH_PORT = "/bodyschema/sim/skin_truth:o"


@dataclass
class TrajectoryRecord:
    """One trajectory's samples, times relative to its start (s)."""

    index: int
    plan: behaviour.Plan
    arm_t: dict[str, np.ndarray]  # arm -> sample times (s)
    arm_q: dict[str, np.ndarray]  # arm -> (n, 16) arm states (deg)
    arm_lat: dict[str, np.ndarray]  # arm -> latencies rx - tx (s)
    skin_t: np.ndarray  # skin sample times (s)
    skin_lat: np.ndarray  # their latencies (s)
    skin: list[list[skin.SkinContact]]  # the contacts of each skin sample
    truth: list[list[skin.SkinContact]] | None  # the taxel skin's: every sample's exact contacts
    touched: list[int]  # regions touched during the hold, sorted


def _times(rng: np.random.Generator, dt: tuple[float, float], duration: float) -> np.ndarray:
    """Sample times (s) in [0, duration): a first offset uniform in [0, dt[1]), then intervals uniform
    in ``dt`` (s)."""
    n = int(duration / dt[0]) + 2
    t = rng.uniform(0.0, dt[1]) + np.concatenate([[0.0], np.cumsum(rng.uniform(*dt, size=n))])
    return t[t < duration]


def run_trajectory(
    index: int, seed: int, target: int, model: str = DEFAULT_MODEL, hands: str = hand.DEFAULT_HANDS,
    true_body: BodyError | None = None, skin_mode: str = "region",
) -> TrajectoryRecord:  # fmt: skip
    """Plan and sample trajectory ``index`` of a run with ``seed`` touching region ``target`` (with the
    ``hands`` geometry, :data:`.hand.HANDS`; on ``true_body``, a body that differs from the model,
    :mod:`.body_error`, whose joint angles are recorded as its encoders read them), its skin felt as
    ``skin_mode`` (:data:`.skin.SKINS`): whole regions (:func:`.skin.skin_contacts`) or single taxels
    (:func:`.skin.taxel_contacts`). The plan is the same whatever the skin: it aims at and accepts a touch
    by the regions' geometry (:mod:`.behaviour`), so the taxel skin feels the same movements."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    sm = get_model(model, hands, true_body)
    plan = behaviour.plan_trajectory(sm, target, rng)  # poses both hands (the touching one points)
    arm_t, arm_q, arm_lat = {}, {}, {}
    for a in ARMS:
        t = _times(rng, ARM_DT, plan.duration)
        q = plan.joints(a, t)
        arm_t[a] = t
        arm_q[a] = np.hstack([q, np.tile(plan.hand_deg[a], (len(t), 1))])
        arm_lat[a] = rng.uniform(*LATENCY, size=len(t))
    skin_t = _times(rng, SKIN_DT, plan.duration)
    ql, qr = plan.joints("left", skin_t), plan.joints("right", skin_t)
    events: list[list[skin.SkinContact]] = []
    truth: list[list[skin.SkinContact]] | None = [] if skin_mode == "taxel" else None
    touched: set[int] = set()
    last: tuple[bytes, list[skin.SkinContact], list[skin.SkinContact]] | None = None
    for t, a, b in zip(skin_t, ql, qr, strict=True):
        posture = a.tobytes() + b.tobytes()
        if last is not None and last[0] == posture:  # held still (the touch, the rest): felt as before
            cs, exact = last[1], last[2]
        else:
            sm.set_arms(a, b)
            sm.collide()
            if truth is None:
                cs, exact = (skin.skin_contacts(sm) if sm.data.ncon else []), []
            else:
                cs, exact = skin.feel_taxels(sm) if sm.data.ncon else ([], [])
            last = (posture, cs, exact)
        if truth is not None:
            truth.append(exact)
        events.append(cs)
        if plan.touch_start <= t <= plan.touch_end:
            touched |= skin.touched(cs)
    return TrajectoryRecord(
        index, plan, arm_t, arm_q, arm_lat, skin_t, rng.uniform(*LATENCY, size=len(skin_t)), events, truth,
        sorted(touched),
    )  # fmt: skip


#: One trajectory's job: ``(index, seed, target, model, hands, true_body, skin_mode)``, the arguments
#: of :func:`run_trajectory`.
Job = tuple[int, int, int, str, str, "BodyError | None", str]
#: How a run's jobs are carried out: jobs in, their records out in the same order (lazily, so that
#: progress is shown per trajectory). A process pool's ``imap``, or Ray tasks (:mod:`.cluster`).
Executor = Callable[[list[Job]], Iterable[TrajectoryRecord]]


def _worker(args: Job) -> TrajectoryRecord:
    """:func:`run_trajectory` on one :data:`Job` (picklable for the pool)."""
    return run_trajectory(*args)


def run_chunk(jobs: list[Job]) -> list[TrajectoryRecord]:
    """:func:`run_trajectory` on each job of a chunk, in order."""
    return [run_trajectory(*job) for job in jobs]


def pool_executor(pool: multiprocessing.pool.Pool | None) -> Executor:
    """The :data:`Executor` of a process pool (chunks of :data:`CHUNKSIZE`), or of this process (None)."""
    if pool is None:
        return lambda jobs: map(_worker, jobs)
    return lambda jobs: pool.imap(_worker, jobs, chunksize=CHUNKSIZE)


def receive_stamps(tx: np.ndarray, latency: np.ndarray) -> np.ndarray:
    """Receive stamps (s) of messages sent at ``tx`` (s, non-decreasing) on one connection.

    ``rx_i = max(tx_i + latency_i, rx_{i-1})``: a message is received ``latency_i`` s after it is sent,
    but never before the one sent ahead of it, since a connection delivers in order. Without the running
    maximum, a message sent just after a long-delayed one (at a trajectory boundary, where sample times
    restart close to the previous trajectory's end) could be stamped as received before it.
    """
    rx = np.asarray(tx, dtype=np.float64) + np.asarray(latency, dtype=np.float64)
    return np.maximum.accumulate(rx) if len(rx) else rx


def _contact(cid: int, c: skin.SkinContact) -> yarp.Contact:
    """The ``yarp.Contact`` of skin contact ``c`` with id ``cid`` (link frame, m, N, N m)."""
    bp = body.BodyPart.LEFT_ARM if c.arm == "left" else body.BodyPart.RIGHT_ARM

    def v3(x: np.ndarray) -> tuple[float, float, float]:
        return (float(x[0]) + 0.0, float(x[1]) + 0.0, float(x[2]) + 0.0)  # + 0.0: no '-0'

    return yarp.Contact(
        cid, int(bp), c.link, int(c.skin_part), v3(c.cop), v3(c.force), v3(c.moment), v3(c.geo_center),
        v3(c.normal), tuple(int(t) for t in c.taxels), float(c.pressure),
    )  # fmt: skip


class _Recorder:
    """The three dumps of a run, written as its trajectories come, in order: each batch of
    :data:`WRITE_BATCH` trajectories is laid end to end on the dump clock after the ones before, written,
    and dropped, so that memory stays bounded whatever the run's length. The arm dumps' lines are
    formatted in ``pool``'s processes when there is one, beside the skin dump's here. ``seq``, the stamps'
    running maximum (:func:`receive_stamps`) and the contact ids carry on across batches, so the dumps
    are the same bytes as if the whole run were written at once. Use it in a ``with`` block, with a last
    :meth:`flush` inside it: a failure leaves no dump half-written."""

    def __init__(
        self, out: Path, float_style: str, pool: multiprocessing.pool.Pool | None, truth: bool = False
    ) -> None:
        self.out, self.float_style, self.pool, self.truth = out, float_style, pool, truth
        self._stack = contextlib.ExitStack()
        self.start = 0.0  # s after EPOCH where the next trajectory starts
        self.cid = 0  # the next contact id
        self.truth_cid = 0  # the next contact id of the truth dump
        self.seq = dict.fromkeys(PORTS, 0)
        self.rx = dict.fromkeys(PORTS, -np.inf)  # each stream's last receive stamp (s)
        self.batch: list[TrajectoryRecord] = []
        self.entries: list[dict] = []

    def __enter__(self) -> _Recorder:
        ports = {**PORTS, TRUTH_FOLDER: TRUTH_PORT} if self.truth else PORTS
        self.writers = {
            f: self._stack.enter_context(yarp.DumpWriter(self.out / f, port=ports[f])) for f in ports
        }
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stack.__exit__(*exc)

    def add(self, rec: TrajectoryRecord) -> None:
        """Take the next trajectory of the run."""
        self.batch.append(rec)
        if len(self.batch) >= WRITE_BATCH:
            self.flush()

    def _stamps(
        self, folder: str, tx: np.ndarray, latency: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This stream's next ``seq`` numbers, the tx its envelopes carry (module docstring) and the
        receive stamps (s) of messages sent at ``tx``."""
        rx = np.maximum(receive_stamps(tx, latency), self.rx[folder])
        seq = np.arange(self.seq[folder], self.seq[folder] + len(tx))
        self.seq[folder] += len(tx)
        self.rx[folder] = rx[-1] if len(rx) else self.rx[folder]
        return seq, yarp.envelope_times(tx) if self.float_style == "yarp3" else tx, rx

    def flush(self) -> None:
        """Write the trajectories taken since the last flush."""
        if not self.batch:
            return
        arm = {a: ([], [], []) for a in ARMS}  # tx, latency, states
        skin_tx, skin_lat, events, truth = [], [], [], []
        for rec in self.batch:
            for a in ARMS:
                tx_a, lat_a, q_a = arm[a]
                tx_a.append(EPOCH + self.start + rec.arm_t[a])
                lat_a.append(rec.arm_lat[a])
                q_a.append(rec.arm_q[a])
            skin_tx.append(EPOCH + self.start + rec.skin_t)
            for cs in rec.truth or []:  # numbered on their own: not the skin's contacts
                truth.append([_contact(self.truth_cid + k, c) for k, c in enumerate(cs)])
                self.truth_cid += len(cs)
            skin_lat.append(rec.skin_lat)
            for cs in rec.skin:
                events.append([_contact(self.cid + k, c) for k, c in enumerate(cs)])
                self.cid += len(cs)
            self.entries.append(
                {
                    "id": rec.index,
                    "start": EPOCH + self.start,
                    "end": EPOCH + self.start + rec.plan.duration,
                    "touching_arm": rec.plan.touching_arm,
                    "target_region": rec.plan.target_region,
                    "touched_regions": rec.touched,
                    "plan": rec.plan.mode,
                    "touch_start": EPOCH + self.start + rec.plan.touch_start,
                    "touch_end": EPOCH + self.start + rec.plan.touch_end,
                }
            )
            self.start += rec.plan.duration
        self.batch = []
        pending = []
        for a, folder in (("left", "joints_leftArm"), ("right", "joints_rightArm")):
            tx = np.concatenate(arm[a][0])
            seq, tx, rx = self._stamps(folder, tx, np.concatenate(arm[a][1]))
            args = (seq, tx, rx, np.vstack(arm[a][2]))
            kw = {"float_style": self.float_style, "folder": self.out / folder}
            if self.pool is None:
                self.writers[folder].write(yarp.vector_lines(*args, **kw))
            else:
                pending.append((folder, self.pool.apply_async(yarp.vector_lines, args, kw)))
        tx = np.concatenate(skin_tx)
        seq, tx, rx = self._stamps("skin_events", tx, np.concatenate(skin_lat))
        if self.truth:  # the same envelopes: the truth dump's line i is the skin dump's line i
            kw = {"float_style": self.float_style, "folder": self.out / TRUTH_FOLDER}
            if self.pool is None:
                self.writers[TRUTH_FOLDER].write(yarp.skin_lines(seq, tx, rx, truth, **kw))
            else:  # formatted in the pool while this process formats the skin dump, as the arm dumps are
                job = self.pool.apply_async(yarp.skin_lines, (seq, tx, rx, truth), kw)
                pending.append((TRUTH_FOLDER, job))
        lines = yarp.skin_lines(seq, tx, rx, events, float_style=self.float_style, folder=self.out)
        self.writers["skin_events"].write(lines)
        for folder, job in pending:
            self.writers[folder].write(job.get())


def _write(
    out: Path,
    records: Iterable[TrajectoryRecord],
    float_style: str,
    pool: multiprocessing.pool.Pool | None,
    truth: bool = False,
) -> list[dict]:
    """Write a run's trajectories, in order, as its three dumps (:class:`_Recorder`), and with ``truth``
    the ground-truth skin dump; returns the manifest entries."""
    with _Recorder(out, float_style, pool, truth) as rec:
        for r in records:
            rec.add(r)
        rec.flush()
    return rec.entries


def _run_jobs(
    seed: int,
    model: str,
    hands: str,
    true_body: BodyError | None,
    skin_mode: str,
    hours: float | None,
    trajectories: int,
    execute: Executor,
    bar: Any,
) -> Iterator[TrajectoryRecord]:
    """Trajectories 0, 1, ... of a run, in order: ``trajectories`` of them, or with ``hours`` the fewest
    whose durations add up to at least ``hours`` h of robot time (the count estimated from the mean
    duration so far, then more as needed). The jobs go to ``execute`` (:data:`Executor`)
    :data:`WRITE_BATCH` at a time, each batch handed over before the records of the one before it are
    taken: the workers run it while the caller writes that one (so at most two batches are held).
    Trajectory ``i`` depends on ``(seed, i)`` only and the target schedule of ``n`` is a prefix of that
    of ``m > n``, so the result is the same whatever the executor."""
    goal_s = None if hours is None else hours * 3600.0
    done, sent, total_s, n = 0, 0, 0.0, trajectories
    targets = behaviour.schedule(n, seed)
    handed: collections.deque[Iterable[TrajectoryRecord]] = collections.deque()

    def hand_over(ahead: bool = False) -> None:
        """The next batch to ``execute``; ``ahead`` (one is still to be taken): unless the ones handed
        over are expected (at the mean duration so far) to reach the run's hours."""
        nonlocal sent
        mean_s = total_s / done if done else MEAN_TRAJECTORY_S
        if ahead and goal_s is not None and total_s + (sent - done) * mean_s >= goal_s:
            return
        if sent < n:
            jobs = [
                (i, seed, targets[i], model, hands, true_body, skin_mode)
                for i in range(sent, min(sent + WRITE_BATCH, n))
            ]
            handed.append(execute(jobs))
            sent += len(jobs)

    while True:
        if not handed:
            hand_over()
        if not handed:
            if goal_s is None:
                return
            # too short: more, sized by the mean duration so far
            n += int(np.ceil((goal_s - total_s) / (total_s / done) * 1.05)) + 1
            targets = behaviour.schedule(n, seed)
            bar.total = n
            bar.refresh()
            continue
        current = handed.popleft()
        hand_over(ahead=True)  # the next batch runs while this one is taken and written
        for rec in current:
            done += 1
            total_s += rec.plan.duration
            bar.update()
            yield rec
            if goal_s is not None and total_s >= goal_s:
                return


def simulate(
    out: str | os.PathLike[str],
    *,
    trajectories: int | None = None,
    hours: float | None = None,
    seed: int = 0,
    workers: int = 1,
    model: str = DEFAULT_MODEL,
    progress: bool = True,
    float_style: str = "yarp3",
    hands: str = hand.DEFAULT_HANDS,
    executor: Executor | None = None,
    writers: multiprocessing.pool.Pool | None = None,
    true_body: BodyError | None = None,
    skin_mode: str | None = None,
) -> dict:
    """Simulate double touches and write the dumps and ``manifest.json`` into ``out``.

    Experience: ``trajectories`` double touches (default 200, ~1 h: the thesis's scale), or ``hours``:
    the fewest trajectories, in order, whose robot time adds up to at least ``hours`` h (the run of
    ``hours=H`` is a prefix of any longer run with the same seed). Give one of the two, not both.

    Returns the manifest: ``{"seed", "model", "epoch", "duration", "hand_deg", "float_style",
    "trajectories": [{"id", "start", "end", "touching_arm", "target_region", "touched_regions", "plan",
    "touch_start", "touch_end"}]}`` with times in s on the dump clock (``duration``: s from ``epoch``);
    ``touched_regions`` are those in contact during the hold, ``plan`` how the touch was planned
    (:attr:`.behaviour.Plan.mode`); ``hand_deg``: the 9 hand joints (deg) of the touching hand
    (``"touching"``) and of the target hand (``"target"``). ``seed``: a non-negative integer. The
    output is identical for a seed whatever ``workers`` (processes; 1 runs in this process).
    ``hands``: the hands' collision geometry (:data:`.hand.HANDS`): ``"urdf"`` (default, the real
    robot's) or ``"icub_sim"`` (iCub_SIM's boxes and cylinders, placed by iCub_SIM's arm kinematics);
    the manifest records it as ``"hands"``. ``executor``: runs the trajectories instead of ``workers``
    processes (:data:`Executor`; e.g. :func:`.cluster.ray_executor`), with the same output; its records
    come back to this process, which writes the dumps: the two arm dumps in ``writers``' processes when
    given (as a ``workers`` pool does; e.g. :data:`WRITE_PROCESSES` of them), all three here otherwise.
    ``true_body`` (:class:`.body_error.BodyError`): the robot's body differs from the model by a seeded
    perturbation; the dumps hold its encoder angles (the nominal convention) and the manifest, under
    ``"true_body"``, what was drawn (the ground truth: ``prepare`` and ``train`` never read it).
    ``skin_mode`` (:data:`.skin.SKINS`; default :func:`.skin.default_skin` of ``hands``): ``"taxel"``,
    the real skin's single taxels, each event's CoP and centre computed from the active taxels, with the
    exact contact points in a ``skin_truth/`` dump beside it (ground truth, like ``true_body``: never read
    by ``prepare``); ``"region"``, iCub_SIM's whole regions with the exact CoP. The manifest records it
    as ``"skin"``.
    """
    if trajectories is not None and hours is not None:
        raise SimError(f"give trajectories or hours, not both (got {trajectories!r} and {hours!r})")
    if hours is not None:
        if isinstance(hours, bool) or not isinstance(hours, numbers.Real) or not 0 < hours < 1e5:
            raise SimError(f"hours: expected a number of hours of robot time > 0, got {hours!r}")
        hours = float(hours)
        trajectories = max(1, int(np.ceil(hours * 3600.0 / MEAN_TRAJECTORY_S)))
    elif trajectories is None:
        trajectories = 200
    for name, value, least in (("trajectories", trajectories, 1), ("workers", workers, 1), ("seed", seed, 0)):
        if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < least:
            raise SimError(f"{name}: expected an integer >= {least}, got {value!r}")
    if float_style not in yarp.FLOAT_STYLES:
        raise SimError(f"float_style {float_style!r} unknown; expected one of {yarp.FLOAT_STYLES}")
    sm = get_model(model, hand.check_hands(hands), true_body)  # fail early on a bad model, hands or body
    skin_mode = skin.check_skin(skin.default_skin(hands) if skin_mode is None else skin_mode, hands)
    from tqdm import tqdm

    # no tqdm monitor thread alive when the worker processes fork; the caller's setting comes back after
    monitor_interval, tqdm.monitor_interval = tqdm.monitor_interval, 0
    bar = tqdm(total=trajectories, desc="simulating", unit="traj", disable=not progress)
    out = Path(out)
    # fork (where there is one) shares the compiled model and needs no import guard in __main__
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    try:
        use_pool = workers > 1 and executor is None
        with mp.get_context(method).Pool(workers) if use_pool else contextlib.nullcontext() as pool:
            execute = pool_executor(pool) if executor is None else executor
            records = _run_jobs(seed, model, hands, true_body, skin_mode, hours, trajectories, execute, bar)
            entries = _write(
                out, records, float_style, pool if executor is None else writers, truth=skin_mode == "taxel"
            )
            bar.close()
    finally:
        bar.close()
        tqdm.monitor_interval = monitor_interval
    manifest = {
        "seed": seed,
        "model": model,
        "hands": hands,
        "skin": skin_mode,
        "epoch": EPOCH,
        "duration": entries[-1]["end"] - EPOCH,
        "hours_requested": hours,
        "hand_deg": {
            "touching": hand.touching_hand_deg(hands).tolist(),
            "target": hand.DEFAULT_HAND_DEG.tolist(),
        },
        "float_style": float_style,
        **({"true_body": sm.body_truth} if sm.body_truth else {}),
        "trajectories": entries,
    }
    write_json(out / "manifest.json", manifest)
    return manifest

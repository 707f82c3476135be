"""Run the double-touch simulator and record it as YARP dumps (the iCub_SIM dumper layout).

Output folder: ``joints_leftArm/``, ``joints_rightArm/`` (arm state: 7 arm joints + 9 hand joints, deg;
the hand joints are constant over a trajectory: the touching hand's pointing posture
:data:`.hand.POINTING_HAND_DEG`, the target hand's open :data:`.hand.DEFAULT_HAND_DEG`),
``skin_events/`` (``skinContactList``; a line for every sample, empty when nothing touches), each with
``data.log`` and ``info.log``, and ``manifest.json``.

Sampling (thesis §4.1): each arm's state every 10-30 ms (uniform, independently per arm), skin events
every 30-70 ms; every stream has its own ``seq`` (from 0) and tx/rx stamps (s): rx = tx + a latency of
0.2-3 ms, but never before the previous message's rx, as on one connection (:func:`receive_stamps`).
Time runs continuously across trajectories from ``EPOCH`` (s, the dump clock). Trajectory ``i`` uses
the RNG ``SeedSequence(seed, spawn_key=(i,))`` (the i-th child of ``SeedSequence(seed).spawn``), so a
run's output depends on the seed only, whatever the number of workers.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.pool
import numbers
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema import body, yarp
from bodyschema._io import write_json
from bodyschema.sim import behaviour, hand, skin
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
    touched: list[int]  # regions touched during the hold, sorted


def _times(rng: np.random.Generator, dt: tuple[float, float], duration: float) -> np.ndarray:
    """Sample times (s) in [0, duration): a first offset uniform in [0, dt[1]), then intervals uniform
    in ``dt`` (s)."""
    n = int(duration / dt[0]) + 2
    t = rng.uniform(0.0, dt[1]) + np.concatenate([[0.0], np.cumsum(rng.uniform(*dt, size=n))])
    return t[t < duration]


def run_trajectory(
    index: int, seed: int, target: int, model: str = DEFAULT_MODEL, hands: str = hand.DEFAULT_HANDS
) -> TrajectoryRecord:
    """Plan and sample trajectory ``index`` of a run with ``seed`` touching region ``target`` (with the
    ``hands`` geometry, :data:`.hand.HANDS`)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    sm = get_model(model, hands)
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
    touched: set[int] = set()
    for t, a, b in zip(skin_t, ql, qr, strict=True):
        sm.set_arms(a, b)
        sm.collide()
        cs = skin.skin_contacts(sm) if sm.data.ncon else []
        events.append(cs)
        if plan.touch_start <= t <= plan.touch_end:
            touched |= skin.touched(cs)
    return TrajectoryRecord(
        index, plan, arm_t, arm_q, arm_lat, skin_t, rng.uniform(*LATENCY, size=len(skin_t)), events,
        sorted(touched),
    )  # fmt: skip


#: One trajectory's job: ``(index, seed, target, model, hands)``, the arguments of :func:`run_trajectory`.
Job = tuple[int, int, int, str, str]
#: How a run's jobs are carried out: jobs in, their records out in the same order (lazily, so that
#: progress is shown per trajectory). A process pool's ``imap``, or Ray tasks (:mod:`.cluster`).
Executor = Callable[[list[Job]], Iterable[TrajectoryRecord]]


def _worker(args: Job) -> TrajectoryRecord:
    """:func:`run_trajectory` on one ``(index, seed, target, model, hands)`` job (picklable for the pool)."""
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


def _write(
    out: Path, records: list[TrajectoryRecord], float_style: str, pool: multiprocessing.pool.Pool | None
) -> list[dict]:
    """Lay the trajectories end to end on the dump clock and write the three dumps (the two arm dumps
    in ``pool``'s processes when there is one, beside the skin dump). Returns the manifest entries."""
    start = 0.0
    arm_rows: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {a: [] for a in ARMS}
    skin_tx: list[np.ndarray] = []
    skin_lat: list[np.ndarray] = []
    events: list[list[yarp.Contact]] = []
    entries = []
    cid = 0
    for rec in records:
        for a in ARMS:
            tx = EPOCH + start + rec.arm_t[a]
            arm_rows[a].append((tx, rec.arm_lat[a], rec.arm_q[a]))
        tx = EPOCH + start + rec.skin_t
        skin_tx.append(tx)
        skin_lat.append(rec.skin_lat)
        for cs in rec.skin:
            events.append([_contact(cid + k, c) for k, c in enumerate(cs)])
            cid += len(cs)
        entries.append(
            {
                "id": rec.index,
                "start": EPOCH + start,
                "end": EPOCH + start + rec.plan.duration,
                "touching_arm": rec.plan.touching_arm,
                "target_region": rec.plan.target_region,
                "touched_regions": rec.touched,
                "plan": rec.plan.mode,
                "touch_start": EPOCH + start + rec.plan.touch_start,
                "touch_end": EPOCH + start + rec.plan.touch_end,
            }
        )
        start += rec.plan.duration
    pending = []
    for a, folder in (("left", "joints_leftArm"), ("right", "joints_rightArm")):
        tx = np.concatenate([r[0] for r in arm_rows[a]])
        rx = receive_stamps(tx, np.concatenate([r[1] for r in arm_rows[a]]))
        vals = np.vstack([r[2] for r in arm_rows[a]])
        args = (out / folder, np.arange(len(tx)), tx, rx, vals)
        kwds = {"port": PORTS[folder], "float_style": float_style}
        if pool is None:
            yarp.write_vector_dump(*args, **kwds)
        else:
            pending.append(pool.apply_async(yarp.write_vector_dump, args, kwds))
    stx = np.concatenate(skin_tx)
    srx = receive_stamps(stx, np.concatenate(skin_lat))
    yarp.write_skin_dump(
        out / "skin_events", np.arange(len(stx)), stx, srx, events, port=PORTS["skin_events"],
        float_style=float_style,
    )  # fmt: skip
    for job in pending:
        job.get()
    return entries


def _run_jobs(
    seed: int,
    model: str,
    hands: str,
    hours: float | None,
    trajectories: int,
    execute: Executor,
    bar: Any,
) -> list[TrajectoryRecord]:
    """Trajectories 0, 1, ... of a run, in order: ``trajectories`` of them, or with ``hours`` the fewest
    whose durations add up to at least ``hours`` h of robot time (simulated in batches sized by
    :data:`MEAN_TRAJECTORY_S`; a batch that overshoots is cut to that prefix). Trajectory ``i`` depends
    on ``(seed, i)`` only and the target schedule of ``n`` is a prefix of that of ``m > n``, so the result
    is the same whatever the executor (``execute``: :data:`Executor`)."""
    goal_s = None if hours is None else hours * 3600.0
    records: list[TrajectoryRecord] = []
    total_s = 0.0
    n = trajectories
    while True:
        targets = behaviour.schedule(n, seed)
        jobs = [(i, seed, targets[i], model, hands) for i in range(len(records), n)]
        for rec in execute(jobs):
            records.append(rec)
            total_s += rec.plan.duration
            bar.update()
        if goal_s is None:
            return records
        if total_s >= goal_s:
            cum = np.cumsum([r.plan.duration for r in records])
            return records[: int(np.searchsorted(cum, goal_s)) + 1]
        # too short: another batch, sized by the mean duration so far
        more = int(np.ceil((goal_s - total_s) / (total_s / len(records)) * 1.05)) + 1
        n += more
        bar.total = n
        bar.refresh()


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
    get_model(model, hand.check_hands(hands))  # fail early on a bad model name or hands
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
            records = _run_jobs(seed, model, hands, hours, trajectories, execute, bar)
            bar.close()
            entries = _write(out, records, float_style, pool if executor is None else writers)
    finally:
        bar.close()
        tqdm.monitor_interval = monitor_interval
    manifest = {
        "seed": seed,
        "model": model,
        "hands": hands,
        "epoch": EPOCH,
        "duration": entries[-1]["end"] - EPOCH,
        "hours_requested": hours,
        "hand_deg": {
            "touching": hand.touching_hand_deg(hands).tolist(),
            "target": hand.DEFAULT_HAND_DEG.tolist(),
        },
        "float_style": float_style,
        "trajectories": entries,
    }
    write_json(out / "manifest.json", manifest)
    return manifest

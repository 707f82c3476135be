"""The simulator's speed against its previous release and against the MuJoCo calls it makes.

Method, in one run on one machine:

1. **Against the previous release.** The simulator of :data:`PREVIOUS` (a pinned commit, checked out in a
   temporary ``git worktree``) and this one each simulate :data:`TRAJECTORIES` trajectories (seed 0)
   with 1 and with 2 workers, in a fresh process each (``python -c`` with the version's ``src`` first on
   ``sys.path``). Real-time factor = robot time (s) / wall (s), start-up included (the whole process)
   and excluded (the ``simulate`` call alone, after the imports and the model's build). Each case runs
   :data:`REPEATS` times, the versions alternated, and the fastest counts (a shared host's speed drifts
   by 10-20 % between runs). Ratio: the previous release's wall ÷ this one's (> 1: faster now).
2. **The behaviour's statistics**, on :data:`STAT_TRAJECTORIES` trajectories of this version and of
   :data:`BEHAVIOUR_BASE` (seed 1), and of that one with another seed (2) for the spread between seeds.
   :data:`BEHAVIOUR_BASE` is the last commit that changed the behaviour on purpose (the URDF palm's
   tiles placed by its taxels); every change since is to leave it as it is. The figures: the share of
   trajectories that end in touch, the total-variation distance between their touched-region
   frequencies (``TV(p, q) = 1/2 sum_r |p_r - q_r|``, over the 42 regions, each trajectory's touched
   regions counted once), and the mean trajectory and hold durations (s). A change in the behaviour
   shows as a distance between versions beyond the one between seeds.
3. **The MuJoCo bound.** This simulator runs :data:`BOUND_TRAJECTORIES` trajectories in this process, on
   one core (``workers=1``), with ``mujoco.mj_kinematics`` and ``mujoco.mj_collision`` counted and their
   arguments' ``qpos`` kept (and the geoms' margins, where a path scan set them); the same calls are
   then replayed bare on the same model (set ``qpos`` and those margins, call). Share = replay time ÷
   the simulator's time: the part of the simulator that is MuJoCo's own. The hands' geometry stays as
   the last trajectory set it, so collision costs differ a little.
4. **Time per stage** of that same run: planning (``behaviour.plan_trajectory``), recording (the rest
   of ``record.run_trajectory``: sampling the streams and the skin) and writing (the recorder's
   ``flush``: stamps, formatting, the files).

5. **The taxel skin's cost.** This version simulates :data:`TRAJECTORIES` trajectories with
   ``--skin taxel`` and with ``--skin region`` (the same plans; 1 and 2 workers; alternated, the fastest
   of :data:`REPEATS` each). Ratio: the region run's wall ÷ the taxel run's (the taxel skin's speed as a
   share of the region skin's).

Items 1 and 2 run every version with the region skin, the previous release's only one.

Run as a script: ``python benchmarks/bench_sim_speed.py [--quick]`` (``--quick``: fewer trajectories).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The previous release of the simulator: the last commit before the changes to its speed.
PREVIOUS = "fab820708d0310c08dfb717b64cf3b3fa65f0b64"
#: The behaviour that the simulator's speed changes must keep: the commit that placed the URDF palm's
#: tiles by its taxels (a change of the behaviour, made on purpose, after :data:`PREVIOUS`).
BEHAVIOUR_BASE = "0d5a2d72afdd7dc176576b0615ab6f5696f06289"
TRAJECTORIES = 200
STAT_TRAJECTORIES = 1000
BOUND_TRAJECTORIES = 20
#: Runs of each case of item 1, alternated between the versions; the fastest of each counts.
REPEATS = 2
#: The skin each version simulates in items 1-2: the region skin, the only one of the previous release.
_SKIN = {"this": "region", "previous": None, "base": "region"}

_DRIVER = """
import json, sys, time
t0 = time.perf_counter()
from bodyschema.sim import simulate
from bodyschema.sim.model import get_model
get_model()
t1 = time.perf_counter()
skin = {"skin_mode": sys.argv[5]} if len(sys.argv) > 5 else {}
man = simulate(sys.argv[1], trajectories=int(sys.argv[2]), seed=int(sys.argv[3]), workers=int(sys.argv[4]),
               progress=False, **skin)
t2 = time.perf_counter()
json.dump({"startup_s": t1 - t0, "simulate_s": t2 - t1, "robot_s": man["duration"],
           "trajectories": man["trajectories"]}, sys.stdout)
"""


def _full_hash(rev: str) -> str | None:
    res = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                         capture_output=True, text=True, check=False)  # fmt: skip
    return res.stdout.strip() if res.returncode == 0 else None


def _simulate(
    src: Path, out: Path, trajectories: int, seed: int, workers: int, skin: str | None = None
) -> dict:
    """One simulation in a fresh process with ``src`` first on the path (with ``skin``, its skin
    setting; the previous release has only the region skin); its timings and manifest."""
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(src)!r})\n" + _DRIVER, str(out),
         str(trajectories), str(seed), str(workers), *([skin] if skin else [])],
        capture_output=True, text=True, check=False, env={"MUJOCO_GL": "egl", **os.environ},
    )  # fmt: skip
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(res.stderr[-2000:])
    rec = json.loads(res.stdout)
    rec["wall_s"] = wall
    return rec


def _stats(trajs: list[dict]) -> dict:
    """The behaviour's statistics of a manifest's trajectories (module docstring, item 2)."""
    counts = np.zeros(42)
    for t in trajs:
        for r in t["touched_regions"]:
            counts[r - 1] += 1
    return {
        "touch_share": float(np.mean([bool(t["touched_regions"]) for t in trajs])),
        "region_freq": counts / max(1.0, counts.sum()),
        "duration_s": float(np.mean([t["end"] - t["start"] for t in trajs])),
        "hold_s": float(np.mean([t["touch_end"] - t["touch_start"] for t in trajs])),
    }


def _tv(p: np.ndarray, q: np.ndarray) -> float:
    return 0.5 * float(np.abs(p - q).sum())


def _bound_and_stages(trajectories: int) -> dict:
    """Item 3 and 4 of the module docstring, on this version, in this process."""
    import mujoco

    from bodyschema.sim import behaviour, record, simulate
    from bodyschema.sim.model import get_model

    sm = get_model()
    # (is a collision check, qpos, the geoms' margins where a scan set them, else None)
    calls: list[tuple[bool, np.ndarray, np.ndarray | None]] = []
    kin, col = mujoco.mj_kinematics, mujoco.mj_collision
    spent = {"planning": 0.0, "trajectory": 0.0, "writing": 0.0}

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*a: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                spent[name] += time.perf_counter() - t0

        return wrapper

    plan, run_traj, flush = behaviour.plan_trajectory, record.run_trajectory, record._Recorder.flush

    def margins(m: Any) -> np.ndarray | None:
        return m.geom_margin.copy() if m.geom_margin.any() else None

    mujoco.mj_kinematics = lambda m, d: (calls.append((False, d.qpos.copy(), None)), kin(m, d))[1]
    mujoco.mj_collision = lambda m, d: (calls.append((True, d.qpos.copy(), margins(m))), col(m, d))[1]
    behaviour.plan_trajectory = timed("planning", plan)
    record.run_trajectory = timed("trajectory", run_traj)
    record._Recorder.flush = timed("writing", flush)
    try:
        with tempfile.TemporaryDirectory(prefix="bench_sim_bound_") as tmp:
            t0 = time.perf_counter()
            simulate(tmp, trajectories=trajectories, seed=0, workers=1, progress=False)
            sim_s = time.perf_counter() - t0
    finally:
        mujoco.mj_kinematics, mujoco.mj_collision = kin, col
        behaviour.plan_trajectory, record.run_trajectory, record._Recorder.flush = plan, run_traj, flush
    m, d = sm.model, sm.data
    t0 = time.perf_counter()
    margined = False
    for is_col, qpos, margin in calls:
        d.qpos[:] = qpos
        if is_col and (margin is not None or margined):  # a scan's margins on, or off again
            m.geom_margin[:] = 0.0 if margin is None else margin
            margined = margin is not None
        (col if is_col else kin)(m, d)
    bare_s = time.perf_counter() - t0
    m.geom_margin[:] = 0.0
    n_col = sum(c for c, _, _ in calls)
    return {
        "name": f"simulate {trajectories} trajectories, 1 worker: its MuJoCo calls replayed bare",
        "trajectories": trajectories,
        "mj_kinematics_calls": len(calls) - n_col,
        "mj_collision_calls": n_col,
        "mj_collision_calls_with_margins": sum(c and g is not None for c, _, g in calls),
        "simulate_s": round(sim_s, 2),
        "mujoco_bare_s": round(bare_s, 2),
        "share_of_mujoco_bound": round(bare_s / sim_s, 3),
        "target": "share >= 0.7",
        "stage_s": {
            "planning": round(spent["planning"], 2),
            "recording": round(spent["trajectory"] - spent["planning"], 2),
            "writing": round(spent["writing"], 2),
            "the rest": round(sim_s - spent["trajectory"] - spent["writing"], 2),
        },
    }


def _speed_rows(versions: dict[str, Path], tmp: Path, n: int) -> list[dict]:
    """Item 1 of the module docstring."""
    runs: dict[tuple[str, int], dict] = {}
    for w in (1, 2):
        for rep in range(REPEATS):  # alternated, the best of each: the host's speed drifts between runs
            for v, src in versions.items():
                r = _simulate(src, tmp / f"{v}-{w}-{rep}", n, 0, w, _SKIN[v])
                if (v, w) not in runs or r["wall_s"] < runs[v, w]["wall_s"]:
                    runs[v, w] = r
    rows = []
    for (name, workers), r in runs.items():
        rec = {
            "name": f"simulate {n} trajectories, {workers} worker(s), {name} version",
            "wall_s": round(r["wall_s"], 2),
            "real_time_factor": round(r["robot_s"] / r["wall_s"], 1),
            "real_time_factor_without_startup": round(r["robot_s"] / r["simulate_s"], 1),
            "startup_s": round(r["startup_s"], 2),
        }
        if name == "this" and ("previous", workers) in runs:
            before = runs["previous", workers]
            rec["peer"] = "the previous release, same run"
            rec["previous_wall_s_ratio"] = round(before["wall_s"] / r["wall_s"], 3)
            rec["previous_simulate_s_ratio"] = round(before["simulate_s"] / r["simulate_s"], 3)
        if name == "this" and workers == 2:
            rec["speedup_over_1_worker"] = round(runs["this", 1]["wall_s"] / r["wall_s"], 3)
            rec["target"] = "real-time factor >= 400; previous ÷ this >= 1.8; 2 ÷ 1 workers >= 1.85"
        rows.append(rec)
    return rows


def _skin_rows(tmp: Path, n: int) -> list[dict]:
    """Item 5 of the module docstring."""
    best: dict[tuple[str, int], dict] = {}
    for w in (1, 2):
        for rep in range(REPEATS):
            for skin in ("taxel", "region"):
                r = _simulate(ROOT / "src", tmp / f"skin-{skin}-{w}-{rep}", n, 0, w, skin)
                if (skin, w) not in best or r["wall_s"] < best[skin, w]["wall_s"]:
                    best[skin, w] = r
    return [
        {
            "name": f"simulate {n} trajectories, {w} worker(s): the taxel skin against the region skin",
            "peer": "--skin region, same run",
            "wall_s": {k: round(best[k, w]["wall_s"], 2) for k in ("taxel", "region")},
            "speed_ratio": round(best["region", w]["wall_s"] / best["taxel", w]["wall_s"], 3),
            "speed_ratio_without_startup": round(
                best["region", w]["simulate_s"] / best["taxel", w]["simulate_s"], 3
            ),
            "target": "taxel ÷ region speed >= 0.8",
        }
        for w in (1, 2)
    ]


def _statistics_row(versions: dict[str, Path], tmp: Path, n: int) -> dict:
    """Item 2 of the module docstring."""
    stats = {
        key: _stats(_simulate(versions[v], tmp / f"stat-{key}", n, seed, 2, _SKIN[v])["trajectories"])
        for key, v, seed in (("this", "this", 1), ("base", "base", 1), ("base, seed 2", "base", 2))
    }
    this, before, other = stats["this"], stats["base"], stats["base, seed 2"]
    return {
        "name": f"the behaviour's statistics, {n} trajectories: this, {BEHAVIOUR_BASE[:7]}, another seed",
        "peer": f"{BEHAVIOUR_BASE[:7]} (the behaviour's last change), same run",
        "touch_share": {k: round(s["touch_share"], 4) for k, s in stats.items()},
        "region_tv_this_vs_base": round(_tv(this["region_freq"], before["region_freq"]), 4),
        "region_tv_seed_1_vs_seed_2": round(_tv(before["region_freq"], other["region_freq"]), 4),
        "duration_s": {k: round(s["duration_s"], 3) for k, s in stats.items()},
        "hold_s": {k: round(s["hold_s"], 3) for k, s in stats.items()},
        "target": "touch share >= 0.95; this against the base within the spread between seeds",
    }


def run(quick: bool = False) -> list[dict]:
    """The records of the module docstring; without git or the pinned commit, only this version's."""
    n, n_stat = (40, 200) if quick else (TRAJECTORIES, STAT_TRAJECTORIES)
    pinned = {"previous": _full_hash(PREVIOUS), "base": _full_hash(BEHAVIOUR_BASE)}
    out: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_sim_speed_") as tmp:
        tmp_p = Path(tmp)
        versions = {"this": ROOT / "src"}
        git = ["git", "-C", str(ROOT), "worktree"]
        for name, commit in pinned.items():
            if commit is not None:
                wt = tmp_p / name
                add = [*git, "add", "--detach", "-q", str(wt), commit]
                subprocess.run(add, check=True, capture_output=True)
                versions[name] = wt / "src"
        try:
            out += _speed_rows({k: v for k, v in versions.items() if k != "base"}, tmp_p, n)
            out += _skin_rows(tmp_p, n)
            if "base" in versions:
                out.append(_statistics_row(versions, tmp_p, n_stat))
        finally:
            for name in pinned:
                if name in versions:
                    subprocess.run(
                        [*git, "remove", "--force", str(tmp_p / name)], check=False, capture_output=True
                    )
    out.append(_bound_and_stages(BOUND_TRAJECTORIES))
    return out


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv[1:]), indent=2))

"""Turn a recording (dumper layout) into one Parquet dataset of records, and records into learning pairs.

Merge (thesis §4.1): the skin stream is the slower one, so there is one record per ``skin_events`` line,
at that line's time ``t_e``; each arm contributes its latest state at or before ``t_e``
(``np.searchsorted(t_arm, t_e, side="right") - 1``). Events before both arms have a state are dropped
and counted. The 14 joints are the first 7 values (deg) of each arm's 16-value state Vector, left then
right (``body.JOINT_NAMES``). Touch: region ``r`` (1..42, thesis Table B.1) is 1 when any taxel id of the
event lies in it (``body.region_numbers``); fake taxels (id 10000) and skin parts other than 1, 2, 4, 5
carry no region and are only counted (over the whole skin dump, dropped events included; a contact may
be counted in both). An event during a gap of an arm stream takes that arm's last state before the gap.

Trajectories: from ``manifest.json`` when present (a record belongs to the trajectory whose
``[start, end]`` holds its time, s; records in none are dropped and counted), otherwise a new trajectory
starts after every gap > 1 s in either arm stream, otherwise there is one. Subsampling keeps every k-th
record of each trajectory, starting with its first (thesis: k = 5).

Split (thesis: train:test = 3:1) by whole trajectories: the trajectories are shuffled with
``numpy.random.default_rng(seed)`` and the first ``max(1, round(n / 4))`` are "test". A recording of a
single trajectory (like the 2015 iCub_SIM one) is first cut into 4 contiguous blocks of (nearly) equal
record counts, numbered 0..3 as trajectories, so that both splits exist and no pair spans two blocks.

Learning pairs (thesis §3.3): input ``(q_t, a_t = q_{t+1} - q_t)``, targets ``(q_{t+1}, touch_{t+1})``,
from consecutive records of one trajectory; ``touch_target="current"`` takes touch at t instead (the
variant of the thesis code).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import bodyschema
from bodyschema import body, yarp
from bodyschema._io import atomic_path
from bodyschema.errors import BodyschemaError

__all__ = [
    "COLUMNS",
    "DEFAULT_FOLDERS",
    "METADATA_KEY",
    "DatasetError",
    "Pairs",
    "inspect_path",
    "learning_pairs",
    "load",
    "prepare",
]

#: Folder of each stream in a recording; "torso" is optional and only reported.
DEFAULT_FOLDERS = {
    "left": "joints_leftArm",
    "right": "joints_rightArm",
    "skin": "skin_events",
    "torso": "joints_torso",
}
#: Parquet key-value metadata key holding the dataset's JSON metadata.
METADATA_KEY = "bodyschema"
TOUCH_TARGETS = ("next", "current")
#: Gap in an arm stream (s) after which a new trajectory starts when there is no manifest.
GAP_S = 1.0
N_SPLIT_BLOCKS = 4
#: Joints of one arm in the thesis's state (the first values of the arm's 16-value state Vector).
ARM_JOINTS = len(body.ARM_JOINT_KINDS)
#: Columns of a dataset: record time (s), trajectory id, split, 14 joint angles (deg), 42 touch flags.
COLUMNS = ("time", "trajectory", "split", *body.JOINT_NAMES, *body.REGION_COLUMNS)


class DatasetError(BodyschemaError):
    """A recording, manifest or dataset file that cannot become (or is not) a bodyschema dataset."""


@dataclass
class Pairs:
    """Learning pairs: ``q`` (N, 14) deg at t, ``action`` = q_{t+1} - q_t (N, 14) deg, ``q_next`` (N, 14)
    deg, ``touch`` (N, 42) uint8 target (t+1, or t for ``touch_target="current"``), ``touch_now`` (N, 42)
    touch at t, ``split`` (N,) ``"train"``/``"test"``, ``trajectory`` (N,) int, ``time`` (N,) s of t."""

    q: np.ndarray
    action: np.ndarray
    q_next: np.ndarray
    touch: np.ndarray
    touch_now: np.ndarray
    split: np.ndarray
    trajectory: np.ndarray
    time: np.ndarray
    touch_target: str = "next"

    def __len__(self) -> int:
        return len(self.q)

    def select(self, split: str) -> Pairs:
        """The pairs of one split (``"train"`` or ``"test"``)."""
        m = self.split == split
        return Pairs(
            self.q[m],
            self.action[m],
            self.q_next[m],
            self.touch[m],
            self.touch_now[m],
            self.split[m],
            self.trajectory[m],
            self.time[m],
            self.touch_target,
        )


# -------------------------------------------------------------------------------------- recording


def _folders(folders: dict[str, str] | None) -> dict[str, str]:
    out = dict(DEFAULT_FOLDERS)
    for key, value in (folders or {}).items():
        if key not in DEFAULT_FOLDERS:
            raise DatasetError(f"unknown stream {key!r} in folders; expected keys {sorted(DEFAULT_FOLDERS)}")
        out[key] = value
    return out


def _source(folder: Path) -> dict[str, Any]:
    files = {}
    for name in ("data.log", "info.log"):
        p = folder / name
        if p.is_file():
            files[name] = p.stat().st_size
    return {"path": str(folder), "bytes": files}


def read_manifest(recording: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The recording's ``manifest.json`` (validated), or None when there is none."""
    path = Path(recording) / "manifest.json"
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not readable JSON ({exc}); expected a manifest object") from exc
    trajs = manifest.get("trajectories") if isinstance(manifest, dict) else None
    if not isinstance(trajs, list):
        raise DatasetError(f"{path}: expected an object with a 'trajectories' list")
    for i, t in enumerate(trajs):
        ok = isinstance(t, dict) and all(isinstance(t.get(k), int | float) for k in ("id", "start", "end"))
        if not ok or t["end"] < t["start"]:
            raise DatasetError(
                f"{path}: trajectory {i} is {str(t)[:80]}; expected numeric 'id', 'start' <= 'end' (s)"
            )
    return manifest


def _trajectories(
    t: np.ndarray, arm_times: list[np.ndarray], manifest: dict[str, Any] | None
) -> tuple[np.ndarray, str]:
    """Trajectory id of each record time (-1: outside every manifest trajectory) and the method used."""
    if manifest is not None:
        trajs = sorted(manifest["trajectories"], key=lambda d: float(d["start"]))
        starts = np.array([float(d["start"]) for d in trajs])
        ends = np.array([float(d["end"]) for d in trajs])
        ids = np.array([int(d["id"]) for d in trajs], dtype=np.int64)
        if not trajs:
            return np.full(len(t), -1, dtype=np.int64), "manifest"
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, None)  # the last start <= t
        inside = (starts[k] <= t) & (t <= ends[k])
        return np.where(inside, ids[k], -1), "manifest"
    cuts = [a[1:][np.diff(a) > GAP_S] for a in arm_times]
    bounds = np.unique(np.concatenate(cuts)) if cuts else np.zeros(0)
    if len(bounds):
        return np.searchsorted(bounds, t, side="right").astype(np.int64), f"gaps > {GAP_S:g} s"
    return np.zeros(len(t), dtype=np.int64), "single"


def _subsample(traj: np.ndarray, every: int) -> np.ndarray:
    """Indices of every ``every``-th record within each run of equal trajectory ids (records are in time
    order, so a trajectory is one run)."""
    n = len(traj)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    new_run = np.ones(n, dtype=bool)
    new_run[1:] = traj[1:] != traj[:-1]
    run_start = np.maximum.accumulate(np.where(new_run, np.arange(n), 0))
    return np.flatnonzero((np.arange(n) - run_start) % every == 0)


def _split(traj: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(trajectory ids, split labels, method): whole trajectories 3:1; one trajectory -> 4 blocks."""
    ids = np.unique(traj)
    method = "trajectories"
    if len(ids) == 1 and len(traj) >= 2:
        blocks = np.array_split(np.arange(len(traj)), N_SPLIT_BLOCKS)
        traj = np.zeros(len(traj), dtype=np.int64)
        for b, idx in enumerate(blocks):
            traj[idx] = b
        ids = np.unique(traj)
        method = f"one trajectory cut into {N_SPLIT_BLOCKS} time blocks"
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(ids)
    n_test = max(1, round(len(ids) / 4)) if len(ids) >= 2 else 0
    test = set(shuffled[:n_test].tolist())
    split = np.where(np.isin(traj, list(test)), "test", "train")
    return traj, split, method


def prepare(
    recording: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    every: int = 5,
    seed: int = 0,
    skip_bad: bool = False,
    stamp: str | None = None,
    touch_target: str = "next",
    folders: dict[str, str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Merge a recording's arm and skin dumps into records and write them as one Parquet file ``out``.

    See the module docstring for the merge, trajectories, subsampling (``every`` = k) and the split
    (``seed``). ``stamp`` picks the dumps' time stamp (None: rx when present). ``touch_target`` is stored
    for :func:`learning_pairs`. Returns the metadata written into the file (key ``bodyschema``).
    """
    if not isinstance(every, int | np.integer) or every < 1:
        raise DatasetError(f"every={every!r}; expected an integer k >= 1")
    if touch_target not in TOUCH_TARGETS:
        raise DatasetError(f"touch_target={touch_target!r}; expected one of {TOUCH_TARGETS}")
    rec = Path(recording)
    if not rec.is_dir():
        raise DatasetError(f"{rec}: recording folder not found; expected a folder of dumper port folders")
    names = _folders(folders)
    try:
        left, right = (
            yarp.read_vector_dump(
                rec / names[arm],
                stamp=stamp,
                expected_size=body.ARM_STATE_SIZE,
                skip_bad=skip_bad,
                progress=progress,
            )
            for arm in ("left", "right")
        )
        skin = yarp.read_skin_dump(rec / names["skin"], stamp=stamp, skip_bad=skip_bad, progress=progress)
        torso_dir = rec / names["torso"]
        torso = (
            yarp.read_vector_dump(torso_dir, stamp=stamp, skip_bad=skip_bad, progress=progress)
            if (torso_dir / "data.log").is_file()
            else None
        )
    except yarp.YarpError as exc:
        raise DatasetError(f"cannot read the recording {rec}: {exc}") from exc
    manifest = read_manifest(rec)

    t_left, t_right, t_skin = left.time(), right.time(), skin.time()
    il = np.searchsorted(t_left, t_skin, side="right") - 1
    ir = np.searchsorted(t_right, t_skin, side="right") - 1
    ok = (il >= 0) & (ir >= 0)
    dropped_before = int((~ok).sum())
    rows = np.flatnonzero(ok)

    touch_all = _touch_matrix(skin)
    traj, traj_method = _trajectories(t_skin[rows], [t_left, t_right], manifest)
    inside = traj >= 0
    dropped_outside = int((~inside).sum())
    rows, traj = rows[inside], traj[inside]
    merged = len(rows)
    keep = _subsample(traj, every)
    rows, traj = rows[keep], traj[keep]
    if len(rows) == 0:
        raise DatasetError(
            f"{rec}: no records ({len(t_skin)} skin events, {dropped_before} before both arms had a state, "
            f"{dropped_outside} outside the manifest's trajectories); expected skin events during arm data"
        )
    traj, split, split_method = _split(traj, seed)

    q = np.concatenate([left.values[il[rows], :ARM_JOINTS], right.values[ir[rows], :ARM_JOINTS]], axis=1)
    df = pd.DataFrame({"time": t_skin[rows], "trajectory": traj.astype(np.int64), "split": split})
    joints = pd.DataFrame(q, columns=list(body.JOINT_NAMES))
    touch = pd.DataFrame(touch_all[rows], columns=list(body.REGION_COLUMNS))
    df = pd.concat([df, joints, touch], axis=1)

    meta: dict[str, Any] = {
        "format": "bodyschema dataset 1",
        "bodyschema_version": bodyschema.__version__,
        "recording": str(rec),
        "sources": {k: _source(rec / names[k]) for k in ("left", "right", "skin")}
        | ({"torso": _source(torso_dir)} if torso is not None else {}),
        "stamps": {"left": left.stamp, "right": right.stamp, "skin": skin.stamp},
        "stamps_present": {"left": list(left.stamps), "right": list(right.stamps), "skin": list(skin.stamps)},
        "every": int(every),
        "touch_target": touch_target,
        "seed": int(seed),
        "skipped_lines": {
            "left": left.skipped,
            "right": right.skipped,
            "skin": skin.skipped,
            **({"torso": torso.skipped} if torso is not None else {}),
        },
        "skin_lines": len(skin),
        "contacts": len(skin.pressure),
        "fake_taxel_contacts": int(_fake_contacts(skin).sum()),
        "ignored_skin_part_contacts": _ignored_part_contacts(skin),
        "events_dropped_before_arms": dropped_before,
        "events_dropped_outside_trajectories": dropped_outside,
        "records_merged": merged,
        "records": len(df),
        "trajectory_method": traj_method,
        "split_method": split_method,
        "trajectories": int(df["trajectory"].nunique()),
        "split_records": {s: int((split == s).sum()) for s in ("train", "test")},
        "split_trajectories": {
            s: sorted(int(x) for x in np.unique(df["trajectory"][split == s])) for s in ("train", "test")
        },
        "time_span_s": [float(df["time"].iloc[0]), float(df["time"].iloc[-1])],
        "torso": None
        if torso is None
        else {"lines": len(torso), "joints_per_line": int(torso.values.shape[1])},
        "manifest": None
        if manifest is None
        else {k: manifest.get(k) for k in ("seed", "model") if k in manifest},
    }
    _write_parquet(df, out, meta)
    return meta


def _touch_matrix(skin: yarp.SkinDump) -> np.ndarray:
    """(lines, 42) uint8: 1 where an event's taxels touch region r (thesis §4.1.1)."""
    out = np.zeros((len(skin), body.N_REGIONS), dtype=np.uint8)
    if skin.taxels.size:
        part = skin.skin_part[skin.taxel_contact]
        reg = body.region_numbers(part, skin.taxels).astype(np.int64)
        hit = reg > 0
        out[skin.taxel_line[hit], reg[hit] - 1] = 1
    return out


def _fake_contacts(skin: yarp.SkinDump) -> np.ndarray:
    """(C,) bool: contacts that list the fake taxel id (iCub_SIM's "no taxel")."""
    fake = np.zeros(len(skin.pressure), dtype=bool)
    hit = skin.taxels == body.FAKE_TAXEL
    fake[skin.taxel_contact[hit]] = True
    return fake


def _ignored_part_contacts(skin: yarp.SkinDump) -> int:
    """Contacts on a skin part without regions (not 1, 2, 4, 5; thesis §4.1.1)."""
    return int((~np.isin(skin.skin_part, list(map(int, body.REGION_SKIN_PARTS)))).sum())


def _write_parquet(df: pd.DataFrame, out: str | os.PathLike[str], meta: dict[str, Any]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    md = dict(table.schema.metadata or {})
    md[METADATA_KEY.encode()] = json.dumps(meta).encode()
    table = table.replace_schema_metadata(md)
    with atomic_path(out) as tmp:
        pq.write_table(table, tmp)


# ---------------------------------------------------------------------------------------- dataset


def load(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a dataset written by :func:`prepare`; ``df.attrs["bodyschema"]`` holds its metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        raise DatasetError(f"{p}: dataset file not found; expected a Parquet file from 'prepare'")
    try:
        table = pq.read_table(p)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"{p}: not a Parquet file ({exc}); expected a dataset from 'prepare'") from exc
    raw = (table.schema.metadata or {}).get(METADATA_KEY.encode())
    if raw is None:
        raise DatasetError(
            f"{p}: Parquet file without '{METADATA_KEY}' metadata; expected one from 'prepare'"
        )
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{p}: '{METADATA_KEY}' metadata is not JSON; expected a JSON object") from exc
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetError(
            f"{p}: missing columns {missing[:5]}{'...' if len(missing) > 5 else ''}; "
            "expected a dataset from 'prepare'"
        )
    df = table.to_pandas()
    df.attrs[METADATA_KEY] = meta
    return df


def learning_pairs(df: pd.DataFrame, touch_target: str | None = None) -> Pairs:
    """Pairs of consecutive records (t, t+1) within one trajectory and split (thesis §3.3).

    ``touch_target``: ``"next"`` (touch at t+1) or ``"current"`` (touch at t); None: the dataset's
    metadata, else ``"next"``.
    """
    if touch_target is None:
        touch_target = df.attrs.get(METADATA_KEY, {}).get("touch_target", "next")
    if touch_target not in TOUCH_TARGETS:
        raise DatasetError(f"touch_target={touch_target!r}; expected one of {TOUCH_TARGETS}")
    missing = [c for c in COLUMNS if c not in df]
    if missing:
        raise DatasetError(f"data frame lacks columns {missing[:5]}; expected a dataset from 'prepare'")
    q = df[list(body.JOINT_NAMES)].to_numpy(dtype=np.float64)
    touch = df[list(body.REGION_COLUMNS)].to_numpy(dtype=np.uint8)
    traj = df["trajectory"].to_numpy(dtype=np.int64)
    split = df["split"].to_numpy(dtype=object).astype(str)
    time = df["time"].to_numpy(dtype=np.float64)
    ok = (traj[1:] == traj[:-1]) & (split[1:] == split[:-1]) & (time[1:] >= time[:-1])
    i = np.flatnonzero(ok)
    j = i + 1
    return Pairs(
        q=q[i],
        action=q[j] - q[i],
        q_next=q[j],
        touch=touch[j] if touch_target == "next" else touch[i],
        touch_now=touch[i],
        split=split[i],
        trajectory=traj[i],
        time=time[i],
        touch_target=touch_target,
    )


# ---------------------------------------------------------------------------------------- inspect


def _is_skin(folder: Path) -> bool:
    info = folder / "info.log"
    if info.is_file():
        try:
            port = yarp.read_info(info).port or ""
        except yarp.YarpError:
            port = ""
        if "skin" in port:
            return True
    if "skin" in folder.name:
        return True
    with open(folder / "data.log", "rb") as fh:
        return b"(" in fh.read(1 << 16)


def _inspect_skin(folder: Path, stamp: str | None, skip_bad: bool, progress: bool) -> dict[str, Any]:
    d = yarp.read_skin_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress)
    touch = _touch_matrix(d)
    parts, counts = np.unique(d.skin_part, return_counts=True)
    t = d.time()
    return {
        "kind": "skin_events",
        "path": d.path,
        "lines": len(d) + d.skipped,  # non-empty lines: each is parsed or skipped
        "parsed_lines": len(d),
        "stamps": list(d.stamps),
        "stamp": d.stamp,
        "lines_with_contacts": int((d.n_contacts > 0).sum()),
        "contacts": len(d.pressure),
        "contacts_per_skin_part": {int(p): int(c) for p, c in zip(parts, counts, strict=True)},
        "region_counts": {r + 1: int(touch[:, r].sum()) for r in range(body.N_REGIONS)},
        "fake_taxel_contacts": int(_fake_contacts(d).sum()),
        "ignored_skin_part_contacts": _ignored_part_contacts(d),
        "skipped": d.skipped,
        "skipped_lines": d.skipped_lines,
        "time_span_s": [float(t[0]), float(t[-1])] if len(t) else None,
    }


def _inspect_vector(folder: Path, stamp: str | None, skip_bad: bool, progress: bool) -> dict[str, Any]:
    d = yarp.read_vector_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress)
    t = d.time()
    return {
        "kind": "vector",
        "path": d.path,
        "lines": len(d) + d.skipped,  # non-empty lines: each is parsed or skipped
        "parsed_lines": len(d),
        "joints_per_line": int(d.values.shape[1]),
        "stamps_per_line": len(d.stamps),
        "stamps": list(d.stamps),
        "stamp": d.stamp,
        "time_span_s": [float(t[0]), float(t[-1])] if len(t) else None,
        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "skipped": d.skipped,
        "skipped_lines": d.skipped_lines,
    }


def _inspect_dataset(path: Path) -> dict[str, Any]:
    df = load(path)
    touch = df[list(body.REGION_COLUMNS)].to_numpy()
    return {
        "kind": "dataset",
        "path": str(path),
        "records": len(df),
        "trajectories": int(df["trajectory"].nunique()),
        "split_records": {s: int((df["split"] == s).sum()) for s in ("train", "test")},
        "split_trajectories": {
            s: int(df.loc[df["split"] == s, "trajectory"].nunique()) for s in ("train", "test")
        },
        "touch_rate": {
            c: float(touch[:, i].mean()) if len(df) else 0.0 for i, c in enumerate(body.REGION_COLUMNS)
        },
        "records_with_touch": int(touch.any(axis=1).sum()),
        "metadata": df.attrs[METADATA_KEY],
    }


def _region_counts(numbers: Any) -> dict[int, int]:
    """{region 1..42: how many of ``numbers`` name it}, every region listed (None and others dropped)."""
    counts = Counter(int(n) for n in numbers if n is not None)
    return {r.number: counts.get(r.number, 0) for r in body.REGIONS}


def inspect_path(
    path: str | os.PathLike[str], *, stamp: str | None = None, skip_bad: bool = False, progress: bool = True
) -> dict[str, Any]:
    """A JSON-able summary of a dump folder or ``data.log``, a recording folder or a ``.parquet`` dataset."""
    p = Path(path)
    if p.is_file() and p.suffix == ".parquet":
        return _inspect_dataset(p)
    if p.is_file() and p.name in ("data.log", "info.log"):
        p = p.parent
    if p.is_dir() and (p / "data.log").is_file():
        if _is_skin(p):
            return _inspect_skin(p, stamp, skip_bad, progress)
        return _inspect_vector(p, stamp, skip_bad, progress)
    if p.is_dir():
        ports = sorted(c for c in p.iterdir() if c.is_dir() and (c / "data.log").is_file())
        if not ports:
            raise DatasetError(f"{p}: no dump folders (with data.log) inside; expected a recording")
        out: dict[str, Any] = {"kind": "recording", "path": str(p), "ports": {}}
        for c in ports:
            out["ports"][c.name] = inspect_path(c, stamp=stamp, skip_bad=skip_bad, progress=progress)
        manifest = read_manifest(p)
        if manifest is not None:
            trajs = manifest["trajectories"]
            out["manifest"] = {
                "seed": manifest.get("seed"),
                "model": manifest.get("model"),
                "trajectories": len(trajs),
                "robot_time_s": float(sum(t["end"] - t["start"] for t in trajs)),
                "touching_arm": dict(Counter(str(t.get("touching_arm")) for t in trajs)),
                # region distribution over trajectories: {region 1..42: trajectories}
                "target_region_counts": _region_counts(t.get("target_region") for t in trajs),
                "touched_region_counts": _region_counts(
                    r for t in trajs for r in set(t.get("touched_regions") or ())
                ),
                "reached_target": sum(
                    t.get("target_region") in (t.get("touched_regions") or ()) for t in trajs
                ),
            }
        return out
    raise DatasetError(
        f"{p}: not found or not recognised; expected a dump folder, data.log, recording folder or .parquet"
    )

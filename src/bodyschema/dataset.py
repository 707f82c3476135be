"""Turn a recording (dumper layout) into one Parquet dataset of records, and records into learning pairs.

Merge (thesis §4.1): the skin stream is the slower one, so there is one record per ``skin_events`` line,
at that line's time ``t_e``; each arm contributes its latest state at or before ``t_e``
(``np.searchsorted(t_arm, t_e, side="right") - 1``). Events before both arms have a state are dropped
and counted. The 14 joints are the first 7 values (deg) of each arm's 16-value state Vector, left then
right (``body.JOINT_NAMES``). Touch: region ``r`` (1..42, thesis Table B.1) is 1 when any taxel id of the
event lies in it (``body.region_numbers``); fake taxels (id 10000) and skin parts other than 1, 2, 4, 5
carry no region and are only counted (over the whole skin dump, dropped events included; a contact may
be counted in both).

Staleness: an event pairs only with arm states at most a bound older than it, ``t_e - t_arm <= b``;
by default ``b`` = 5 x the arm stream's median period (100 ms at 50 Hz), settable. Events beyond it
(after a stream stops early, or in a gap inside a trajectory) are dropped and counted per arm; when
more than 1 % of the events (those with both arms' states, inside a trajectory) are, ``prepare`` fails
naming the stream and its time span, unless ``skip_bad``.

Checks (errors naming file and line; with ``skip_bad`` counted skips): an arm state with one of its 7
joints outside thesis Table A.1's range by more than 10 deg (radians, or another robot), a contact
naming a body part or skin part id that does not exist, a missing ``info.log``, arm and skin streams
with no time in common (always an error), and what :mod:`bodyschema.yarp` checks.

Memory: the dumps are read in blocks (:func:`bodyschema.yarp.iter_vector_dump`); what is kept grows
with the skin events (their times and touch bits, each arm's state at each event) and the arm stamps.

Trajectories: from ``manifest.json`` when present (a record belongs to the trajectory whose
``[start, end]`` holds its time, s; records in none are dropped and counted), otherwise a new trajectory
starts after every gap > 1 s in either arm stream, otherwise there is one. Subsampling keeps every k-th
record of each trajectory, starting with its first (thesis: k = 5).

Split (thesis: train:test = 3:1) by whole trajectories: the trajectories are shuffled with
``numpy.random.default_rng(seed)`` and the first ``max(1, round(n / 4))`` are "test". A recording of a
single trajectory (like the 2015 iCub_SIM one) is first cut into 4 contiguous blocks of (nearly) equal
record counts, numbered 0..3 as trajectories, so that both splits exist and no pair spans two blocks.

Taxels (``taxels=True``, ``prepare --taxels``): beside the 42 regions, each record keeps which of the
hands' and forearms' 736 taxels (:data:`bodyschema.body.TAXELS`) its event lists, bit-packed in the
column ``taxels`` (92 bytes a record, :func:`taxel_matrix` unpacks them). A listed id that is none of
them (and not the fake taxel) on a hand or forearm is a bad line: an error naming it, or with
``skip_bad`` a counted skip.

Learning pairs (thesis §3.3): input ``(q_t, a_t = q_{t+1} - q_t)``, targets ``(q_{t+1}, touch_{t+1})``,
from consecutive records of one trajectory; ``touch_target="current"`` takes touch at t instead (the
variant of the thesis code).
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import bodyschema
from bodyschema import body, yarp
from bodyschema._io import atomic_path, check_output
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
    "summary",
    "taxel_matrix",
]

#: Folder of each stream in a recording; "torso" is optional and only reported.
DEFAULT_FOLDERS = {
    "left": "joints_leftArm",
    "right": "joints_rightArm",
    "skin": "skin_events",
    "torso": "joints_torso",
}
#: The column of per-taxel touch bits (``prepare --taxels``).
TAXEL_COLUMN = "taxels"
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
#: Default staleness bound, in median periods of the arm stream (5 x 20 ms = 100 ms at 50 Hz).
STALENESS_PERIODS = 5
#: Largest fraction of events that may be dropped as stale without ``skip_bad``.
STALE_LIMIT = 0.01
#: Stale stretches listed in the metadata (those with the most events).
MAX_SPANS = 20
#: Margin (deg) around thesis Table A.1's joint range beyond which an arm state is a units mistake.
RANGE_MARGIN_DEG = 10.0
ARMS = body.ARMS


class DatasetError(BodyschemaError):
    """A recording, manifest or dataset file that cannot become (or is not) a bodyschema dataset."""


@dataclass
class Pairs:
    """Learning pairs: ``q`` (N, 14) deg at t, ``action`` = q_{t+1} - q_t (N, 14) deg, ``q_next`` (N, 14)
    deg, ``touch`` (N, 42) uint8 target (t+1, or t for ``touch_target="current"``), ``touch_now`` (N, 42)
    touch at t, ``split`` (N,) ``"train"``/``"test"``, ``trajectory`` (N,) int, ``time`` (N,) s of t;
    ``taxels`` and ``taxels_now`` (N, 736) uint8: the per-taxel touch bits (:data:`bodyschema.body.TAXELS`
    order) at the touch target's record and at t, for ``learning_pairs(..., taxels=True)``, else None."""

    q: np.ndarray
    action: np.ndarray
    q_next: np.ndarray
    touch: np.ndarray
    touch_now: np.ndarray
    split: np.ndarray
    trajectory: np.ndarray
    time: np.ndarray
    touch_target: str = "next"
    taxels: np.ndarray | None = None
    taxels_now: np.ndarray | None = None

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
            None if self.taxels is None else self.taxels[m],
            None if self.taxels_now is None else self.taxels_now[m],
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
        target, touched = t.get("target_region"), t.get("touched_regions")
        listed = touched is None or (isinstance(touched, list) and all(_is_region(r) for r in touched))
        if not listed or not (target is None or _is_region(target)):
            raise DatasetError(
                f"{path}: trajectory {i} has target_region {target!r} and touched_regions "
                f"{touched!r}; expected a region number 1..{body.N_REGIONS} (or null) and a list of them"
            )
    return manifest


def _is_region(r: Any) -> bool:
    return isinstance(r, int) and not isinstance(r, bool) and 1 <= r <= body.N_REGIONS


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


@dataclass
class _SkinScan:
    """What :func:`prepare` keeps of a skin dump, per kept line: time (s), packed touch bits, line number."""

    path: str
    time: np.ndarray
    touch_bits: np.ndarray  # (n, 6) uint8, np.packbits of the (n, 42) touch matrix
    taxel_bits: np.ndarray | None  # (n, 92) uint8, np.packbits of the (n, 736) taxel matrix, or None
    lines: np.ndarray
    stamps: tuple[str, ...]
    stamp: str
    skipped: int
    skipped_lines: list[int]
    repeated: int  # lines dropped as repeats of the line before (bodyschema.yarp)
    contacts: int
    fake_taxel_contacts: int
    ignored_skin_part_contacts: int
    unknown_id_lines: int
    unknown_taxel_lines: int


@dataclass
class _ArmScan:
    """What :func:`prepare` keeps of an arm dump: every kept line's time (s) and, per skin event, the
    arm's latest state at or before it (7 joints, deg; NaN before the arm's first state) and that
    state's time (s; -inf before the first state)."""

    path: str
    times: np.ndarray
    q: np.ndarray
    state_time: np.ndarray
    stamps: tuple[str, ...]
    stamp: str
    lines: int
    skipped: int
    skipped_lines: list[int]
    repeated: int  # lines dropped as repeats of the line before (bodyschema.yarp)
    out_of_range_lines: int


_SKIN_PART_IDS = np.array(sorted(int(p) for p in body.SkinPart))
_BODY_PART_IDS = np.array(sorted(int(p) for p in body.BodyPart))


def _check_info(folder: Path, skip_bad: bool) -> bool:
    """Whether ``folder`` has its ``info.log``; without one, an error unless ``skip_bad``."""
    if (folder / "info.log").is_file() or not (folder / "data.log").is_file():
        return True
    if not skip_bad:
        raise DatasetError(
            f"{folder / 'info.log'}: file not found; expected the dumper's info.log beside data.log "
            "(--skip-bad reads data.log alone, its stamps guessed from the lines)"
        )
    return False


def _skin_ids_ok(d: yarp.SkinDump, skip_bad: bool) -> np.ndarray:
    """(lines,) bool: lines whose contacts name only existing body part and skin part ids
    (:class:`body.BodyPart`, :class:`body.SkinPart`); a bad one raises unless ``skip_bad``."""
    ok_contact = np.isin(d.contact_ids[:, 1], _BODY_PART_IDS) & np.isin(d.contact_ids[:, 3], _SKIN_PART_IDS)
    ok = np.ones(len(d), dtype=bool)
    if ok_contact.all():
        return ok
    c = int(np.flatnonzero(~ok_contact)[0])
    if not skip_bad:
        bp, sp = int(d.contact_ids[c, 1]), int(d.contact_ids[c, 3])
        what = f"body part {bp}" if bp not in _BODY_PART_IDS else f"skin part {sp}"
        raise DatasetError(
            f"{d.path}, line {int(d.line_numbers[d.contact_line[c]])}: contact with {what}, which does not "
            f"exist; expected body parts {_BODY_PART_IDS.tolist()} and skin parts {_SKIN_PART_IDS.tolist()}"
        )
    ok[d.contact_line[~ok_contact]] = False
    return ok


def _scan_skin(
    folder: Path, stamp: str | None, skip_bad: bool, progress: bool, taxels: bool = False
) -> _SkinScan:
    """Stream a skin dump: per kept line its time, touch bits (and with ``taxels`` taxel bits) and line
    number, and the counts."""
    times, bits, lines, tbits = [], [], [], []
    skipped: list[int] = []
    contacts = fake = ignored = unknown = repeated = unknown_taxel = 0
    d: yarp.SkinDump | None = None
    for d in yarp.iter_skin_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress):
        skipped.extend(d.skipped_lines)
        repeated += len(d.repeated_lines)
        contacts += len(d.pressure)
        fake += int(_fake_contacts(d).sum())
        ignored += _ignored_part_contacts(d)
        ok = _skin_ids_ok(d, skip_bad)
        touch = _touch_matrix(d)
        if not ok.all():
            unknown += int((~ok).sum())
            skipped.extend(int(x) for x in d.line_numbers[~ok])
        if taxels:
            known = _taxel_ids_ok(d, skip_bad)
            unknown_taxel += int((ok & ~known).sum())
            skipped.extend(int(x) for x in d.line_numbers[ok & ~known])
            ok &= known
            tbits.append(np.packbits(_taxel_matrix(d)[ok], axis=1))
        times.append(d.time()[ok])
        bits.append(np.packbits(touch[ok], axis=1))
        lines.append(d.line_numbers[ok])
    assert d is not None  # the reader yields at least one block or raises
    return _SkinScan(
        path=d.path,
        time=np.concatenate(times),
        touch_bits=np.concatenate(bits),
        taxel_bits=np.concatenate(tbits) if taxels else None,
        lines=np.concatenate(lines),
        stamps=d.stamps,
        stamp=d.stamp,
        skipped=len(skipped),
        skipped_lines=sorted(skipped),
        repeated=repeated,
        contacts=contacts,
        fake_taxel_contacts=fake,
        ignored_skin_part_contacts=ignored,
        unknown_id_lines=unknown,
        unknown_taxel_lines=unknown_taxel,
    )


def _in_range(d: yarp.VectorDump, skip_bad: bool) -> np.ndarray:
    """(lines,) bool: arm states whose 7 joints (deg) are finite and within thesis Table A.1's range
    widened by :data:`RANGE_MARGIN_DEG` on each side; a bad one raises unless ``skip_bad``."""
    q = d.values[:, :ARM_JOINTS]
    lo = np.array([lo for lo, _ in body.ARM_LIMITS_DEG]) - RANGE_MARGIN_DEG
    hi = np.array([hi for _, hi in body.ARM_LIMITS_DEG]) + RANGE_MARGIN_DEG
    bad = ~((q >= lo) & (q <= hi))  # NaN is bad too
    rows = bad.any(axis=1)
    if rows.any() and not skip_bad:
        i = int(np.flatnonzero(rows)[0])
        j = int(np.flatnonzero(bad[i])[0])
        lo_j, hi_j = body.ARM_LIMITS_DEG[j]
        raise DatasetError(
            f"{d.path}, line {int(d.line_numbers[i])}: {body.ARM_JOINT_KINDS[j]} is {q[i, j]:.6g}, outside "
            f"its range [{lo_j:g}, {hi_j:g}] deg (thesis Table A.1) by more than {RANGE_MARGIN_DEG:g} deg; "
            "expected iCub arm joint angles in deg (radians, or another robot?)"
        )
    return ~rows


def _scan_arm(
    folder: Path, t_skin: np.ndarray, stamp: str | None, skip_bad: bool, progress: bool
) -> _ArmScan:
    """Stream an arm dump; pair each skin event time in ``t_skin`` (sorted, s) with the arm's latest
    state at or before it (``searchsorted(t_arm, t_e, side="right") - 1``), one block at a time: a
    block resolves the events before its last state, the rest wait for the next block."""
    n = len(t_skin)
    q = np.full((n, ARM_JOINTS), np.nan)
    state_time = np.full(n, -np.inf)
    times: list[np.ndarray] = []
    skipped: list[int] = []
    out_of_range = lines = repeated = 0
    pos = 0  # first skin event not yet paired
    carry: tuple[np.ndarray, np.ndarray] | None = None  # the last state so far: (time (1,), q (1, 7))
    d: yarp.VectorDump | None = None
    for d in yarp.iter_vector_dump(
        folder, stamp=stamp, expected_size=body.ARM_STATE_SIZE, skip_bad=skip_bad, progress=progress
    ):
        lines += len(d) + d.skipped + len(d.repeated_lines)
        skipped.extend(d.skipped_lines)
        repeated += len(d.repeated_lines)
        ok = _in_range(d, skip_bad)
        if not ok.all():
            out_of_range += int((~ok).sum())
            skipped.extend(int(x) for x in d.line_numbers[~ok])
        t, v = d.time()[ok], d.values[ok, :ARM_JOINTS]
        if not len(t):
            continue
        times.append(t)
        if carry is not None:
            t, v = np.concatenate([carry[0], t]), np.concatenate([carry[1], v])
        hi = int(np.searchsorted(t_skin, t[-1], side="left"))
        if hi > pos:
            j = np.searchsorted(t, t_skin[pos:hi], side="right") - 1
            have = j >= 0
            q[pos:hi][have] = v[j[have]]
            state_time[pos:hi][have] = t[j[have]]
            pos = hi
        carry = (t[-1:], v[-1:])
    if carry is not None and pos < n:
        q[pos:] = carry[1]
        state_time[pos:] = carry[0]
    assert d is not None  # the reader yields at least one block or raises
    return _ArmScan(
        path=d.path,
        times=np.concatenate(times) if times else np.zeros(0),
        q=q,
        state_time=state_time,
        stamps=d.stamps,
        stamp=d.stamp,
        lines=lines,
        skipped=len(skipped),
        skipped_lines=sorted(skipped),
        repeated=repeated,
        out_of_range_lines=out_of_range,
    )


def _scan_torso(folder: Path, stamp: str | None, skip_bad: bool, progress: bool) -> dict[str, Any]:
    """Lines, joints per line, skipped and repeated lines of the (optional) torso dump, streamed."""
    lines = skipped = repeated = width = 0
    for d in yarp.iter_vector_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress):
        lines += len(d)
        skipped += d.skipped
        repeated += len(d.repeated_lines)
        width = int(d.values.shape[1])
    return {"lines": lines, "joints_per_line": width, "skipped": skipped, "repeated": repeated}


def _median_period(t: np.ndarray) -> float | None:
    """Median interval (s) between consecutive states; None with fewer than two."""
    return float(np.median(np.diff(t))) if len(t) >= 2 else None


def _stale_spans(
    name: str, arm: _ArmScan, stale: np.ndarray, t_skin: np.ndarray, traj: np.ndarray | None
) -> list[dict[str, Any]]:
    """The arm's stretches without a fresh state that ``stale`` events fell into, most events first:
    each ``{"stream", "kind": "gap"|"ends early", "from", "to" (s; None: the stream ended), "events",
    "trajectory"}``; one stretch per last state before it."""
    st = arm.state_time[stale]
    if not len(st):
        return []
    starts, first, counts = np.unique(st, return_index=True, return_counts=True)
    nxt = np.searchsorted(arm.times, starts, side="right")
    spans = []
    for s, f, c, k in zip(starts.tolist(), first.tolist(), counts.tolist(), nxt.tolist(), strict=True):
        ends = k >= len(arm.times)
        spans.append(
            {
                "stream": name,
                "kind": "ends early" if ends else "gap",
                "from": s,
                "to": None if ends else float(arm.times[k]),
                "events": c,
                "last_event": float(t_skin[stale][f:][:c][-1]),
                "trajectory": None if traj is None else int(traj[stale][f]),
            }
        )
    spans.sort(key=lambda d: -d["events"])
    return spans


def _describe_span(span: dict[str, Any], t0: float) -> str:
    """One phrase naming a stale stretch and its time span (stamps in s, and s into the recording)."""

    def at(t: float) -> str:
        return f"{t:.3f} ({t - t0:.2f} s into the recording)"

    where = "" if span["trajectory"] is None else f" inside trajectory {span['trajectory']}"
    if span["kind"] == "ends early":
        return (
            f"{span['stream']} ends early: its last state is at {at(span['from'])} while skin events go on "
            f"to {at(span['last_event'])} ({span['events']} events)"
        )
    return (
        f"{span['stream']} has a gap of {span['to'] - span['from']:.3f} s from {at(span['from'])} to "
        f"{span['to']:.3f}{where} ({span['events']} events)"
    )


def _check_overlap(name: str, t_arm: np.ndarray, t_skin: np.ndarray) -> None:
    """An arm stream and the skin stream must share time: disjoint spans are streams of two recordings."""
    if not len(t_arm) or not len(t_skin):
        return
    if t_arm[-1] < t_skin[0] or t_arm[0] > t_skin[-1]:
        raise DatasetError(
            f"{name} spans stamps {t_arm[0]:.3f}-{t_arm[-1]:.3f} s and skin_events {t_skin[0]:.3f}-"
            f"{t_skin[-1]:.3f} s: no time in common; expected the streams of one recording"
        )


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
    max_staleness_s: float | None = None,
    overwrite: bool = True,
    taxels: bool = False,
) -> dict[str, Any]:
    """Merge a recording's arm and skin dumps into records and write them as one Parquet file ``out``.

    See the module docstring for the merge, the staleness bound (``max_staleness_s``, s; None: 5x each
    arm's median period), trajectories, subsampling (``every`` = k) and the split (``seed``). ``stamp``
    picks the dumps' time stamp (None: rx when present). ``touch_target`` is stored for
    :func:`learning_pairs`. ``skip_bad`` skips and counts bad lines and lets more than 1 % of the events
    be dropped as stale. ``out`` may be missing or a dataset (replaced, atomically, only with
    ``overwrite``); anything else is refused (:func:`bodyschema._io.check_output`). The dumps are read
    in blocks (memory grows with the number of skin events, not with the size of the files).
    ``taxels``: keep the per-taxel touch bits too (module docstring). Returns the metadata written into
    the file (key ``bodyschema``).
    """
    if not isinstance(every, int | np.integer) or every < 1:
        raise DatasetError(f"every={every!r}; expected an integer k >= 1")
    if touch_target not in TOUCH_TARGETS:
        raise DatasetError(f"touch_target={touch_target!r}; expected one of {TOUCH_TARGETS}")
    if max_staleness_s is not None and not (
        isinstance(max_staleness_s, int | float) and math.isfinite(max_staleness_s) and max_staleness_s > 0
    ):
        raise DatasetError(f"max_staleness_s={max_staleness_s!r}; expected a bound > 0 s")
    rec = Path(recording)
    if not rec.is_dir():
        raise DatasetError(f"{rec}: recording folder not found; expected a folder of dumper port folders")
    check_output(out, "dataset", overwrite=overwrite)
    names = _folders(folders)
    torso_dir = rec / names["torso"]
    no_info = [k for k in ("left", "right", "skin") if not _check_info(rec / names[k], skip_bad)]
    try:
        skin = _scan_skin(rec / names["skin"], stamp, skip_bad, progress, taxels)
        t_skin = skin.time
        left, right = (_scan_arm(rec / names[arm], t_skin, stamp, skip_bad, progress) for arm in ARMS)
        torso = (
            _scan_torso(torso_dir, stamp, skip_bad, progress) if (torso_dir / "data.log").is_file() else None
        )
    except yarp.YarpError as exc:
        raise DatasetError(f"cannot read the recording {rec}: {exc}") from exc
    manifest = read_manifest(rec)
    arms = {"left": left, "right": right}
    for arm in ARMS:
        _check_overlap(names[arm], arms[arm].times, t_skin)

    have = np.isfinite(left.state_time) & np.isfinite(right.state_time)
    dropped_before = int((~have).sum())
    traj_all = np.full(len(t_skin), -1, dtype=np.int64)
    traj_all[have], traj_method = _trajectories(t_skin[have], [left.times, right.times], manifest)
    inside = traj_all >= 0
    dropped_outside = int((have & ~inside).sum())
    candidate = have & inside

    # staleness (module docstring): an event pairs only with states at most the bound older than it
    bounds: dict[str, float | None] = {}
    stale_by: dict[str, np.ndarray] = {}
    for arm in ARMS:
        period = _median_period(arms[arm].times)
        bound = max_staleness_s if max_staleness_s is not None else None
        if bound is None and period is not None:
            bound = STALENESS_PERIODS * period
        bounds[arm] = bound
        age = t_skin - arms[arm].state_time
        stale_by[arm] = candidate & (age > bound) if bound is not None else np.zeros(len(t_skin), bool)
    stale = stale_by["left"] | stale_by["right"]
    n_candidates, n_stale = int(candidate.sum()), int(stale.sum())
    t0 = min(float(a[0]) for a in (t_skin, left.times, right.times) if len(a)) if len(t_skin) else 0.0
    spans = [
        s
        for arm in ARMS
        for s in _stale_spans(
            names[arm], arms[arm], stale_by[arm], t_skin, traj_all if manifest is not None else None
        )
    ]
    spans.sort(key=lambda d: -d["events"])
    if n_candidates and n_stale > STALE_LIMIT * n_candidates and not skip_bad:
        per = ", ".join(
            f"{names[a]} {int(stale_by[a].sum())} (bound {1e3 * bounds[a]:.0f} ms)"
            for a in ARMS
            if bounds[a] is not None
        )
        raise DatasetError(
            f"{rec}: {n_stale} of {n_candidates} skin events ({100 * n_stale / n_candidates:.1f} %) have no "
            f"arm state within the staleness bound ({per}): "
            + "; ".join(_describe_span(s, t0) for s in spans[:2])
            + f"; expected at most {100 * STALE_LIMIT:g} % (--skip-bad drops them, --max-staleness MS "
            "sets the bound)"
        )
    keep_rows = candidate & ~stale
    rows = np.flatnonzero(keep_rows)
    traj = traj_all[rows]
    merged = len(rows)
    keep = _subsample(traj, every)
    rows, traj = rows[keep], traj[keep]
    if len(rows) == 0:
        raise DatasetError(
            f"{rec}: no records ({len(t_skin)} skin events, {dropped_before} before both arms had a state, "
            f"{dropped_outside} outside the manifest's trajectories, {n_stale} without a fresh arm state); "
            "expected skin events during arm data"
        )
    traj, split, split_method = _split(traj, seed)

    q = np.concatenate([left.q[rows], right.q[rows]], axis=1)
    touch = np.unpackbits(skin.touch_bits[rows], axis=1, count=body.N_REGIONS)
    df = pd.DataFrame({"time": t_skin[rows], "trajectory": traj.astype(np.int64), "split": split})
    joints = pd.DataFrame(q, columns=list(body.JOINT_NAMES))
    touch_df = pd.DataFrame(touch, columns=list(body.REGION_COLUMNS))
    df = pd.concat([df, joints, touch_df], axis=1)
    del q, touch, joints, touch_df
    taxel_meta = None
    if skin.taxel_bits is not None:
        packed = np.ascontiguousarray(skin.taxel_bits[rows])
        df[TAXEL_COLUMN] = [bytes(r) for r in packed]
        hours = (float(df["time"].iloc[-1]) - float(df["time"].iloc[0])) / 3600.0
        taxel_meta = {
            "taxels": body.N_TAXELS,
            "bytes_per_record": int(packed.shape[1]),
            "bytes_per_hour": float(packed.nbytes / hours) if hours > 0 else None,
            "records_touching": int(packed.any(axis=1).sum()),
            "taxels_touched": int(np.unpackbits(packed, axis=1, count=body.N_TAXELS).any(axis=0).sum()),
        }

    streams = {"left": left, "right": right, "skin": skin}
    meta: dict[str, Any] = {
        "format": "bodyschema dataset 1",
        "bodyschema_version": bodyschema.__version__,
        "recording": str(rec),
        # the simulator's hand geometry for a simulated recording (its manifest), None for a real one
        "hands": manifest.get("hands") if manifest is not None else None,
        # what the simulator's skin reported ("taxel", "region"), None for a real recording
        "skin": manifest.get("skin") if manifest is not None else None,
        # the per-taxel touch bits (prepare --taxels), None without them
        "taxel_bits": taxel_meta,
        "sources": {k: _source(rec / names[k]) for k in ("left", "right", "skin")}
        | ({"torso": _source(torso_dir)} if torso is not None else {}),
        "stamps": {k: s.stamp for k, s in streams.items()},
        "stamps_present": {k: list(s.stamps) for k, s in streams.items()},
        "every": int(every),
        "touch_target": touch_target,
        "seed": int(seed),
        "skipped_lines": {
            **{k: s.skipped for k, s in streams.items()},
            **({"torso": torso["skipped"]} if torso is not None else {}),
        },
        # lines that repeat the line before whole, dropped (the same envelope with a new payload is kept)
        "repeated_lines": {
            **{k: s.repeated for k, s in streams.items()},
            **({"torso": torso["repeated"]} if torso is not None else {}),
        },
        "bad_lines": {
            "left_out_of_range": left.out_of_range_lines,
            "right_out_of_range": right.out_of_range_lines,
            "skin_unknown_ids": skin.unknown_id_lines,
            "skin_unknown_taxels": skin.unknown_taxel_lines,
        },
        "missing_info_log": no_info,
        "skin_lines": len(t_skin),
        "contacts": skin.contacts,
        "fake_taxel_contacts": skin.fake_taxel_contacts,
        "ignored_skin_part_contacts": skin.ignored_skin_part_contacts,
        "events_dropped_before_arms": dropped_before,
        "events_dropped_outside_trajectories": dropped_outside,
        "events_dropped_stale": {"left": int(stale_by["left"].sum()), "right": int(stale_by["right"].sum())},
        "staleness": {
            "bound_s": bounds,
            "bound_from": "--max-staleness"
            if max_staleness_s is not None
            else f"{STALENESS_PERIODS}x median",
            "median_period_s": {a: _median_period(arms[a].times) for a in ARMS},
            "events": n_candidates,
            "dropped": n_stale,
            "limit_fraction": STALE_LIMIT,
            "spans": spans[:MAX_SPANS],
        },
        "stream_spans_s": {
            k: [float(t[0]), float(t[-1])] if len(t) else None
            for k, t in (("left", left.times), ("right", right.times), ("skin", t_skin))
        },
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
        else {"lines": torso["lines"], "joints_per_line": torso["joints_per_line"]},
        "manifest": None
        if manifest is None
        else {k: manifest.get(k) for k in ("seed", "model") if k in manifest},
    }
    _write_parquet(df, out, meta)
    return meta


def summary(meta: dict[str, Any], out: str | os.PathLike[str] | None = None) -> list[str]:
    """A few lines for a reader of :func:`prepare`'s metadata ``meta``: what was kept, what was dropped
    and skipped and why, the staleness bound, and ``out`` (the full metadata is in the file and in
    ``inspect``)."""
    sr, st = meta["split_records"], meta["staleness"]
    stale = meta["events_dropped_stale"]
    bound = ", ".join(
        f"{a} {1e3 * b:.0f} ms" if b is not None else f"{a} none" for a, b in st["bound_s"].items()
    )
    lines = [
        f"{meta['records']} records ({sr['train']} train, {sr['test']} test) in {meta['trajectories']} "
        f"trajectories ({meta['trajectory_method']}; split: {meta['split_method']}): 1 in {meta['every']} "
        f"of {meta['records_merged']} merged from {meta['skin_lines']} skin events",
        f"dropped events: {meta['events_dropped_before_arms']} before both arms had a state, "
        f"{meta['events_dropped_outside_trajectories']} outside the trajectories, "
        f"{st['dropped']} stale (left {stale['left']}, right {stale['right']}; bound {bound})",
    ]
    for span in st["spans"][:2]:
        t0 = min(s[0] for s in meta["stream_spans_s"].values() if s)
        lines.append(f"stale: {_describe_span(span, t0)}")
    skipped = {k: v for k, v in meta["skipped_lines"].items() if v}
    bad = {k: v for k, v in meta.get("bad_lines", {}).items() if v}
    if skipped or bad:
        lines.append(
            "skipped lines: "
            + (", ".join(f"{k} {v}" for k, v in skipped.items()) or "none")
            + (f" (of which {', '.join(f'{k} {v}' for k, v in bad.items())})" if bad else "")
        )
    repeated = {k: v for k, v in meta.get("repeated_lines", {}).items() if v}
    if repeated:
        lines.append(
            "repeated lines (the line before, again; dropped): "
            + ", ".join(f"{k} {v}" for k, v in repeated.items())
        )
    bits = meta.get("taxel_bits")
    if bits:
        lines.append(
            f"taxels: {bits['taxels_touched']} of {bits['taxels']} touched in {bits['records_touching']} "
            f"records ({bits['bytes_per_record']} bytes a record)"
        )
    if meta.get("missing_info_log"):
        lines.append(
            f"no info.log for: {', '.join(meta['missing_info_log'])} (stamps guessed from the lines)"
        )
    if out is not None:
        lines.append(f"wrote {out} (full metadata: bodyschema inspect {out})")
    return lines


def _touch_matrix(skin: yarp.SkinDump) -> np.ndarray:
    """(lines, 42) uint8: 1 where an event's taxels touch region r (thesis §4.1.1)."""
    out = np.zeros((len(skin), body.N_REGIONS), dtype=np.uint8)
    if skin.taxels.size:
        part = skin.skin_part[skin.taxel_contact]
        reg = body.region_numbers(part, skin.taxels).astype(np.int64)
        hit = reg > 0
        out[skin.taxel_line[hit], reg[hit] - 1] = 1
    return out


def _taxel_matrix(skin: yarp.SkinDump) -> np.ndarray:
    """(lines, 736) uint8: 1 where a line's events list taxel :data:`bodyschema.body.TAXELS` [j]."""
    out = np.zeros((len(skin), body.N_TAXELS), dtype=np.uint8)
    if skin.taxels.size:
        col = body.taxel_columns(skin.skin_part[skin.taxel_contact], skin.taxels)
        hit = col >= 0
        out[skin.taxel_line[hit], col[hit]] = 1
    return out


def _taxel_ids_ok(d: yarp.SkinDump, skip_bad: bool) -> np.ndarray:
    """(lines,) bool: lines whose hand and forearm contacts list only taxels of
    :data:`bodyschema.body.TAXELS` (or the fake taxel); a bad one raises unless ``skip_bad``."""
    ok = np.ones(len(d), dtype=bool)
    bad = _unknown_taxels(d)
    if not bad.any():
        return ok
    part = d.skin_part[d.taxel_contact]
    k = int(np.flatnonzero(bad)[0])
    if not skip_bad:
        raise DatasetError(
            f"{d.path}, line {int(d.line_numbers[d.taxel_line[k]])}: taxel id {int(d.taxels[k])} of skin "
            f"part {int(part[k])}, which the skin does not have; expected the hands' ids 0..59 and 96..143 "
            f"and the forearm modules' {list(body.FOREARM_MODULES)} ids (12 m + 0..11 but the thermal pads "
            "6, 10), or --skip-bad"
        )
    ok[d.taxel_line[bad]] = False
    return ok


def _unknown_taxels(d: yarp.SkinDump) -> np.ndarray:
    """(taxel entries,) bool: the ids listed on a hand or forearm that are none of its taxels
    (:data:`bodyschema.body.TAXELS`) and not the fake taxel."""
    part = d.skin_part[d.taxel_contact]
    bad = np.isin(part, body.REGION_SKIN_PARTS) & (d.taxels != body.FAKE_TAXEL)
    return bad & (body.taxel_columns(part, d.taxels) < 0)


def taxel_matrix(df: pd.DataFrame) -> np.ndarray:
    """(records, 736) uint8: the per-taxel touch bits of a dataset prepared with ``taxels=True``, in the
    order of :data:`bodyschema.body.TAXELS`."""
    if TAXEL_COLUMN not in df.columns:
        raise DatasetError(f"the dataset has no {TAXEL_COLUMN!r} column; prepare it with --taxels")
    packed = np.frombuffer(b"".join(df[TAXEL_COLUMN].tolist()), dtype=np.uint8).reshape(len(df), -1)
    return np.unpackbits(packed, axis=1, count=body.N_TAXELS)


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
    except ValueError as exc:  # not UTF-8, or not JSON
        raise DatasetError(f"{p}: '{METADATA_KEY}' metadata is not JSON; expected a JSON object") from exc
    if not isinstance(meta, dict):
        raise DatasetError(
            f"{p}: '{METADATA_KEY}' metadata is a JSON {type(meta).__name__}; expected a JSON object"
        )
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetError(
            f"{p}: missing columns {missing[:5]}{'...' if len(missing) > 5 else ''}; "
            "expected a dataset from 'prepare'"
        )
    _check_columns(table, p)
    df = table.to_pandas()
    df.attrs[METADATA_KEY] = meta
    return df


def _check_columns(table: Any, p: Path) -> None:
    """Each column of :data:`COLUMNS` of the type that ``prepare`` writes, without nulls: time (s) and the
    joint angles (deg) numbers, the trajectory an integer, the split text, the touch flags integers or
    booleans; a :class:`DatasetError` naming the file and the column otherwise. ``table``: a
    ``pyarrow.Table``."""
    import pyarrow as pa

    kinds = {"time": "number", "trajectory": "integer", "split": "text"}
    kinds.update(dict.fromkeys(body.JOINT_NAMES, "number"))
    kinds.update(dict.fromkeys(body.REGION_COLUMNS, "flag"))
    fits = {
        "number": lambda t: pa.types.is_floating(t) or pa.types.is_integer(t),
        "integer": pa.types.is_integer,
        "text": lambda t: (
            pa.types.is_string(t)
            or pa.types.is_large_string(t)
            or (pa.types.is_dictionary(t) and pa.types.is_string(t.value_type))
        ),
        "flag": lambda t: pa.types.is_integer(t) or pa.types.is_boolean(t),
    }
    for name, kind in kinds.items():
        col = table.column(name)
        if not fits[kind](col.type):
            raise DatasetError(f"{p}: column {name!r} holds {col.type}; expected {kind}s")
        if col.null_count:
            raise DatasetError(
                f"{p}: column {name!r} has {col.null_count} empty (null) values; expected none"
            )


def learning_pairs(df: pd.DataFrame, touch_target: str | None = None, taxels: bool = False) -> Pairs:
    """Pairs of consecutive records (t, t+1) within one trajectory and split (thesis §3.3).

    ``touch_target``: ``"next"`` (touch at t+1) or ``"current"`` (touch at t); None: the dataset's
    metadata, else ``"next"``. ``taxels``: also the per-taxel bits (:func:`taxel_matrix`; a dataset
    prepared without ``--taxels`` is a :class:`DatasetError`).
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
    bits = taxel_matrix(df) if taxels else None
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
        taxels=None if bits is None else bits[j] if touch_target == "next" else bits[i],
        taxels_now=None if bits is None else bits[i],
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
    parsed = with_contacts = contacts = fake = ignored = 0
    skipped: list[int] = []
    repeated: list[int] = []
    parts: Counter[int] = Counter()
    regions = np.zeros(body.N_REGIONS, dtype=np.int64)
    taxels = np.zeros(body.N_TAXELS, dtype=np.int64)
    unknown_taxels: Counter[tuple[int, int]] = Counter()
    span: list[float] = []
    d: yarp.SkinDump | None = None
    for d in yarp.iter_skin_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress):
        parsed += len(d)
        skipped.extend(d.skipped_lines)
        repeated.extend(d.repeated_lines)
        with_contacts += int((d.n_contacts > 0).sum())
        contacts += len(d.pressure)
        p, c = np.unique(d.skin_part, return_counts=True)
        parts.update(dict(zip(p.tolist(), c.tolist(), strict=True)))
        regions += _touch_matrix(d).sum(axis=0, dtype=np.int64)
        taxels += _taxel_matrix(d).sum(axis=0, dtype=np.int64)
        other = _unknown_taxels(d)
        part = d.skin_part[d.taxel_contact][other]
        unknown_taxels.update(zip(part.tolist(), d.taxels[other].tolist(), strict=True))
        fake += int(_fake_contacts(d).sum())
        ignored += _ignored_part_contacts(d)
        t = d.time()
        if len(t):
            span = [float(t[0]) if not span else span[0], float(t[-1])]
    assert d is not None  # the reader yields at least one block or raises
    return {
        "kind": "skin_events",
        "path": d.path,
        "lines": parsed + len(skipped) + len(repeated),  # non-empty lines: parsed, skipped or repeated
        "parsed_lines": parsed,
        "stamps": list(d.stamps),
        "stamp": d.stamp,
        "lines_with_contacts": with_contacts,
        "contacts": contacts,
        "contacts_per_skin_part": {int(p): int(parts[p]) for p in sorted(parts)},
        "region_counts": {r + 1: int(regions[r]) for r in range(body.N_REGIONS)},
        # lines listing each taxel of the hands and forearms ("skin part:taxel id"), those listed only
        "taxel_counts": {
            f"{p}:{t}": int(n) for (p, t), n in zip(body.TAXELS.tolist(), taxels, strict=True) if n
        },
        "taxels_listed": int((taxels > 0).sum()),
        # ids on a hand or forearm that are none of its taxels (prepare --taxels refuses them)
        "unknown_taxel_ids": {f"{p}:{t}": n for (p, t), n in sorted(unknown_taxels.items())},
        "fake_taxel_contacts": fake,
        "ignored_skin_part_contacts": ignored,
        "skipped": len(skipped),
        "skipped_lines": skipped,
        "repeated": len(repeated),
        "repeated_lines": repeated,
        "time_span_s": span or None,
    }


def _inspect_vector(folder: Path, stamp: str | None, skip_bad: bool, progress: bool) -> dict[str, Any]:
    parsed = width = 0
    skipped: list[int] = []
    repeated: list[int] = []
    span: list[float] = []
    d: yarp.VectorDump | None = None
    for d in yarp.iter_vector_dump(folder, stamp=stamp, skip_bad=skip_bad, progress=progress):
        parsed += len(d)
        skipped.extend(d.skipped_lines)
        repeated.extend(d.repeated_lines)
        width = int(d.values.shape[1])
        t = d.time()
        if len(t):
            span = [float(t[0]) if not span else span[0], float(t[-1])]
    assert d is not None  # the reader yields at least one block or raises
    return {
        "kind": "vector",
        "path": d.path,
        "lines": parsed + len(skipped) + len(repeated),  # non-empty lines: parsed, skipped or repeated
        "parsed_lines": parsed,
        "joints_per_line": width,
        "stamps_per_line": len(d.stamps),
        "stamps": list(d.stamps),
        "stamp": d.stamp,
        "time_span_s": span or None,
        "duration_s": span[1] - span[0] if span else 0.0,
        "skipped": len(skipped),
        "skipped_lines": skipped,
        "repeated": len(repeated),
        "repeated_lines": repeated,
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

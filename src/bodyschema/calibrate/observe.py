"""Touch observations from a recording's dumps: one per self-touch, each closing the two arms' chains.

Method. The skin events dump is read line by line. A line is a *closing line* when its contacts lie on
one link of each arm (hand or forearm, by skin part: 1/4 hands, 2/5 forearms); a line with contacts on
two links of one arm, or on other skin parts, is skipped and counted. Per arm, the line's contacts on its
link give one point in that link's frame (m), force-weighted (``w_c = |F_c|``):

* ``ideal``: ``p = sum w_c CoP_c / sum w_c``: the contact point (the simulator's CoP is the exact mean
  contact point, and both sides' CoPs are the same world point);
* ``skin``: ``p = sum w_c geoCenter_c / sum w_c``: where the skin says it was touched, at the skin's
  resolution (the region's or forearm module's centre). Lines whose contacts carry only the fake taxel
  (no skin there) have no skin measurement and are skipped.

A recording of the simulator's taxel skin (``simulate --skin taxel``) has a ``skin_truth`` dump beside
``skin_events``, line for line the same events with the exact contact point as CoP. There ``ideal``
reads the truth dump's CoPs, and ``skin`` the skin's own CoPs: the response-weighted mean of the active
taxels' positions, as skinManager computes it. With ``skin``, each point also has the skin's outward
normal there, ``n = sum w_c normal_c / |sum w_c normal_c|`` (the taxel skin's: its response-weighted
mean taxel normal), along which the fit may move it by the skin's depth (:mod:`.chain`).

A *self-touch* is a run of closing lines on the same pair of links, each within :data:`MAX_GAP_S` of the
one before; its observation is the run's stillest line (the smallest largest joint speed between the
arm samples around it, where the interpolation below errs least). Both arms' 7 joint angles (deg) are
interpolated linearly to the line's time (tx when every dump has it) from the arm state
dumps; a line outside either arm's samples is skipped. The torso is not read: it cancels
(:mod:`.chain`). Noise (:func:`with_noise`) is added per axis: ``N(0, sigma_mm^2)`` on each coordinate
of both points and ``N(0, sigma_deg^2)`` on each joint angle.

With ``skin``, each skin must have located its contact (``min_taxels``, :data:`MIN_TAXELS`). A CoP is a
weighted mean of the active taxels' positions, so it can only lie within the polygon that they span: one
taxel gives its own centre wherever in its receptive field it was pressed, two a point on the segment
between them. Three taxels, not on a line, are the fewest that can surround a contact on a surface. An
observation whose line has fewer taxels listed on either arm (over its contacts) is dropped and counted
(``skipped_few_taxels``). It is judged on the line observed: another line of the same self-touch is
no stiller, so its joint angles would be interpolated worse.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bodyschema import body, yarp
from bodyschema.calibrate.chain import FOREARM, HAND
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.sim.hand import DEFAULT_HANDS
from bodyschema.sim.model import ARMS
from bodyschema.sim.record import TRUTH_FOLDER

#: Two closing lines further apart than this (s) belong to different self-touches.
MAX_GAP_S = 0.25
#: The fewest taxels each arm's skin must list on an observation read with ``skin`` (module docstring):
#: three, the fewest that surround a point on a surface.
MIN_TAXELS = 3
#: The measurement settings.
MEASURES = ("ideal", "skin")
#: The frames a dump's CoPs are in: the model's link frames (what the simulator writes) or the iKin DH
#: frames of the links (what iCub's skin software and iCub_SIM write: the URDF's ``*_dh_frame``).
FRAMES = ("link", "dh")
#: Skin part -> (arm, chain link) of the skin parts that close the chain.
PART_LINK = {
    body.SkinPart.LEFT_HAND: ("left", HAND),
    body.SkinPart.LEFT_FOREARM: ("left", FOREARM),
    body.SkinPart.RIGHT_HAND: ("right", HAND),
    body.SkinPart.RIGHT_FOREARM: ("right", FOREARM),
}


@dataclass(frozen=True)
class Touches:
    """n self-touch observations: per arm its encoder angles ``q`` (n, 7; deg), the touched ``link`` (n;
    :data:`.chain.FOREARM` or :data:`.chain.HAND`), the contact ``point`` in that link's frame (n, 3; m)
    and the Table B.1 ``region`` there (n; 0 where none); per touch its ``time`` (s), skin dump ``line``
    (1-based) and the measurement setting."""

    q: dict[str, np.ndarray]
    link: dict[str, np.ndarray]
    point: dict[str, np.ndarray]
    region: dict[str, np.ndarray]
    time: np.ndarray
    line: np.ndarray
    measure: str = "ideal"
    episode: np.ndarray | None = None  # per observation, its self-touch (0-based, in time order)
    #: per arm, with the ``skin`` measure: the skin's outward unit normal at the point (n, 3; the point's
    #: frame; zero where the dump has none), along which the skin's depth moves it (:mod:`.chain`)
    normal: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.time)

    def subset(self, idx: np.ndarray) -> Touches:
        idx = np.asarray(idx)
        return Touches(
            {a: v[idx] for a, v in self.q.items()},
            {a: v[idx] for a, v in self.link.items()},
            {a: v[idx] for a, v in self.point.items()},
            {a: v[idx] for a, v in self.region.items()},
            self.time[idx],
            self.line[idx],
            self.measure,
            None if self.episode is None else self.episode[idx],
            None if self.normal is None else {a: v[idx] for a, v in self.normal.items()},
        )


def with_noise(t: Touches, rng: np.random.Generator, point_mm: float, joint_deg: float) -> Touches:
    """``t`` with Gaussian noise per axis: ``point_mm`` (mm) on each point coordinate, ``joint_deg``
    (deg) on each joint angle."""
    if point_mm < 0 or joint_deg < 0:
        raise CalibrateError(f"noise: expected sizes >= 0, got {point_mm} mm and {joint_deg} deg")
    n = len(t)
    return replace(
        t,
        q={a: t.q[a] + rng.normal(0.0, joint_deg, (n, 7)) for a in ARMS},
        point={a: t.point[a] + rng.normal(0.0, point_mm / 1000.0, (n, 3)) for a in ARMS},
    )


def _interp(t_arm: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 7 joint angles (deg) at times ``t`` by linear interpolation of the samples ``(t_arm, q)``."""
    return np.column_stack([np.interp(t, t_arm, q[:, j]) for j in range(7)])


def dh_frames(model: str) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]:
    """Per (arm, link) of :data:`PART_LINK`, the iKin DH frame's pose in the link frame (m, rotation):
    the URDF's ``{l,r}_forearm_dh_frame`` and ``{l,r}_hand_dh_frame``, fixed to the link."""
    from bodyschema.sim.model import ARM_PREFIX, _fixed_child_poses, _urdf_root

    root, path = _urdf_root(model)
    out = {}
    for arm in ARMS:
        for name, k in (("forearm", FOREARM), ("hand", HAND)):
            link = f"{ARM_PREFIX[arm]}_{name}"
            pose = _fixed_child_poses(root, link).get(f"{link}_dh_frame")
            if pose is None:
                raise CalibrateError(f"{path}: no {link}_dh_frame fixed to {link} (expected an iCub URDF)")
            out[arm, k] = pose
    return out


def from_recording(
    recording: str | os.PathLike[str],
    measure: str = "ideal",
    every_line: bool = False,
    frames: str = "link",
    model: str | None = None,
    surface: bool = False,
    hands: str = DEFAULT_HANDS,
    min_taxels: int = 0,
) -> tuple[Touches, dict]:
    """The self-touches of a recording folder (``joints_leftArm``, ``joints_rightArm``, ``skin_events``)
    with the ``measure`` setting (module docstring), and the counts of what was read and skipped.
    ``every_line``: every closing line is an observation (for a recording whose arms move while they
    touch, as iCub_SIM's do), not only each self-touch's stillest one. ``frames``: the frames of the
    dump's CoPs (:data:`FRAMES`); ``dh`` ones are moved into the link frames of ``model``. ``surface``
    (with ``skin``): each point moved along its normal onto its link's collision surface in ``model``
    with the ``hands`` geometry, the hand posed by its recorded joints (:mod:`.surface`).
    ``min_taxels`` (with ``skin``): drop the observations where either arm's skin lists fewer taxels
    (module docstring)."""
    if measure not in MEASURES:
        raise CalibrateError(f"--measure {measure!r}: expected one of {list(MEASURES)}")
    if frames not in FRAMES:
        raise CalibrateError(f"--frames {frames!r}: expected one of {list(FRAMES)}")
    if min_taxels < 0:
        raise CalibrateError(f"--min-taxels {min_taxels}: expected a count of at least 0")
    min_taxels = min_taxels if measure == "skin" else 0
    dh = dh_frames(model or "iCubGazeboV2_5") if frames == "dh" else None
    rec = Path(recording)
    taxel_skin = (rec / TRUTH_FOLDER / "data.log").is_file()
    skin_folder = rec / (TRUTH_FOLDER if taxel_skin and measure == "ideal" else "skin_events")
    folders = {"left": rec / "joints_leftArm", "right": rec / "joints_rightArm", "skin": skin_folder}
    for name, f in folders.items():
        if not (f / "data.log").is_file():
            raise CalibrateError(f"{rec}: no {f.name}/data.log (expected the {name} dump of a recording)")
    try:
        arms = {a: yarp.read_vector_dump(folders[a], expected_size=body.ARM_STATE_SIZE) for a in ARMS}
        skin = yarp.read_skin_dump(folders["skin"])
    except yarp.YarpError as e:
        raise CalibrateError(str(e)) from e
    stamp = "tx" if skin.tx is not None and all(d.tx is not None for d in arms.values()) else None
    t_skin = skin.time(stamp)
    t_arm = {a: d.time(stamp) for a, d in arms.items()}
    ids, vec = skin.contact_ids, skin.contact_vectors
    force = np.linalg.norm(vec[:, 1], axis=1)
    listed = np.diff(skin.taxel_offsets)  # the taxels each contact lists
    skip_fake = measure == "skin"  # the skin has no measurement where it lists only the fake taxel
    fake = np.array(
        [
            skin.taxels[skin.taxel_offsets[c] : skin.taxel_offsets[c + 1]].tolist() == [body.FAKE_TAXEL]
            for c in range(len(ids))
        ],
        dtype=bool,
    )
    which = 0 if measure == "ideal" or taxel_skin else 3  # the CoP, or the geometric centre
    counts = {
        "lines": len(skin),
        "lines_in_contact": int((skin.n_contacts > 0).sum()),
        "closing_lines": 0,
        "skipped_one_arm": 0,
        "skipped_two_links": 0,
        "skipped_other_parts": 0,
        "skipped_no_skin": 0,
        "skipped_few_taxels": 0,
        "skipped_no_joints": 0,
    }
    rows = []  # (line row, links, points, regions, joint speed, too few taxels) per closing line
    starts = np.concatenate([[0], np.cumsum(skin.n_contacts)])
    for r in np.flatnonzero(skin.n_contacts):
        cs = range(starts[r], starts[r + 1])
        parts = {int(ids[c, 3]) for c in cs}
        if not parts <= set(PART_LINK):
            counts["skipped_other_parts"] += 1
            continue
        links = {PART_LINK[p] for p in parts}
        if {a for a, _ in links} != set(ARMS):
            counts["skipped_one_arm"] += 1
            continue
        if len(links) != 2:
            counts["skipped_two_links"] += 1
            continue
        if measure == "skin" and any(
            all(fake[c] for c in cs if PART_LINK[int(ids[c, 3])][0] == a) for a in ARMS
        ):
            counts["skipped_no_skin"] += 1
            continue
        if not all(t_arm[a][0] <= t_skin[r] <= t_arm[a][-1] for a in ARMS):
            counts["skipped_no_joints"] += 1
            continue
        mine_of = {
            arm: [c for c in cs if PART_LINK[int(ids[c, 3])][0] == arm and not (skip_fake and fake[c])]
            for arm in ARMS
        }
        few = bool(min_taxels) and any(int(listed[mine_of[a]].sum()) < min_taxels for a in ARMS)
        point, region, link, normal = {}, {}, {}, {}
        for arm, k in links:
            mine = mine_of[arm]
            w = force[mine] + 1e-12
            pos, rot = dh[arm, k] if dh is not None else (np.zeros(3), np.eye(3))
            point[arm] = pos + rot @ ((w[:, None] * vec[mine, which]).sum(0) / w.sum())
            if measure == "skin":
                normal[arm] = rot @ _unit((w[:, None] * vec[mine, 4]).sum(0))
            regs = [
                int(body.region_numbers(int(ids[c, 3]), skin.taxels[skin.taxel_offsets[c]])) for c in mine
            ]
            region[arm] = max(regs, key=regs.count)
            link[arm] = k
        counts["closing_lines"] += 1
        speed = max(_speed(t_arm[a], arms[a].values[:, :7], t_skin[r]) for a in ARMS)
        rows.append((r, link, point, region, speed, normal, few))
    runs = _runs(rows, t_skin)
    chosen = list(range(len(rows))) if every_line else [_stillest(rows, run) for run in runs]
    counts["touches"] = len(runs)
    counts["skipped_few_taxels"] = sum(rows[i][6] for i in chosen)  # judged on the line observed
    chosen = [i for i in chosen if not rows[i][6]]
    counts["observations"] = len(chosen)
    if not chosen:
        return _empty(measure), counts
    sel = [rows[i] for i in chosen]
    r_idx = np.array([s[0] for s in sel])
    links = {a: np.array([s[1][a] for s in sel]) for a in ARMS}
    points = {a: np.array([s[2][a] for s in sel]) for a in ARMS}
    normals = {a: np.array([s[5][a] for s in sel]) for a in ARMS} if measure == "skin" else None
    if surface and normals is not None:
        points, counts["skin_points_unmoved"] = _onto_surface(
            links, points, normals, arms, t_arm, t_skin[r_idx], model, hands
        )
    touches = Touches(
        q={a: _interp(t_arm[a], arms[a].values[:, :7], t_skin[r_idx]) for a in ARMS},
        link=links,
        point=points,
        region={a: np.array([s[3][a] for s in sel]) for a in ARMS},
        time=t_skin[r_idx],
        line=skin.line_numbers[r_idx],
        measure=measure,
        episode=np.searchsorted(np.array([run[0] for run in runs]), chosen, side="right") - 1,
        normal=normals,
    )
    return touches, counts


def _onto_surface(
    links: dict[str, np.ndarray],
    points: dict[str, np.ndarray],
    normals: dict[str, np.ndarray],
    arms: dict,
    t_arm: dict[str, np.ndarray],
    t: np.ndarray,
    model: str | None,
    hands: str,
) -> tuple[dict[str, np.ndarray], int]:
    """The skin points moved onto their links' surfaces (:func:`.surface.onto_surface`), each hand posed
    by its joints (deg) at the arm sample nearest the touch's time ``t`` (s; a hand holds still while
    it touches), and the count of points left unmoved."""
    from bodyschema.calibrate import surface
    from bodyschema.sim.model import DEFAULT_MODEL, get_model

    sm = get_model(model or DEFAULT_MODEL, hands)
    out, unmoved = {}, 0
    for a in ARMS:
        near = np.clip(np.searchsorted(t_arm[a], t), 1, len(t_arm[a]) - 1)
        near -= (t - t_arm[a][near - 1]) < (t_arm[a][near] - t)
        hand_deg = arms[a].values[near, 7 : body.ARM_STATE_SIZE]
        out[a], k = surface.onto_surface(sm, a, links[a], points[a], normals[a], hand_deg)
        unmoved += k
    return out, unmoved


def _unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|``, or zero where ``v`` is zero (a dump without normals)."""
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else np.zeros(3)


def _speed(t_arm: np.ndarray, q: np.ndarray, t: float) -> float:
    """The largest joint speed (deg/s) between the two samples around time ``t``."""
    i = int(np.clip(np.searchsorted(t_arm, t), 1, len(t_arm) - 1))
    return float(np.abs(q[i] - q[i - 1]).max() / max(t_arm[i] - t_arm[i - 1], 1e-9))


def _runs(rows: list, t_skin: np.ndarray) -> list[range]:
    """The self-touches: runs of consecutive closing lines on the same links, each within
    :data:`MAX_GAP_S` of the one before (ranges of indices into ``rows``)."""
    starts = [
        i for i in range(len(rows))
        if i == 0 or rows[i][1] != rows[i - 1][1] or t_skin[rows[i][0]] - t_skin[rows[i - 1][0]] > MAX_GAP_S
    ]  # fmt: skip
    return [range(a, b) for a, b in zip(starts, [*starts[1:], len(rows)][: len(starts)], strict=True)]


def _stillest(rows: list, run: range) -> int:
    """The index of ``run``'s stillest line (module docstring)."""
    return min(run, key=lambda i: rows[i][4])


def _empty(measure: str) -> Touches:
    z = {a: np.zeros((0, 7)) for a in ARMS}
    return Touches(
        z,
        {a: np.zeros(0, int) for a in ARMS},
        {a: np.zeros((0, 3)) for a in ARMS},
        {a: np.zeros(0, int) for a in ARMS},
        np.zeros(0),
        np.zeros(0, int),
        measure,
    )

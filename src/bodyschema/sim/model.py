"""The iCub URDF of ``icub-models`` loaded into MuJoCo, with the skin and hand geometry of the simulator.

What is built (:func:`get_model`, cached per process and model name):

* Every link of the URDF with its STL mesh (``package://iCub/...`` resolved inside the installed
  ``icub-models`` share folder). Only the 14 arm joints ever move; torso, head and legs stay at 0 rad.
* Collision filtering by ``contype``/``conaffinity`` bits: left arm (bit 0), right arm (bit 1), trunk
  (chest, torso, neck, head; bit 2). Arm geoms collide with the other arm and the trunk, never with their
  own arm; the trunk does not collide with itself; the legs collide with nothing. Links that touch
  each other in every posture (the shoulder assembly against the chest) are excluded pairwise.
* The hand mesh is visual only. Each hand collides as primitives in its DH frame (see :mod:`.hand`), driven by
  the 9 hand joints, in one of two geometries (``hands``): ``"urdf"`` (default): five palm tiles (the palm
  regions, placed by the published palm taxels) and five skinless rims around them, a back-of-hand box, and
  one capsule per phalanx along iCub's finger kinematics; ``"icub_sim"``: iCub_SIM's own palm box and finger
  cylinders, moved as iCub_SIM moved them. The forearm collides as its mesh (MuJoCo uses the convex hull).
* The forearm skin modules: the URDF's ``{l,r}_forearm_skin_N`` frames (fixed links that MuJoCo's URDF
  import fuses, so their poses are read from the URDF XML); each frame's origin is the module centre
  and its z axis the outward normal. Table B.1 names two modules that the model lacks (21 and 26): they
  are placed at the lateral positions of modules 29 and 24 and with their normals, two triangle rows
  (2 x 0.0164 m) from them toward the elbow (the forearm link's origin: along -x on the left forearm,
  +x on the right), next to regions 1 (24, 25, 29) and 2 (17, 28) that Table B.1 puts beside them.
* A light grey gradient skybox, the background of the renders (visual only).

Units: m and rad inside MuJoCo; the API of the simulator takes deg.
"""

from __future__ import annotations

import contextlib
import functools
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from bodyschema import body
from bodyschema.sim import body_error, hand
from bodyschema.sim.errors import SimError

DEFAULT_MODEL = "iCubGazeboV2_5"

#: The two arms, in body.JOINTS order (index 0 left, 1 right, as in ``SimModel.geom_arm``).
ARMS = ("left", "right")
ARM_PREFIX = {"left": "l", "right": "r"}
#: Number of the arm's first region less one (Table B.1): left 1..21, right 22..42; per arm, 5
#: fingertips (in ``hand.FINGER_ORDER``), 5 palm tiles, then the 11 forearm regions.
REGION_OFFSET = {"left": 0, "right": 21}
N_FINGERTIPS = 5
N_PALM_TILES = 5
#: Most hand postures whose finger-segment poses a model keeps (:meth:`SimModel.set_hand`).
FINGER_POSE_CACHE = 64
ARM_LINKS = ("shoulder_1", "shoulder_2", "shoulder_3", "upper_arm", "elbow_1", "forearm", "wrist_1", "hand")
TRUNK_BODIES = ("world", "root_link", "torso_1", "torso_2", "chest", "neck_1", "neck_2", "head")
ARM_BIT = {"left": 1, "right": 2}
TRUNK_BIT = 4
#: Body pairs that touch in every posture of the arm (mounting), excluded from collision.
_ALWAYS_TOUCHING = ("shoulder_1", "shoulder_2", "shoulder_3")

#: The URDF palm's skin areas in the hand DH frame (x toward the fingers, y toward the little finger, z
#: out of the palm for the right hand, mirrored for the left): (x0, x1, y0, y1) in m, by where they are.
#: They cover the published palm taxels (``taxels.palm_taxels``: x = -38..+0.6 mm, y = -24..+26 mm):
#: - the cuts between areas are iCub_SIM's palm rectangles' (``skin.ICUB_SIM_PALM_RECTS`` without its
#:   margins: x = -24 and -14 mm, and y = -5.5 and +10 mm across the distal strip), so that every
#:   region's taxels lie in its own area;
#: - the outer edges lie about a half pitch (2.5 mm) beyond the outermost taxels of a region: x = +3 mm
#:   distally, y = -27 mm on the index side and +24 mm on the little-finger side, y = -1.5 mm below
#:   the middle and proximal regions (whose thumb side has no taxels), x = -38 mm proximally. The one
#:   exception is the distal strip's index side, which reaches back to iCub_SIM's cut at x = -14 mm,
#:   5-7 mm beyond its taxels, over taxel 131 (in no region).
PALM_AREAS: dict[str, tuple[float, float, float, float]] = {
    "distal_index": (-0.014, 0.003, -0.027, -0.0055),
    "distal_centre": (-0.014, 0.003, -0.0055, 0.010),
    "distal_little": (-0.014, 0.003, 0.010, 0.024),
    "middle": (-0.024, -0.014, -0.0015, 0.024),
    "proximal": (-0.038, -0.024, -0.0015, 0.024),
}
#: The palm area of each of an arm's palm regions 1..5 (Table B.1's taxel lists: the two hands' palm
#: patches are mirror images, so their first two regions sit at different places of the DH frame).
PALM_REGION_AREAS = {
    "left": ("distal_centre", "distal_little", "middle", "distal_index", "proximal"),
    "right": ("distal_little", "distal_centre", "middle", "distal_index", "proximal"),
}
#: The palm face's parts without skin (region 0), same frame and units, which with the areas tile the
#: hand's face (x = -45..+30 mm, y = -32..+30 mm): the knuckles beyond the taxels, the little-finger
#: and index sides, the thenar (the thumb's base) and the proximal end.
PALM_RIMS = (
    (0.003, 0.030, -0.032, 0.030),
    (-0.045, 0.003, 0.024, 0.030),
    (-0.014, 0.003, -0.032, -0.027),
    (-0.045, -0.014, -0.032, -0.0015),
    (-0.045, -0.038, -0.0015, 0.024),
)
#: The palm face's height in the hand DH frame (m): the plane of the published palm taxels (their z is
#: 0). The hand mesh lies 0-2 mm above it over the skin, and up to 10 mm on the thenar.
PALM_FACE_Z = 0.0
#: Thickness of the palm's skin slab, the tiles and rims (m), below the face.
PALM_SLAB = 0.008
#: Back of the hand under the palm slab: z from this to the slab (m).
HAND_BACK_Z = -0.030
#: Centre (x, y) and half extents (x, y) of the back-of-hand box in the hand DH frame (m).
HAND_BACK_CENTRE_XY = (-0.0075, -0.001)
HAND_BACK_HALF_XY = (0.0375, 0.031)


def palm_tiles(arm: str) -> tuple[tuple[float, float, float, float], ...]:
    """The URDF palm's tiles of ``arm``'s palm regions 1..5 (Table B.1 order): (x0, x1, y0, y1), m, in
    the hand DH frame (:data:`PALM_AREAS`, :data:`PALM_REGION_AREAS`)."""
    return tuple(PALM_AREAS[a] for a in PALM_REGION_AREAS[arm])


#: A contact on iCub_SIM's palm box, or on a URDF palm tile, is on its skin cover (the palm face) when its
#: outward normal is within 60 deg of the palm normal: the cosine. A box's faces are 90 deg apart, so any
#: value in (0, 1) tells the palm face from the sides.
PALM_FACE_COS = 0.5
#: Radius and half thickness (m) of the forearm module markers (visual only; a module is ~3 cm across).
MODULE_MARKER_SIZE = (0.009, 0.0008)

#: Offset (m) toward the elbow of the two modules the URDF lacks from their reference modules: two rows
#: of the skin's triangles (0.0164 m per row).
_MODULE_ROW_PITCH = 2 * 0.0164
#: Missing module -> the module whose lateral position and normal it takes.
_SYNTHETIC_MODULES = {21: 29, 26: 24}


def _as_slice(addresses: np.ndarray) -> np.ndarray | slice:
    """``addresses`` as a slice when they are consecutive (a slice assigns about twice as fast as an
    index array, and :meth:`SimModel.set_arms` runs for every sampled posture), else unchanged."""
    a = np.asarray(addresses)
    if len(a) and np.array_equal(a, np.arange(a[0], a[0] + len(a))):
        return slice(int(a[0]), int(a[0]) + len(a))
    return a


def other_arm(arm: str) -> str:
    """The arm that is not ``arm`` (``"left"`` <-> ``"right"``)."""
    return "right" if arm == "left" else "left"


def palm_sign(arm: str) -> float:
    """Sign of the palm's outward z in the hand DH frame: +1 right hand, -1 left (mirrored)."""
    return 1.0 if arm == "right" else -1.0


def arm_angles(q_deg: np.ndarray, what: str) -> np.ndarray:
    """``q_deg`` as 7 finite arm joint angles (deg), else :class:`SimError` naming ``what``."""
    a = np.asarray(q_deg, dtype=float)
    if a.shape != (7,) or not np.all(np.isfinite(a)):
        raise SimError(f"{what}: expected 7 finite joint angles in deg, got shape {a.shape}")
    return a


def _collision_bits(arm: str) -> dict[str, int]:
    """An arm geom's ``contype`` (its arm's bit) and ``conaffinity`` (the other arm and the trunk)."""
    return {"contype": ARM_BIT[arm], "conaffinity": ARM_BIT[other_arm(arm)] + TRUNK_BIT}


@functools.cache
def _tip_slot(arm: str, finger: str, hands: str = hand.DEFAULT_HANDS) -> int:
    """Position of ``finger``'s distal segment in ``SimModel.finger_geoms[arm]``."""
    phs = segments(arm, hand.DEFAULT_HAND_DEG, hands)
    return next(i for i, ph in enumerate(phs) if ph.finger == finger and ph.tip)


def segments(arm: str, hand_deg: np.ndarray, hands: str = hand.DEFAULT_HANDS) -> list[hand.Phalanx]:
    """The finger segments of ``arm``'s hand for ``hand_deg`` (deg) in the ``hands`` geometry (hand DH
    frame, m): :func:`.hand.phalanges` (capsules) or :func:`.hand.icub_sim_segments` (cylinders)."""
    if hands == "icub_sim":
        return hand.icub_sim_segments(arm, hand_deg)
    return hand.phalanges(arm, hand_deg)


def finger_radius(hands: str) -> float:
    """Radius (m) of the finger segments of the ``hands`` geometry."""
    return hand.ICUB_SIM_FINGER_RADIUS if hands == "icub_sim" else hand.FINGER_RADIUS


def tip_cap(hands: str) -> float:
    """How far (m) a fingertip reaches past its segment's end point: a capsule's cap (its radius) for
    ``"urdf"``, nothing for iCub_SIM's flat-ended cylinders."""
    return hand.FINGER_RADIUS if hands == "urdf" else 0.0


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF roll-pitch-yaw (rad) to a rotation matrix, R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _quat(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).ravel())
    return q


#: iCub_SIM's arm kinematics, which it lays its arm and hand bodies out by (iCub.cpp loadJointPosition
#: takes the joint positions from iKin; app/simConfig/conf/Sim_joints.ini lists them: shoulder, elbow
#: 0.15228 m and wrist 0.1373 m below, end-effector 0.0625 m below the wrist): iKin's ``iCubArm`` v1
#: (iKinFwd.cpp, iCubArm::allocate), standard DH rows (a m, d m, alpha rad, theta offset rad), three
#: torso links (held at 0) then the 7 arm joints, after the base rotation ``_IKIN_H0``.
_IKIN_ARM_DH = {
    "right": (
        (0.032, 0.0, np.pi / 2, 0.0),
        (0.0, -0.0055, np.pi / 2, -np.pi / 2),
        (-0.0233647, -0.1433, np.pi / 2, np.deg2rad(-105.0)),
        (0.0, -0.10774, np.pi / 2, -np.pi / 2),
        (0.0, 0.0, -np.pi / 2, -np.pi / 2),
        (-0.015, -0.15228, -np.pi / 2, np.deg2rad(-105.0)),
        (0.015, 0.0, np.pi / 2, 0.0),
        (0.0, -0.1373, np.pi / 2, -np.pi / 2),
        (0.0, 0.0, np.pi / 2, np.pi / 2),
        (0.0625, 0.016, 0.0, np.pi),
    ),
    "left": (
        (0.032, 0.0, np.pi / 2, 0.0),
        (0.0, -0.0055, np.pi / 2, -np.pi / 2),
        (0.0233647, -0.1433, -np.pi / 2, np.deg2rad(105.0)),
        (0.0, 0.10774, -np.pi / 2, np.pi / 2),
        (0.0, 0.0, np.pi / 2, -np.pi / 2),
        (0.015, 0.15228, -np.pi / 2, np.deg2rad(75.0)),
        (-0.015, 0.0, np.pi / 2, 0.0),
        (0.0, 0.1373, np.pi / 2, -np.pi / 2),
        (0.0, 0.0, np.pi / 2, np.pi / 2),
        (0.0625, -0.016, 0.0, 0.0),
    ),
}
_IKIN_H0 = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
_N_TORSO = 3


@functools.cache
def _ikin_chain(arm: str) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The base (H0 and the torso links at 0 rad) and the 7 arm links' fixed parts of iCub_SIM's arm: each
    a standard DH link at its joint's 0, Rz(offset) Tz(d) Tx(a) Rx(alpha)."""
    rows = [hand.dh_transform(offset, a, d, alpha) for a, d, alpha, offset in _IKIN_ARM_DH[arm]]
    base = _IKIN_H0.copy()
    for t in rows[:_N_TORSO]:
        base = base @ t
    return base, tuple(rows[_N_TORSO:])


def icub_sim_end_effector(arm: str, q_deg: np.ndarray) -> np.ndarray:
    """iCub_SIM's end-effector (hand) frame for ``arm``'s 7 joints ``q_deg`` (deg), torso at 0: a 4x4
    pose in the robot's root frame (m): H0 * prod_i Rz(q_i) * fixed_i (:data:`_IKIN_ARM_DH`)."""
    base, rows = _ikin_chain(arm)
    t = base
    for q, fixed in zip(np.deg2rad(np.asarray(q_deg, float)), rows, strict=True):
        c, s = np.cos(q), np.sin(q)
        rz = np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        t = t @ rz @ fixed
    return t


@dataclass(frozen=True)
class Module:
    """A forearm skin module: centre ``pos`` (m) and outward unit ``normal`` in the forearm link frame."""

    number: int
    pos: np.ndarray
    normal: np.ndarray
    synthetic: bool = False

    @property
    def taxels(self) -> tuple[int, ...]:
        """Taxel ids 12N..12N+11 without the thermal pads (slots 6 and 10)."""
        return tuple(12 * self.number + s for s in range(12) if s not in (6, 10))


@dataclass(frozen=True)
class _FingerGeoms:
    """The model fields of one hand posture's finger segments, one row per geom: ``pos`` (m) and
    ``quat`` in the hand link frame, ``half`` length (m), bounding sphere radius ``rbound`` (m) and the
    half sizes of the local bounding box ``aabb_half`` (m)."""

    ids: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    half: np.ndarray
    rbound: np.ndarray
    aabb_half: np.ndarray

    @classmethod
    def of(
        cls, ids: Sequence[int], poses: Sequence[tuple[np.ndarray, np.ndarray, float]], hands: str
    ) -> _FingerGeoms:
        """From each segment's (centre, quat, half length), in ``ids`` order, for the ``hands`` geometry:
        capsules reach one radius (:func:`tip_cap`) past their ends, cylinders do not."""
        r = finger_radius(hands)
        cap = tip_cap(hands)
        half = np.array([h for _, _, h in poses])
        return cls(
            ids=np.asarray(ids, dtype=int),
            pos=np.array([c for c, _, _ in poses]),
            quat=np.array([q for _, q, _ in poses]),
            half=half,
            rbound=half + r if cap else np.hypot(half, r),
            aabb_half=np.column_stack([np.full_like(half, r), np.full_like(half, r), half + cap]),
        )


#: A chain's bodies that :meth:`SimModel.sweep` bounds: (its last body's name, their indices in
#: ``_Chain.bodies``, their radii rho_b (m)).
_Swept = tuple[str, np.ndarray, np.ndarray]


@dataclass
class SimModel:
    """A compiled MuJoCo model of iCub with the simulator's skin; one per process and model name."""

    name: str
    model: mujoco.MjModel
    data: mujoco.MjData
    arm_qadr: dict[str, np.ndarray | slice]  # qpos addresses of the 7 arm joints of each arm
    arm_dofadr: dict[str, np.ndarray]  # dof (Jacobian column) addresses of the 7 arm joints of each arm
    body_id: dict[str, int]
    dh_frame: dict[str, tuple[np.ndarray, np.ndarray]]  # hand link -> DH frame (pos, rot)
    modules: dict[str, dict[int, Module]]  # arm -> module number -> Module (forearm frame)
    geom_region: np.ndarray  # region number per geom (0: none)
    geom_part: np.ndarray  # SkinPart per geom (0: not skin)
    geom_arm: np.ndarray  # 0 left, 1 right, -1 not an arm
    finger_geoms: dict[str, list[int]]  # arm -> finger segment geom ids (in segments() order)
    hand_geoms: dict[str, list[int]]  # arm -> every collision geom of the hand
    forearm_geom: dict[str, int]
    hands: str = hand.DEFAULT_HANDS  # the hand geometry, one of hand.HANDS
    palm_box: dict[str, int] = field(default_factory=dict)  # arm -> iCub_SIM palm box geom ("icub_sim")
    hand_deg: dict[str, np.ndarray] = field(default_factory=dict)
    # "icub_sim": qpos addresses of the iCub_SIM arm chains that carry its hands, their dof addresses,
    # and the bodies of those chains per arm
    sim_qadr: dict[str, np.ndarray | slice] = field(default_factory=dict)
    sim_dofadr: dict[str, np.ndarray] = field(default_factory=dict)
    sim_bodies: dict[str, frozenset[int]] = field(default_factory=dict)
    # the URDF palm tiles' geoms (both arms): a contact on one is on its region's skin only on the palm
    # face (:data:`PALM_FACE_COS`), not on the slab's edges
    palm_tiles: frozenset[int] = frozenset()
    # (arm, hand angles) -> the finger segment geoms' fields for that hand posture (:class:`_FingerGeoms`):
    # a posture's hands take one of a few hand postures, and recomputing their segments was most of the
    # oracle's time
    finger_poses: dict[tuple[str, bytes], _FingerGeoms] = field(default_factory=dict)
    # (arm, body name) -> the chain :meth:`link_poses` walks
    chains: dict[tuple[str, str], _Chain] = field(default_factory=dict)
    # (arm, its hand angles) -> the bodies :meth:`sweep` bounds
    sweep_bodies: dict[tuple[str, bytes], list[_Swept]] = field(default_factory=dict)
    # a true body that differs from the model (:mod:`.body_error`): the drawn perturbation, and the joint
    # offsets (rad) per arm added to every encoder angle set; empty for the nominal body
    body_truth: dict[str, Any] = field(default_factory=dict)
    offset_rad: dict[str, np.ndarray] = field(default_factory=dict)

    def hand_body(self, arm: str) -> str:
        """Name of the body that carries ``arm``'s hand geoms: the URDF's ``{l,r}_hand``, or for the
        iCub_SIM hands the last body of iCub_SIM's arm chain, ``{l,r}_simarm_wrist_yaw``."""
        return f"{ARM_PREFIX[arm]}_{'simarm_wrist_yaw' if self.hands == 'icub_sim' else 'hand'}"

    def arm_dofs(self, arm: str, body_name: str) -> np.ndarray:
        """Dof (Jacobian column) addresses of ``arm``'s 7 joints that move ``body_name``: those of
        iCub_SIM's chain for a body on it, else the URDF arm's."""
        if self.body_id[body_name] in self.sim_bodies.get(arm, ()):
            return self.sim_dofadr[arm]
        return self.arm_dofadr[arm]

    def set_hand(self, arm: str, hand_deg: np.ndarray) -> None:
        """Pose the finger segments of ``arm`` for its 9 hand joints (deg); a no-op when unchanged."""
        hand_deg = np.asarray(hand_deg, dtype=float)
        old = self.hand_deg.get(arm)
        if old is not None and np.array_equal(old, hand_deg):
            return
        key = (arm, hand_deg.tobytes())
        geoms = self.finger_poses.get(key)
        if geoms is None:
            pos0, rot = self.dh_frame[arm]
            poses = [_capsule_pose(pos0, rot, ph) for ph in segments(arm, hand_deg, self.hands)]
            geoms = _FingerGeoms.of(self.finger_geoms[arm], poses, self.hands)
            if len(self.finger_poses) >= FINGER_POSE_CACHE:
                self.finger_poses.clear()
            self.finger_poses[key] = geoms
        m, g = self.model, geoms.ids
        m.geom_sameframe[g] = 0  # the segments are offset from the hand frame
        m.geom_pos[g] = geoms.pos
        m.geom_quat[g] = geoms.quat
        m.geom_size[g, 1] = geoms.half
        m.geom_rbound[g] = geoms.rbound
        m.geom_aabb[g, 3:] = geoms.aabb_half
        self.hand_deg[arm] = hand_deg.copy()

    def set_hands(self, touching: str | None) -> None:
        """The ``touching`` arm's hand takes :func:`.hand.touching_hand_deg` (it points, with the URDF
        hands), any other hand is open (:data:`.hand.DEFAULT_HAND_DEG`); ``touching`` None: both open."""
        for arm in ARMS:
            pose = hand.touching_hand_deg(self.hands) if arm == touching else hand.DEFAULT_HAND_DEG
            self.set_hand(arm, pose)

    def tip_geom(self, arm: str, finger: str = "index") -> int:
        """Geom id of the distal (fingertip) segment of ``finger`` of ``arm``'s hand."""
        return self.finger_geoms[arm][_tip_slot(arm, finger, self.hands)]

    def set_arms(self, left_deg: np.ndarray, right_deg: np.ndarray) -> None:
        """Set the 7 joints (deg, as the encoders read them) of each arm and run forward kinematics
        (``mj_kinematics``); on a true body (:mod:`.body_error`) each joint is set to its angle plus its
        offset."""
        d = self.data
        d.qpos[self.arm_qadr["left"]] = np.deg2rad(left_deg)
        d.qpos[self.arm_qadr["right"]] = np.deg2rad(right_deg)
        if self.offset_rad:  # a true body: encoder angles + the joint offsets
            d.qpos[self.arm_qadr["left"]] += self.offset_rad["left"]
            d.qpos[self.arm_qadr["right"]] += self.offset_rad["right"]
        if self.sim_qadr:  # iCub_SIM's arm chains carry its hands
            d.qpos[self.sim_qadr["left"]] = d.qpos[self.arm_qadr["left"]]
            d.qpos[self.sim_qadr["right"]] = d.qpos[self.arm_qadr["right"]]
        mujoco.mj_kinematics(self.model, d)

    def link_poses(self, arm: str, qs_deg: np.ndarray, body_name: str) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, 3; m) and rotations (n, 3, 3) of ``body_name`` for n postures ``qs_deg``
        (n, 7; deg) of ``arm``'s joints, every other joint as the data holds it: forward kinematics of
        many postures at once, down the chain from the last body that no arm joint moves, as
        ``mj_kinematics`` computes one. For body b with parent p, offset ``t_b`` and rotation ``Q_b``
        (the model's ``body_pos``, ``body_quat``) and each hinge j of b (axis ``a_j`` and anchor ``c_j``
        in b's frame, angle ``theta_j = q_j - q0_j``)::

            x_b = x_p + R_p t_b,   R_b = R_p Q_b,
            R_b <- R_b Rot(a_j, theta_j),   x_b <- x_b + R_b_before c_j - R_b c_j

        with ``Rot(a, theta) = I + sin(theta) [a]x + (1 - cos(theta)) [a]x^2`` (Rodrigues). The result
        agrees with ``set_arms`` then ``data.xpos``/``data.xmat`` to about 1e-15 (tested)."""
        pos, rot = self.chain_poses(arm, qs_deg, body_name)
        return pos[:, -1], rot[:, -1]

    def chain_poses(self, arm: str, qs_deg: np.ndarray, body_name: str) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`link_poses`, for every body of the chain down to ``body_name`` (the order of
        ``_Chain.bodies``, ``body_name`` last): positions (n, B, 3; m) and rotations (n, B, 3, 3)."""
        chain = self._chain(arm, body_name)
        d = self.data
        qs = np.deg2rad(np.asarray(qs_deg, dtype=np.float64).reshape(-1, 7))
        if self.offset_rad:
            qs = qs + self.offset_rad[arm]
        n = len(qs)
        # The rotations' rows side by side, ``rows[:, 3 i + r]`` = row r of posture i's rotation (3, 3n):
        # a link's products with its constant matrices are then one matrix product, and its parts are
        # contiguous; a link's first hinge is fused with its offset and rotation.
        theta = np.vstack([qs[:, col] if col >= 0 else np.full(n, d.qpos[adr]) for col, adr in chain.angles])
        theta -= chain.qpos0[:, None]
        sin, vers = np.repeat(np.sin(theta), 3, axis=1), np.repeat(1.0 - np.cos(theta), 3, axis=1)
        pos = np.tile(d.xpos[chain.root], n)  # (3n,): x of posture i at 3 i .. 3 i + 2
        rows = np.tile(d.xmat[chain.root].reshape(3, 3).T, (1, n))
        out_pos, out_rot = np.empty((n, len(chain.links), 3)), np.empty((n, len(chain.links), 3, 3))
        for b, (turn, hinges) in enumerate(chain.links):
            h = turn @ rows
            if hinges:  # [R Q | R t | R Q K | R Q K^2 | R Q K c | R Q K^2 c] of the first hinge
                sn, vr = sin[hinges[0]], vers[hinges[0]]
                rows = h[0:3] + sn * h[4:7] + vr * h[7:10]
                pos = pos + h[3] - sn * h[10] - vr * h[11]
            else:  # [R Q | R t]
                rows, pos = h[0:3], pos + h[3]
            for j in hinges[1:]:  # [R K | R K^2 | R K c | R K^2 c] of a further hinge
                sn, vr = sin[j], vers[j]
                h = chain.turns[j] @ rows
                rows = rows + sn * h[0:3] + vr * h[3:6]
                pos = pos - sn * h[6] - vr * h[7]
            out_pos[:, b] = pos.reshape(n, 3)
            out_rot[:, b] = rows.T.reshape(n, 3, 3)
        return out_pos, out_rot

    def _chain(self, arm: str, body_name: str) -> _Chain:
        key = (arm, body_name)
        if key not in self.chains:
            self.chains[key] = _Chain.of(self, arm, body_name)
        return self.chains[key]

    def sweep(self, arm: str, qs_deg: np.ndarray) -> np.ndarray:
        """A bound (m) on how far any point of ``arm``'s collision geometry has moved from the first of
        the postures ``qs_deg`` (n, 7; deg) of its joints to each, along them: ``L_0 = 0``,
        ``L_k = L_{k-1} + max_b (|x_b(k) - x_b(k-1)| + |R_b(k) - R_b(k-1)| rho_b)``.

        For a body b at ``x_b``, ``R_b`` (:meth:`chain_poses`) and a point ``c`` of it (body frame)
        within ``rho_b`` of its origin (``rho_b = max_g |c_g| + r_g`` over its collision geoms, centre
        ``c_g`` and bounding radius ``r_g``), the point moves by ``|dx_b + dR_b c| <= |dx_b| + |dR_b|
        rho_b`` between two postures, where the rotation's change has the spectral norm ``|dR_b| = 2
        sin(theta / 2) = sqrt(3 - tr(R_a^T R_b))`` (theta its angle). The bound between postures i < k is
        ``L_k - L_i`` by the triangle inequality. It depends on the hands' posture now, which places the
        finger geoms."""
        qs = np.asarray(qs_deg, dtype=np.float64).reshape(-1, 7)
        step = np.zeros(max(0, len(qs) - 1))
        for leaf, index, rho in self._sweep_bodies(arm):
            pos, rot = self.chain_poses(arm, qs, leaf)
            pos, rot = pos[:, index], rot[:, index]
            dx = np.linalg.norm(pos[1:] - pos[:-1], axis=-1)
            dr = np.sqrt(np.clip(3.0 - np.einsum("nbij,nbij->nb", rot[1:], rot[:-1]), 0.0, None))
            step = np.maximum(step, np.max(dx + dr * rho, axis=1))
        return np.concatenate([[0.0], np.cumsum(step)])

    def _sweep_bodies(self, arm: str) -> list[_Swept]:
        """The bodies of ``arm`` that carry collision geoms, by chain: ``(leaf body, their indices in
        the chain's bodies, rho_b (m))`` (:meth:`sweep`); cached per hand posture."""
        key = (arm, self.hand_deg.get(arm, np.empty(0)).tobytes())
        if key in self.sweep_bodies:
            return self.sweep_bodies[key]
        m = self.model
        rho: dict[int, float] = {}
        for g in self.collision_geoms[arm]:
            b = int(m.geom_bodyid[g])
            rho[b] = max(rho.get(b, 0.0), float(np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g]))
        out, covered = [], set()
        for leaf in dict.fromkeys([f"{ARM_PREFIX[arm]}_hand", self.hand_body(arm)]):
            bodies = self._chain(arm, leaf).bodies
            index = [k for k, b in enumerate(bodies) if b in rho]
            out.append((leaf, np.array(index, dtype=np.int64), np.array([rho[bodies[k]] for k in index])))
            covered |= {bodies[k] for k in index}
        if set(rho) - covered:
            raise SimError(f"{arm} arm: collision geoms on bodies off its chains: {set(rho) - covered}")
        if len(self.sweep_bodies) >= FINGER_POSE_CACHE:
            self.sweep_bodies.clear()
        self.sweep_bodies[key] = out
        return out

    @functools.cached_property
    def collision_geoms(self) -> dict[str, np.ndarray]:
        """Per arm, the ids of its geoms that collide (``contype`` or ``conaffinity`` set): its links',
        its hand's primitives."""
        m = self.model
        collides = (m.geom_contype | m.geom_conaffinity) > 0
        return {arm: np.flatnonzero((self.geom_arm == k) & collides) for k, arm in enumerate(ARMS)}

    def collide(self) -> None:
        """Run MuJoCo's collision detection on the current posture (fills ``data.contact``)."""
        mujoco.mj_collision(self.model, self.data)

    @contextlib.contextmanager
    def margin(self, arm: str, margin: float) -> Iterator[None]:
        """Within the block, ``arm``'s collision geoms carry the margin ``margin`` (m): MuJoCo then
        reports every geom pair with one of them that lies closer than ``margin`` (a pair's margin is
        the larger of its geoms'), with its distance (``contact.dist``, negative when penetrating)."""
        m = self.model
        ids = self.collision_geoms[arm]
        before = m.geom_margin[ids].copy()
        m.geom_margin[ids] = margin
        try:
            yield
        finally:
            m.geom_margin[ids] = before

    def to_link(self, body_name: str, p_world: np.ndarray) -> np.ndarray:
        """A world point (m) in the frame of ``body_name``."""
        b = self.body_id[body_name]
        return self.data.xmat[b].reshape(3, 3).T @ (np.asarray(p_world) - self.data.xpos[b])

    def vec_to_link(self, body_name: str, v_world: np.ndarray) -> np.ndarray:
        """A world direction in the frame of ``body_name``."""
        return self.data.xmat[self.body_id[body_name]].reshape(3, 3).T @ np.asarray(v_world)

    def to_world(self, body_name: str, p_link: np.ndarray) -> np.ndarray:
        """A point of ``body_name``'s frame (m) in world coordinates."""
        b = self.body_id[body_name]
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ np.asarray(p_link)

    def rot(self, body_name: str) -> np.ndarray:
        """World rotation matrix of ``body_name``."""
        return self.data.xmat[self.body_id[body_name]].reshape(3, 3)


def _capsule_pose(
    pos0: np.ndarray, rot: np.ndarray, ph: hand.Phalanx
) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre (m), orientation quaternion (capsule axis = local z) and half-length (m) of a phalanx
    capsule in the hand link frame, from its end points in the hand DH frame (``pos0``, ``rot``)."""
    a = pos0 + rot @ ph.p0
    b = pos0 + rot @ ph.p1
    half = float(np.linalg.norm(b - a)) / 2
    return (a + b) / 2, _quat(_frame_from_z(b - a)), half


def _urdf_root(name: str) -> tuple[ET.Element, Path]:
    """The URDF of ``name``, parsed, without its Gazebo and transmission tags and with its iCub mesh URIs
    (``package://iCub/...``) resolved: an icub-models robot, or a URDF file of an iCub (a path ending in
    ``.urdf``, e.g. a calibrated model), whose other mesh paths are taken from its own folder."""
    try:
        import icub_models
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise SimError("the icub-models package is required for the simulator") from exc
    share = Path(icub_models.get_models_path()).parent  # .../share/iCub/robots -> .../share/iCub
    if name.endswith(".urdf"):
        urdf = Path(name)
        if not urdf.is_file():
            raise SimError(f"{urdf}: no such URDF file; expected an iCub model (e.g. a calibrated one)")
    else:
        try:
            urdf = Path(icub_models.get_model_file(name))
        except OSError as exc:  # FileNotFoundError: no such robot
            known = sorted(p.parent.name for p in Path(icub_models.get_models_path()).glob("*/model.urdf"))
            raise SimError(
                f"icub-models has no model {name!r}; expected one of {known}, or a path to a .urdf file"
            ) from exc
    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise SimError(f"{urdf}: not valid URDF XML: {exc}") from exc
    if root.tag != "robot":
        raise SimError(f"{urdf}: the root element is <{root.tag}>; expected a URDF <robot>")
    for tag in ("gazebo", "transmission"):
        for el in root.findall(tag):
            root.remove(el)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://iCub/"):
            path = share / fn[len("package://iCub/") :]
        elif "://" in fn:
            raise SimError(f"{urdf}: mesh {fn}: only package://iCub/ URIs and file paths are understood")
        else:
            path = urdf.parent / fn
        if not path.is_file():
            raise SimError(f"{urdf}: mesh {fn} not found at {path}")
        mesh.set("filename", str(path))
    return root, urdf


def _fixed_child_poses(root: ET.Element, parent: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Poses (pos m, rotation) of the links fixed directly to ``parent``, from the URDF joints."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for j in root.findall("joint"):
        if j.get("type") != "fixed" or j.find("parent").get("link") != parent:  # type: ignore[union-attr]
            continue
        origin = j.find("origin")
        xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), float)
        rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), float)
        out[j.find("child").get("link")] = (xyz, _rpy_matrix(*rpy))  # type: ignore[union-attr]
    return out


def _modules(root: ET.Element, arm: str) -> dict[int, Module]:
    prefix = f"{ARM_PREFIX[arm]}_forearm_skin_"
    mods: dict[int, Module] = {}
    for link, (pos, rot) in _fixed_child_poses(root, f"{ARM_PREFIX[arm]}_forearm").items():
        if link.startswith(prefix):
            n = int(link[len(prefix) :])
            mods[n] = Module(n, pos, rot[:, 2] / np.linalg.norm(rot[:, 2]))
    needed = {m for mods_ in body.FOREARM_REGION_MODULES for m in mods_}
    for n, ref in _SYNTHETIC_MODULES.items():
        if n in mods or ref not in mods:
            continue
        # toward the elbow, which is the forearm link's origin: -x on the left arm, +x on the right
        shift = np.array([-np.sign(mods[ref].pos[0]) * _MODULE_ROW_PITCH, 0.0, 0.0])  # forearm frame, m
        mods[n] = Module(n, mods[ref].pos + shift, mods[ref].normal, synthetic=True)
    missing = needed - set(mods)
    if missing:
        raise SimError(f"forearm skin modules {sorted(missing)} of Table B.1 cannot be placed on this model")
    return mods


def _build(
    name: str, hands: str = hand.DEFAULT_HANDS, perturb: body_error.BodyError | None = None
) -> SimModel:
    hand.check_hands(hands)
    if perturb is not None and not perturb.is_nominal and hands != "urdf":
        raise SimError(f"a body error needs the URDF hands (hands='urdf'), not {hands!r}")
    root, urdf = _urdf_root(name)
    hand_dh: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    modules: dict[str, dict[int, Module]] = {}
    for arm, p in ARM_PREFIX.items():
        poses = _fixed_child_poses(root, f"{p}_hand")
        if f"{p}_hand_dh_frame" not in poses:
            raise SimError(f"{urdf}: no {p}_hand_dh_frame link; the simulator needs iCub's hand DH frame")
        hand_dh[arm] = poses[f"{p}_hand_dh_frame"]
        modules[arm] = _modules(root, arm)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", discardvisual="false", fusestatic="true", strippath="false")
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except ValueError as exc:
        raise SimError(f"{urdf}: MuJoCo cannot load it: {exc}") from exc
    # Kinematics only. The mid-phase prunes geom pairs with bounding boxes built at compile time,
    # which the moving finger capsules would outgrow: it is off (a hand has only 25 primitives).
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_GRAVITY) | int(
        mujoco.mjtDisableBit.mjDSBL_MIDPHASE
    )

    bodies = {b.name: b for b in spec.bodies}
    arm_of_body = {f"{ARM_PREFIX[a]}_{lk}": a for a in ARM_PREFIX for lk in ARM_LINKS}
    for b in spec.bodies:
        for g in b.geoms:
            if g.contype == 0 and g.conaffinity == 0:
                g.group = 1  # visual
                continue
            g.group = 3
            arm = arm_of_body.get(b.name)
            if arm is not None and not b.name.endswith("_hand"):
                bits = _collision_bits(arm)
                g.contype, g.conaffinity = bits["contype"], bits["conaffinity"]
            elif b.name in TRUNK_BODIES:
                g.contype, g.conaffinity = TRUNK_BIT, 0
            else:  # legs and the hand mesh
                g.contype, g.conaffinity = 0, 0
    for p in ARM_PREFIX.values():
        for lk in _ALWAYS_TOUCHING:
            for other in ("chest", "torso_2", "neck_1"):
                if other in bodies:
                    spec.add_exclude(bodyname1=f"{p}_{lk}", bodyname2=other)

    names: list[tuple[str, str, int, int]] = []  # (geom name, arm, region, part)
    for arm, p in ARM_PREFIX.items():
        hb = bodies[f"{p}_hand"]
        if hands == "icub_sim":
            wrist, ee = _add_icub_sim_arm(spec, arm)
            hand_dh[arm] = (ee[:3, 3].copy(), ee[:3, :3].copy())  # iCub_SIM's hand frame in that body
            _add_icub_sim_hand(wrist, arm, *hand_dh[arm], names)
        else:
            pos0, rot = hand_dh[arm]
            _add_urdf_hand(hb, arm, pos0, rot, names)
        fb = bodies[f"{p}_forearm"]
        for mod in modules[arm].values():  # visual markers of the modules
            fb.add_geom(
                name=f"{p}_module_{mod.number}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[*MODULE_MARKER_SIZE, 0.0],
                pos=mod.pos,
                quat=_quat(_frame_from_z(mod.normal)),
                rgba=[0.95, 0.8, 0.2, 1.0] if not mod.synthetic else [0.2, 0.9, 0.3, 1.0],
                contype=0,
                conaffinity=0,
                group=2,
            )

    # a light grey gradient sky behind the renders (visual only)
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.93, 0.93, 0.93], rgb2=[0.72, 0.72, 0.72], width=32, height=192,
    )  # fmt: skip
    try:
        m = spec.compile()
    except ValueError as exc:
        raise SimError(f"{urdf}: MuJoCo cannot compile the simulator model: {exc}") from exc
    d = mujoco.MjData(m)
    body_id = {m.body(i).name: i for i in range(m.nbody)}
    joint_names = {m.joint(i).name for i in range(m.njnt)}
    missing = [
        f"{p}_{k}" for p in ARM_PREFIX.values() for k in body.ARM_JOINT_KINDS if f"{p}_{k}" not in joint_names
    ]
    if missing:
        raise SimError(f"{urdf}: no joints {missing}; expected an iCub model with both arms' 7 joints")
    arm_joints = {
        arm: [m.joint(f"{p}_{k}").id for k in body.ARM_JOINT_KINDS] for arm, p in ARM_PREFIX.items()
    }
    arm_qadr = {arm: _as_slice(m.jnt_qposadr[ids]) for arm, ids in arm_joints.items()}
    arm_dofadr = {arm: m.jnt_dofadr[ids] for arm, ids in arm_joints.items()}
    geom_region = np.zeros(m.ngeom, dtype=np.int64)
    geom_part = np.zeros(m.ngeom, dtype=np.int64)
    geom_arm = np.full(m.ngeom, -1, dtype=np.int64)
    finger_geoms: dict[str, list[int]] = {"left": [], "right": []}
    hand_geoms: dict[str, list[int]] = {"left": [], "right": []}
    palm_box: dict[str, int] = {}
    palm_tiles: set[int] = set()
    for gname, arm, region, part in names:
        gid = m.geom(gname).id
        geom_region[gid], geom_part[gid], geom_arm[gid] = region, part, ARMS.index(arm)
        hand_geoms[arm].append(gid)
        if gname.endswith("_simpalm"):
            palm_box[arm] = gid
        elif "_palm_" in gname and region:
            palm_tiles.add(gid)
        elif "_palm_" not in gname and not gname.endswith("_hand_back"):
            finger_geoms[arm].append(gid)
    forearm_geom: dict[str, int] = {}
    for arm, p in ARM_PREFIX.items():
        links = {f"{p}_{lk}" for lk in ARM_LINKS}
        for gid in range(m.ngeom):
            bname = m.body(m.geom_bodyid[gid]).name
            if bname in links:
                geom_arm[gid] = ARMS.index(arm)
            if bname == f"{p}_forearm" and m.geom_contype[gid]:
                forearm_geom[arm] = gid
                geom_part[gid] = body.SkinPart.LEFT_FOREARM if arm == "left" else body.SkinPart.RIGHT_FOREARM
    sim_qadr: dict[str, np.ndarray | slice] = {}
    sim_dofadr: dict[str, np.ndarray] = {}
    sim_bodies: dict[str, frozenset[int]] = {}
    if hands == "icub_sim":
        for arm, p in ARM_PREFIX.items():
            ids = [m.joint(f"{p}_sim_{k}").id for k in body.ARM_JOINT_KINDS]
            sim_qadr[arm] = _as_slice(m.jnt_qposadr[ids])
            sim_dofadr[arm] = m.jnt_dofadr[ids]
            sim_bodies[arm] = frozenset(i for i in range(m.nbody) if m.body(i).name.startswith(f"{p}_sim"))
    sm = SimModel(
        name, m, d, arm_qadr, arm_dofadr, body_id, hand_dh, modules, geom_region, geom_part, geom_arm,
        finger_geoms, hand_geoms, forearm_geom, hands, palm_box, {}, sim_qadr, sim_dofadr, sim_bodies,
        frozenset(palm_tiles),
    )  # fmt: skip
    if perturb is not None and not perturb.is_nominal:
        links = {
            a: [n for n in (f"{p}_{lk}" for lk in ARM_LINKS) if n in body_id] for a, p in ARM_PREFIX.items()
        }
        sm.body_truth = body_error.draw(perturb, links)
        sm.offset_rad = body_error.apply(m, body_id, sm.body_truth)
    sm.set_hands(None)
    sm.set_arms(body.HOME_DEG[:7], body.HOME_DEG[7:])
    return sm


def _hand_part(arm: str) -> body.SkinPart:
    """The skin part of ``arm``'s hand."""
    return body.SkinPart.LEFT_HAND if arm == "left" else body.SkinPart.RIGHT_HAND


def _add_hand_box(
    hb: mujoco.MjsBody,
    arm: str,
    name: str,
    half_size: Any,
    centre: np.ndarray,
    pos0: np.ndarray,
    rot: np.ndarray,
    rgba: list[float],
    region: int,
    names: list[tuple[str, str, int, int]],
) -> None:
    """A box geom of half sizes ``half_size`` (m, DH-frame axes) centred at ``centre`` (m, in the hand's
    DH frame ``pos0``, ``rot``) on the hand body ``hb``; appends (geom, arm, region, part)."""
    hb.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half_size),
        pos=pos0 + rot @ centre,
        quat=_quat(rot),
        rgba=rgba,
        group=2,
        **_collision_bits(arm),
    )
    names.append((name, arm, region, int(_hand_part(arm))))


def _add_urdf_hand(
    hb: mujoco.MjsBody, arm: str, pos0: np.ndarray, rot: np.ndarray, names: list[tuple[str, str, int, int]]
) -> None:
    """The URDF hand's collision primitives on the hand body ``hb``: palm tiles and rims, back box, phalanx
    capsules (DH frame ``pos0``, ``rot`` in the hand link frame); appends (geom, arm, region, part)."""
    p = ARM_PREFIX[arm]
    zsign = palm_sign(arm)
    first = REGION_OFFSET[arm] + 1
    slabs = [(f"{p}_palm_{i + 1}", t, first + N_FINGERTIPS + i) for i, t in enumerate(palm_tiles(arm))]
    slabs += [(f"{p}_palm_rim_{k + 1}", t, 0) for k, t in enumerate(PALM_RIMS)]
    for name, (x0, x1, y0, y1), region in slabs:
        c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, zsign * (PALM_FACE_Z - PALM_SLAB / 2)])
        half = [(x1 - x0) / 2, (y1 - y0) / 2, PALM_SLAB / 2]
        rgba = [0.2, 0.5, 0.9, 1.0] if region else [0.6, 0.6, 0.6, 1.0]
        _add_hand_box(hb, arm, name, half, c, pos0, rot, rgba, region, names)
    zb0, zb1 = HAND_BACK_Z, PALM_FACE_Z - PALM_SLAB
    c = np.array([*HAND_BACK_CENTRE_XY, zsign * (zb0 + zb1) / 2])
    half = [*HAND_BACK_HALF_XY, (zb1 - zb0) / 2]
    _add_hand_box(hb, arm, f"{p}_hand_back", half, c, pos0, rot, [0.6, 0.6, 0.6, 1.0], 0, names)
    _add_fingers(
        hb, arm, hand.phalanges(arm, hand.DEFAULT_HAND_DEG), mujoco.mjtGeom.mjGEOM_CAPSULE,
        hand.FINGER_RADIUS, pos0, rot, names,
    )  # fmt: skip


def _add_fingers(
    hb: mujoco.MjsBody,
    arm: str,
    segments: Any,
    geom_type: Any,
    radius: float,
    pos0: np.ndarray,
    rot: np.ndarray,
    names: list[tuple[str, str, int, int]],
) -> None:
    """One geom of ``geom_type`` (capsule or cylinder, ``radius`` m) per finger segment on the hand body
    ``hb``; appends (geom, arm, region, part): a fingertip's region (Table B.1), 0 for the other segments."""
    p = ARM_PREFIX[arm]
    first = REGION_OFFSET[arm] + 1
    part = _hand_part(arm)
    for ph in segments:
        gname = f"{p}_{ph.finger}_{ph.index}"
        centre, quat, half = _capsule_pose(pos0, rot, ph)
        hb.add_geom(
            name=gname,
            type=geom_type,
            size=[radius, half, 0.0],
            pos=centre,
            quat=quat,
            rgba=[0.9, 0.3, 0.2, 1.0] if ph.tip else [0.8, 0.8, 0.8, 1.0],
            group=2,
            **_collision_bits(arm),
        )
        region = first + hand.FINGER_ORDER.index(ph.finger) if ph.tip else 0
        names.append((gname, arm, region, int(part)))


def _add_icub_sim_arm(spec: mujoco.MjSpec, arm: str) -> tuple[mujoco.MjsBody, np.ndarray]:
    """iCub_SIM's arm chain for ``arm`` (:data:`_IKIN_ARM_DH`) as bodies under the world (the robot's
    root frame): the base (H0 and the torso at 0), then one body per arm joint with a hinge about its
    local z (``{l,r}_sim_<joint kind>``, set to the same angles as the URDF arm's joints). Returns the
    last body and, in its frame, iCub_SIM's hand (end-effector) frame (4x4). The chain has no geoms
    of its own: it only carries the iCub_SIM hand."""
    p = ARM_PREFIX[arm]
    base, rows = _ikin_chain(arm)
    parent = spec.worldbody.add_body(name=f"{p}_simarm_base", pos=base[:3, 3], quat=_quat(base[:3, :3]))
    pose = np.eye(4)
    for kind, fixed in zip(body.ARM_JOINT_KINDS, rows, strict=True):
        child = parent.add_body(name=f"{p}_simarm_{kind}", pos=pose[:3, 3], quat=_quat(pose[:3, :3]))
        child.explicitinertial = True  # kinematics only: a token mass so that the model compiles
        child.mass, child.inertia = 1e-3, [1e-6, 1e-6, 1e-6]  # kg, kg m^2
        child.add_joint(name=f"{p}_sim_{kind}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
        parent, pose = child, fixed
    return parent, pose


def _add_icub_sim_hand(
    hb: mujoco.MjsBody, arm: str, pos0: np.ndarray, rot: np.ndarray, names: list[tuple[str, str, int, int]]
) -> None:
    """iCub_SIM's hand on the hand body ``hb``: the palm box (:data:`.hand.ICUB_SIM_PALM_SIZE`, centred
    at :func:`.hand.icub_sim_palm_centre`; its regions follow from where a contact falls, see
    :mod:`.skin`) and the finger cylinders (:func:`.hand.icub_sim_segments`); appends
    (geom, arm, region, part), region 0 for the palm box and the segments that are not fingertips."""
    half = [s / 2 for s in hand.ICUB_SIM_PALM_SIZE]
    centre = hand.icub_sim_palm_centre()
    name = f"{ARM_PREFIX[arm]}_simpalm"
    _add_hand_box(hb, arm, name, half, centre, pos0, rot, [0.2, 0.5, 0.9, 1.0], 0, names)
    _add_fingers(
        hb, arm, hand.icub_sim_segments(arm, hand.DEFAULT_HAND_DEG), mujoco.mjtGeom.mjGEOM_CYLINDER,
        hand.ICUB_SIM_FINGER_RADIUS, pos0, rot, names,
    )  # fmt: skip


@dataclass(frozen=True)
class _Chain:
    """The kinematic chain from the last body that no joint of an arm moves (``root``) down to a body.

    Per body (``bodies``), its rotation and offset in its parent, ``Q`` and ``t`` (``body_quat`` as a
    matrix, ``body_pos``), and its hinges, indices into ``angles`` ((column of the arm's 7 joints or
    -1, qpos address) per hinge), ``qpos0`` and ``turns``. A hinge of axis a (``K = [a]x``) and anchor c
    turns the body (:meth:`SimModel.link_poses`) by ``x <- x - R (sin theta K c + (1 - cos theta) K^2
    c)``, ``R <- R (I + sin theta K + (1 - cos theta) K^2)``; ``turns[j] = [K | K^2 | K c | K^2 c]``
    (3, 8). A body's matrix (``links``: (matrix, hinges)) is ``[Q | t]`` (3, 4) without a hinge, else
    ``[Q | t | Q turns[first hinge]]`` (3, 12). Both are stored transposed, as :meth:`SimModel.chain_poses`
    uses them."""

    root: int
    links: list[tuple[np.ndarray, list[int]]]
    bodies: list[int]
    angles: list[tuple[int, int]]
    qpos0: np.ndarray
    turns: list[np.ndarray]

    @classmethod
    def of(cls, sm: SimModel, arm: str, body_name: str) -> _Chain:
        m = sm.model
        column = {}  # qpos address -> column of the arm's joints (and of iCub_SIM's chain that copies them)
        for qadr in (sm.arm_qadr[arm], sm.sim_qadr.get(arm)):
            if qadr is not None:
                column.update({int(a): k for k, a in enumerate(np.arange(m.nq)[qadr])})
        bodies = []
        b = sm.body_id[body_name]
        while b > 0:
            bodies.append(b)
            b = int(m.body_parentid[b])
        bodies.reverse()

        def joints(b: int) -> range:
            return range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b]))

        moved = [any(int(m.jnt_qposadr[j]) in column for j in joints(b)) for b in bodies]
        first = moved.index(True) if any(moved) else len(bodies)
        links, angles, qpos0, turns = [], [], [], []
        for b in bodies[first:]:
            hinges = []
            for j in joints(b):
                if int(m.jnt_type[j]) != mujoco.mjtJoint.mjJNT_HINGE:
                    raise SimError(f"body {m.body(b).name}: only hinge joints are supported on an arm chain")
                a = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
                k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
                c = m.jnt_pos[j]
                adr = int(m.jnt_qposadr[j])
                hinges.append(len(angles))
                angles.append((column.get(adr, -1), adr))
                qpos0.append(float(m.qpos0[adr]))
                turns.append(np.column_stack([k, k @ k, k @ c, k @ k @ c]).T.copy())
            quat = np.empty(9)
            mujoco.mju_quat2Mat(quat, m.body_quat[b])
            head = np.column_stack([quat.reshape(3, 3), m.body_pos[b]])
            if hinges:
                head = np.column_stack([head, quat.reshape(3, 3) @ turns[hinges[0]].T])
            links.append((head.T.copy(), hinges))
        root = bodies[first - 1] if first > 0 else 0
        return cls(root, links, bodies[first:], angles, np.array(qpos0), turns)


def _frame_from_z(z: np.ndarray) -> np.ndarray:
    z = np.asarray(z, float) / np.linalg.norm(z)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def get_model(
    name: str = DEFAULT_MODEL, hands: str = hand.DEFAULT_HANDS, true_body: body_error.BodyError | None = None
) -> SimModel:
    """The simulator's compiled model of ``name`` (an icub-models robot) with the ``hands`` geometry
    (:data:`.hand.HANDS`) and, with ``true_body``, a body that differs from the nominal one
    (:mod:`.body_error`); built once per process and triple (however the arguments are given)."""
    return _cached_model(name, hands, None if true_body is None or true_body.is_nominal else true_body)


@functools.cache
def _cached_model(name: str, hands: str, true_body: body_error.BodyError | None) -> SimModel:
    return _build(name, hand.check_hands(hands), true_body)

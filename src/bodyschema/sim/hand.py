"""iCub hand geometry: finger kinematics driven by the 9 hand joints, and the palm, in two geometries
(:data:`HANDS`): the URDF hand's (this docstring) and iCub_SIM's own (the second half of the module).

The V2_5 URDF has a single rigid hand link whose mesh has its fingers fused together in one fixed pose,
while iCub's hand (and iCub_SIM's) moves its fingers with 9 motors (arm state values 7..15, deg):
finger adduction, thumb opposition, thumb proximal, thumb distal, index proximal, index distal, middle
proximal, middle distal, ring+little (coupled). The fingers here follow iCub's finger kinematics (the
published Denavit-Hartenberg chains of iCub's kinematics library, one per finger, each based at a fixed
transform ``H0`` from the hand's end-effector frame, the URDF's ``{l,r}_hand_dh_frame``), with these
couplings (deg): index abduction = q7/3, index distal joints = q12/2 each, middle distal = q14/2 each,
ring and little abduction = q7/3 and their three flexions = q15/3 each, thumb distal = q10/2 each.

Every phalanx becomes a capsule between consecutive joint origins; the fingertip region (Table B.1,
regions 1-5 and 22-26) is the distal capsule. All lengths in m, angles in deg at the interface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bodyschema.sim.errors import SimError

#: Default hand posture (9 hand joints, deg, arm state values 7..15): the one that the iCub_SIM
#: double-touch recording holds throughout (fingers spread and nearly straight, thumb opposed).
DEFAULT_HAND_DEG = np.array([59.0, 20.0, 75.0, 20.0, 10.0, 10.0, 10.0, 10.0, 10.0])

#: Pointing posture of the touching hand (9 hand joints, deg, arm state values 7..15; Table A.1 ranges):
#: fingers together (adduction 0), the index extended as in the recording (proximal 10, distal 10: a
#: slight curl, with which the reach plans succeed more often than with a straight index); the middle
#: finger flexed (proximal 90, distal 180: 90 at each distal joint), ring and little curled (270: 90 at
#: each of their three joints); the thumb opposed and curled under the fingers (opposition 90, proximal
#: 90, distal 180). Every other phalanx then lies at least 61 mm behind the index fingertip along the
#: finger's distal axis, so only the index tip can meet the skin that the finger points at.
POINTING_HAND_DEG = np.array([0.0, 90.0, 90.0, 180.0, 10.0, 10.0, 90.0, 180.0, 270.0])

#: Capsule radius of a phalanx, m (iCub's fingers are about 14 mm thick).
FINGER_RADIUS = 0.007

#: Shortest chain segment (m) that becomes a capsule (the zero-length DH links of the chains do not).
MIN_PHALANX = 1e-3

FINGER_ORDER = ("index", "middle", "ring", "little", "thumb")

# Standard DH rows (a, d, alpha, offset) of each finger of the RIGHT hand, m and rad; the left hand
# mirrors them (see _mirror). The thumb's second row is a fixed metacarpal link (its angle is held at 0).
_DH_RIGHT: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "thumb": (
        (0.0, 0.0, -np.pi / 2, 0.0),
        (0.0210, 0.0056, 0.0, 0.0),
        (0.0260, 0.0, 0.0, 0.0),
        (0.0220, 0.0, 0.0, 0.0),
        (0.0168, 0.0, -np.pi / 2, 0.0),
    ),
    "index": (
        (0.0148, 0.0, np.pi / 2, 0.0),
        (0.0259, 0.0, 0.0, 0.0),
        (0.0220, 0.0, 0.0, 0.0),
        (0.0168, 0.0, -np.pi / 2, 0.0),
    ),
    "middle": (
        (0.0285, 0.0, 0.0, 0.0),
        (0.0240, 0.0, 0.0, 0.0),
        (0.0168, 0.0, -np.pi / 2, 0.0),
    ),
    "ring": (
        (0.0148, 0.0, -np.pi / 2, np.deg2rad(-20.0)),
        (0.0259, 0.0, 0.0, 0.0),
        (0.0220, 0.0, 0.0, 0.0),
        (0.0168, 0.0, -np.pi / 2, 0.0),
    ),
    "little": (
        (0.0148, 0.0, -np.pi / 2, np.deg2rad(-20.0)),
        (0.0219, 0.0, 0.0, 0.0),
        (0.0190, 0.0, 0.0, 0.0),
        (0.0168, 0.0, -np.pi / 2, 0.0),
    ),
}

# H0 of each finger of the RIGHT hand: 3x3 rotation rows then translation (m), in the hand DH frame.
_H0_RIGHT: dict[str, tuple[tuple[float, ...], ...]] = {
    "thumb": (
        (0.478469, 0.063689, -0.875792, -0.024029759),
        (-0.878095, 0.039246, -0.476873, -0.01193433),
        (0.004, 0.997198, 0.074703, -0.00168926),
    ),
    "index": (
        (0.898138, 0.439714, 0.0, 0.00245549),
        (-0.43804, 0.89472, 0.087156, -0.025320433),
        (0.038324, -0.078278, 0.996195, -0.010973325),
    ),
    "middle": (
        (1.0, 0.0, 0.0, 0.0178),
        (0.0, 0.0, -1.0, -0.00830233),
        (0.0, 1.0, 0.0, -0.0118),
    ),
    "ring": (
        (0.9998, 0.0192, 0.0, 0.001569230),
        (0.0191, -0.9960, 0.0872, 0.007158757),
        (0.0017, -0.0871, -0.9962, -0.011458935),
    ),
    "little": (
        (0.9998, 0.0192, 0.0, -0.00042147),
        (0.0191, -0.9960, 0.0872, 0.0232755),
        (0.0017, -0.0871, -0.9962, -0.00956329),
    ),
}

# Entries of H0 (row, col) whose sign flips for the left hand, per finger, and whether the first DH row's
# alpha (and the thumb's metacarpal d) flips too. The left hand is the right hand mirrored in its DH z.
_LEFT_FLIPS: dict[str, tuple[tuple[int, int], ...]] = {
    "thumb": ((2, 1), (0, 2), (1, 2), (2, 3)),
    "index": ((2, 0), (2, 1), (1, 2), (2, 3)),
    "middle": ((2, 1), (1, 2), (2, 3)),
    "ring": ((2, 0), (2, 1), (1, 2), (2, 3)),
    "little": ((2, 0), (2, 1), (1, 2), (2, 3)),
}


def _h0(arm: str, finger: str) -> np.ndarray:
    h = np.eye(4)
    h[:3, :] = np.array(_H0_RIGHT[finger])
    if arm == "left":
        for r, c in _LEFT_FLIPS[finger]:
            h[r, c] = -h[r, c]
    return h


def _dh_rows(arm: str, finger: str) -> list[tuple[float, float, float, float]]:
    rows = [tuple(r) for r in _DH_RIGHT[finger]]
    if arm == "left":
        if finger in ("thumb", "index", "ring", "little"):
            a, d, al, off = rows[0]
            rows[0] = (a, d, -al, off)
        if finger == "thumb":
            a, d, al, off = rows[1]
            rows[1] = (a, -d, al, off)
    return rows  # type: ignore[return-value]


def finger_angles(hand_deg: np.ndarray) -> dict[str, np.ndarray]:
    """DH joint angles (rad) of each finger chain from the 9 hand joints ``hand_deg`` (deg).

    iCub's couplings (see the module docstring); the thumb's second angle is its fixed metacarpal.
    """
    q = np.deg2rad(np.asarray(hand_deg, dtype=float))
    if q.shape != (9,) or not np.all(np.isfinite(q)):
        raise SimError(f"hand_deg: expected 9 finite hand joint angles in deg, got shape {q.shape}")
    return {
        "thumb": np.array([q[1], 0.0, q[2], q[3] / 2, q[3] / 2]),
        "index": np.array([q[0] / 3, q[4], q[5] / 2, q[5] / 2]),
        "middle": np.array([q[6], q[7] / 2, q[7] / 2]),
        "ring": np.array([q[0] / 3, q[8] / 3, q[8] / 3, q[8] / 3]),
        "little": np.array([q[0] / 3, q[8] / 3, q[8] / 3, q[8] / 3]),
    }


def dh_transform(theta: float, a: float, d: float, alpha: float) -> np.ndarray:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha) (4x4; theta, alpha rad; a, d m)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class Phalanx:
    """A finger segment, a capsule from ``p0`` to ``p1`` (m, hand DH frame); ``tip``: the distal one."""

    finger: str
    index: int
    p0: np.ndarray
    p1: np.ndarray
    tip: bool


def finger_points(arm: str, hand_deg: np.ndarray) -> dict[str, np.ndarray]:
    """Joint origins of each finger chain in the hand DH frame (m), shape (links + 1, 3), base first."""
    angles = finger_angles(hand_deg)
    out: dict[str, np.ndarray] = {}
    for finger in FINGER_ORDER:
        t = _h0(arm, finger)
        pts = [t[:3, 3].copy()]
        for (a, d, alpha, off), th in zip(_dh_rows(arm, finger), angles[finger], strict=True):
            t = t @ dh_transform(th + off, a, d, alpha)
            pts.append(t[:3, 3].copy())
        out[finger] = np.array(pts)
    return out


def phalanges(arm: str, hand_deg: np.ndarray) -> list[Phalanx]:
    """The capsules of the five fingers (hand DH frame, m): every segment longer than ``MIN_PHALANX``."""
    result: list[Phalanx] = []
    for finger, pts in finger_points(arm, hand_deg).items():
        segs = [
            (pts[i], pts[i + 1])
            for i in range(len(pts) - 1)
            if np.linalg.norm(pts[i + 1] - pts[i]) > MIN_PHALANX
        ]
        for i, (p0, p1) in enumerate(segs):
            result.append(Phalanx(finger, i, p0, p1, i == len(segs) - 1))
    return result


# --------------------------------------------------------------------------------------------------
# iCub_SIM's own hands
#
# iCub_SIM (robotology/icub-main, src/simulators/iCubSimulation/odesdl/iCub.cpp) built each hand, with
# the hand "on", as ODE bodies: the palm a box, each finger four cylinders (the thumb three), all of
# radius 0.0065 m, in the arm's straight-down rest posture; the fingers move about hinges whose anchors
# the source gives as offsets (m) from the palm centre. Below, those facts are written in the hand DH
# frame (x toward the fingers, y toward the little finger, z out of the palm of the right hand; the left
# hand is its mirror image in z). iCub_SIM's world axes map onto it as: down (-y_ODE) -> +x, the arm's
# forward axis (+z_ODE, toward the thumb) -> -y, the lateral axis (x_ODE) -> the palm normal.
#
# Where the palm is: iCub_SIM centres the palm box on the end-effector's lateral position and halfway
# between the wrist and the end-effector along the arm (setPosition: the palm body at
# ``jP[7]`` laterally, ``jP[6] - |jP[7] - jP[6]| / 2`` vertically), so its centre is at
# x = -ICUB_SIM_WRIST_TO_EE / 2, y = z = 0 in the DH frame. The thumb's bodies sit 0.045 m below the
# wrist (x = 0.045 - ICUB_SIM_WRIST_TO_EE).

#: The two hand geometries the simulator offers: the icub-models URDF hand (palm tiles, phalanx
#: capsules, iCub's finger kinematics) and iCub_SIM's boxes and cylinders.
HANDS = ("urdf", "icub_sim")
DEFAULT_HANDS = "urdf"

#: Wrist to end-effector distance along the arm (m): the ``a`` of iCub's last arm DH link (iKin).
ICUB_SIM_WRIST_TO_EE = 0.0625
#: Palm box full size (m) along the DH x (the arm), y (across the palm) and z (thickness):
#: iCub.cpp initLeftHandOn/initRightHandOn, ``dCreateBox(iCub, 0.022, 0.069, 0.065)`` (ODE x, y, z).
ICUB_SIM_PALM_SIZE = (0.069, 0.065, 0.022)
#: Radius of every finger cylinder (m): ``dCreateCylinder(iCub, 0.0065, length)`` in initLeftHandOn.
ICUB_SIM_FINGER_RADIUS = 0.0065
#: Hinge stops of every finger joint (deg): ``dParamLoStop``/``dParamHiStop`` = -/+2.7925 rad.
ICUB_SIM_JOINT_STOP_DEG = float(np.rad2deg(2.7925))

# Finger segment end points along x, as offsets (m) from the palm centre toward the fingers, from the
# body centres of setPosition (palm centre - 0.04, -0.059/-0.060, -0.083/-0.086, -0.104/-0.108) and the
# cylinder lengths of initLeftHandOn (index 0.012, 0.026, 0.022, 0.020; middle 0.012, 0.028, 0.024,
# 0.020; ring as the index; little 0.012, 0.022, 0.019, 0.020, offset 0.002, 0.0055 and 0.007 toward
# the wrist within the ring-and-little bodies).
_ICUB_SIM_ENDS = {
    "index": (0.034, 0.046, 0.072, 0.094, 0.114),
    "middle": (0.034, 0.046, 0.074, 0.098, 0.118),
    "ring": (0.034, 0.046, 0.072, 0.094, 0.114),
    "little": (0.034, 0.046, 0.068, 0.087, 0.107),
}
# Finger lines across the palm (DH y, m): setPosition's forward offsets from the end-effector, index
# +0.025, middle +0.01, and the ring-and-little bodies at -0.016125 holding the ring at +0.008125 and
# the little finger at -0.008125 from their centre (ODE z; DH y is its negative).
_ICUB_SIM_Y = {"index": -0.025, "middle": -0.010, "ring": 0.008, "little": 0.02425}
#: Abduction hinges (about the palm normal) at this x offset from the palm centre (m): initLeftHandJoints,
#: ``... - 0.034``; the ring and little fingers share one hinge on their common body's line.
_ICUB_SIM_ABDUCTION_X = 0.034
#: DH y (m) of the common body of the ring and little fingers, whose abduction hinge they share
#: (initLeftHandOn: the ring-and-little bodies at -0.016125 ODE z).
_ICUB_SIM_PAIR_Y = 0.016125
# Flexion hinges (m from the palm centre, about the axis across the palm): initLeftHandJoints, joints
# 10-12 at 0.046, 14-16 at 0.072 / 0.074 / 0.070, 18-20 at 0.094 / 0.098 / 0.0905 (ring and little
# share the ring-and-little bodies' hinges).
_ICUB_SIM_FLEX_X = {
    "index": (0.046, 0.072, 0.094),
    "middle": (0.046, 0.074, 0.098),
    "ring": (0.046, 0.070, 0.0905),
    "little": (0.046, 0.070, 0.0905),
}
# Thumb: three cylinders of 0.026, 0.022, 0.016 m centred 0.045, 0.069, 0.088 m toward the thumb side
# (setPosition), so ends at these DH y (m); hinges at -0.032 (universal, joint 22), -0.058 (joint 23)
# and -0.080 (joint 24).
_ICUB_SIM_THUMB_Y = (-0.032, -0.058, -0.080, -0.096)
#: How far (m) below the wrist the thumb's bodies sit along the hand (setPosition: 0.045 m).
_ICUB_SIM_THUMB_BELOW_WRIST = 0.045
# The thumb's universal joint (22): first axis (0, 1, -0.5) on the left hand and (0, 1.5, -0.5) on the
# right (ODE), i.e. (-1, 0.5, 0) and (-1.5, 0.5, 0) in the DH frame; second axis the palm normal.
_ICUB_SIM_THUMB_AXIS1 = {"left": (-1.0, 0.5, 0.0), "right": (-1.5, 0.5, 0.0)}


def check_hands(hands: str) -> str:
    """``hands`` if it is one of :data:`HANDS`, else :class:`SimError`."""
    if hands not in HANDS:
        raise SimError(f"hands must be one of {HANDS}, got {hands!r}")
    return hands


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _about(axis: np.ndarray, angle: float, point: np.ndarray) -> np.ndarray:
    """4x4 rotation of ``angle`` (rad) about the line through ``point`` (m) along ``axis``."""
    t = np.eye(4)
    r = _rot(axis, angle)
    t[:3, :3] = r
    t[:3, 3] = np.asarray(point, float) - r @ np.asarray(point, float)
    return t


#: Whether motor 7 (adduction) spreads the fingers. iCubLogicalJoints.cpp gives it the index's hinge 6
#: and, mirrored, the ring-and-little hinge 8, at the full motor angle (the recording's 59 deg would
#: splay the fingers 59 deg). iCub_SIM's own skin events in the shared recording show no such spread:
#: their fingertip contact points (hand frame) lie on the fingers' rest lines (y = -0.028, -0.015,
#: +0.005, +0.017 m for index..little against -0.025, -0.010, +0.008, +0.024 m), where a 59 deg spread
#: would put the ring and little tips 5-7 cm away. So the spread is not applied (False).
ICUB_SIM_SPREAD = False


def icub_sim_joint_angles(hand_deg: np.ndarray) -> dict[str, tuple[float, ...]]:
    """iCub_SIM's hinge angles (rad) for the 9 hand motors ``hand_deg`` (deg, arm state values 7..15).

    iCubLogicalJoints.cpp: motor 7 (adduction) drives the index's abduction hinge and, mirrored, the
    ring-and-little one (the middle finger has none); 11, 13 the index and middle proximal flexion;
    12, 14 both distal hinges of the index and middle, each by the full motor angle (OdeLogicalJoint
    passes a nested joint the same target); 15 all three ring-and-little flexion hinges; 8, 9 the
    thumb's universal joint (opposition, proximal); 10 both distal thumb hinges. Each angle is held
    within the hinge stops (:data:`ICUB_SIM_JOINT_STOP_DEG`); the spread is 0 unless
    :data:`ICUB_SIM_SPREAD`. Returns per finger
    ``(abduction, flex1, flex2, flex3)``; the thumb ``(opposition, proximal, distal1, distal2)``.
    """
    q = np.asarray(hand_deg, dtype=float)
    if q.shape != (9,) or not np.all(np.isfinite(q)):
        raise SimError(f"hand_deg: expected 9 finite hand joint angles in deg, got shape {q.shape}")
    q = np.deg2rad(np.clip(q, -ICUB_SIM_JOINT_STOP_DEG, ICUB_SIM_JOINT_STOP_DEG))
    spread = q[0] if ICUB_SIM_SPREAD else 0.0
    return {
        "index": (spread, q[4], q[5], q[5]),
        "middle": (0.0, q[6], q[7], q[7]),
        "ring": (spread, q[8], q[8], q[8]),
        "little": (spread, q[8], q[8], q[8]),
        "thumb": (q[1], q[2], q[3], q[3]),
    }


def icub_sim_palm_centre(wrist_to_ee: float = ICUB_SIM_WRIST_TO_EE) -> np.ndarray:
    """Centre of iCub_SIM's palm box in the hand DH frame (m): halfway from the wrist to the
    end-effector (``wrist_to_ee``, m, along -x from the DH origin)."""
    return np.array([-wrist_to_ee / 2, 0.0, 0.0])


def icub_sim_segments(
    arm: str, hand_deg: np.ndarray, wrist_to_ee: float = ICUB_SIM_WRIST_TO_EE
) -> list[Phalanx]:
    """iCub_SIM's finger and thumb cylinders for ``hand_deg`` (deg), hand DH frame (m), in
    :data:`FINGER_ORDER` order, base first; each a :class:`Phalanx` from ``p0`` to ``p1`` (the
    cylinder's axis, radius :data:`ICUB_SIM_FINGER_RADIUS`); ``tip``: the distal one.

    Kinematics (see :func:`icub_sim_joint_angles` for the angles): a finger's body k moves by the
    product of its hinges' rotations, proximal first, each about its rest-pose axis through its
    rest-pose anchor, so that a child's hinge turns with its parent. Abduction (about z) spreads the
    index toward the thumb (-y) and the ring and little fingers away from it; flexion (about -y) and
    the thumb's distal hinges (about -x) curl toward the palm (+z); the thumb's opposition turns it
    about the universal joint's first axis toward the palm and its proximal joint about the palm
    normal toward the fingers (+x). The left hand is the right hand's geometry mirrored in z.
    """
    if arm not in ("left", "right"):
        raise SimError(f"arm must be 'left' or 'right', got {arm!r}")
    angles = icub_sim_joint_angles(hand_deg)
    xc = float(icub_sim_palm_centre(wrist_to_ee)[0])
    z_axis, flex_axis, thumb_distal_axis = (
        np.array([0.0, 0, 1]),
        np.array([0.0, -1, 0]),
        np.array([-1.0, 0, 0]),
    )
    out: list[Phalanx] = []
    for finger in FINGER_ORDER:
        if finger == "thumb":
            x = _ICUB_SIM_THUMB_BELOW_WRIST - wrist_to_ee
            ys = _ICUB_SIM_THUMB_Y
            rest = [np.array([x, y, 0.0]) for y in ys]
            opp, prox, d1, d2 = angles["thumb"]
            t1 = _about(np.array(_ICUB_SIM_THUMB_AXIS1[arm]), opp, rest[0]) @ _about(z_axis, prox, rest[0])
            t2 = t1 @ _about(thumb_distal_axis, d1, rest[1])
            t3 = t2 @ _about(thumb_distal_axis, d2, rest[2])
            transforms = [t1, t2, t3]
        else:
            y = _ICUB_SIM_Y[finger]
            rest = [np.array([xc + e, y, 0.0]) for e in _ICUB_SIM_ENDS[finger]]
            abd, f1, f2, f3 = angles[finger]
            pivot_y = y if finger in ("index", "middle") else _ICUB_SIM_PAIR_Y
            spread = -abd if finger == "index" else abd  # the index toward the thumb, the others away
            t0 = _about(z_axis, spread, np.array([xc + _ICUB_SIM_ABDUCTION_X, pivot_y, 0.0]))
            transforms = [t0]
            for fx, ang in zip(_ICUB_SIM_FLEX_X[finger], (f1, f2, f3), strict=True):
                transforms.append(transforms[-1] @ _about(flex_axis, ang, np.array([xc + fx, y, 0.0])))
        n = len(rest) - 1
        for i in range(n):
            t = transforms[i]
            p0 = t[:3, :3] @ rest[i] + t[:3, 3]
            p1 = t[:3, :3] @ rest[i + 1] + t[:3, 3]
            if arm == "left":
                p0, p1 = p0 * [1, 1, -1], p1 * [1, 1, -1]
            out.append(Phalanx(finger, i, p0, p1, i == n - 1))
    return out


def touching_hand_deg(hands: str = DEFAULT_HANDS) -> np.ndarray:
    """The 9 hand joints (deg) of the touching hand with the ``hands`` geometry: the pointing posture
    (:data:`POINTING_HAND_DEG`) with the URDF hands; with iCub_SIM's hands the open posture
    (:data:`DEFAULT_HAND_DEG`), which both hands of the iCub_SIM double-touch recording hold
    throughout (its touches are made with the open hand's fingertips)."""
    return (POINTING_HAND_DEG if check_hands(hands) == "urdf" else DEFAULT_HAND_DEG).copy()

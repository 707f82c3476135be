"""iCub hand geometry: finger kinematics driven by the 9 hand joints, and the palm.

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


def _dh(theta: float, a: float, d: float, alpha: float) -> np.ndarray:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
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
            t = t @ _dh(th + off, a, d, alpha)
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

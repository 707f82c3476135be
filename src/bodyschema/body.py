"""Facts about the iCub body that every stage shares.

* The 14 arm joints of the thesis, in its order (left arm, then right arm; each shoulder pitch, roll,
  yaw, elbow, wrist pronosupination, pitch, yaw), with their ranges in degrees (thesis Table A.1).
* The 42 tactile regions of thesis Table B.1, with readable names, their skin part and taxel ids.
* The ``SkinPart`` and ``BodyPart`` ids that iCub's skin software writes into a ``skinContact``.
* A vectorised lookup from (skin part, taxel id) to region number.

Joint ranges. Table A.1 gives min/max per joint, rounded to whole degrees, and a "range" column that
is max - min except for the elbow, where 122 is a |max| + |min| slip (106 - 16 = 90). We use the limits
that the thesis code used, which are iCub's own joint limits that the table rounds: shoulder roll
[0, 160.8] and elbow [15.5, 106]. Every range here is max - min.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from bodyschema.errors import BodyschemaError


class BodyError(BodyschemaError):
    """A lookup into the body facts got something that is not part of the iCub body."""


class SkinPart(IntEnum):
    """``SkinPart`` ids of iCub's skin software (``skinContact`` field 4)."""

    LEFT_HAND = 1
    LEFT_FOREARM = 2
    LEFT_UPPER_ARM = 3
    RIGHT_HAND = 4
    RIGHT_FOREARM = 5
    RIGHT_UPPER_ARM = 6
    FRONT_TORSO = 7


class BodyPart(IntEnum):
    """``BodyPart`` ids of iCub's skin software (``skinContact`` field 2)."""

    TORSO = 1
    HEAD = 2
    LEFT_ARM = 3
    RIGHT_ARM = 4


#: iCub_SIM's "no taxel" marker: a contact that it could not attribute to a taxel (for example on a
#: forearm, whose patches iCub_SIM did not emulate in 2015).
FAKE_TAXEL = 10000

#: Skin parts that carry regions (thesis §4.1.1): left hand, left forearm, right hand, right forearm.
REGION_SKIN_PARTS = (SkinPart.LEFT_HAND, SkinPart.LEFT_FOREARM, SkinPart.RIGHT_HAND, SkinPart.RIGHT_FOREARM)

ARMS = ("left", "right")
ARM_JOINT_KINDS = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_prosup",
    "wrist_pitch",
    "wrist_yaw",
)
#: Joint limits of one arm in degrees, (min, max), in the order of ``ARM_JOINT_KINDS``.
ARM_LIMITS_DEG = (
    (-95.0, 10.0),
    (0.0, 160.8),
    (-37.0, 80.0),
    (15.5, 106.0),
    (-90.0, 90.0),
    (-90.0, 0.0),
    (-20.0, 40.0),
)
#: Number of values in an arm state Vector (7 arm joints + 9 hand joints), deg.
ARM_STATE_SIZE = 16
#: The doubleTouch home posture of one arm, deg: shoulder -30, 30, 0; elbow 45; wrists 0.
ARM_HOME_DEG = (-30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    """One arm joint: ``name`` like ``left_elbow``; limits ``lo``/``hi`` in degrees."""

    name: str
    arm: str
    kind: str
    index: int  # 0..6 within its arm's state Vector
    lo: float
    hi: float

    @property
    def range(self) -> float:
        """``hi - lo`` in degrees."""
        return self.hi - self.lo


JOINTS: tuple[Joint, ...] = tuple(
    Joint(f"{arm}_{kind}", arm, kind, i, lo, hi)
    for arm in ARMS
    for i, (kind, (lo, hi)) in enumerate(zip(ARM_JOINT_KINDS, ARM_LIMITS_DEG, strict=True))
)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
#: Lower and upper joint limits of the 14 joints, deg, shape (14,).
JOINT_LO = np.array([j.lo for j in JOINTS])
JOINT_HI = np.array([j.hi for j in JOINTS])
#: Home posture of the 14 joints, deg, shape (14,).
HOME_DEG = np.array(ARM_HOME_DEG * 2)


@dataclass(frozen=True)
class Region:
    """One of the 42 tactile regions of Table B.1.

    ``number`` is the thesis's neuron id (1..42); ``taxels`` are the taxel ids of ``skin_part`` that
    make it up. ``module`` groups are the skin's triangular modules (12 taxel ids each, ids 12m..12m+11
    for module m; slots 6 and 10 are thermal pads with no taxel).
    """

    number: int
    name: str
    skin_part: SkinPart
    taxels: tuple[int, ...]

    @property
    def arm(self) -> str:
        return "left" if self.skin_part in (SkinPart.LEFT_HAND, SkinPart.LEFT_FOREARM) else "right"

    @property
    def kind(self) -> str:
        """``"fingertip"``, ``"palm"`` or ``"forearm"``."""
        if self.name.endswith("_tip"):
            return "fingertip"
        return "palm" if "_palm_" in self.name else "forearm"

    @property
    def modules(self) -> tuple[int, ...]:
        """Forearm module numbers (taxel id // 12) that the region covers, sorted."""
        return tuple(sorted({t // 12 for t in self.taxels}))


def _module(m: int) -> tuple[int, ...]:
    """The 10 taxel ids of forearm module ``m``: 12m..12m+11 without slots 6 and 10 (thermal pads)."""
    return tuple(12 * m + s for s in range(12) if s not in (6, 10))


FINGERS = ("index", "middle", "ring", "little", "thumb")
# Table B.1, fingertips: 12 taxels per fingertip, in the hand patch's order.
_FINGERTIPS = tuple(tuple(range(12 * f, 12 * f + 12)) for f in range(5))
# Table B.1, palms: the two hands' palm patches are mirror images, so their regions differ.
_LEFT_PALM = (
    (96, 97, 98, 99, 102, 103, 120, 129, 130),
    (100, 101, 104, 105, 106, 113, 116, 117),
    (108, 109, 110, 111, 112, 114, 115, 118, 142, 143),
    (121, 122, 123, 124, 125, 126, 127, 128),
    (132, 133, 134, 135, 136, 137, 138, 140, 141),
)
_RIGHT_PALM = (
    (96, 97, 98, 100, 101, 110, 111, 112),
    (99, 102, 103, 104, 105, 106, 127, 129, 130),
    (108, 109, 113, 114, 115, 116, 117, 118, 142, 143),
    (120, 121, 122, 123, 124, 125, 126, 128),
    (132, 133, 134, 135, 136, 137, 138, 140, 141),
)
# Table B.1, forearms (the same on both arms): each region is a union of modules, listed in the
# table's order. Region 11/32 has three modules, the others two.
FOREARM_REGION_MODULES: tuple[tuple[int, ...], ...] = (
    (24, 25, 29),
    (17, 28),
    (21, 26),
    (0, 15),
    (2, 1),
    (13, 12),
    (11, 14),
    (10, 5),
    (8, 9),
    (7, 6),
    (3, 4),
)


def _build_regions() -> tuple[Region, ...]:
    regions: list[Region] = []
    for arm, hand, forearm, palm in (
        ("left", SkinPart.LEFT_HAND, SkinPart.LEFT_FOREARM, _LEFT_PALM),
        ("right", SkinPart.RIGHT_HAND, SkinPart.RIGHT_FOREARM, _RIGHT_PALM),
    ):
        first = len(regions) + 1
        named: list[tuple[str, SkinPart, tuple[int, ...]]] = []
        named += [(f"{arm}_{f}_tip", hand, t) for f, t in zip(FINGERS, _FINGERTIPS, strict=True)]
        named += [(f"{arm}_palm_{i + 1}", hand, t) for i, t in enumerate(palm)]
        named += [
            (f"{arm}_forearm_{i + 1}", forearm, tuple(t for m in mods for t in _module(m)))
            for i, mods in enumerate(FOREARM_REGION_MODULES)
        ]
        regions += [Region(first + i, n, p, t) for i, (n, p, t) in enumerate(named)]
    return tuple(regions)


REGIONS: tuple[Region, ...] = _build_regions()
N_REGIONS = len(REGIONS)  # 42
REGION_NAMES: tuple[str, ...] = tuple(r.name for r in REGIONS)
#: Column names of the touch regions in datasets: ``touch_01_left_index_tip`` ... ``touch_42_...``.
REGION_COLUMNS: tuple[str, ...] = tuple(f"touch_{r.number:02d}_{r.name}" for r in REGIONS)

#: Taxel ids per skin part in the lookup table; the forearm patch has 32 modules of 12 ids.
TAXELS_PER_PART = 384
_REGION_OF = np.zeros((max(SkinPart) + 1, TAXELS_PER_PART), dtype=np.int8)
for _r in REGIONS:
    _REGION_OF[int(_r.skin_part), list(_r.taxels)] = _r.number
_REGION_OF.setflags(write=False)


# Bilateral symmetry. The two arms have the same joints, limits (Table A.1) and sign conventions: the mirror
# image of a posture in the body's sagittal plane is the posture with the arms' joint angles swapped.
# Fingertips mirror by name. The palm patches are mirror images taxel by taxel (a taxel id lies at
# mirror-image places on the two hands), but Table B.1 groups them differently on the two hands: by where
# their taxels lie, left palm 1 (the distal row's centre) is right palm 2's image and left palm 2 (the distal
# row's little-finger side) right palm 1's; palms 3-5 mirror by name. The forearm patch's modules are numbered
# round the forearm the same way on both arms, so on the image they run the other way: forearm region k
# mirrors to forearm region 15 - k for k = 4..11, and region 3 to itself. Forearm regions 1 and 2 (modules 24,
# 25, 29 and 17, 28, at the wrist end) have no image: on the URDF at the home posture, a left region's centre
# mirrored lies 11 mm and 25 mm from the nearest right region's, where every other region's lies within 2 mm
# (``tests/test_sim.py`` measures this, and the simulator's touch of mirrored postures).
_FOREARM_MIRROR = {1: 0, 2: 0, 3: 3, **{k: 15 - k for k in range(4, 12)}}
#: Palm number (1..5) of each palm region's image on the other arm.
_PALM_MIRROR = {1: 2, 2: 1, 3: 3, 4: 4, 5: 5}
#: Column of each joint's mirror image in the 14-joint order: the other arm's same joint, shape (14,).
MIRROR_JOINTS = np.array([(i + 7) % 14 for i in range(14)])


def _mirror_region(r: Region) -> int:
    """The number of region ``r``'s mirror image, 0 where it has none (see :data:`MIRROR_REGIONS`)."""
    other_arm = 21 if r.arm == "left" else 0  # the other arm's first region, less one
    within = (r.number - 1) % 21 + 1  # 1..21 on its own arm: 5 fingertips, 5 palm, 11 forearm regions
    if r.kind == "fingertip":
        return other_arm + within
    if r.kind == "palm":
        return other_arm + 5 + _PALM_MIRROR[within - 5]
    k = _FOREARM_MIRROR[within - 10]
    return other_arm + 10 + k if k else 0


#: Region number (1..42) of each region's mirror image on the other arm, 0 where it has none, shape (42,).
MIRROR_REGIONS = np.array([_mirror_region(r) for r in REGIONS])


def region(key: int | str) -> Region:
    """The region with thesis number ``key`` (1..42) or name ``key`` (``"left_palm_3"``)."""
    if isinstance(key, str):
        for r in REGIONS:
            if r.name == key:
                return r
        raise BodyError(f"no region named {key!r}; expected one of {', '.join(REGION_NAMES)}")
    if not 1 <= int(key) <= N_REGIONS:
        raise BodyError(f"region number {key} out of range; expected 1..{N_REGIONS}")
    return REGIONS[int(key) - 1]


def region_numbers(skin_part: np.ndarray | int, taxel: np.ndarray | int) -> np.ndarray:
    """Region number (1..42) of each (skin part, taxel id) pair, broadcast; 0 where there is none.

    There is none for skin parts other than 1, 2, 4, 5, for taxel ids that no region lists (thermal
    pads, palm edge taxels), for :data:`FAKE_TAXEL`, and for ids outside 0..383.
    """
    part = np.asarray(skin_part, dtype=np.int64)
    tax = np.asarray(taxel, dtype=np.int64)
    part, tax = np.broadcast_arrays(part, tax)
    ok = (part >= 0) & (part < _REGION_OF.shape[0]) & (tax >= 0) & (tax < TAXELS_PER_PART)
    out = np.zeros(part.shape, dtype=np.int8)
    out[ok] = _REGION_OF[part[ok], tax[ok]]
    return out


def touch_vector(skin_part: np.ndarray | int, taxel: np.ndarray | int) -> np.ndarray:
    """42-element binary touch vector (uint8) of a set of (skin part, taxel id) pairs (thesis §4.1.1)."""
    numbers = region_numbers(skin_part, taxel).ravel()
    vec = np.zeros(N_REGIONS, dtype=np.uint8)
    vec[numbers[numbers > 0] - 1] = 1
    return vec


# The skin taxel by taxel. The iCub v2 forearm has 24 skin modules (the URDF's ``*_forearm_skin_N``
# frames and icub-main's skinGui ``*_forearm_V2`` positions); Table B.1 names two more, 21 and 26, from
# the earlier forearm, which the simulator places beside modules 29 and 24 (:mod:`bodyschema.sim.taxels`).
# A hand patch has the five fingertips' 12 taxels each (ids 0..59) and the palm's 48 (ids 96..143).
#: The forearm modules with taxels, sorted.
FOREARM_MODULES: tuple[int, ...] = (*range(18), 19, 21, 22, 24, 25, 26, 28, 29)
HAND_TAXEL_IDS: tuple[int, ...] = (*range(60), *range(96, 144))


def _taxel_table() -> np.ndarray:
    rows = []
    for hand, forearm in (
        (SkinPart.LEFT_HAND, SkinPart.LEFT_FOREARM),
        (SkinPart.RIGHT_HAND, SkinPart.RIGHT_FOREARM),
    ):
        rows += [(int(hand), t) for t in HAND_TAXEL_IDS]
        rows += [(int(forearm), t) for m in FOREARM_MODULES for t in _module(m)]
    table = np.array(rows, dtype=np.int64)
    table.setflags(write=False)
    return table


#: Every taxel of the hands and forearms, in the order of per-taxel data (datasets, models): rows of (skin
#: part, taxel id); per arm, left first, the hand's ids then the forearm modules' 10 each. Shape (736, 2).
TAXELS: np.ndarray = _taxel_table()
N_TAXELS = len(TAXELS)
_TAXEL_COLUMN = np.full((max(SkinPart) + 1, TAXELS_PER_PART), -1, dtype=np.int64)
_TAXEL_COLUMN[TAXELS[:, 0], TAXELS[:, 1]] = np.arange(N_TAXELS)
_TAXEL_COLUMN.setflags(write=False)
#: Region number (1..42, 0: none) of each taxel of :data:`TAXELS`.
TAXEL_REGIONS: np.ndarray = region_numbers(TAXELS[:, 0], TAXELS[:, 1]).astype(np.int64)


def taxel_columns(skin_part: np.ndarray | int, taxel: np.ndarray | int) -> np.ndarray:
    """Row of each (skin part, taxel id) pair in :data:`TAXELS`, broadcast; -1 where it is not a taxel
    of the hands and forearms (other skin parts, thermal pads, absent modules, :data:`FAKE_TAXEL`)."""
    part = np.asarray(skin_part, dtype=np.int64)
    tax = np.asarray(taxel, dtype=np.int64)
    part, tax = np.broadcast_arrays(part, tax)
    ok = (part >= 0) & (part < _TAXEL_COLUMN.shape[0]) & (tax >= 0) & (tax < TAXELS_PER_PART)
    out = np.full(part.shape, -1, dtype=np.int64)
    out[ok] = _TAXEL_COLUMN[part[ok], tax[ok]]
    return out

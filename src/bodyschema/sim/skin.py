"""The simulated skin: which region a MuJoCo contact falls on, and the ``skinContact`` it produces.

* Hands: each collision primitive of a hand (see :mod:`.model`) carries its region: the five palm tiles
  are the palm regions, the distal phalanx capsules the fingertips. A contact elsewhere on the hand
  (back, proximal phalanges) is reported like iCub_SIM did for hand contacts it could not attribute: a
  contact of the hand's skin part whose only taxel is :data:`bodyschema.body.FAKE_TAXEL`.
* Forearms: a contact point on the forearm falls on the nearest skin module (distance between the point
  and the module centres, forearm frame); its region is the Table B.1 region holding that module.
  Modules of no region still report their own 10 taxel ids.
* A contact on a region activates all of its taxels (as iCub_SIM did).

Force model (kinematics only, no dynamics): a penetration of depth ``d`` (m) pushes with
``|F| = K_CONTACT * d`` (N) along the contact normal, into the skin. Per skin contact: CoP = force-weighted
mean contact point (link frame, m), geometric centre = the region's (module's) centre (link frame, m),
moment = (CoP - centre) x F (N m), normal = outward surface normal (unit, link frame), pressure = the
mean taxel response in skin units, ``255 * (1 - exp(-d_max / D_PRESSURE))``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from bodyschema import body
from bodyschema.sim import hand as handgeo
from bodyschema.sim.model import (
    ARM_PREFIX,
    ARMS,
    DEFAULT_MODEL,
    N_FINGERTIPS,
    N_PALM_TILES,
    PALM_FACE_Z,
    PALM_TILES,
    REGION_OFFSET,
    SimModel,
    get_model,
    palm_sign,
)

#: Contact stiffness of the penetration-based force, N/m (2 mm -> 2 N, a firm fingertip press).
K_CONTACT = 1000.0
#: Penetration depth (m) at which a taxel's response reaches 63% of its 255 full scale.
D_PRESSURE = 0.002
#: iCub's link numbers within an arm chain for the skin parts: forearm 4, hand 6.
LINK_FOREARM = 4
LINK_HAND = 6
#: Two regions of one body part are neighbours when their skin points come within this distance (m).
NEIGHBOUR_DISTANCE = 0.025
#: The ray onto the forearm mesh (:func:`_project_to_forearm`) starts this far outside the point (m).
RAY_START = 0.05


@dataclass
class SkinContact:
    """One aggregated skin contact before it becomes a ``yarp.Contact`` (all link frame, SI units)."""

    arm: str
    skin_part: int
    link: int
    region: int
    taxels: tuple[int, ...]
    cop: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    geo_center: np.ndarray
    normal: np.ndarray
    pressure: float
    depth: float


_FOREARM_OFFSET = N_FINGERTIPS + N_PALM_TILES  # the first forearm region of an arm, less one


@functools.cache
def _module_region(arm: str) -> dict[int, int]:
    """Forearm module number -> its Table B.1 region on ``arm`` (modules of no region absent)."""
    first = REGION_OFFSET[arm] + _FOREARM_OFFSET + 1
    return {m: first + i for i, mods in enumerate(body.FOREARM_REGION_MODULES) for m in mods}


def _palm_tile(sm: SimModel, arm: str, tile: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Palm tile ``tile`` (0..4) on the palm face, hand link frame (m): its centre, its four corners
    (4, 3) and the outward unit normal."""
    pos0, rot = sm.dh_frame[arm]
    zs = palm_sign(arm)
    x0, x1, y0, y1 = PALM_TILES[tile]
    centre = pos0 + rot @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, zs * PALM_FACE_Z])
    corners = np.array([pos0 + rot @ np.array([x, y, zs * PALM_FACE_Z]) for x in (x0, x1) for y in (y0, y1)])
    return centre, corners, rot[:, 2] * zs


def _fingertip_points(sm: SimModel, arm: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Extreme point of each fingertip capsule and the finger's distal direction, hand link frame,
    for the default hand posture."""
    pos0, rot = sm.dh_frame[arm]
    out = {}
    for ph in handgeo.phalanges(arm, handgeo.DEFAULT_HAND_DEG):
        if ph.tip:
            a, b = pos0 + rot @ ph.p0, pos0 + rot @ ph.p1
            u = (b - a) / np.linalg.norm(b - a)
            out[ph.finger] = (b + handgeo.FINGER_RADIUS * u, u)
    return out


@dataclass(frozen=True)
class RegionSite:
    """Where a region is: ``link`` body name, centre on the surface and outward normal (link frame)."""

    number: int
    link: str
    centre: np.ndarray
    normal: np.ndarray
    points: np.ndarray  # skin points of the region (link frame), for neighbourhood


@functools.cache
def region_sites(model: str = DEFAULT_MODEL) -> dict[int, RegionSite]:
    """The 42 regions' sites on ``model``: forearm centres are module centres projected on the surface
    (cast with both arms at ``body.HOME_DEG``, whatever the model's current posture, which is kept)."""
    sm = get_model(model)
    qpos = sm.data.qpos.copy()
    sm.set_arms(body.HOME_DEG[:7], body.HOME_DEG[7:])
    sites: dict[int, RegionSite] = {}
    for arm in ARMS:
        p = ARM_PREFIX[arm]
        first = REGION_OFFSET[arm] + 1
        hand_link, fore_link = f"{p}_hand", f"{p}_forearm"
        tips = _fingertip_points(sm, arm)
        for i, f in enumerate(handgeo.FINGER_ORDER):
            pt, u = tips[f]
            sites[first + i] = RegionSite(first + i, hand_link, pt, u, pt[None, :])
        for t in range(N_PALM_TILES):
            c, corners, n = _palm_tile(sm, arm, t)
            r = first + N_FINGERTIPS + t
            sites[r] = RegionSite(r, hand_link, c, n, corners)
        mods = sm.modules[arm]
        for i, ms in enumerate(body.FOREARM_REGION_MODULES):
            pts = np.array([mods[m].pos for m in ms])
            n = np.sum([mods[m].normal for m in ms], axis=0)
            n /= np.linalg.norm(n)
            c = _project_to_forearm(sm, arm, pts.mean(axis=0), n)
            r = first + _FOREARM_OFFSET + i
            sites[r] = RegionSite(r, fore_link, c, n, pts)
    sm.data.qpos[:] = qpos
    mujoco.mj_kinematics(sm.model, sm.data)
    return sites


def _project_to_forearm(sm: SimModel, arm: str, p_link: np.ndarray, n_link: np.ndarray) -> np.ndarray:
    """Cast a ray from ``RAY_START`` outside ``p_link`` along ``-n_link`` onto the forearm's collision
    mesh (link frame, m); the point itself when the ray misses it."""
    link = f"{ARM_PREFIX[arm]}_forearm"
    start = sm.to_world(link, p_link + RAY_START * n_link)
    direction = -(sm.rot(link) @ n_link)
    geomid = np.array([-1], dtype=np.int32)
    groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    groups[3] = 1  # the collision geoms (model.py puts them in group 3)
    m, d = sm.model, sm.data
    gid = sm.forearm_geom[arm]
    dist = mujoco.mj_ray(m, d, start, direction, groups, 1, -1, geomid)
    if dist < 0 or geomid[0] != gid:
        return np.asarray(p_link, float)
    return sm.to_link(link, start + dist * direction)


@functools.cache
def _neighbour_table(model: str = DEFAULT_MODEL) -> dict[int, frozenset[int]]:
    sites = region_sites(model)
    table: dict[int, frozenset[int]] = {}
    for r in body.REGIONS:
        near = set()
        for s in body.REGIONS:
            if s.number == r.number or sites[s.number].link != sites[r.number].link:
                continue
            a, b = sites[r.number].points, sites[s.number].points
            if np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)) <= NEIGHBOUR_DISTANCE:
                near.add(s.number)
        table[r.number] = frozenset(near)
    return table


def neighbours(region: int, *, model: str = DEFAULT_MODEL) -> frozenset[int]:
    """Regions next to ``region`` (1..42) on the same link: skin points within ``NEIGHBOUR_DISTANCE``.

    Skin points: forearm module centres, palm tile corners, the fingertip's extreme point. Forearm
    regions neighbour forearm regions, hand regions (palm and fingertips of one hand) each other.
    """
    r = body.region(region)
    return _neighbour_table(model)[r.number]


def skin_contacts(sm: SimModel) -> list[SkinContact]:
    """Skin contacts of the current collision state (call ``sm.collide()`` first), one per skin region.

    Only penetrating contacts (MuJoCo ``dist < 0``) count; each side of a contact that lies on a hand
    or forearm contributes to that arm's skin.
    """
    d = sm.data
    groups: dict[tuple[str, int, int], list[tuple[np.ndarray, np.ndarray, float, str]]] = {}
    for i in range(d.ncon):
        c = d.contact[i]
        if c.dist >= 0:
            continue
        depth = -float(c.dist)
        n = c.frame[:3].copy()  # from geom1 to geom2
        for g, outward in ((c.geom1, n), (c.geom2, -n)):
            part = int(sm.geom_part[g])
            if part == 0:
                continue
            arm = ARMS[int(sm.geom_arm[g])]
            if part in (body.SkinPart.LEFT_HAND, body.SkinPart.RIGHT_HAND):
                key = int(sm.geom_region[g])
                link = f"{ARM_PREFIX[arm]}_hand"
            else:
                link = f"{ARM_PREFIX[arm]}_forearm"
                key = -1 - _nearest_module(sm, arm, sm.to_link(link, c.pos))
            groups.setdefault((arm, part, key), []).append((c.pos.copy(), outward, depth, link))
    sites = region_sites(sm.name)
    out: list[SkinContact] = []
    for (arm, part, key), items in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][2])):
        link = items[0][3]
        region, taxels, centre = _region_of_key(sm, arm, part, key, sites)
        pts = np.array([sm.to_link(link, p) for p, _, _, _ in items])
        outs = np.array([sm.vec_to_link(link, o) for _, o, _, _ in items])
        depths = np.array([dd for _, _, dd, _ in items])
        w = depths / depths.sum()
        cop = (w[:, None] * pts).sum(axis=0)
        normal = (w[:, None] * outs).sum(axis=0)
        normal /= max(np.linalg.norm(normal), 1e-12)
        force = -K_CONTACT * depths.sum() * normal  # pushes into the skin
        geo = cop if centre is None else centre
        moment = np.cross(cop - geo, force)
        dmax = float(depths.max())
        pressure = 255.0 * (1.0 - np.exp(-dmax / D_PRESSURE))
        is_hand = part in (body.SkinPart.LEFT_HAND, body.SkinPart.RIGHT_HAND)
        out.append(
            SkinContact(
                arm,
                part,
                LINK_HAND if is_hand else LINK_FOREARM,
                region,
                taxels,
                cop,
                force,
                moment,
                geo,
                normal,
                pressure,
                dmax,
            )
        )
    return out


@functools.cache
def _module_table(model: str, arm: str) -> tuple[tuple[int, ...], np.ndarray]:
    """The module numbers of ``arm``'s forearm and their centres (forearm frame, m), (n, 3)."""
    mods = get_model(model).modules[arm]
    return tuple(mods), np.array([m.pos for m in mods.values()])


def _nearest_module(sm: SimModel, arm: str, p_link: np.ndarray) -> int:
    """The forearm module whose centre is nearest the point ``p_link`` (forearm frame, m)."""
    nums, pos = _module_table(sm.name, arm)
    return nums[int(np.argmin(np.linalg.norm(pos - p_link, axis=1)))]


def _region_of_key(
    sm: SimModel, arm: str, part: int, key: int, sites: dict[int, RegionSite]
) -> tuple[int, tuple[int, ...], np.ndarray | None]:
    if key > 0:
        r = body.region(key)
        return key, r.taxels, sites[key].centre
    if key == 0:
        return 0, (body.FAKE_TAXEL,), None
    module = -1 - key
    region = _module_region(arm).get(module, 0)
    if region:
        return region, body.region(region).taxels, sites[region].centre
    return 0, sm.modules[arm][module].taxels, sm.modules[arm][module].pos


def touched(contacts: list[SkinContact]) -> set[int]:
    """Region numbers (1..42) among ``contacts``."""
    return {c.region for c in contacts if c.region > 0}

"""The simulated skin: which region a MuJoCo contact falls on, and the ``skinContact`` it produces.

* Hands, URDF geometry: each collision primitive of a hand (see :mod:`.model`) carries its region: the
  five palm tiles are the palm regions, the distal phalanx capsules the fingertips. A contact elsewhere
  on the hand (back, proximal phalanges) is reported like iCub_SIM did for hand contacts it could not
  attribute: a contact of the hand's skin part whose only taxel is :data:`bodyschema.body.FAKE_TAXEL`.
* Hands, iCub_SIM geometry, as iCub_SIM's skin emulation mapped them (iCub_Sim.cpp,
  OdeSdlSimulation::inspectWholeBodyContactsAndSendTouch, mapFingertipIntoTaxelList and
  mapPositionIntoTaxelList): a distal finger cylinder gives its fingertip's 12 taxels; a contact on the
  palm face of the palm box (outward normal within 60 deg of the palm normal) gives the palm region
  whose rectangle of :data:`ICUB_SIM_PALM_RECTS` holds the contact point (hand DH frame, first
  match); any other hand contact, and a palm contact outside every rectangle, gives the fake taxel.
  The palm face stands in for iCub_SIM's palm skin cover, a mesh (app/simConfig/models/leftPalm.x,
  rightPalm.x) that iCub.cpp initCovers fixes to the palm body 0.01 m toward the palm side and whose
  contacts alone it mapped to taxels; the mesh itself is not rebuilt.
* Forearms: a contact point on the forearm falls on the nearest skin module (distance between the point
  and the module centres, forearm frame); its region is the Table B.1 region holding that module.
  Modules of no region still report their own 10 taxel ids.
* A contact on a region activates all of its taxels (as iCub_SIM did).

The taxel skin (``simulate --skin taxel``, :func:`feel_taxels`): instead of whole regions, the single
taxels of :mod:`.taxels` near a contact fire, and a contact's CoP and centre come from them (the firing
rule: :func:`taxel_responses`; the regions follow from the taxels).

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
from bodyschema.sim import taxels
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import (
    ARM_PREFIX,
    ARMS,
    DEFAULT_MODEL,
    N_FINGERTIPS,
    N_PALM_TILES,
    PALM_FACE_COS,
    PALM_FACE_Z,
    REGION_OFFSET,
    SimModel,
    get_model,
    palm_sign,
    palm_tiles,
    segments,
    tip_cap,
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

# iCub_SIM's palm taxel rectangles (mapPositionIntoTaxelList, SKIN_LEFT_HAND / SKIN_RIGHT_HAND): x and
# y bounds (m) in the hand frame, with its margins EXTRA = 0.03 m and MORE_EXTRA = 0.01 m, tested in
# this order; each gives the taxels of one Table B.1 palm region (palm number 1..5 per arm: the left and
# right hands' taxel lists differ, the bounds do not).
_E, _M = 0.03, 0.01
ICUB_SIM_PALM_RECTS: tuple[tuple[float, float, float, float], ...] = (
    (-0.014, 0.003 + _M, -0.026 - _E - 1.5 * _M, -0.0055),  # left 121..128, right 120..126, 128
    (-0.014, 0.003 + _M, -0.0055, 0.01),  # left 96..99, 102, 103, 120, 129, 130; right 99, 102..106, ...
    (-0.014, 0.003 + _M, 0.01, 0.03 + _E),  # left 100, 101, 104..106, 113, 116, 117; right 96..98, ...
    (-0.024, -0.014, -_E - 2 * _M, 0.03 + _E),  # 108.. 118, 142, 143 (both)
    (-0.040 - _E - 2 * _M, -0.024, -_E - 2 * _M, 0.03 + _E),  # 132..138, 140, 141 (both)
)
#: Palm number (1..5, Table B.1 order) of each rectangle, per arm.
ICUB_SIM_RECT_PALM = {"left": (4, 1, 2, 3, 5), "right": (4, 2, 1, 3, 5)}


def icub_sim_palm_region(arm: str, x: float, y: float) -> int:
    """The region (Table B.1 number) that iCub_SIM gave a palm-cover contact at (``x``, ``y``) (m, hand
    DH frame) on ``arm``'s palm, or 0 where no rectangle of :data:`ICUB_SIM_PALM_RECTS` holds it."""
    for (x0, x1, y0, y1), palm in zip(ICUB_SIM_PALM_RECTS, ICUB_SIM_RECT_PALM[arm], strict=True):
        if x0 <= x <= x1 and y0 <= y <= y1:
            return REGION_OFFSET[arm] + N_FINGERTIPS + palm
    return 0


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
    x0, x1, y0, y1 = palm_tiles(arm)[tile]
    centre = pos0 + rot @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, zs * PALM_FACE_Z])
    corners = np.array([pos0 + rot @ np.array([x, y, zs * PALM_FACE_Z]) for x in (x0, x1) for y in (y0, y1)])
    return centre, corners, rot[:, 2] * zs


def _fingertip_points(sm: SimModel, arm: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Extreme point of each fingertip segment and the finger's distal direction, hand link frame,
    for the default hand posture."""
    pos0, rot = sm.dh_frame[arm]
    out = {}
    for ph in segments(arm, handgeo.DEFAULT_HAND_DEG, sm.hands):
        if ph.tip:
            a, b = pos0 + rot @ ph.p0, pos0 + rot @ ph.p1
            u = (b - a) / np.linalg.norm(b - a)
            out[ph.finger] = (b + tip_cap(sm.hands) * u, u)
    return out


def _icub_sim_palm_site(sm: SimModel, arm: str, tile: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """iCub_SIM palm rectangle of palm ``tile`` (0..4) clipped to the palm box's face, hand link frame
    (m): its centre, its four corners and the outward unit normal."""
    pos0, rot = sm.dh_frame[arm]
    zs = palm_sign(arm)
    k = ICUB_SIM_RECT_PALM[arm].index(tile + 1)
    x0, x1, y0, y1 = ICUB_SIM_PALM_RECTS[k]
    cx = handgeo.icub_sim_palm_centre()[0]
    hx, hy, hz = (v / 2 for v in handgeo.ICUB_SIM_PALM_SIZE)
    x0, x1 = max(x0, cx - hx), min(x1, cx + hx)
    y0, y1 = max(y0, -hy), min(y1, hy)
    centre = pos0 + rot @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, zs * hz])
    corners = np.array([pos0 + rot @ np.array([x, y, zs * hz]) for x in (x0, x1) for y in (y0, y1)])
    return centre, corners, rot[:, 2] * zs


@dataclass(frozen=True)
class RegionSite:
    """Where a region is: ``link`` body name, centre on the surface and outward normal (link frame)."""

    number: int
    link: str
    centre: np.ndarray
    normal: np.ndarray
    points: np.ndarray  # skin points of the region (link frame), for neighbourhood


@functools.cache
def region_sites(model: str = DEFAULT_MODEL, hands: str = handgeo.DEFAULT_HANDS) -> dict[int, RegionSite]:
    """The 42 regions' sites on ``model`` with the ``hands`` geometry: forearm centres are module centres
    projected on the surface (cast with both arms at ``body.HOME_DEG``, whatever the model's current
    posture, which is kept)."""
    sm = get_model(model, hands)
    qpos = sm.data.qpos.copy()
    sm.set_arms(body.HOME_DEG[:7], body.HOME_DEG[7:])
    sites: dict[int, RegionSite] = {}
    for arm in ARMS:
        p = ARM_PREFIX[arm]
        first = REGION_OFFSET[arm] + 1
        hand_link, fore_link = sm.hand_body(arm), f"{p}_forearm"
        tips = _fingertip_points(sm, arm)
        for i, f in enumerate(handgeo.FINGER_ORDER):
            pt, u = tips[f]
            sites[first + i] = RegionSite(first + i, hand_link, pt, u, pt[None, :])
        for t in range(N_PALM_TILES):
            c, corners, n = (_icub_sim_palm_site if hands == "icub_sim" else _palm_tile)(sm, arm, t)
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
def _neighbour_table(
    model: str = DEFAULT_MODEL, hands: str = handgeo.DEFAULT_HANDS
) -> dict[int, frozenset[int]]:
    sites = region_sites(model, hands)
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


def neighbours(
    region: int, *, model: str = DEFAULT_MODEL, hands: str = handgeo.DEFAULT_HANDS
) -> frozenset[int]:
    """Regions next to ``region`` (1..42) on the same link: skin points within ``NEIGHBOUR_DISTANCE``.

    Skin points: forearm module centres, palm tile corners, the fingertip's extreme point. Forearm
    regions neighbour forearm regions, hand regions (palm and fingertips of one hand) each other.
    """
    r = body.region(region)
    return _neighbour_table(model, handgeo.check_hands(hands))[r.number]


def _contact_groups(
    sm: SimModel, within: float = 0.0
) -> dict[tuple[str, int, int], list[tuple[np.ndarray, np.ndarray, float, str]]]:
    """The current contacts closer than ``within`` (m; MuJoCo ``dist < within``, so 0 keeps the
    penetrating ones) grouped by (arm, skin part, key): key > 0 a region, 0 a hand contact outside
    every region, -1 - m forearm module m. Each item: world point, outward normal, depth (m), link."""
    d = sm.data
    groups: dict[tuple[str, int, int], list[tuple[np.ndarray, np.ndarray, float, str]]] = {}
    for i in range(d.ncon):
        c = d.contact[i]
        if c.dist >= within:
            continue
        depth = -float(c.dist)
        n = c.frame[:3].copy()  # from geom1 to geom2
        for g, outward in ((c.geom1, n), (c.geom2, -n)):
            part = int(sm.geom_part[g])
            if part == 0:
                continue
            arm = ARMS[int(sm.geom_arm[g])]
            if part in (body.SkinPart.LEFT_HAND, body.SkinPart.RIGHT_HAND):
                link = sm.hand_body(arm)
                key = int(sm.geom_region[g])
                if g == sm.palm_box.get(arm):
                    key = _icub_sim_palm_key(sm, arm, sm.to_link(link, c.pos), sm.vec_to_link(link, outward))
                elif g in sm.palm_tiles and not _on_palm_face(sm, arm, sm.vec_to_link(link, outward)):
                    key = 0
            else:
                link = f"{ARM_PREFIX[arm]}_forearm"
                key = -1 - _nearest_module(sm, arm, sm.to_link(link, c.pos))
            groups.setdefault((arm, part, key), []).append((c.pos.copy(), outward, depth, link))
    return groups


def contact_regions(sm: SimModel, within: float = 0.0) -> set[int]:
    """Regions (1..42) of the current contacts closer than ``within`` (m; 0: penetrating only); the
    collision detection must have looked that far (geom margins >= ``within``)."""
    out = set()
    for arm, _, key in _contact_groups(sm, within):
        if key > 0:
            out.add(key)
        elif key < 0:
            out.add(_module_region(arm).get(-1 - key, 0))
    out.discard(0)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cross product of two 3-vectors, by the same operations as ``np.cross`` (the same bits), in
    3 us instead of its 26 us: the simulator takes one per skin contact and step."""
    a0, a1, a2 = (float(v) for v in a)
    b0, b1, b2 = (float(v) for v in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def skin_contacts(sm: SimModel) -> list[SkinContact]:
    """Skin contacts of the current collision state (call ``sm.collide()`` first), one per skin region.

    Only penetrating contacts (MuJoCo ``dist < 0``) count; each side of a contact that lies on a hand
    or forearm contributes to that arm's skin.
    """
    groups = _contact_groups(sm)
    sites = region_sites(sm.name, sm.hands)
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
        moment = _cross(cop - geo, force)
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


def _on_palm_face(sm: SimModel, arm: str, out_link: np.ndarray) -> bool:
    """Whether a contact with outward normal ``out_link`` (hand link frame, unit) is on ``arm``'s palm
    face: ``out . n_palm >= cos 60 deg`` (:data:`PALM_FACE_COS`), not on a side of the box."""
    rot = sm.dh_frame[arm][1]
    return float(out_link @ (rot[:, 2] * palm_sign(arm))) >= PALM_FACE_COS


def _icub_sim_palm_key(sm: SimModel, arm: str, p_link: np.ndarray, out_link: np.ndarray) -> int:
    """Region of a contact on iCub_SIM's palm box at ``p_link`` with outward normal ``out_link`` (hand
    link frame): :func:`icub_sim_palm_region` on the palm face, else 0."""
    if not _on_palm_face(sm, arm, out_link):
        return 0
    pos0, rot = sm.dh_frame[arm]
    p = rot.T @ (p_link - pos0)
    return icub_sim_palm_region(arm, float(p[0]), float(p[1]))


@functools.cache
def _module_table(model: str, hands: str, arm: str) -> tuple[tuple[int, ...], np.ndarray]:
    """The module numbers of ``arm``'s forearm and their centres (forearm frame, m), (n, 3), in the
    model of ``model`` and ``hands`` (the one already built)."""
    mods = get_model(model, hands).modules[arm]
    return tuple(mods), np.array([m.pos for m in mods.values()])


def _nearest_module(sm: SimModel, arm: str, p_link: np.ndarray) -> int:
    """The forearm module whose centre is nearest the point ``p_link`` (forearm frame, m)."""
    nums, pos = _module_table(sm.name, sm.hands, arm)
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
    """Region numbers (1..42) among ``contacts``: a region is touched when any of its taxels is."""
    out: set[int] = set()
    for c in contacts:
        out |= _regions_of(int(c.skin_part), c.taxels)
    return out


@functools.lru_cache(maxsize=4096)
def _regions_of(part: int, taxel_ids: tuple[int, ...]) -> frozenset[int]:
    """The regions (1..42) of skin ``part``'s taxels ``taxel_ids`` (a contact's taxel sets recur)."""
    return frozenset(int(r) for r in body.region_numbers(part, np.array(taxel_ids)).ravel()) - {0}


# --- The skin taxel by taxel (``skin="taxel"``) ----------------------------------------------------------

#: The skin settings of the simulator: iCub_SIM's whole regions, or the real skin's single taxels.
SKINS = ("taxel", "region")
#: A taxel feels a contact whose outward normal is within 60 deg of its own normal (cosine) ...
FACING_COS = 0.5
#: ... and that lies within this distance (m) of it along its normal, on the forearm: its collision
#: surface (the convex hull of the mesh) stands up to 9.6 mm above the taxels, and a contact point lies up
#: to half a press (``behaviour.MAX_PLAN_DEPTH``, 4 mm) below the surface ...
NORMAL_REACH_FOREARM = 0.012
#: ... and on the hands, whose collision surfaces carry the taxels (the palm face lies on the plane of
#: the palm's taxels, the fingertip taxels on the distal capsule): the depth of a press. A contact on a
#: finger or the thumb above the palm is not felt by the palm's taxels.
NORMAL_REACH_HAND = 0.004
#: Responses under one skin unit (of 255) are below the skin's resolution: the taxel stays silent.
RESPONSE_MIN = 1.0


def check_skin(skin: str, hands: str) -> str:
    """``skin`` when it is one of :data:`SKINS` and can go with ``hands``, else :class:`SimError`."""
    if skin not in SKINS:
        raise SimError(f"skin {skin!r} unknown; expected one of {SKINS}")
    if skin == "taxel" and hands != "urdf":
        raise SimError(f"the taxel skin needs the URDF hands (hands='urdf'), not {hands!r}")
    return skin


def default_skin(hands: str) -> str:
    """The skin a simulation of ``hands`` gets by default: the real robot's taxels for ``"urdf"``,
    iCub_SIM's regions for ``"icub_sim"``."""
    return "taxel" if hands == "urdf" else "region"


def _part_contacts(sm: SimModel) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The penetrating contact sides on skin parts, by (arm, skin part): world points (k, 3), outward
    normals (k, 3) and depths (k,) (m), read from MuJoCo's contact arrays at once."""
    c = sm.data.contact
    dist = c.dist[: sm.data.ncon]
    pen = np.flatnonzero(dist < 0.0)
    sides: dict[tuple[str, int], list[tuple[int, float]]] = {}  # (contact, sign of the frame's normal)
    for geoms, sign in ((c.geom1[pen], 1.0), (c.geom2[pen], -1.0)):  # the normal points geom1 -> geom2
        parts = sm.geom_part[geoms]
        for k in np.flatnonzero(parts):
            key = (ARMS[int(sm.geom_arm[geoms[k]])], int(parts[k]))
            sides.setdefault(key, []).append((int(pen[k]), sign))
    out = {}
    for key, items in sides.items():
        idx = np.array([i for i, _ in items])
        signs = np.array([sg for _, sg in items])
        out[key] = (c.pos[idx], signs[:, None] * c.frame[idx, :3], -dist[idx])
    return out


def taxel_responses(
    tx: taxels.TaxelSet, points: np.ndarray, outward: np.ndarray, depth: np.ndarray
) -> np.ndarray:
    """(k, n) response (skin units, 0..255) of each of ``tx``'s n taxels to each of k contacts at
    ``points`` (link frame, m) with ``outward`` surface normals and penetration ``depth`` (m).

    For taxel i at ``t_i`` with normal ``n_i`` and contact k at ``p_k``: the offset ``e = t_i - p_k``
    splits into its part along the normal, ``h = e . n_i``, and the tangential distance
    ``rho = |e - h n_i|``; the taxel feels the contact when ``n_i . o_k >= FACING_COS`` and
    ``|h| <=`` the part's normal reach (:data:`NORMAL_REACH_FOREARM`, :data:`NORMAL_REACH_HAND`), with
    ``255 (1 - exp(-d_k / D_PRESSURE)) max(0, 1 - rho / r_i)``: full at
    the contact, none at the receptive radius ``r_i`` (:attr:`.taxels.TaxelSet.radius`).
    """
    e = tx.pos[None, :, :] - points[:, None, :]
    h = np.einsum("kni,ni->kn", e, tx.normal)
    rho = np.sqrt(np.maximum(np.einsum("kni,kni->kn", e, e) - h * h, 0.0))  # |e - h n|, n unit
    near = np.maximum(1.0 - rho * tx.inv_radius, 0.0)
    forearm = tx.skin_part in (body.SkinPart.LEFT_FOREARM, body.SkinPart.RIGHT_FOREARM)
    reach = NORMAL_REACH_FOREARM if forearm else NORMAL_REACH_HAND
    near[(outward @ tx.normal.T < FACING_COS) | (np.abs(h) > reach)] = 0.0
    return (255.0 * (1.0 - np.exp(-depth / D_PRESSURE)))[:, None] * near


def _components(pos: np.ndarray, reach: np.ndarray) -> list[np.ndarray]:
    """Index groups of the points ``pos`` (n, 3) joined when two lie within the sum of their ``reach``
    (m), transitively: the connected clusters of active taxels, each sorted, by their first index.

    Each point takes the smallest label among its neighbours until none changes (at most n rounds,
    usually two or three)."""
    d2 = np.sum((pos[:, None, :] - pos[None, :, :]) ** 2, axis=-1)
    near = d2 <= (reach[:, None] + reach[None, :]) ** 2
    if near.all():
        return [np.arange(len(pos))]
    label = np.arange(len(pos))
    while True:
        new = np.where(near, label[None, :], len(pos)).min(axis=1)
        if np.array_equal(new, label):
            break
        label = new
    return [np.flatnonzero(label == k) for k in np.unique(label)]


def part_taxels(sm: SimModel, arm: str, part: int) -> taxels.TaxelSet:
    """The taxels of ``arm``'s skin ``part`` on ``sm`` now (the fingertips' for the current hand
    posture), link frame."""
    if part in (body.SkinPart.LEFT_HAND, body.SkinPart.RIGHT_HAND):
        return taxels.hand_taxels(arm, sm.hand_deg[arm], sm.name)
    return taxels.forearm_taxels(arm, sm.name)


def taxel_contacts(sm: SimModel) -> list[SkinContact]:
    """The skin contacts of :func:`feel_taxels` (without the exact ones)."""
    return feel_taxels(sm)[0]


def feel_taxels(sm: SimModel) -> tuple[list[SkinContact], list[SkinContact]]:
    """Skin contacts of the current collision state as the real skin reports them (call
    ``sm.collide()`` first): one per cluster of active taxels of a skin part.

    A taxel is active when its response (:func:`taxel_responses`, the largest over the part's
    penetrating contacts) reaches :data:`RESPONSE_MIN`; active taxels within the sum of their receptive
    radii are one cluster. Per cluster (link frame), as skinManager computes them from the taxels: CoP =
    the response-weighted mean taxel position, geometric centre = the mean active taxel position, normal
    = the response-weighted mean taxel normal (unit), pressure = the mean response. The force is
    ``K_CONTACT`` times the depth summed over the contacts that the cluster feels, along -normal;
    moment = (CoP - centre) x F; ``region``: the region of the most responsive taxel (0: none).

    Returns them and the exact contacts, the ground truth: per skin part in contact, CoP = the
    depth-weighted mean contact point (what :func:`skin_contacts` gives, its contacts of the part
    force-weighted together), normal the depth-weighted mean outward normal, force as above over all the
    part's contacts, its taxels the active ones (none: the fake taxel).
    """
    out: list[SkinContact] = []
    exact: list[SkinContact] = []
    for (arm, part), items in sorted(_part_contacts(sm).items(), key=lambda kv: kv[0][1]):
        tx = part_taxels(sm, arm, part)
        b_id = sm.body_id[tx.link]
        rot, origin = sm.data.xmat[b_id].reshape(3, 3), sm.data.xpos[b_id]
        world, outward, depths = items
        pts = (world - origin) @ rot  # world -> link: R^T (p - o)
        outs = outward @ rot
        resp = taxel_responses(tx, pts, outs, depths)
        best = resp.max(axis=0)
        active = np.flatnonzero(best >= RESPONSE_MIN)
        is_hand = part in (body.SkinPart.LEFT_HAND, body.SkinPart.RIGHT_HAND)
        link_no = LINK_HAND if is_hand else LINK_FOREARM
        exact.append(_exact(arm, part, link_no, pts, outs, depths, tuple(tx.ids[active].tolist())))
        if not len(active):
            continue
        for group in _components(tx.pos[active], tx.radius[active]):
            idx = active[group]
            w = best[idx]
            w_sum = float(w.sum())
            pos = tx.pos[idx]
            cop = w @ pos / w_sum
            geo = pos.sum(axis=0) / len(idx)
            normal = w @ tx.normal[idx]
            normal /= max(float(np.sqrt(normal @ normal)), 1e-12)
            felt = np.flatnonzero(resp[:, idx].max(axis=1) >= RESPONSE_MIN)
            fd = depths[felt]
            force = -K_CONTACT * fd.sum() * normal
            top = int(tx.regions[idx[int(np.argmax(w))]])
            out.append(
                SkinContact(
                    arm,
                    part,
                    link_no,
                    top,
                    tuple(tx.ids[idx].tolist()),
                    cop,
                    force,
                    _cross(cop - geo, force),
                    geo,
                    normal,
                    w_sum / len(idx),
                    float(fd.max()),
                )
            )
    return out, exact


def _exact(
    arm: str, part: int, link: int, pts: np.ndarray, outs: np.ndarray, depths: np.ndarray,
    active: tuple[int, ...],
) -> SkinContact:  # fmt: skip
    """The exact contact of one skin part (:func:`feel_taxels`): link frame, m, N, N m."""
    w = depths / depths.sum()
    cop = w @ pts
    normal = w @ outs
    normal /= max(float(np.sqrt(normal @ normal)), 1e-12)
    dmax = float(depths.max())
    return SkinContact(
        arm, part, link, 0, active or (body.FAKE_TAXEL,), cop, -K_CONTACT * float(depths.sum()) * normal,
        np.zeros(3), cop, normal, 255.0 * (1.0 - np.exp(-dmax / D_PRESSURE)), dmax,
    )  # fmt: skip

"""Offscreen pictures of a posture through MuJoCo's renderer (PNG).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported; :mod:`bodyschema.sim`
sets ``MUJOCO_GL=egl`` (headless, works with Mesa on the CPU) when the variable is unset. Where no
backend can make a context, :func:`render` raises :class:`SimError`.

The picture of a touch posture frames the touch: the camera looks at the contact (the mean of the
penetrating contacts' points, m) from the front (the robot's -x side) and a little above, at a distance
that makes the two hands fill about half the frame; a light grey sky (the model's skybox) and a brighter
headlight make the meshes readable, and the contact points show as cyan discs.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from bodyschema._io import atomic_path
from bodyschema.sim import hand
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import ARM_PREFIX, DEFAULT_MODEL, SimModel, get_model

#: Candidate views (deg): azimuth 0 looks along the robot's +x, i.e. from its front; negative
#: elevation looks down. The default view is the first of them, in this order of preference, from
#: which the contact is not hidden and which sees the touching finger most nearly side-on.
AZIMUTHS = (0.0, 20.0, -20.0, 40.0, -40.0, 60.0, -60.0)
ELEVATIONS = (-20.0, -40.0, -5.0)
#: Camera distance (m) = ``FRAME_SCALE`` x the distance between the two hands' origins + ``FRAME_MARGIN``,
#: kept within ``DISTANCE_RANGE``.
FRAME_SCALE = 1.1
FRAME_MARGIN = 0.14
DISTANCE_RANGE = (0.18, 0.6)
#: Headlight of the renders (ambient, diffuse; grey levels 0..1); MuJoCo's default is 0.1, 0.4.
HEADLIGHT = (0.45, 0.6)

#: Colour of the contact discs (RGBA).
CONTACT_RGBA = (0.0, 0.85, 0.9, 1.0)

_TOUCHING_CHOICES = ("auto", "left", "right", None)


def touching_arm(sm: SimModel, left_q_deg: np.ndarray, right_q_deg: np.ndarray) -> str:
    """The arm that touches in a posture (7 arm joints per arm, deg): the one whose pointing index
    fingertip (:data:`.hand.POINTING_HAND_DEG`, the other hand open) comes nearest (signed distance, m,
    ``mj_geomDistance``) to the other arm's skin (palm tiles and forearm). Ties go to the left arm."""
    best: tuple[float, str] | None = None
    for arm in ("left", "right"):
        other = "right" if arm == "left" else "left"
        sm.set_hand(arm, hand.POINTING_HAND_DEG)
        sm.set_hand(other, hand.DEFAULT_HAND_DEG)
        sm.set_arms(left_q_deg, right_q_deg)
        tip = _index_tip_geom(sm, arm)
        skin_geoms = [g for g in sm.hand_geoms[other] if g not in sm.finger_geoms[other]]
        skin_geoms.append(sm.forearm_geom[other])
        dist = 1.0
        for g in skin_geoms:
            dist = min(dist, mujoco.mj_geomDistance(sm.model, sm.data, tip, g, dist, None))
        if best is None or dist < best[0]:
            best = (dist, arm)
    assert best is not None
    return best[1]


def _index_tip_geom(sm: SimModel, arm: str) -> int:
    phs = hand.phalanges(arm, hand.DEFAULT_HAND_DEG)
    slot = next(i for i, ph in enumerate(phs) if ph.finger == "index" and ph.tip)
    return sm.finger_geoms[arm][slot]


def _pose_hands(sm: SimModel, touching: str | None) -> None:
    for arm in ("left", "right"):
        pointing = touching == arm
        sm.set_hand(arm, hand.POINTING_HAND_DEG if pointing else hand.DEFAULT_HAND_DEG)


def _forward(azimuth: float, elevation: float) -> np.ndarray:
    """Unit viewing direction of MuJoCo's free camera at ``azimuth``, ``elevation`` (deg)."""
    a, e = np.radians(azimuth), np.radians(elevation)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _visible(sm: SimModel, eye: np.ndarray, point: np.ndarray) -> bool:
    """Nothing drawn (geom groups 1 and 2) lies between ``eye`` and ``point`` (m), but for the last 15 mm."""
    v = point - eye
    dist = float(np.linalg.norm(v))
    groups = np.array([0, 1, 1, 0, 0, 0], dtype=np.uint8)
    gid = np.array([-1], dtype=np.int32)
    hit = mujoco.mj_ray(sm.model, sm.data, eye, v / dist, groups, 1, -1, gid)
    return hit < 0 or hit >= dist - 0.015


def default_camera(sm: SimModel, touching: str | None = None) -> dict:
    """The framing of the current posture (call after posing it): ``{"lookat", "distance", "azimuth",
    "elevation"}`` (m, deg).

    Looks at the mean point of the penetrating contacts, if any, else at the midpoint of the two hands
    (the hand links' origins), from ``FRAME_SCALE`` x the hands' distance + ``FRAME_MARGIN`` away. Of
    the candidate views (``AZIMUTHS`` x ``ELEVATIONS``) it takes the one that sees the contact point
    unhidden (a ray from the eye, ``mj_ray``) and the touching index finger (of ``touching``) most nearly
    side-on, preferring the earlier candidates on ties (within 0.1 of ``sin`` of the angle to the finger);
    the first candidate when none sees the contact.
    """
    sm.collide()
    d = sm.data
    pts = [d.contact[i].pos.copy() for i in range(d.ncon) if d.contact[i].dist < 0]
    hl, hr = d.xpos[sm.body_id["l_hand"]], d.xpos[sm.body_id["r_hand"]]
    lookat = np.mean(pts, axis=0) if pts else (hl + hr) / 2
    distance = float(np.clip(FRAME_SCALE * np.linalg.norm(hl - hr) + FRAME_MARGIN, *DISTANCE_RANGE))
    axis = None
    if touching is not None:
        axis = d.geom_xmat[_index_tip_geom(sm, touching)].reshape(3, 3)[:, 2]
    best, best_score = (AZIMUTHS[0], ELEVATIONS[0]), -np.inf
    for el in ELEVATIONS:
        for az in AZIMUTHS:
            f = _forward(az, el)
            if not _visible(sm, lookat - distance * f, lookat):
                continue
            side = 1.0 if axis is None else float(np.linalg.norm(np.cross(f, axis)))
            score = round(side / 0.1)  # ties within 0.1 go to the earlier candidate
            if score > best_score:
                best, best_score = (az, el), score
    return {"lookat": lookat, "distance": distance, "azimuth": best[0], "elevation": best[1]}


def render(
    left_q_deg: np.ndarray,
    right_q_deg: np.ndarray,
    path: str | os.PathLike[str],
    *,
    width: int = 640,
    height: int = 480,
    camera: dict | None = None,
    model: str = DEFAULT_MODEL,
    meshes: float = 1.0,
    touching: str | None = "auto",
    hand_meshes: bool = False,
) -> Path:
    """Render the posture (7 arm joints per arm, deg) to the PNG ``path``; returns the path.

    ``touching``: the arm whose hand points (:data:`.hand.POINTING_HAND_DEG`, as in the simulated
    trajectories), the other hand open; ``"auto"``: the arm that :func:`touching_arm` picks; None:
    both hands open (:data:`.hand.DEFAULT_HAND_DEG`).
    ``camera``: ``{"lookat": (x, y, z) m, "distance": m, "azimuth": deg, "elevation": deg}``, any of
    them; the rest from :func:`default_camera` (the contact, or the hands, from the front and above).
    The picture shows the meshes (opacity ``meshes``, 0 to 1; the hand's mesh, whose fingers are fused
    in one fixed pose, only with ``hand_meshes``), the hands' collision primitives (palm tiles blue,
    fingertips red, phalanges and back of the hand grey), the forearm skin modules (yellow discs; the
    two placed ones green) and the contact points (cyan discs, ``CONTACT_RGBA``).
    """
    sm = get_model(model)
    if width < 1 or height < 1:
        raise SimError(f"render size must be positive, got {width}x{height}")
    if touching not in _TOUCHING_CHOICES:
        raise SimError(f"touching must be one of {_TOUCHING_CHOICES}, got {touching!r}")
    ql, qr = np.asarray(left_q_deg, float), np.asarray(right_q_deg, float)
    if ql.shape != (7,) or qr.shape != (7,):
        raise SimError(f"render: expected 7 arm joint angles (deg) per arm, got {ql.shape} and {qr.shape}")
    if touching == "auto":
        touching = touching_arm(sm, ql, qr)
    _pose_hands(sm, touching)
    sm.set_arms(ql, qr)
    d = sm.data
    cfg = default_camera(sm, touching)  # also fills the contacts that the picture shows
    cfg.update(camera or {})
    cam = mujoco.MjvCamera()
    cam.lookat[:] = np.asarray(cfg["lookat"], float)
    cam.distance, cam.azimuth, cam.elevation = (
        float(cfg["distance"]),
        float(cfg["azimuth"]),
        float(cfg["elevation"]),
    )
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = [0, int(meshes > 0), 1, 0, 0, 0]
    opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = 1
    m = sm.model
    visual = m.geom_group == 1
    rgba = m.geom_rgba[visual].copy()
    alpha = rgba[:, 3] * float(np.clip(meshes, 0.0, 1.0))
    if not hand_meshes:
        hand_bodies = [sm.body_id[f"{p}_hand"] for p in ARM_PREFIX.values()]
        alpha[np.isin(m.geom_bodyid[visual], hand_bodies)] = 0.0
    saved = (
        m.vis.headlight.ambient.copy(),
        m.vis.headlight.diffuse.copy(),
        float(m.vis.scale.contactwidth),
        float(m.vis.scale.contactheight),
        m.vis.rgba.contactpoint.copy(),
    )
    m.geom_rgba[visual, 3] = alpha
    m.vis.headlight.ambient[:] = HEADLIGHT[0]
    m.vis.headlight.diffuse[:] = HEADLIGHT[1]
    # x the model's mean size (~0.1 m): a 12 mm wide, 2 mm thick disc around each contact point
    m.vis.scale.contactwidth, m.vis.scale.contactheight = 0.12, 0.02
    m.vis.rgba.contactpoint[:] = CONTACT_RGBA
    try:
        try:
            renderer = mujoco.Renderer(m, height, width)
        except Exception as exc:
            raise SimError(
                "no OpenGL renderer available for MuJoCo "
                f"(MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {exc}"
            ) from exc
        try:
            renderer.update_scene(d, cam, opt)
            img = renderer.render()
        finally:
            renderer.close()
    finally:
        m.geom_rgba[visual] = rgba
        m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = saved[0], saved[1]
        m.vis.scale.contactwidth, m.vis.scale.contactheight = saved[2], saved[3]
        m.vis.rgba.contactpoint[:] = saved[4]
    from matplotlib import image as mpimg  # no pyplot: leaves the caller's backend alone

    target = Path(path)
    with atomic_path(target) as tmp:
        mpimg.imsave(tmp, img, format="png")
    return target

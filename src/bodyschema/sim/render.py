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
from typing import Any

import mujoco
import numpy as np

from bodyschema._io import atomic_path
from bodyschema.sim.errors import SimError
from bodyschema.sim.hand import DEFAULT_HANDS, check_hands
from bodyschema.sim.model import ARM_PREFIX, ARMS, DEFAULT_MODEL, SimModel, arm_angles, get_model, other_arm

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
#: Contact disc size (width, height) as fractions of the model's mean size (~0.1 m): a 12 mm wide,
#: 2 mm thick disc around each contact point.
CONTACT_DISC = (0.12, 0.02)
#: The last stretch (m) of a sight line that may be blocked (the contact lies within the surfaces).
VISIBLE_SLACK = 0.015
#: Distance (m) beyond which :func:`touching_arm` does not look for the nearest skin.
_FAR = 1.0

#: The values of the ``touching`` argument of :func:`render` and :func:`bodyschema.sim.touch_regions`.
TOUCHING_CHOICES = ("auto", "left", "right", None)


def check_touching(touching: str | None) -> None:
    """:class:`SimError` unless ``touching`` is one of :data:`TOUCHING_CHOICES`."""
    if touching not in TOUCHING_CHOICES:
        raise SimError(f"touching must be one of {TOUCHING_CHOICES}, got {touching!r}")


def pose(
    left_q_deg: np.ndarray,
    right_q_deg: np.ndarray,
    touching: str | None,
    model: str,
    what: str,
    hands: str = DEFAULT_HANDS,
    true_body: Any = None,
) -> tuple[SimModel, str | None]:
    """Check and set a posture (7 arm joints per arm, deg) and its hands (``touching`` as in
    :func:`render`; ``"auto"`` resolved by :func:`touching_arm`) on ``model``'s compiled model with the
    ``hands`` geometry (on ``true_body``, a :class:`.body_error.BodyError`, the perturbed body); returns
    the model and the touching arm. Errors name ``what`` (the caller)."""
    check_touching(touching)
    ql, qr = arm_angles(left_q_deg, f"{what}left_q_deg"), arm_angles(right_q_deg, f"{what}right_q_deg")
    sm = get_model(model, check_hands(hands), true_body)
    if touching == "auto":
        touching = touching_arm(sm, ql, qr)
    sm.set_hands(touching)
    sm.set_arms(ql, qr)
    return sm, touching


def touching_arm(sm: SimModel, left_q_deg: np.ndarray, right_q_deg: np.ndarray) -> str:
    """The arm that touches in a posture (7 arm joints per arm, deg): the one whose pointing index
    fingertip (:data:`.hand.POINTING_HAND_DEG`, the other hand open) comes nearest (signed distance, m,
    ``mj_geomDistance``, looked for up to ``_FAR``) to the other arm's skin (palm tiles and forearm).
    Ties go to the left arm. Leaves the hands posed for the right arm touching."""
    ql = arm_angles(left_q_deg, "touching_arm: left_q_deg")
    qr = arm_angles(right_q_deg, "touching_arm: right_q_deg")
    dist = {}
    for arm in ARMS:
        other = other_arm(arm)
        sm.set_hands(arm)
        sm.set_arms(ql, qr)
        tip = sm.tip_geom(arm)
        skin_geoms = [g for g in sm.hand_geoms[other] if g not in sm.finger_geoms[other]]
        skin_geoms.append(sm.forearm_geom[other])
        d = _FAR
        for g in skin_geoms:
            d = min(d, mujoco.mj_geomDistance(sm.model, sm.data, tip, g, d, None))
        dist[arm] = d
    return "right" if dist["right"] < dist["left"] else "left"


def _forward(azimuth: float, elevation: float) -> np.ndarray:
    """Unit viewing direction of MuJoCo's free camera at ``azimuth``, ``elevation`` (deg)."""
    a, e = np.radians(azimuth), np.radians(elevation)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _visible(sm: SimModel, eye: np.ndarray, point: np.ndarray) -> bool:
    """Nothing drawn (geom groups 1 and 2) lies between ``eye`` and ``point`` (m), but for the last
    ``VISIBLE_SLACK``."""
    v = point - eye
    dist = float(np.linalg.norm(v))
    groups = np.array([0, 1, 1, 0, 0, 0], dtype=np.uint8)
    gid = np.array([-1], dtype=np.int32)
    hit = mujoco.mj_ray(sm.model, sm.data, eye, v / dist, groups, 1, -1, gid)
    return hit < 0 or hit >= dist - VISIBLE_SLACK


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
    hl, hr = d.xpos[sm.body_id[sm.hand_body("left")]], d.xpos[sm.body_id[sm.hand_body("right")]]
    lookat = np.mean(pts, axis=0) if pts else (hl + hr) / 2
    distance = float(np.clip(FRAME_SCALE * np.linalg.norm(hl - hr) + FRAME_MARGIN, *DISTANCE_RANGE))
    axis = None
    if touching is not None:
        axis = d.geom_xmat[sm.tip_geom(touching)].reshape(3, 3)[:, 2]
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
    hands: str = DEFAULT_HANDS,
) -> Path:
    """Render the posture (7 arm joints per arm, deg) to the PNG ``path``, ``width`` x ``height``
    pixels; returns the path.

    ``hands``: the hands' collision geometry (:data:`.hand.HANDS`; ``"icub_sim"`` draws iCub_SIM's palm
    box in blue, its finger cylinders grey and fingertips red).
    ``touching``: the arm whose hand takes the touching posture (:func:`.hand.touching_hand_deg`, as in
    the simulated trajectories), the other hand open; ``"auto"``: the arm that :func:`touching_arm`
    picks; None: both hands open (:data:`.hand.DEFAULT_HAND_DEG`).
    ``camera``: ``{"lookat": (x, y, z) m, "distance": m, "azimuth": deg, "elevation": deg}``, any of
    them; the rest from :func:`default_camera` (the contact, or the hands, from the front and above).
    The picture shows the meshes (opacity ``meshes``, 0 to 1; the hand's mesh, whose fingers are fused
    in one fixed pose, only with ``hand_meshes``), the hands' collision primitives (palm tiles blue,
    fingertips red, phalanges and back of the hand grey), the forearm skin modules (yellow discs; the
    two placed ones green) and the contact points (cyan discs, ``CONTACT_RGBA``).
    """
    if width < 1 or height < 1:
        raise SimError(f"render size: expected positive width and height in pixels, got {width}x{height}")
    sm, touching = pose(left_q_deg, right_q_deg, touching, model, "render: ", hands)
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
    m.vis.scale.contactwidth, m.vis.scale.contactheight = CONTACT_DISC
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

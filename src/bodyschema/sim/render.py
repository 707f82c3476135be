"""Offscreen pictures of a posture through MuJoCo's renderer (PNG).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported; :mod:`bodyschema.sim`
sets ``MUJOCO_GL=egl`` (headless, works with Mesa on the CPU) when the variable is unset. Where no
backend can make a context, :func:`render` raises :class:`SimError`.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from bodyschema._io import atomic_path
from bodyschema.sim import hand
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import DEFAULT_MODEL, get_model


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
) -> Path:
    """Render the posture (7 arm joints per arm, deg) to the PNG ``path``; returns the path.

    ``camera``: ``{"lookat": (x, y, z) m, "distance": m, "azimuth": deg, "elevation": deg}``; default: the
    two hands from the front, above. The picture shows the meshes (opacity ``meshes``, 0 to 1),
    the hands' collision primitives (palm tiles blue, fingertips red, phalanges and back of the hand
    grey) and the forearm skin modules (yellow discs; the two placed ones green).
    """
    sm = get_model(model)
    if width < 1 or height < 1:
        raise SimError(f"render size must be positive, got {width}x{height}")
    for a in ("left", "right"):
        sm.set_hand(a, hand.DEFAULT_HAND_DEG)
    sm.set_arms(np.asarray(left_q_deg, float), np.asarray(right_q_deg, float))
    d = sm.data
    cam = mujoco.MjvCamera()
    hands = (d.xpos[sm.body_id["l_hand"]] + d.xpos[sm.body_id["r_hand"]]) / 2
    cfg = {"lookat": hands, "distance": 0.45, "azimuth": 20.0, "elevation": -30.0}
    cfg.update(camera or {})
    cam.lookat[:] = np.asarray(cfg["lookat"], float)
    cam.distance, cam.azimuth, cam.elevation = (
        float(cfg["distance"]),
        float(cfg["azimuth"]),
        float(cfg["elevation"]),
    )
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = [0, int(meshes > 0), 1, 0, 0, 0]
    m = sm.model
    visual = m.geom_group == 1
    rgba = m.geom_rgba[visual].copy()
    m.geom_rgba[visual, 3] = rgba[:, 3] * float(np.clip(meshes, 0.0, 1.0))
    try:
        renderer = mujoco.Renderer(sm.model, height, width)
    except Exception as exc:
        raise SimError(
            f"no OpenGL renderer available for MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {exc}"
        ) from exc
    try:
        renderer.update_scene(d, cam, opt)
        img = renderer.render()
    finally:
        renderer.close()
        m.geom_rgba[visual] = rgba
    from matplotlib import image as mpimg  # no pyplot: leaves the caller's backend alone

    target = Path(path)
    with atomic_path(target) as tmp:
        mpimg.imsave(tmp, img, format="png")
    return target

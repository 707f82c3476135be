"""The double-touch simulator: iCub self-touch on the official iCub model (icub-models URDF, MuJoCo).

iCub_SIM, which made the thesis data, is gone; this stage makes the same kind of data from the
``icub-models`` URDF in MuJoCo, kinematics only and far faster than real time: the thesis's double-touch
behaviour (:mod:`.behaviour`), the 42 skin regions of Table B.1 on the model's surfaces (:mod:`.skin`,
:mod:`.hand`), recorded as YARP dumps in iCub_SIM's layout (:mod:`.record`).

Public API: :func:`simulate`, :func:`touch_regions`, :func:`touch_matrix`, :func:`neighbours`,
:func:`render`, :class:`SimError`.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported: headless rendering

import numpy as np

from bodyschema import body
from bodyschema.sim import hand
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import DEFAULT_MODEL, get_model
from bodyschema.sim.record import simulate
from bodyschema.sim.render import render
from bodyschema.sim.skin import neighbours, skin_contacts, touched

__all__ = ["SimError", "neighbours", "render", "simulate", "touch_matrix", "touch_regions"]


def _arm(q: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape != (7,) or not np.all(np.isfinite(a)):
        raise SimError(f"{what}: expected 7 finite joint angles in deg, got shape {a.shape}")
    return a


def touch_regions(left_q_deg: np.ndarray, right_q_deg: np.ndarray, *, model: str = DEFAULT_MODEL) -> set[int]:
    """Regions (1..42) in contact (penetration > 0) for the two arms' 7 joints (deg), default hands."""
    sm = get_model(model)
    for a in ("left", "right"):
        sm.set_hand(a, hand.DEFAULT_HAND_DEG)
    sm.set_arms(_arm(left_q_deg, "left_q_deg"), _arm(right_q_deg, "right_q_deg"))
    sm.collide()
    return touched(skin_contacts(sm)) if sm.data.ncon else set()


def touch_matrix(q_deg: np.ndarray, *, model: str = DEFAULT_MODEL) -> np.ndarray:
    """Batched oracle: (N, 14) joint angles (deg, body.JOINTS order) -> (N, 42) uint8 touch vectors."""
    q = np.asarray(q_deg, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(body.JOINTS):
        raise SimError(f"q_deg: expected shape (N, 14) in deg, got {q.shape}")
    out = np.zeros((len(q), body.N_REGIONS), dtype=np.uint8)
    for i, row in enumerate(q):
        for r in touch_regions(row[:7], row[7:], model=model):
            out[i, r - 1] = 1
    return out

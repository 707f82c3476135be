"""Inverse kinematics of the touching arm: bring the index fingertip onto a target, against its normal.

Levenberg-Marquardt on the 7 arm joints with MuJoCo's Jacobians (``mj_jac``): residual
``e = [p* - c ; w (b - a)]`` where ``c`` is the body point (the index fingertip's extreme point),
``p*`` the target point, ``a`` the point's direction (the finger's distal axis) and ``b`` the target
direction (``-n``, into the surface), ``w = ORIENT_WEIGHT`` (m per unit direction error). Step
``dq = (J^T J + lambda I)^-1 J^T e`` over the joints not held at a limit by the descent direction,
clamped to the limits; accepted if it lowers ``|e|`` (then lambda shrinks), else lambda grows.
The limits are ``body.JOINT_LO/HI`` (:func:`arm_limits`). A step changes no joint by more than
``MAX_STEP`` deg; the solve stops when the tip is within 0.3 mm (``DONE_POS_SQ``) and ``DONE_ANGLE``
deg of the goal, after ``iterations`` steps, or after three steps running that gain less than
``STALL_GAIN`` of ``|e|^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bodyschema import body
from bodyschema.sim.model import SimModel, tip_cap

#: Weight of the direction error against the position error (m).
ORIENT_WEIGHT = 0.03
#: Weight (m per rad) of the pull toward a rest posture, when one is given.
REST_WEIGHT = 0.004
#: Damping of the least-squares step (lambda, m); lambda^2 stays within ``LAMBDA2_RANGE`` (m^2).
DAMPING = 0.01
LAMBDA2_RANGE = (1e-7, 1.0)
#: Largest change of one joint in one step (deg).
MAX_STEP = 20.0
#: Converged: tip within sqrt(DONE_POS_SQ) = 0.3 mm of the goal (m^2) and its direction within
#: ``DONE_ANGLE`` (deg).
DONE_POS_SQ = 9e-8
DONE_ANGLE = 5.0
#: A step that lowers ``|e|^2`` by less than this fraction of it counts toward stalling.
STALL_GAIN = 1e-4


def arm_limits(arm: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits (deg) of ``arm``'s 7 joints: ``body.JOINT_LO/HI``, the limits of the thesis robot.

    (The V2_5 URDF is stricter on the wrist, e.g. pronosupination +-60 deg against the thesis's +-90;
    the simulator moves within the thesis's limits, as iCub_SIM did.)
    """
    k = 0 if arm == "left" else 7
    return body.JOINT_LO[k : k + 7].copy(), body.JOINT_HI[k : k + 7].copy()


@dataclass
class IKResult:
    """``q`` (deg, 7) of the touching arm; ``pos_err`` (m) and ``angle_err`` (deg) at the solution."""

    q: np.ndarray
    pos_err: float
    angle_err: float
    iterations: int

    def ok(self, pos_tol: float = 0.002, angle_tol: float = 35.0) -> bool:
        """Within ``pos_tol`` (m) and ``angle_tol`` (deg) of the goal."""
        return self.pos_err <= pos_tol and self.angle_err <= angle_tol


def fingertip(sm: SimModel, arm: str, finger: str = "index") -> tuple[np.ndarray, np.ndarray]:
    """World position (m) of the fingertip's extreme point and its distal unit direction, current posture."""
    gid = sm.tip_geom(arm, finger)
    d = sm.data
    axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
    half = sm.model.geom_size[gid, 1]
    return d.geom_xpos[gid] + (half + tip_cap(sm.hands)) * axis, axis.copy()


def solve(
    sm: SimModel,
    arm: str,
    other_q: np.ndarray,
    link: str,
    point: np.ndarray,
    direction: np.ndarray,
    target: np.ndarray,
    target_dir: np.ndarray,
    q0: np.ndarray,
    *,
    iterations: int = 80,
    rest: np.ndarray | None = None,
    rest_weight: float = REST_WEIGHT,
    orient_weight: float = ORIENT_WEIGHT,
) -> IKResult:
    """Joints (deg) of ``arm`` that put ``point`` of body ``link`` (link frame, m) at world ``target`` (m)
    with the link-frame unit ``direction`` along world ``target_dir``; the other arm stays at ``other_q``
    (deg). Starts from ``q0`` (deg); the result is within :func:`arm_limits`. With ``rest`` (deg), the
    residual also holds ``rest_weight * (rest - q)`` (rad), which pulls the redundant arm toward it;
    ``orient_weight``: ``w`` of the direction error (m)."""
    m, d = sm.model, sm.data
    lo, hi = arm_limits(arm)
    q = np.clip(np.asarray(q0, float), lo, hi)
    other = np.asarray(other_q, float)
    b = np.asarray(target_dir, float) / np.linalg.norm(target_dir)
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    dofs = sm.arm_dofs(arm, link)
    hb = sm.body_id[link]
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))

    def pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        left, right = (q, other) if arm == "left" else (other, q)
        sm.set_arms(left, right)
        return sm.to_world(link, point), sm.rot(link) @ u

    wr = 0.0 if rest is None else rest_weight
    wo = orient_weight
    q_rest = np.zeros(7) if rest is None else np.asarray(rest, float)

    def residual(c: np.ndarray, a: np.ndarray, q: np.ndarray) -> np.ndarray:
        return np.concatenate([target - c, wo * (b - a), wr * np.deg2rad(q_rest - q)])

    c, a = pose(q)
    e = residual(c, a, q)
    lam = DAMPING**2
    eye7 = np.eye(7)
    j = np.vstack([np.zeros((6, 7)), wr * eye7])  # the Jacobian of the residual: position, direction, rest
    skew = np.zeros((3, 3))
    lo_r, hi_r = np.deg2rad(lo) + 1e-9, np.deg2rad(hi) - 1e-9  # at a limit, within rounding (rad)
    cos_done = np.cos(np.radians(DONE_ANGLE))
    it = 0
    stalled = 0
    while it < iterations and stalled < 3:
        it += 1
        if e[0] ** 2 + e[1] ** 2 + e[2] ** 2 < DONE_POS_SQ and a @ b > cos_done:
            break
        mujoco.mj_comPos(m, d)
        mujoco.mj_jac(m, d, jacp, jacr, c, hb)
        j[0:3] = jacp[:, dofs]
        skew[0, 1], skew[0, 2], skew[1, 2] = -a[2], a[1], -a[0]
        skew[1, 0], skew[2, 0], skew[2, 1] = a[2], -a[1], a[0]
        j[3:6] = -wo * (skew @ jacr[:, dofs])  # d a / d q = omega x a = -[a]x omega
        g = j.T @ e
        # active set: a joint at a limit whose descent direction points out of range does not move
        qr = np.deg2rad(q)
        free = ~(((qr <= lo_r) & (g < 0)) | ((qr >= hi_r) & (g > 0)))
        jf = j * free
        dq = np.linalg.solve(jf.T @ jf + lam * eye7, jf.T @ e) * free
        step = np.rad2deg(dq)
        big = np.max(np.abs(step))
        if big > MAX_STEP:
            step *= MAX_STEP / big
        q_new = np.clip(q + step, lo, hi)
        c_new, a_new = pose(q_new)
        e_new = residual(c_new, a_new, q_new)
        old, new = float(e @ e), float(e_new @ e_new)
        if new < old:
            # little progress three times running: converged or stuck
            stalled = stalled + 1 if old - new < STALL_GAIN * old else 0
            q, c, a, e = q_new, c_new, a_new, e_new
            lam = max(lam * 0.3, LAMBDA2_RANGE[0])
        else:
            lam = min(lam * 5.0, LAMBDA2_RANGE[1])
            stalled += lam >= LAMBDA2_RANGE[1]
            pose(q)
    c, a = pose(q)
    ang = float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))
    return IKResult(q, float(np.linalg.norm(target - c)), ang, it)


def fingertip_local(sm: SimModel, arm: str, finger: str = "index") -> tuple[np.ndarray, np.ndarray]:
    """The fingertip's extreme point (m) and distal direction in the hand link frame (current hand pose)."""
    gid = sm.tip_geom(arm, finger)
    m = sm.model
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[gid])
    axis = rot.reshape(3, 3)[:, 2]
    return m.geom_pos[gid] + (m.geom_size[gid, 1] + tip_cap(sm.hands)) * axis, axis

"""Skin points moved onto the surface that touches, in the nominal model's own geometry.

Why. A skin reports where its taxels are, and the taxels lie beneath the surface that meets the other
arm: under a real robot's cover, and in the simulator under its collision bodies. Where that surface's
height above the taxels varies (the simulator's forearm collides as its mesh's convex hull, which
stands 0-10 mm above the forearm taxels), a constant depth (:mod:`.chain`) cannot take it up. The
robot's model of itself knows that surface: the nominal model's collision geometry, fixed to the link.

Method. A skin point ``p`` (link frame, m) with outward unit normal ``n`` is moved along its normal to
``p + t n``, where the line ``p + s n`` leaves the link's collision geometry. Each geom ``g`` of the
link is convex, so the line meets it on one interval ``[s_in, s_out]`` (m):

* a box or a mesh (its convex hull, as MuJoCo collides it), as half-spaces ``a_i . x <= b_i``:
  ``s_out = min_{a_i.n > 0} (b_i - a_i.p) / (a_i.n)`` and ``s_in = max_{a_i.n < 0}`` of the same;
* a sphere of centre ``c`` and radius ``r``: the roots of ``|p + s n - c|^2 = r^2``, i.e.
  ``s = -b -+ sqrt(b^2 - |p - c|^2 + r^2)`` with ``b = n.(p - c)``;
* a cylinder (axis ``c +- h u``, radius ``r``): the roots of ``|w_perp + s n_perp|^2 = r^2``
  (``w = p - c``, ``perp``: the part normal to ``u``) within the slab ``|u.(p + s n - c)| <= h``;
* a capsule: the hull of that cylinder's interval and its two end spheres'.

The point's geom is the one whose interval lies nearest ``s = 0`` (containing it, for a point beneath
the surface), within :data:`MAX_SHIFT`; ``t = s_out`` of that geom. A point with no geom within reach,
or with no normal, stays where it is. A hand's geoms are posed by the hand's joints at the touch
(:meth:`.sim.model.SimModel.set_hand`).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from bodyschema.calibrate.chain import FOREARM, HAND
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.sim.model import SimModel

#: Farthest a point is moved onto its surface (m); no geom within it leaves the point unmoved.
MAX_SHIFT = 0.015
_EPS = 1e-12


def halfspace_interval(
    a: np.ndarray, b: np.ndarray, p: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``[s_in, s_out]`` (m) of the lines ``p + s n`` (each (k, 3)) inside the convex polytope
    ``a x <= b`` (``a`` (f, 3), ``b`` (f,)); NaN where a line misses it."""
    an = n @ a.T
    num = b[None, :] - p @ a.T
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = num / an
    s_out = np.where(an > _EPS, s, np.inf).min(1)
    s_in = np.where(an < -_EPS, s, -np.inf).max(1)
    outside = ((np.abs(an) <= _EPS) & (num < 0)).any(1)  # parallel to a face, beyond it
    hit = (s_in <= s_out) & ~outside
    return np.where(hit, s_in, np.nan), np.where(hit, s_out, np.nan)


def sphere_interval(c: np.ndarray, r: float, p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval (m) of the lines ``p + s n`` inside the sphere ``|x - c| <= r``; NaN where missed."""
    w = p - c
    b = (w * n).sum(1)
    disc = b * b - ((w * w).sum(1) - r * r)
    root = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return -b - root, -b + root


def cylinder_interval(
    c: np.ndarray, u: np.ndarray, half: float, r: float, p: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval (m) of the lines ``p + s n`` inside the cylinder of axis ``c +- half u`` and radius
    ``r`` (module docstring); NaN where missed."""
    w = p - c
    nu, wu = n @ u, w @ u
    n_perp, w_perp = n - nu[:, None] * u, w - wu[:, None] * u
    qa = (n_perp * n_perp).sum(1)
    qb = (n_perp * w_perp).sum(1)
    disc = qb * qb - qa * ((w_perp * w_perp).sum(1) - r * r)
    along = np.abs(nu) > _EPS
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        root = np.sqrt(np.where((disc >= 0) & (qa > _EPS), disc, np.nan))
        s_in, s_out = (-qb - root) / qa, (-qb + root) / qa
        s1, s2 = (-half - wu) / nu, (half - wu) / nu
    # a line along the axis is inside the round part wherever it is within r of the axis
    axial = (qa <= _EPS) & ((w_perp * w_perp).sum(1) <= r * r)
    s_in, s_out = np.where(axial, -np.inf, s_in), np.where(axial, np.inf, s_out)
    lo = np.where(along, np.minimum(s1, s2), np.where(np.abs(wu) <= half, -np.inf, np.nan))
    hi = np.where(along, np.maximum(s1, s2), np.inf)
    s_in, s_out = np.maximum(s_in, lo), np.minimum(s_out, hi)
    missed = ~(s_in <= s_out)
    return np.where(missed, np.nan, s_in), np.where(missed, np.nan, s_out)


def capsule_interval(
    c: np.ndarray, u: np.ndarray, half: float, r: float, p: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval (m) of the lines ``p + s n`` inside the capsule of axis ``c +- half u`` and radius ``r``
    (module docstring); NaN where missed."""
    parts = [sphere_interval(c + k * half * u, r, p, n) for k in (1.0, -1.0)]
    parts.append(cylinder_interval(c, u, half, r, p, n))
    with np.errstate(invalid="ignore"):
        return np.fmin.reduce([a for a, _ in parts], axis=0), np.fmax.reduce([b for _, b in parts], axis=0)


@functools.lru_cache(maxsize=8)
def _mesh_hull(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-spaces ``(a, b)`` of a mesh's convex hull in the mesh's frame (m)."""
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    eq = ConvexHull(np.asarray(model.mesh_vert[start : start + count], float)).equations
    return eq[:, :3].copy(), -eq[:, 3].copy()


def geom_interval(
    model: mujoco.MjModel, g: int, p: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Interval (m) of the lines ``p + s n`` (body frame of geom ``g``) inside ``g``; NaN where missed."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    rot = rot.reshape(3, 3)
    c, size, kind = model.geom_pos[g].copy(), model.geom_size[g], model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        a = np.vstack([rot.T, -rot.T])
        return halfspace_interval(a, np.concatenate([size + rot.T @ c, size - rot.T @ c]), p, n)
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        a, b = _mesh_hull(model, int(model.geom_dataid[g]))
        return halfspace_interval(a @ rot.T, b + a @ rot.T @ c, p, n)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return capsule_interval(c, rot[:, 2], float(size[1]), float(size[0]), p, n)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return cylinder_interval(c, rot[:, 2], float(size[1]), float(size[0]), p, n)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return sphere_interval(c, float(size[0]), p, n)
    raise CalibrateError(
        f"geom {g}: a {mujoco.mjtGeom(kind).name} has no surface rule "
        "(expected a box, mesh, capsule, cylinder or sphere)"
    )


def shift(model: mujoco.MjModel, geoms: list[int], p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``t`` (m) per point ``p`` (k, 3) along its unit normal ``n`` onto the surface of ``geoms``
    (module docstring); NaN where no geom lies within :data:`MAX_SHIFT`."""
    best = np.full(len(p), np.inf)
    t = np.full(len(p), np.nan)
    for g in geoms:
        s_in, s_out = geom_interval(model, g, p, n)
        gap = np.where(np.isnan(s_in), np.inf, np.maximum(0.0, np.maximum(s_in, -s_out)))
        take = (gap < best) & (gap <= MAX_SHIFT)
        best, t = np.where(take, gap, best), np.where(take, s_out, t)
    return t


def onto_surface(
    sm: SimModel, arm: str, link: np.ndarray, point: np.ndarray, normal: np.ndarray, hand_deg: np.ndarray
) -> tuple[np.ndarray, int]:
    """``arm``'s skin points (n, 3; m, link frames) moved along their normals onto the collision surface
    of their links (``link``: :data:`.chain.FOREARM` or :data:`.chain.HAND`) in ``sm``; the hand's geoms
    posed at each touch's hand joints ``hand_deg`` (n, 9; deg). Returns the points and how many stayed
    (no normal, or no surface within :data:`MAX_SHIFT`)."""
    out = point.copy()
    t = np.full(len(point), np.nan)
    on = link == FOREARM
    t[on] = shift(sm.model, [sm.forearm_geom[arm]], point[on], normal[on])
    hands = np.flatnonzero(link == HAND)
    postures, which = np.unique(hand_deg[hands], axis=0, return_inverse=True)
    before = sm.hand_deg.get(arm)
    try:
        for k, posture in enumerate(postures):
            sel = hands[which.ravel() == k]
            sm.set_hand(arm, posture)
            t[sel] = shift(sm.model, sm.hand_geoms[arm], point[sel], normal[sel])
    finally:
        if before is not None:
            sm.set_hand(arm, before)
    t[np.linalg.norm(normal, axis=1) < 0.5] = np.nan
    moved = ~np.isnan(t)
    out[moved] += t[moved, None] * normal[moved]
    return out, int((~moved).sum())

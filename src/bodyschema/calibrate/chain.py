"""Both arms' kinematic chains as functions of calibration parameters, with their exact Jacobian.

The chains are the nominal model's (the compiled MuJoCo model of an icub-models URDF, :mod:`.sim.model`),
from the chest (the last body no arm joint moves, frame ``C``) to the hand: per arm seven links
``shoulder_1 .. hand`` (:data:`LINKS`), each with its offset ``t_k`` (m) and rotation ``Q_k`` in its
parent (MuJoCo's ``body_pos``, ``body_quat``) and one hinge of unit axis ``a_k`` at its origin. The
torso is not in the chain: a self-touch residual is the difference of two points in the chest frame, and
a torso posture moves both points rigidly, so it cancels exactly (its encoders' noise too).

Parameters. A body is a vector ``x`` of :class:`Param` values (each in its declared unit: mm or mrad)
that perturbs link ``k`` as::

    t_k' = t_k + sum_i x_i d_i              (translations, d_i a unit direction in the parent frame)
    Q_k' = Exp(phi_k) Q_k,  phi_k = sum_i x_i d_i   (rotations, a rotation vector in the parent frame)
    theta_k' = theta_k(encoder) + x_offset  (the joint offset)

and the forearm skin (``all``) by a frame ``S`` on the forearm: a point ``p`` of it is at
``Exp(phi_S) p + t_S`` in the forearm frame. The skin's *depth* (``--skin-depth``) is a measurement's
parameter, not the body's: the taxels lie ``h`` (mm) beneath the surface that touches, so a point that
the skin reports at ``p`` with outward normal ``n`` (link frame) was touched at ``p + h n``. There is
one depth per skin-carrying link, the forearm's and the hand's, shared by both arms (their skins are
built alike). Shared, both are seen: a touch closes on the sum of its two sides' depths, and a
forearm-hand touch and a hand-hand one give two different sums; a depth per arm would leave one
difference (the left arm's deeper and the right's shallower, by as much) unseen.

Forward kinematics, per arm, link by link::

    x_k = x_{k-1} + R_{k-1} t_k',   R_k = R_{k-1} Q_k' Rot(a_k, theta_k'),   X = x_k + R_k p

with ``Rot(a, theta) = I + sin(theta) [a]x + (1 - cos(theta)) [a]x^2`` (Rodrigues), ``x_0 = 0`` and
``R_0 = I`` (the chest frame).

A minimal set (``dh``). Three changes of a link leave every point unchanged, and are left out:
a turn of ``Q_k`` about its own joint axis ``w_k = Q_k a_k`` is the joint offset (``Exp(s w_k) Q_k =
Q_k Rot(a_k, s)``); a shift of link ``k`` along ``w_k`` is a shift of its children by ``-s a_k`` in its
frame, where no point of link ``k`` is measured (the shoulders, the elbow and the wrist's first link);
a rotation is two parameters, perpendicular to ``w_k``. Per link: the offset, two rotations, and three
translations on the forearm and hand (which carry skin) or two elsewhere: 37 per arm, at least 4 per arm
joint. Any body drawn by :mod:`.sim.body_error` is this set's exactly (:func:`truth_vector`: a
swing-twist split of each turn, the along-axis shifts carried down the chain).

The Jacobian (exact, analytic). For a point ``X`` on link ``m`` and each link ``k <= m``, with
``R_p = R_{k-1}`` and ``J_l(phi) = I + (1 - cos|phi|)/|phi|^2 [phi]x + (|phi| - sin|phi|)/|phi|^3 [phi]x^2``
(the left Jacobian of SO(3), ``d Exp(phi + e d) = [J_l d]x Exp(phi) de``)::

    dX/d offset_k = (R_k a_k) x (X - x_k)
    dX/d t_k(d)   = R_p d
    dX/d r_k(d)   = (R_p J_l(phi_k) d) x (X - x_k)

for the skin frame on the forearm (``F``: the forearm's pose): ``dX/d t_S(d) = R_F d``, ``dX/d
r_S(d) = (R_F J_l(phi_S) d) x (X - x_F - R_F t_S)``, and for a depth ``dX/dh = R_m n'`` (``n'`` the
normal in link ``m``'s frame, through the skin frame on a forearm). Each is scaled by the unit (1e-3 m
or 1e-3 rad) and by 1000 for a residual in mm. Tested against finite differences.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from bodyschema.calibrate.errors import CalibrateError
from bodyschema.sim.model import ARM_PREFIX, ARMS, SimModel

#: The compiled model's links of an arm chain (URDF's ``upper_arm`` is fused into ``shoulder_3``).
LINKS = ("shoulder_1", "shoulder_2", "shoulder_3", "elbow_1", "forearm", "wrist_1", "hand")
FOREARM = LINKS.index("forearm")
HAND = LINKS.index("hand")
#: Links whose own points are measured (skin), which therefore keep a shift along their own axis.
MEASURED = (FOREARM, HAND)
#: The skin frame's link index (a pseudo-link on the forearm).
SKIN = len(LINKS)
#: Parameter kinds: what each perturbs.
KINDS = ("offset", "t", "r", "skin_t", "skin_r", "depth")
#: Which kinds each ``--params`` whitelist frees.
WHITELISTS = {
    "offsets": ("offset",),
    "dh": ("offset", "t", "r"),
    "all": ("offset", "t", "r", "skin_t", "skin_r"),
}
#: Unit of one parameter step: 1 mm (translations) or 1 mrad (angles).
UNIT = 1e-3


@dataclass(frozen=True)
class Param:
    """One calibration parameter: ``arm``, chain ``link`` (0..6, or :data:`SKIN`), ``kind`` and unit
    ``direction`` (in the parent's frame; the forearm's for the skin frame); unit mm or mrad."""

    name: str
    arm: str
    link: int
    kind: str
    direction: tuple[float, float, float]

    @property
    def unit(self) -> str:
        return "mm" if self.kind in ("t", "skin_t", "depth") else "mrad"

    @property
    def group(self) -> str:
        """``offsets``, ``lengths`` or ``angles``, as :mod:`.sim.body_error` names its sizes, or
        ``depth`` (the skin's, no part of a body)."""
        return {"offset": "offsets", "t": "lengths", "skin_t": "lengths", "depth": "depth"}.get(
            self.kind, "angles"
        )


@dataclass(frozen=True)
class Link:
    """A nominal link: offset ``t`` (m) and rotation ``Q`` in its parent, joint axis ``a`` (unit, own
    frame)."""

    t: np.ndarray
    Q: np.ndarray
    a: np.ndarray

    @property
    def w(self) -> np.ndarray:
        """The joint axis in the parent frame, ``Q a``."""
        return self.Q @ self.a


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` for one vector (3,) or many (n, 3) -> (..., 3, 3)."""
    v = np.asarray(v, float)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """``Exp(phi)``: the rotation by ``|phi|`` (rad) about ``phi / |phi|`` (Rodrigues)."""
    phi = np.asarray(phi, float)
    th = float(np.linalg.norm(phi))
    k = _skew(phi)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1.0 - np.cos(th)) / th**2 * (k @ k)


def log_so3(rot: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of a rotation matrix with angle below pi."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, float).ravel())
    q = q if q[0] >= 0 else -q
    s = float(np.linalg.norm(q[1:]))
    return np.zeros(3) if s < 1e-15 else 2.0 * np.arctan2(s, q[0]) * q[1:] / s


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """``J_l(phi)`` of SO(3) (module docstring)."""
    phi = np.asarray(phi, float)
    th = float(np.linalg.norm(phi))
    k = _skew(phi)
    if th < 1e-8:
        return np.eye(3) + 0.5 * k
    return np.eye(3) + (1.0 - np.cos(th)) / th**2 * k + (th - np.sin(th)) / th**3 * (k @ k)


def _rot_about(a: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``Rot(a, theta)`` for one unit axis and n angles (rad) -> (n, 3, 3)."""
    k = _skew(a)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _perpendicular_basis(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``u, v = w x u`` spanning the plane normal to ``w``: ``u`` is the coordinate axis
    least aligned with ``w``, made normal to it."""
    e = np.eye(3)[int(np.argmin(np.abs(w)))]
    u = e - (e @ w) * w
    u /= np.linalg.norm(u)
    return u, np.cross(w, u)


class Chains:
    """Both arms' nominal chains and the full parameter list (both arms, every kind: 88 parameters, of
    which 2 are the skin's depths); a calibration frees a subset and holds the rest at 0 (the nominal
    body) or at given values."""

    def __init__(self, links: dict[str, tuple[Link, ...]], model: str = "") -> None:
        self.model = model
        self.links = links
        params: list[Param] = []
        for arm in ARMS:
            for k, (name, link) in enumerate(zip(LINKS, links[arm], strict=True)):
                w = link.w
                u, v = _perpendicular_basis(w)
                params.append(Param(f"{arm}.{name}.offset", arm, k, "offset", tuple(link.a)))
                if k in MEASURED:
                    for axis, d in zip("xyz", np.eye(3), strict=True):
                        params.append(Param(f"{arm}.{name}.t{axis}", arm, k, "t", tuple(d)))
                else:
                    params += [
                        Param(f"{arm}.{name}.tu", arm, k, "t", tuple(u)),
                        Param(f"{arm}.{name}.tv", arm, k, "t", tuple(v)),
                    ]
                params += [
                    Param(f"{arm}.{name}.ru", arm, k, "r", tuple(u)),
                    Param(f"{arm}.{name}.rv", arm, k, "r", tuple(v)),
                ]
            for kind in ("skin_t", "skin_r"):
                for axis, d in zip("xyz", np.eye(3), strict=True):
                    params.append(Param(f"{arm}.skin.{kind[5]}{axis}", arm, SKIN, kind, tuple(d)))
        for k in MEASURED:
            params.append(Param(f"skin.{LINKS[k]}.depth", "both", k, "depth", (0.0, 0.0, 0.0)))
        self.params = tuple(params)
        self._dirs = np.array([p.direction for p in params])
        #: which parameters are the skin's depths
        self.is_depth = np.array([p.kind == "depth" for p in params])
        self._depth = {p.link: i for i, p in enumerate(params) if p.kind == "depth"}
        # per (arm, link): the indices of its translations, rotations and offset (the skin frame's too)
        self._of: dict[tuple[str, int], tuple[list[int], list[int], list[int]]] = {}
        for i, p in enumerate(params):
            if p.kind == "depth":
                continue
            t, r, o = self._of.setdefault((p.arm, p.link), ([], [], []))
            (t if p.kind in ("t", "skin_t") else r if p.kind in ("r", "skin_r") else o).append(i)

    @property
    def size(self) -> int:
        return len(self.params)

    def names(self, mask: np.ndarray | None = None) -> list[str]:
        return [p.name for p, m in zip(self.params, self._mask(mask), strict=True) if m]

    def depth_index(self, link: int) -> int:
        """The index of the skin's depth on ``link`` (:data:`FOREARM` or :data:`HAND`)."""
        return self._depth[link]

    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        return np.ones(self.size, bool) if mask is None else np.asarray(mask, bool)

    def select(self, params: str, arms: str, depth: bool = False) -> np.ndarray:
        """The mask of the parameters a ``--params`` whitelist (``offsets``, ``dh``, ``all``) frees on
        ``--arm`` (``left``, ``right``, ``both``), with ``depth`` also the skin's depths (both arms')."""
        if params not in WHITELISTS:
            raise CalibrateError(f"--params {params!r}: expected one of {sorted(WHITELISTS)}")
        if arms not in (*ARMS, "both"):
            raise CalibrateError(f"--arm {arms!r}: expected left, right or both")
        kinds = WHITELISTS[params] + (("depth",) if depth else ())
        return np.array(
            [p.kind in kinds and (arms in (p.arm, "both") or p.arm == "both") for p in self.params]
        )

    # ------------------------------------------------------------------------- kinematics

    def _arm_frames(self, arm: str, x: np.ndarray, q_rad: np.ndarray) -> list[tuple[np.ndarray, ...]]:
        """Per link ``k``: ``(x_k, R_k, R_{k-1}, phi_k)`` for n postures (module docstring)."""
        n = len(q_rad)
        pos, rot = np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3))
        out = []
        for k, link in enumerate(self.links[arm]):
            dt, phi, offset = self.delta(x, arm, k)
            parent = rot
            pos = pos + parent @ (link.t + dt)
            rot = parent @ (exp_so3(phi) @ link.Q) @ _rot_about(link.a, q_rad[:, k] + offset)
            out.append((pos, rot, parent, phi))
        return out

    def delta(self, x: np.ndarray, arm: str, link: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Body ``x``'s change of ``arm``'s link ``link`` (or of its skin frame, :data:`SKIN`): the shift
        ``dt`` (m), the rotation vector ``phi`` (rad) and the joint offset (rad) (module docstring)."""
        t, r, o = self._of[arm, link]
        x = np.asarray(x, float)
        return x[t] @ self._dirs[t] * UNIT, x[r] @ self._dirs[r] * UNIT, float(x[o].sum()) * UNIT

    def points(
        self,
        x: np.ndarray,
        arm: str,
        q_deg: np.ndarray,
        link: np.ndarray,
        p_link: np.ndarray,
        jacobian: bool = False,
        normal: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Chest-frame positions (n, 3; mm) of n points ``p_link`` (n, 3; m) on ``arm``'s links ``link``
        (n; :data:`FOREARM` or :data:`HAND`, forearm points in its skin frame) at encoder postures
        ``q_deg`` (n, 7; deg), on body ``x``; with ``jacobian``, also ``dX/dx`` (n, 3, P; mm per unit).
        ``normal`` (n, 3; unit, the points' frames): the skin's outward normals, by which its depths move
        the points (module docstring); without it the depths move nothing."""
        x = np.asarray(x, float)
        q = np.deg2rad(np.asarray(q_deg, float).reshape(-1, 7))
        link = np.asarray(link, int)
        p = np.asarray(p_link, float).reshape(-1, 3)
        n = len(q)
        frames = self._arm_frames(arm, x, q)
        t_s, phi_s, _ = self.delta(x, arm, SKIN)
        on_forearm = link == FOREARM
        if normal is not None:
            h = np.zeros(n)  # each point's depth (m)
            for k in MEASURED:
                h[link == k] = x[self._depth[k]] * UNIT
            p = p + h[:, None] * normal
            normal = np.where(on_forearm[:, None], normal @ exp_so3(phi_s).T, normal)
        p = np.where(on_forearm[:, None], p @ exp_so3(phi_s).T + t_s, p)
        pos_all = np.stack([f[0] for f in frames])  # (7, n, 3)
        rot_all = np.stack([f[1] for f in frames])  # (7, n, 3, 3)
        rows = np.arange(n)
        xk, rk = pos_all[link, rows], rot_all[link, rows]
        world = xk + np.einsum("nij,nj->ni", rk, p)
        if not jacobian:
            return world * 1000.0, None
        jac = np.zeros((n, 3, self.size))
        for i, par in enumerate(self.params):
            if par.kind == "depth":
                if normal is not None:
                    on = (link == par.link)[:, None]
                    jac[:, :, i] = np.where(on, np.einsum("nij,nj->ni", rk, normal), 0.0)
                continue
            if par.arm != arm:
                continue
            d = self._dirs[i]
            if par.kind in ("skin_t", "skin_r"):
                rf, xf = rot_all[FOREARM], pos_all[FOREARM]
                if par.kind == "skin_t":
                    col = rf @ d
                else:
                    axis = rf @ (left_jacobian(phi_s) @ d)
                    col = np.cross(axis, world - xf - rf @ t_s)
                jac[:, :, i] = np.where(on_forearm[:, None], col, 0.0)
                continue
            k = par.link
            pos_k, rot_k, parent, phi = frames[k]
            if par.kind == "offset":
                col = np.cross(rot_k @ self.links[arm][k].a, world - pos_k)
            elif par.kind == "t":
                col = parent @ d
            else:
                col = np.cross(parent @ (left_jacobian(phi) @ d), world - pos_k)
            jac[:, :, i] = np.where((link >= k)[:, None], col, 0.0)
        return world * 1000.0, jac * (UNIT * 1000.0)

    def frame(self, x: np.ndarray, arm: str, q_deg: np.ndarray, link: int) -> tuple[np.ndarray, np.ndarray]:
        """Chest-frame pose of ``arm``'s link ``link`` (the skin frame for :data:`FOREARM`) at n postures:
        positions (n, 3; mm) and rotations (n, 3, 3)."""
        q = np.deg2rad(np.asarray(q_deg, float).reshape(-1, 7))
        pos, rot, _, _ = self._arm_frames(arm, np.asarray(x, float), q)[link]
        if link == FOREARM:
            t_s, phi_s, _ = self.delta(x, arm, SKIN)
            pos, rot = pos + rot @ t_s, rot @ exp_so3(phi_s)
        return pos * 1000.0, rot


def _links_of(sm: SimModel) -> dict[str, tuple[Link, ...]]:
    """The nominal links of both arms from a compiled model; a model whose arm chain differs from
    :data:`LINKS` (one hinge at each link's origin) is refused."""
    m = sm.model
    out = {}
    for arm in ARMS:
        rows = []
        parent = "chest"
        for name in LINKS:
            body = f"{ARM_PREFIX[arm]}_{name}"
            b = sm.body_id.get(body)
            if b is None or m.body(int(m.body_parentid[b])).name != parent or int(m.body_jntnum[b]) != 1:
                raise CalibrateError(
                    f"model {sm.name!r}: expected the arm chain chest -> {' -> '.join(LINKS)} with one hinge "
                    f"per link; {body!r} does not fit it"
                )
            j = int(m.body_jntadr[b])
            if np.linalg.norm(m.jnt_pos[j]) > 1e-9 or abs(float(m.qpos0[m.jnt_qposadr[j]])) > 1e-12:
                raise CalibrateError(
                    f"model {sm.name!r}: joint {m.jnt(j).name!r} is not at its link's origin"
                )
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, m.body_quat[b])
            a = m.jnt_axis[j] / np.linalg.norm(m.jnt_axis[j])
            rows.append(Link(m.body_pos[b].copy(), rot.reshape(3, 3), a.copy()))
            parent = body
        out[arm] = tuple(rows)
    return out


@functools.cache
def nominal(model: str) -> Chains:
    """The nominal chains of an icub-models robot ``model`` (or a URDF file's path)."""
    from bodyschema.sim.model import get_model

    return Chains(_links_of(get_model(model)), model)


def _swing_twist(rot: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    """Split a rotation as ``Exp(phi) Rot(w, s)`` with ``phi`` normal to the unit axis ``w``: returns
    ``(phi, s)`` (rad)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, float).ravel())
    proj = (q[1:] @ w) * w
    twist = np.array([q[0], *proj])
    twist /= np.linalg.norm(twist)
    s = 2.0 * np.arctan2(twist[1:] @ w, twist[0])
    swing = rot @ _rot_about(w, np.array([-s]))[0]
    return log_so3(swing), float(s)


def truth_vector(chains: Chains, truth: dict) -> np.ndarray:
    """A body drawn by :func:`.sim.body_error.draw` (a manifest's ``true_body``) as this parameter set,
    exactly (module docstring): per link, ``t_k (1 + dl / |t_k|)`` plus the shift carried from its parent
    is split into the link's translations and a shift ``s`` along its axis (carried on as ``s a_k`` to the
    next link) where that shift is not a parameter; ``Rot(u, dphi) Q_k`` is split into a swing normal to
    ``w_k`` and a twist about it, which joins the joint's offset."""
    from bodyschema.sim.body_error import MIN_LINK_M

    x = np.zeros(chains.size)
    for arm in ARMS:
        rows = {r["link"]: r for r in truth["arms"][arm]["links"]}
        offsets = np.deg2rad(truth["arms"][arm]["offsets_deg"])
        carry = np.zeros(3)
        for k, (name, link) in enumerate(zip(LINKS, chains.links[arm], strict=True)):
            row = rows[f"{ARM_PREFIX[arm]}_{name}"]
            t_true = link.t.copy()
            if np.linalg.norm(link.t) >= MIN_LINK_M:
                t_true = link.t * (1.0 + row["length_mm"] / 1000.0 / np.linalg.norm(link.t))
            t_true = t_true + carry
            turn = exp_so3(np.asarray(row["axis"]) * np.deg2rad(row["angle_deg"]))
            phi, s = _swing_twist(turn, link.w)
            mine = {
                p.name.rsplit(".", 1)[1]: i
                for i, p in enumerate(chains.params)
                if p.arm == arm and p.link == k
            }
            x[mine["offset"]] = (offsets[k] + s) / UNIT
            u, v = (
                np.asarray(chains.params[mine["ru"]].direction),
                np.asarray(chains.params[mine["rv"]].direction),
            )
            x[mine["ru"]], x[mine["rv"]] = phi @ u / UNIT, phi @ v / UNIT
            dt = t_true - link.t
            if k in MEASURED:
                for axis, d in zip("xyz", np.eye(3), strict=True):
                    x[mine["t" + axis]] = dt @ d / UNIT
                carry = np.zeros(3)
            else:
                w_true = exp_so3(phi) @ link.w
                alpha, beta, lam = np.linalg.solve(np.column_stack([u, v, w_true]), dt)
                x[mine["tu"]], x[mine["tv"]] = alpha / UNIT, beta / UNIT
                carry = lam * link.a
    return x

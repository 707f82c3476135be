"""Self-calibration: nonlinear least squares on the chains that self-touch closes, and its observability.

Residual. Per touch ``i``, both contact points placed in the chest frame by their own arm's chain
(:meth:`.chain.Chains.points`; with the ``skin`` measure each point first moved out along its skin's
normal by the skin's depth, when that is free), ``r_i(x) = X_left,i(x) - X_right,i(x)`` (3 values, mm);
the cost is ``1/2 sum_i |r_i|^2``, plus with a prior (``--prior``, regularised least squares: a Gaussian
at the nominal body with the perturbation's spread ``s_j``, the build tolerance) ``1/2 sum_j (sigma_r
x_j / s_j)^2``, where ``sigma_r = sqrt(2) sigma_point`` is the residual's noise per axis (``sigma_point``: the
declared noise of a point per axis, ``--point-noise``; 1 mm when that is 0, as for a real recording,
whose noise is not added but there).

Observability. The identification Jacobian ``J = dr/dx`` (3n x p, in the parameters' units) at the
nominal body has singular values ``sigma_1 >= ... >= sigma_p``. A direction ``v_j`` with ``sigma_j <
RANK_TOL sigma_1`` moves no touch residual: it is *unobservable*, and the fit never moves along it (the
free parameters are ``x = V z``, ``V`` the observable right singular vectors), so it stays at its nominal
value. Reported: the singular values, the condition number ``sigma_1 / sigma_r`` (``r`` observable), the
Borm-Menq index ``O1 = (sigma_1 ... sigma_r)^(1/r) / sqrt(n)`` and the Nahvi-Hollerbach noise
amplification index ``O4 = sigma_r^2 / sigma_1``. Each unobservable direction is named: by whether it is
a *structural* redundancy of the parameter set (it moves no point of either forearm or hand even when
their whole poses are measured, :func:`structural_null`), a *rigid motion of both arms* relative to the
chest (a common shift or turn, which a relative measurement cannot see), or neither, and by its largest
components.

Solver. ``scipy.optimize.least_squares`` with the analytic Jacobian (Levenberg-Marquardt, or the
trust-region reflective method with bounds), from the nominal body and from ``restarts - 1`` starting
points drawn uniformly within the perturbation's sizes; the best cost is kept and the spread of the
restarts' solutions reported. Standard errors: ``cov = s^2 V (J_z^T J_z)^-1 V^T`` with ``s^2 = 2 cost /
(3n - r)``.

Error bound. Near the solution the residuals are linear in the body, ``r = r_0 + J_z dz``, and their
noise per touch has covariance ``S_i = 2 sigma_point^2 I_3 + sigma_q^2 Q_i Q_i^T`` (each point's noise per
axis, both points; ``Q_i = dr_i/dtheta``, the 14 arm joints' Jacobian, with ``sigma_q`` the encoders'
noise per joint). Least squares then leaves the error covariance ``C_z = A J_z^T S J_z A`` with ``A =
(J_z^T J_z)^-1``: the sandwich form, which is ``(J_z^T S^-1 J_z)^-1``, the Cramer-Rao bound, when ``S``
is a multiple of the identity. With the prior, ``A = (J_z^T J_z + W)^-1`` (``W``: the prior's weights
squared) and the mean squared error over bodies drawn with the build tolerance's spread ``L`` is
``A (J_z^T S J_z + W L W) A``. In the parameters ``C = V C_z V^T``: the variance on the observable
directions (an unobservable direction's error is its true value, which no fit moves).

Pose selection. ``random``: N touches drawn without replacement. ``informative``: greedy D-optimal design
(maximising the product of the singular values, as O1 does): from ``A = eps I``, each step adds the touch
``i`` maximising ``log det(I_3 + J_i A^-1 J_i^T)`` (matrix determinant lemma) and updates ``A^-1`` by the
Woodbury identity.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.optimize

from bodyschema import body
from bodyschema.calibrate.chain import FOREARM, HAND, UNIT, Chains
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.calibrate.observe import Touches
from bodyschema.sim.model import ARMS

#: Relative singular value below which a direction is unobservable.
RANK_TOL = 1e-6
#: The build tolerance of the prior and the restarts' spread, per group: uniform sizes (mm, deg) as
#: :data:`.sim.body_error.DEFAULTS`, and the skin's depth beneath the surface that touches (mm: the
#: cover over the taxels and the outer shell's distance from them).
SPREAD = {"offsets": 2.0, "lengths": 5.0, "angles": 1.0, "depth": 5.0}
SELECTIONS = ("random", "informative")


def _size_units(group: str, size: float) -> float:
    """A size (mm or deg) in the parameters' units (mm or mrad)."""
    return size if group in ("lengths", "depth") else np.deg2rad(size) / UNIT


def _sizes(chains: Chains, mask: np.ndarray) -> np.ndarray:
    """Each free parameter's perturbation size (:data:`SPREAD`) in the parameters' units."""
    return np.array(
        [_size_units(chains.params[i].group, SPREAD[chains.params[i].group]) for i in np.flatnonzero(mask)]
    )


def _tolerance_var(sizes: np.ndarray) -> np.ndarray:
    """The variance (units^2) of parameters drawn uniformly within ``+-sizes``, the build tolerance:
    ``s^2 / 3``."""
    return sizes**2 / 3.0


def point_sigma(point_mm: float) -> float:
    """The declared noise of a point per axis (mm): ``point_mm``, or 1 mm when that is 0 (module
    docstring)."""
    return point_mm if point_mm > 0 else 1.0


def _prior_weights(sizes: np.ndarray, point_mm: float) -> np.ndarray:
    """The prior's weights ``sigma_r / s_j`` (module docstring), ``s_j`` the standard deviation of the
    uniform spread ``sizes`` (``size / sqrt(3)``)."""
    return np.sqrt(2.0) * point_sigma(point_mm) / (sizes / np.sqrt(3.0))


def residuals(chains: Chains, x: np.ndarray, t: Touches, jacobian: bool = False) -> tuple[np.ndarray, Any]:
    """``r = X_left - X_right`` (n, 3; mm) and, with ``jacobian``, ``dr/dx`` (n, 3, P)."""
    n = t.normal or {}
    xl, jl, xr, jr = (
        v
        for arm in ARMS
        for v in chains.points(x, arm, t.q[arm], t.link[arm], t.point[arm], jacobian, n.get(arm))
    )
    return xl - xr, (jl - jr if jacobian else None)


_BASES: dict[tuple[int, str, bytes], np.ndarray] = {}


def _cached(kind: str, chains: Chains, mask: np.ndarray) -> np.ndarray:
    """:func:`structural_null` or :func:`rigid_motions` of ``chains`` and ``mask``, computed once."""
    key = (id(chains), kind, np.asarray(mask, bool).tobytes())
    if key not in _BASES:
        _BASES[key] = (structural_null if kind == "structural" else rigid_motions)(chains, mask)
    return _BASES[key]


def structural_null(chains: Chains, mask: np.ndarray, n: int = 100, seed: int = 0) -> np.ndarray:
    """An orthonormal basis (columns) of the free directions that move no point of either arm's forearm
    or hand, their whole poses measured, over ``n`` random postures within the joint limits: the
    redundancy of the parameter set itself. The skin's depths are the measurement's, never structural:
    the basis has no component on them."""
    body_mask = mask & ~chains.is_depth
    j = _full_pose(chains, n, seed)[1][:, body_mask]
    _, s, vt = np.linalg.svd(j, full_matrices=True)
    s = np.concatenate([s, np.zeros(vt.shape[0] - len(s))])
    null = vt[s < RANK_TOL * s[0]].T
    out = np.zeros((int(mask.sum()), null.shape[1]))
    out[~chains.is_depth[mask]] = null
    return out


def _full_pose(chains: Chains, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Both arms' forearm and hand frames at ``n`` random postures within the joint limits, each frame
    seen through four probe points (its origin and 50 mm along each axis, which span its whole pose):
    the points (mm, chest frame) and their Jacobian at the nominal body, one row per coordinate."""
    rng = np.random.default_rng(seed)
    pts, rows = [], []
    probe = 0.05 * np.vstack([np.zeros(3), np.eye(3)])
    for arm, lo, hi in (
        ("left", body.JOINT_LO[:7], body.JOINT_HI[:7]),
        ("right", body.JOINT_LO[7:], body.JOINT_HI[7:]),
    ):
        q = rng.uniform(lo, hi, (n, 7))
        for link in (FOREARM, HAND):
            for p in probe:
                x, jac = chains.points(
                    np.zeros(chains.size), arm, q, np.full(n, link), np.tile(p, (n, 1)), True
                )
                pts.append(x)
                rows.append(jac.reshape(-1, chains.size))
    return np.vstack(pts), np.vstack(rows)


def rigid_motions(chains: Chains, mask: np.ndarray, n: int = 60, seed: int = 1) -> np.ndarray:
    """The free directions (columns, up to 6) that move both arms' forearms and hands as one rigid body
    relative to the chest: each the least-squares solution of ``J_pose d = G xi`` for a unit shift or turn
    ``xi`` of the chest frame, kept where it is exact on postures of two independent draws."""
    fits = [_full_pose(chains, n, s)[::-1] for s in (seed, seed + 1)]  # (jacobian, points)
    cols = []
    for k in range(6):
        xi = np.zeros(6)
        xi[k] = 1.0
        motions = [(j[:, mask], (xi[:3] + np.cross(xi[3:] * UNIT, pts)).ravel()) for j, pts in fits]
        d, *_ = np.linalg.lstsq(motions[0][0], motions[0][1], rcond=None)
        if all(np.linalg.norm(j @ d - g) < 1e-9 * np.linalg.norm(g) for j, g in motions):
            cols.append(d / np.linalg.norm(d))
    return np.array(cols).T if cols else np.zeros((int(mask.sum()), 0))


@dataclass
class Observability:
    """The identification Jacobian's figures (module docstring) and its observable basis ``V``."""

    singular_values: np.ndarray
    rank: int
    condition: float
    o1: float
    o4: float
    V: np.ndarray
    null: np.ndarray
    named: list[dict] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        return {
            "parameters": len(self.singular_values),
            "observable": self.rank,
            "unobservable": int(len(self.singular_values) - self.rank),
            "singular_values": self.singular_values.tolist(),
            "condition_number": self.condition,
            "O1_borm_menq": self.o1,
            "O4_noise_amplification": self.o4,
            "unobservable_directions": self.named,
        }


def closed(chains: Chains, x: np.ndarray, t: Touches) -> Touches:
    """Touches ``t`` closed on body ``x``: each right-arm point replaced by the left point, placed by the
    left chain, in the right link's frame. Their residual is 0, so their Jacobian sees the touches'
    geometry without the gap of a wrong body (across a gap ``g``, a common turn ``w`` of both arms moves
    the residual by ``w x g``, which is no information about the body)."""
    n = t.normal or {}
    world, _ = chains.points(x, "left", t.q["left"], t.link["left"], t.point["left"], normal=n.get("left"))
    point = t.point["right"].copy()
    for k in (FOREARM, HAND):
        on = t.link["right"] == k
        pos, rot = chains.frame(x, "right", t.q["right"][on], k)
        point[on] = np.einsum("nji,nj->ni", rot, world[on] - pos) / 1000.0  # skin frame on a forearm
        if "right" in n:  # the point the skin would report there, its depth beneath
            point[on] -= x[chains.depth_index(k)] * UNIT * n["right"][on]
    return replace(t, point={"left": t.point["left"], "right": point})


def observability(chains: Chains, t: Touches, mask: np.ndarray, x: np.ndarray | None = None) -> Observability:
    """The observability of the free parameters ``mask`` from touches ``t`` closed (:func:`closed`) on
    body ``x`` (nominal)."""
    x = np.zeros(chains.size) if x is None else x
    _, jac = residuals(chains, x, closed(chains, x, t), jacobian=True)
    j = jac.reshape(-1, chains.size)[:, mask]
    _, s, vt = np.linalg.svd(j, full_matrices=True)
    s_full = np.concatenate([s, np.zeros(vt.shape[0] - len(s))])
    keep = s_full > RANK_TOL * (s_full[0] if len(s_full) and s_full[0] > 0 else 1.0)
    r = int(keep.sum())
    obs = Observability(
        singular_values=s_full,
        rank=r,
        condition=float(s_full[0] / s_full[r - 1]) if r else float("inf"),
        o1=float(np.exp(np.log(s_full[:r]).mean()) / np.sqrt(len(t))) if r else 0.0,
        o4=float(s_full[r - 1] ** 2 / s_full[0]) if r else 0.0,
        V=vt[keep].T,
        null=vt[~keep].T,
    )
    obs.named = _name_null(chains, mask, obs.null)
    return obs


def _name_null(chains: Chains, mask: np.ndarray, null: np.ndarray) -> list[dict]:
    """Each unobservable direction: its kind and its largest components. The null space is split into
    its structural part, the rigid motions of both arms, and the rest (an orthonormal basis of each)."""
    if null.shape[1] == 0:
        return []
    names = chains.names(mask)
    out: list[dict] = []
    remaining = null
    for kind in ("structural", "rigid motion of both arms"):
        basis = _cached(kind, chains, mask)
        if basis.shape[1] == 0:
            continue
        inside = remaining @ (remaining.T @ basis)  # the part of the basis within the remaining null space
        u, s, _ = np.linalg.svd(inside, full_matrices=False)
        part = u[:, s > 0.5]
        for v in part.T:
            out.append(describe(kind, v, names))
        remaining = remaining - part @ (part.T @ remaining)
        u, s, _ = np.linalg.svd(remaining, full_matrices=False)
        remaining = u[:, s > 0.5]
    for v in remaining.T:
        out.append(describe("unseen by these touches", v, names))
    return out


def describe(kind: str, v: np.ndarray, names: list[str]) -> dict:
    """A direction ``v`` of the parameters ``names`` by its ``kind`` and its (at most 4) components of
    at least 0.1, largest first."""
    order = np.argsort(-np.abs(v))
    top = [(names[i], round(float(v[i]), 3)) for i in order[:4] if abs(v[i]) >= 0.1]
    return {"kind": kind, "components": top}


@dataclass
class Fit:
    """A calibration: the full body vector ``x`` (units mm/mrad; held parameters at their start), the free
    ``mask``, standard errors of the free parameters, costs, the restarts' spread and observability."""

    x: np.ndarray
    mask: np.ndarray
    se: np.ndarray
    rms_before: float
    rms_after: float
    spread: float
    restarts: list[float]
    observability: Observability
    seconds: float
    nfev: int
    prior: bool


def fit(
    chains: Chains,
    t: Touches,
    mask: np.ndarray,
    *,
    prior: bool = False,
    point_mm: float = 1.0,
    restarts: int = 3,
    seed: int = 0,
    bounds: float | None = None,
    basis: np.ndarray | None = None,
) -> Fit:
    """Fit the free parameters ``mask`` to touches ``t`` (module docstring). ``bounds``: each parameter
    within ``bounds`` times its perturbation size of nominal (trust-region reflective), else unbounded
    (Levenberg-Marquardt). ``basis``: the directions to fit along instead of ``t``'s observable ones."""
    start = time.perf_counter()
    p = int(mask.sum())
    if p == 0:
        raise CalibrateError("no parameter to fit: the whitelist frees nothing on that arm")
    if 3 * len(t) < p and not prior:
        raise CalibrateError(
            f"{len(t)} touches give {3 * len(t)} residuals, fewer than the {p} free parameters: "
            f"at least {-(-p // 3)} touches are needed (or --prior)"
        )
    obs = observability(chains, t, mask)
    V = obs.V if basis is None else basis
    sizes = _sizes(chains, mask)
    prior_w = _prior_weights(sizes, point_mm)

    def full(z: np.ndarray) -> np.ndarray:
        x = np.zeros(chains.size)
        x[mask] = V @ z
        return x

    def fun(z: np.ndarray) -> np.ndarray:
        r, _ = residuals(chains, full(z), t)
        r = r.ravel()
        return np.concatenate([r, prior_w * (V @ z)]) if prior else r

    def jac(z: np.ndarray) -> np.ndarray:
        _, j = residuals(chains, full(z), t, jacobian=True)
        jz = j.reshape(-1, chains.size)[:, mask] @ V
        return np.vstack([jz, prior_w[:, None] * V]) if prior else jz

    rng = np.random.default_rng(seed)
    method = "trf" if bounds is not None else "lm"
    lim = (sizes * bounds) if bounds is not None else None
    results = []
    for k in range(max(restarts, 1)):
        x0 = np.zeros(p) if k == 0 else rng.uniform(-1.0, 1.0, p) * sizes
        z0 = V.T @ x0
        kw: dict[str, Any] = {"method": method, "x_scale": 1.0}
        if lim is not None:
            # bounds on z, from the free parameters' box (conservative: the box's projection)
            zl = -np.abs(V.T) @ lim
            kw["bounds"] = (zl, -zl)
            z0 = np.clip(z0, zl * 0.999, -zl * 0.999)
        if method == "lm" and len(fun(z0)) < V.shape[1]:
            kw["method"] = "trf"
        res = scipy.optimize.least_squares(fun, z0, jac=jac, **kw)
        results.append(res)
    costs = [float(r.cost) for r in results]
    best = results[int(np.argmin(costs))]
    xs = np.array([V @ r.x for r in results])
    spread = float(np.abs(xs - xs[int(np.argmin(costs))]).max()) if len(xs) > 1 else 0.0
    jz = jac(best.x)
    dof = max(len(best.fun) - V.shape[1], 1)
    s2 = 2.0 * best.cost / dof
    cov_z = s2 * np.linalg.pinv(jz.T @ jz)
    se = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", V, cov_z, V), 0.0, None))
    r0, _ = residuals(chains, np.zeros(chains.size), t)
    r1, _ = residuals(chains, full(best.x), t)
    return Fit(
        x=full(best.x),
        mask=mask,
        se=se,
        rms_before=float(np.sqrt((r0**2).sum(1).mean())),
        rms_after=float(np.sqrt((r1**2).sum(1).mean())),
        spread=spread,
        restarts=costs,
        observability=obs,
        seconds=time.perf_counter() - start,
        nfev=int(sum(r.nfev for r in results)),
        prior=prior,
    )


def error_covariance(
    chains: Chains,
    t: Touches,
    mask: np.ndarray,
    *,
    prior: bool = False,
    point_mm: float = 1.0,
    joint_deg: float = 0.0,
    basis: np.ndarray | None = None,
) -> np.ndarray:
    """The error covariance (p, p; the free parameters' units squared: mm^2, mrad^2) that a fit of the free
    parameters ``mask`` to touches ``t`` is expected to leave, to first order (module docstring's
    *Error bound*); along ``basis`` (default: ``t``'s observable directions) only (the rest:
    :func:`unseen_covariance`)."""
    x = np.zeros(chains.size)
    _, jac = residuals(chains, x, closed(chains, x, t), jacobian=True)
    V = observability(chains, t, mask).V if basis is None else basis
    jz = jac[:, :, mask] @ V  # (n, 3, r)
    # an encoder's error is its joint's offset: the offset columns are dr/dtheta (mm per mrad)
    jq = jac[:, :, chains.select("offsets", "both")] * (np.deg2rad(joint_deg) / UNIT)  # (n, 3, 14)
    info = np.einsum("nip,niq->pq", jz, jz)
    b = np.einsum("niq,nip->nqp", jq, jz)
    meat = 2.0 * point_sigma(point_mm) ** 2 * info + np.einsum("nqp,nqs->ps", b, b)
    if prior:
        sizes = _sizes(chains, mask)
        w = V.T @ (_prior_weights(sizes, point_mm)[:, None] ** 2 * V)
        spread = V.T @ (_tolerance_var(sizes)[:, None] * V)
        a = np.linalg.inv(info + w)
        mse = a @ (meat + w @ spread @ w) @ a
    else:
        a = np.linalg.pinv(info)
        mse = a @ meat @ a
    return V @ mse @ V.T


def unseen_covariance(chains: Chains, mask: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """The error covariance (p, p; mm^2, mrad^2) of the free parameters ``mask`` off the observable
    directions ``basis`` (``V``, orthonormal columns): no fit moves a direction that the touches do not
    observe, so its error is the body's own, of the build tolerance's spread ``L``: ``P L P`` with ``P =
    I - V V^T``. Added to :func:`error_covariance`'s, it gives the whole error's. A structural redundancy
    or a rigid motion of both arms moves no relative point, so only the directions that the touches leave
    unseen add to a relative error."""
    rest = np.eye(len(basis)) - basis @ basis.T
    return rest @ np.diag(_tolerance_var(_sizes(chains, mask))) @ rest


def select(chains: Chains, t: Touches, n: int, how: str, mask: np.ndarray, seed: int = 0) -> np.ndarray:
    """Indices of ``n`` touches of ``t`` chosen ``random``ly or ``informative``ly (module docstring),
    in the order chosen (so that the first k of an informative choice are its choice of k)."""
    if how not in SELECTIONS:
        raise CalibrateError(f"--select {how!r}: expected one of {list(SELECTIONS)}")
    if n > len(t):
        raise CalibrateError(f"--touches {n}: the recording has {len(t)} touches")
    if how == "random":
        return np.random.default_rng(seed).permutation(len(t))[:n]
    _, jac = residuals(chains, np.zeros(chains.size), t, jacobian=True)
    j = jac[:, :, mask]  # (m, 3, p)
    obs_v = observability(chains, t, mask).V
    j = j @ obs_v
    p = j.shape[2]
    scale = float(np.linalg.norm(j.reshape(-1, p), 2)) ** 2 / len(t)
    a_inv = np.eye(p) / (1e-6 * scale)
    chosen: list[int] = []
    free = np.ones(len(t), bool)
    for _ in range(n):
        ja = j @ a_inv  # (m, 3, p)
        s = np.einsum("mip,mjp->mij", ja, j) + np.eye(3)
        gain = np.linalg.slogdet(s)[1]
        gain[~free] = -np.inf
        i = int(np.argmax(gain))
        chosen.append(i)
        free[i] = False
        m = np.linalg.inv(s[i])
        a_inv = a_inv - ja[i].T @ m @ ja[i]
    return np.array(chosen)


def in_gauge(chains: Chains, f: Fit, x_true: np.ndarray, n: int = 300, seed: int = 0) -> np.ndarray:
    """The true body as the fit ``f`` can express it: the fit, along ``f``'s observable directions, of
    ``n`` noise-free touches that close the true chains at random postures (:func:`closing_touches`).
    The unobservable directions are fixed at nominal, so the observable parameters' true values depend
    on them (to second order); this is the reference a parameter error is measured from."""
    g = fit(
        chains,
        closing_touches(chains, x_true, n, seed),
        f.mask,
        point_mm=0.0,
        restarts=1,
        basis=f.observability.V,
    )
    return g.x


def closing_touches(chains: Chains, x: np.ndarray, n: int, seed: int = 0) -> Touches:
    """``n`` touches that close the chains of body ``x`` exactly, at postures uniform within the joint
    limits: a fingertip-like point of one hand (``(30, 0, 10)`` mm plus 10 mm per axis, normal) placed in
    the other arm's forearm or hand frame, the left hand touching in every other one."""
    rng = np.random.default_rng(seed)
    limits = {"left": (body.JOINT_LO[:7], body.JOINT_HI[:7]), "right": (body.JOINT_LO[7:], body.JOINT_HI[7:])}
    q = {a: rng.uniform(*limits[a], (n, 7)) for a in ARMS}
    src = np.where(np.arange(n) % 2 == 0, "left", "right")
    link = {a: np.where(src == a, HAND, rng.choice([FOREARM, HAND], n)) for a in ARMS}
    point = {a: np.zeros((n, 3)) for a in ARMS}
    p = np.array([0.03, 0.0, 0.01]) + rng.normal(size=(n, 3)) * 0.01
    for s in ARMS:
        d = "right" if s == "left" else "left"
        sel = np.flatnonzero(src == s)
        world, _ = chains.points(x, s, q[s][sel], np.full(len(sel), HAND), p[sel])
        point[s][sel] = p[sel]
        for k in (FOREARM, HAND):
            on = sel[link[d][sel] == k]
            pos, rot = chains.frame(x, d, q[d][on], k)
            point[d][on] = np.einsum("nji,nj->ni", rot, world[np.searchsorted(sel, on)] - pos) / 1000.0
    z = {a: np.zeros(n, int) for a in ARMS}
    return Touches(q, link, point, z, np.arange(n, dtype=float), np.arange(n))


def group_error(chains: Chains, x: np.ndarray, mask: np.ndarray, x_ref: np.ndarray) -> dict[str, float]:
    """RMS error of body ``x``'s free parameters ``mask`` from a reference ``x_ref`` (the truth as the fit
    expresses it, :func:`in_gauge`), per group (offsets and angles in deg, lengths in mm)."""
    return _per_group(chains, mask, (x - x_ref)[mask] ** 2)


def group_bound(chains: Chains, cov: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """The RMS error per group that the error covariance ``cov`` (:func:`error_covariance`) predicts:
    ``sqrt(mean_j C_jj)`` over the group's free parameters (offsets and angles in deg, lengths in mm)."""
    return _per_group(chains, mask, np.clip(np.diag(cov), 0.0, None))


def _per_group(chains: Chains, mask: np.ndarray, sq: np.ndarray) -> dict[str, float]:
    groups = np.array([chains.params[i].group for i in np.flatnonzero(mask)])
    out = {}
    for g in ("offsets", "lengths", "angles"):
        sel = groups == g
        if sel.any():
            rms = float(np.sqrt(sq[sel].mean()))
            out[g] = rms if g == "lengths" else float(np.rad2deg(rms * UNIT))
    return out

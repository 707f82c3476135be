"""How well a calibration knows the body, measured against the simulated truth (never the fit's touches).

All errors are of one point: the *fingertip*, the mean of the touching hand's contact points (hand frame,
m) over the touches given, placed by each body's chains.

* touch-region error: per held-out touch, the toucher's fingertip expressed in the touched link's frame
  (the skin frame on a forearm), ``e = T_c^-1 X_c(p) - T_t^-1 X_t(p)`` for the calibrated body ``c``
  and the true one ``t``; RMS and maximum of ``|e|`` (mm). A hand-hand touch counts both ways.
* workspace error: the same over random postures of both arms, uniform within the joint limits (Table
  A.1), each arm's fingertip in the other's forearm (skin) frame and, separately, in its hand frame.
* one-arm error: an arm's fingertip in the chest frame over random postures (meaningful when the other
  arm is known: ``--arm left|right``).

The touch-region error's *bound*, without the truth: to first order a body error ``dx`` moves touch
``i``'s error by ``e_i = G_i dx``, where ``G_i = R_i^T (J_X,i - J_Y,i)``: ``J_X`` the Jacobian of the
fingertip ``X``, ``J_Y`` that of the point ``Y`` fixed in the touched frame ``(P, R)`` where ``X`` is
(``d[R^T (X - P)] = R^T (dX - dP - dR R^T (X - P))``). A fit with error covariance ``C``
(:func:`.fit.error_covariance`) leaves ``E|e_i|^2 = tr(G_i C G_i^T)``; the bound is ``sqrt(mean_i
E|e_i|^2)`` (mm), the RMS that the touches' noise leaves. The workspace error's bound is the same over
the workspace's random postures (:func:`workspace_bound`): where the touches see a direction poorly
that those postures move through (a wrist turned through its range), it is larger than the touch-region
bound.
"""

from __future__ import annotations

import numpy as np

from bodyschema import body
from bodyschema.calibrate.chain import FOREARM, HAND, Chains
from bodyschema.calibrate.fit import describe
from bodyschema.calibrate.observe import Touches
from bodyschema.sim.model import ARMS

_LIMITS = {"left": (body.JOINT_LO[:7], body.JOINT_HI[:7]), "right": (body.JOINT_LO[7:], body.JOINT_HI[7:])}


def fingertip(t: Touches) -> np.ndarray:
    """The mean contact point (m, hand frame) of the touching hands in ``t``."""
    pts = [t.point[a][t.link[a] == HAND] for a in ARMS]
    pts = np.vstack([p for p in pts if len(p)])
    return pts.mean(0)


def _in_frame(
    chains: Chains,
    x: np.ndarray,
    src: str,
    q_src: np.ndarray,
    p: np.ndarray,
    dst: str,
    q_dst: np.ndarray,
    link: np.ndarray,
) -> np.ndarray:
    """Point ``p`` of ``src``'s hand at ``q_src``, in ``dst``'s link ``link`` frame at ``q_dst`` (mm)."""
    n = len(q_src)
    world, _ = chains.points(x, src, q_src, np.full(n, HAND), np.tile(p, (n, 1)))
    out = np.empty((n, 3))
    for k in np.unique(link):
        sel = link == k
        pos, rot = chains.frame(x, dst, q_dst[sel], int(k))
        out[sel] = np.einsum("nji,nj->ni", rot, world[sel] - pos)
    return out


def _other(arm: str) -> str:
    return "right" if arm == "left" else "left"


def _stats(e: np.ndarray) -> dict[str, float]:
    d = np.linalg.norm(e, axis=1)
    return {"rms_mm": float(np.sqrt((d**2).mean())), "max_mm": float(d.max()), "n": len(d)}


def _hand_touches(t: Touches) -> list[tuple[str, np.ndarray, str, np.ndarray, np.ndarray]]:
    """Per arm whose hand touched in ``t``: ``(src, q_src, dst, q_dst, link)``, the touching arm and its
    angles (deg), the touched arm, its angles and the link it was touched on (a hand-hand touch counts
    both ways)."""
    out = []
    for src in ARMS:
        dst = _other(src)
        sel = t.link[src] == HAND
        if sel.any():
            out.append((src, t.q[src][sel], dst, t.q[dst][sel], t.link[dst][sel]))
    return out


def touch_region(chains: Chains, x: np.ndarray, x_true: np.ndarray, t: Touches, tip: np.ndarray) -> dict:
    """The touch-region error (module docstring) over the touches ``t``."""
    errs = [
        _in_frame(chains, x, src, q_src, tip, dst, q_dst, link)
        - _in_frame(chains, x_true, src, q_src, tip, dst, q_dst, link)
        for src, q_src, dst, q_dst, link in _hand_touches(t)
    ]
    return _stats(np.vstack(errs))


def _g(
    chains: Chains,
    mask: np.ndarray,
    src: str,
    q_src: np.ndarray,
    tip: np.ndarray,
    dst: str,
    q_dst: np.ndarray,
    link: np.ndarray,
) -> np.ndarray:
    """Per posture, ``G`` (n, 3, p; mm per unit of the free parameters ``mask``, module docstring) of
    ``src``'s fingertip ``tip`` in ``dst``'s ``link`` frame, at the nominal body, less the rotation
    ``R^T``: it leaves every ``|G dx|`` as it is."""
    x = np.zeros(chains.size)
    y = _in_frame(chains, x, src, q_src, tip, dst, q_dst, link) / 1000.0  # m, in the touched frame
    _, jx = chains.points(x, src, q_src, np.full(len(y), HAND), np.tile(tip, (len(y), 1)), jacobian=True)
    _, jy = chains.points(x, dst, q_dst, link, y, jacobian=True)
    return (jx - jy)[:, :, mask]


def _expected_sq(g: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Per posture, ``E|e|^2 = tr(G C G^T)`` (mm^2) for a fit with error covariance ``C`` = ``cov``."""
    return np.einsum("nip,pq,niq->n", g, cov, g)


def touch_region_bound(
    chains: Chains, cov: np.ndarray, mask: np.ndarray, t: Touches, tip: np.ndarray
) -> float:
    """The touch-region RMS (mm) over the touches ``t`` that a fit of the free parameters ``mask`` with
    error covariance ``cov`` (mm^2 and mrad^2, :func:`.fit.error_covariance`) leaves, to first order
    (module docstring), at the nominal body."""
    sq = [_expected_sq(g, cov) for g in _touch_gs(chains, mask, t, tip)]
    return float(np.sqrt(np.concatenate(sq).mean()))


def _touch_gs(chains: Chains, mask: np.ndarray, t: Touches, tip: np.ndarray) -> list[np.ndarray]:
    """``G`` of :func:`_g` over the touches ``t``, per touching arm."""
    return [_g(chains, mask, src, q, tip, dst, q_dst, link) for src, q, dst, q_dst, link in _hand_touches(t)]


def _postures(n: int, seed: int) -> dict[str, np.ndarray]:
    """``n`` postures (deg) of each arm, uniform within its joint limits (Table A.1)."""
    rng = np.random.default_rng(seed)
    return {a: rng.uniform(*_LIMITS[a], (n, 7)) for a in ARMS}


def workspace(
    chains: Chains, x: np.ndarray, x_true: np.ndarray, tip: np.ndarray, n: int = 1000, seed: int = 0
) -> dict:
    """The workspace error (module docstring) over ``n`` random postures, in the forearm and hand frames."""
    q = _postures(n, seed)
    out = {}
    for name, link in (("forearm", FOREARM), ("hand", HAND)):
        k = np.full(n, link)
        errs = [
            _in_frame(chains, x, src, q[src], tip, _other(src), q[_other(src)], k)
            - _in_frame(chains, x_true, src, q[src], tip, _other(src), q[_other(src)], k)
            for src in ARMS
        ]
        out[name] = _stats(np.vstack(errs))
    return out


def _workspace_gs(
    chains: Chains, mask: np.ndarray, tip: np.ndarray, link: int, n: int, seed: int
) -> np.ndarray:
    """``G`` of :func:`_g` over :func:`workspace`'s postures in the frame of ``link``, both arms'."""
    q = _postures(n, seed)
    k = np.full(n, link)
    return np.concatenate([_g(chains, mask, a, q[a], tip, _other(a), q[_other(a)], k) for a in ARMS])


def workspace_bound(
    chains: Chains, cov: np.ndarray, mask: np.ndarray, tip: np.ndarray, n: int = 1000, seed: int = 0
) -> dict[str, float]:
    """The workspace RMS (mm) in the forearm and hand frames (``{"forearm": ..., "hand": ...}``, over the
    postures of :func:`workspace`) that a fit of ``mask`` with error covariance ``cov`` leaves, to first
    order (module docstring), at the nominal body."""
    return {
        name: float(np.sqrt(_expected_sq(_workspace_gs(chains, mask, tip, link, n, seed), cov).mean()))
        for name, link in (("forearm", FOREARM), ("hand", HAND))
    }


def workspace_directions(
    chains: Chains,
    cov: np.ndarray,
    mask: np.ndarray,
    t: Touches,
    tip: np.ndarray,
    frame: str = "hand",
    k: int = 3,
    n: int = 1000,
    seed: int = 0,
) -> list[dict]:
    """The ``k`` error directions that make most of the workspace bound in the ``frame`` frame
    (:func:`workspace_bound`), and what each costs on the touches ``t``.

    With ``M_w = mean_i G_i^T G_i`` over the workspace's postures, the bound squared is ``tr(M_w C)``.
    The eigen-decomposition ``C^1/2 M_w C^1/2 = sum_k mu_k u_k u_k^T`` splits it into independent error
    directions ``d_k = C^1/2 u_k`` (one standard deviation each, in mm and mrad) with ``sum_k mu_k = tr(M_w
    C)``: ``d_k`` leaves ``sqrt(mu_k)`` mm RMS in the workspace and ``sqrt(d_k^T M_t d_k)`` on the
    touches (``M_t`` the same mean over ``t``). A direction large in the first and small in the second is
    one that the touches barely see and the workspace moves through. Each is named by its largest
    components (of ``d_k`` normalised), with its share of the bound squared."""
    link = {"forearm": FOREARM, "hand": HAND}[frame]
    gw = _workspace_gs(chains, mask, tip, link, n, seed)
    m_w = np.einsum("nip,niq->pq", gw, gw) / len(gw)
    gt = np.concatenate(_touch_gs(chains, mask, t, tip))
    m_t = np.einsum("nip,niq->pq", gt, gt) / len(gt)
    vals, vecs = np.linalg.eigh(cov)
    root = (vecs * np.sqrt(np.maximum(vals, 0.0))) @ vecs.T  # C^1/2
    mu, u = np.linalg.eigh(root @ m_w @ root)
    names = chains.names(mask)
    out = []
    for j in np.argsort(-mu)[:k]:
        d = root @ u[:, j]
        out.append({
            "workspace_rms_mm": float(np.sqrt(max(mu[j], 0.0))),
            "share": float(mu[j] / mu.sum()),
            "touch_region_rms_mm": float(np.sqrt(max(d @ m_t @ d, 0.0))),
            **describe("error", d / np.linalg.norm(d), names),
        })  # fmt: skip
    return out


def one_arm(
    chains: Chains, x: np.ndarray, x_true: np.ndarray, arm: str, tip: np.ndarray, n: int = 1000, seed: int = 0
) -> dict:
    """The one-arm error (module docstring) of ``arm`` over ``n`` random postures."""
    q = np.random.default_rng(seed).uniform(*_LIMITS[arm], (n, 7))
    k, p = np.full(n, HAND), np.tile(tip, (n, 1))
    return _stats(chains.points(x, arm, q, k, p)[0] - chains.points(x_true, arm, q, k, p)[0])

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
E|e_i|^2)`` (mm), the RMS that the touches' noise leaves.
"""

from __future__ import annotations

import numpy as np

from bodyschema import body
from bodyschema.calibrate.chain import FOREARM, HAND, Chains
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


def _stats(e: np.ndarray) -> dict[str, float]:
    d = np.linalg.norm(e, axis=1)
    return {"rms_mm": float(np.sqrt((d**2).mean())), "max_mm": float(d.max()), "n": len(d)}


def _hand_touches(t: Touches) -> list[tuple[str, np.ndarray, str, np.ndarray, np.ndarray]]:
    """Per arm whose hand touched in ``t``: ``(src, q_src, dst, q_dst, link)``, the touching arm and its
    angles (deg), the touched arm, its angles and the link it was touched on (a hand-hand touch counts
    both ways)."""
    out = []
    for src in ARMS:
        dst = "right" if src == "left" else "left"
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


def touch_region_bound(
    chains: Chains, cov: np.ndarray, mask: np.ndarray, t: Touches, tip: np.ndarray
) -> float:
    """The touch-region RMS (mm) over the touches ``t`` that a fit of the free parameters ``mask`` with
    error covariance ``cov`` (mm^2 and mrad^2, :func:`.fit.error_covariance`) leaves, to first order
    (module docstring), at the nominal body."""
    x = np.zeros(chains.size)
    sq = []
    for src, q_src, dst, q_dst, link in _hand_touches(t):
        y = _in_frame(chains, x, src, q_src, tip, dst, q_dst, link) / 1000.0  # m, in the touched frame
        _, jx = chains.points(x, src, q_src, np.full(len(y), HAND), np.tile(tip, (len(y), 1)), jacobian=True)
        _, jy = chains.points(x, dst, q_dst, link, y, jacobian=True)
        g = (jx - jy)[:, :, mask]  # R^T drops out of the trace
        sq.append(np.einsum("nip,pq,niq->n", g, cov, g))
    return float(np.sqrt(np.concatenate(sq).mean()))


def workspace(
    chains: Chains, x: np.ndarray, x_true: np.ndarray, tip: np.ndarray, n: int = 1000, seed: int = 0
) -> dict:
    """The workspace error (module docstring) over ``n`` random postures, in the forearm and hand frames."""
    rng = np.random.default_rng(seed)
    q = {a: rng.uniform(*_LIMITS[a], (n, 7)) for a in ARMS}
    out = {}
    for name, link in (("forearm", FOREARM), ("hand", HAND)):
        errs = []
        for src in ARMS:
            dst = "right" if src == "left" else "left"
            k = np.full(n, link)
            errs.append(
                _in_frame(chains, x, src, q[src], tip, dst, q[dst], k)
                - _in_frame(chains, x_true, src, q[src], tip, dst, q[dst], k)
            )
        out[name] = _stats(np.vstack(errs))
    return out


def one_arm(
    chains: Chains, x: np.ndarray, x_true: np.ndarray, arm: str, tip: np.ndarray, n: int = 1000, seed: int = 0
) -> dict:
    """The one-arm error (module docstring) of ``arm`` over ``n`` random postures."""
    q = np.random.default_rng(seed).uniform(*_LIMITS[arm], (n, 7))
    k, p = np.full(n, HAND), np.tile(tip, (n, 1))
    return _stats(chains.points(x, arm, q, k, p)[0] - chains.points(x_true, arm, q, k, p)[0])

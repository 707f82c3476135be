"""The calibrated URDF: the nominal URDF with each arm joint's origin corrected.

A link ``k``'s fitted placement in its MuJoCo parent ``B`` (:mod:`.chain`: ``t_k' = t_k + dt``,
``Q_k' = Exp(phi) Q_k``) and its joint offset ``o`` become its URDF joint's origin, in the URDF parent
link ``P`` (``B`` itself, or a link fixed to it, as ``upper_arm`` is to ``shoulder_3``, at pose
``T_BP``)::

    origin' = T_BP^-1 (Q_k', t_k') Rot(a_k, o)

so that the URDF's joint angle is the encoder's (the offset folded into the origin: URDF joints turn
about their origin). The forearm skin frame (``all``) has no URDF joint and is not written; its values
are in ``calibration.json``. Everything else is the nominal file's text, element for element.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from bodyschema import _io
from bodyschema.calibrate.chain import LINKS, Chains, exp_so3
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.sim.model import ARM_PREFIX, ARMS, _rpy_matrix, _urdf_root


def _rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of ``R = Rz(y) Ry(p) Rx(r)``."""
    p = float(np.arcsin(np.clip(-rot[2, 0], -1.0, 1.0)))
    return float(np.arctan2(rot[2, 1], rot[2, 2])), p, float(np.arctan2(rot[1, 0], rot[0, 0]))


def _origin(joint: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    o = joint.find("origin")
    xyz = np.array((o.get("xyz", "0 0 0") if o is not None else "0 0 0").split(), float)
    rpy = np.array((o.get("rpy", "0 0 0") if o is not None else "0 0 0").split(), float)
    return xyz, _rpy_matrix(*rpy)


def write(chains: Chains, x: np.ndarray, out: str | os.PathLike[str]) -> Path:
    """Write the nominal URDF of ``chains.model`` with body ``x`` (units mm/mrad) to ``out``, atomically."""
    _, path = _urdf_root(chains.model)
    tree = ET.parse(path)
    root = tree.getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}  # type: ignore[union-attr]
    for arm in ARMS:
        for k, name in enumerate(LINKS):
            child = f"{ARM_PREFIX[arm]}_{name}"
            j = joints.get(child)
            if j is None or j.get("type") not in ("revolute", "continuous"):
                raise CalibrateError(f"{path}: no revolute joint with child link {child!r}")
            parent_body = "chest" if k == 0 else f"{ARM_PREFIX[arm]}_{LINKS[k - 1]}"
            t_bp, r_bp = np.zeros(3), np.eye(3)  # the URDF parent in the MuJoCo parent body's frame
            link = j.find("parent").get("link")  # type: ignore[union-attr]
            while link != parent_body:
                up = joints.get(link)
                if up is None or up.get("type") != "fixed":
                    raise CalibrateError(f"{path}: link {link!r} is neither {parent_body!r} nor fixed to it")
                t_up, r_up = _origin(up)
                t_bp, r_bp = t_up + r_up @ t_bp, r_up @ r_bp
                link = up.find("parent").get("link")  # type: ignore[union-attr]
            nom = chains.links[arm][k]
            dt, phi, off = chains.delta(x, arm, k)
            q_new = exp_so3(phi) @ nom.Q @ exp_so3(nom.a * off)
            t_new = nom.t + dt
            xyz, rot = r_bp.T @ (t_new - t_bp), r_bp.T @ q_new
            o = j.find("origin")
            if o is None:
                o = ET.SubElement(j, "origin")
            o.set("xyz", " ".join(repr(float(v)) for v in xyz))
            o.set("rpy", " ".join(repr(v) for v in _rpy(rot)))
    out = Path(out)
    with _io.atomic_path(out) as tmp:
        tree.write(tmp, encoding="unicode", xml_declaration=True)
    return out

"""Agreement of the simulator's geometry with iCub_SIM on a real recording (hand-hand contact).

For each line of the recording's ``skin_events`` dump, the 14 arm joints (each arm's latest state at or
before the line's stamp) and both hands' 9 finger joints go into the simulator. iCub_SIM's label: the
line holds contacts on both skin part 1 (left hand) and skin part 4 (right hand), whatever their taxel
ids. The simulator's label: the two hands' collision bodies (palm tiles, back of hand, phalanx
capsules) come within ``tolerance`` (m) of each other (``mj_geomDistance``, signed: < 0 is
penetration). The score is the balanced accuracy (TPR + TNR) / 2.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from bodyschema import body, yarp
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import DEFAULT_MODEL, get_model

#: Contact tolerance (m) of the hand-hand label: iCub_SIM's hands were coarser boxes and cylinders.
TOLERANCE = 0.01
#: Distance (m) beyond which :func:`hand_distance` does not look further.
_FAR = 1.0


def hand_distance(left_state: np.ndarray, right_state: np.ndarray, *, model: str = DEFAULT_MODEL) -> float:
    """Smallest signed distance (m) between the two hands for two 16-value arm states (deg), looked for
    up to ``_FAR``."""
    ls, rs = np.asarray(left_state, float), np.asarray(right_state, float)
    if ls.shape != (body.ARM_STATE_SIZE,) or rs.shape != (body.ARM_STATE_SIZE,):
        raise SimError(
            f"hand_distance: expected two arm states of {body.ARM_STATE_SIZE} values (deg), "
            f"got shapes {ls.shape} and {rs.shape}"
        )
    sm = get_model(model)
    sm.set_hand("left", ls[7:])
    sm.set_hand("right", rs[7:])
    sm.set_arms(ls[:7], rs[:7])
    best = _FAR
    for a in sm.hand_geoms["left"]:
        for b in sm.hand_geoms["right"]:
            best = min(best, mujoco.mj_geomDistance(sm.model, sm.data, a, b, best, None))
    return float(best)


def hand_contact_agreement(
    recording: str | os.PathLike[str], *, tolerance: float = TOLERANCE, model: str = DEFAULT_MODEL
) -> dict:
    """Compare hand-hand contact in the simulator with a recording's (see the module docstring).

    Returns ``{"balanced_accuracy", "tpr", "tnr", "n", "positives", "tolerance"}``; lines before both
    arms' first state are left out.
    """
    root = Path(recording)
    left = yarp.read_vector_dump(root / "joints_leftArm", stamp="tx")
    right = yarp.read_vector_dump(root / "joints_rightArm", stamp="tx")
    skin = yarp.read_skin_dump(root / "skin_events", stamp="tx")
    for d, name in ((left, "joints_leftArm"), (right, "joints_rightArm")):
        if d.values.shape[1] != body.ARM_STATE_SIZE:
            raise SimError(
                f"{root / name / 'data.log'}: {d.values.shape[1]} values per line, "
                f"expected {body.ARM_STATE_SIZE} (7 arm + 9 hand joints, deg)"
            )
    t = skin.time("tx")
    parts = skin.skin_part
    line = skin.contact_line
    has1 = np.zeros(len(t), bool)
    has4 = np.zeros(len(t), bool)
    has1[line[parts == int(body.SkinPart.LEFT_HAND)]] = True
    has4[line[parts == int(body.SkinPart.RIGHT_HAND)]] = True
    truth = has1 & has4
    il = np.searchsorted(left.time("tx"), t, side="right") - 1
    ir = np.searchsorted(right.time("tx"), t, side="right") - 1
    keep = (il >= 0) & (ir >= 0)
    dist = np.array(
        [
            hand_distance(left.values[i], right.values[j], model=model)
            for i, j in zip(il[keep], ir[keep], strict=True)
        ]
    )
    y = truth[keep]
    pred = dist <= tolerance
    if y.all() or not y.any():
        raise SimError(f"{root}: the recording needs lines with and without hand-hand contact")
    tpr = float((pred & y).sum() / y.sum())
    tnr = float((~pred & ~y).sum() / (~y).sum())
    return {
        "balanced_accuracy": (tpr + tnr) / 2,
        "tpr": tpr,
        "tnr": tnr,
        "n": int(keep.sum()),
        "positives": int(y.sum()),
        "tolerance": tolerance,
    }

"""Agreement of the simulator's geometry with iCub_SIM on a real recording (hand-hand contact).

For each line of the recording's ``skin_events`` dump, the 14 arm joints (each arm's latest state at or
before the line's stamp) and both hands' 9 finger joints go into the simulator, with the chosen hand
geometry (``hands``: the URDF hands or iCub_SIM's own, :data:`.hand.HANDS`). iCub_SIM's label: the line
holds contacts on both skin part 1 (left hand) and skin part 4 (right hand), whatever their taxel ids.
The simulator's label: the two hands' collision bodies (URDF: palm tiles, back of hand, phalanx
capsules; iCub_SIM: palm box and finger cylinders) come within ``tolerance`` (m) of each other
(``mj_geomDistance``, signed: < 0 is penetration). The score is the balanced accuracy (TPR + TNR) / 2.

Per region, for each region that the recording labels (some line's contacts carry its taxels): the
line's label is whether iCub_SIM reported that region; the simulator's, whether a contact closer than
``tolerance`` (strictly: penetrating at 0) falls on it (:func:`.skin.contact_regions`). Reported as TPR,
TNR, balanced accuracy (None where a class is empty) and the count of positive lines.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from bodyschema import body, yarp
from bodyschema.sim import skin
from bodyschema.sim.errors import SimError
from bodyschema.sim.hand import DEFAULT_HANDS, check_hands
from bodyschema.sim.model import DEFAULT_MODEL, SimModel, get_model

#: Contact tolerance (m) of the URDF hands' hand-hand label, the test's: the URDF hands are not
#: iCub_SIM's (its hands were coarser boxes and cylinders). ``bodyschema validate`` defaults to 0.
TOLERANCE = 0.01
#: Distance (m) beyond which :func:`hand_distance` does not look further.
_FAR = 1.0


def _pose_states(sm: SimModel, left_state: np.ndarray, right_state: np.ndarray) -> None:
    ls, rs = np.asarray(left_state, float), np.asarray(right_state, float)
    if ls.shape != (body.ARM_STATE_SIZE,) or rs.shape != (body.ARM_STATE_SIZE,):
        raise SimError(
            f"hand_distance: expected two arm states of {body.ARM_STATE_SIZE} values (deg), "
            f"got shapes {ls.shape} and {rs.shape}"
        )
    sm.set_hand("left", ls[7:])
    sm.set_hand("right", rs[7:])
    sm.set_arms(ls[:7], rs[:7])


def hand_distance(
    left_state: np.ndarray,
    right_state: np.ndarray,
    *,
    model: str = DEFAULT_MODEL,
    hands: str = DEFAULT_HANDS,
) -> float:
    """Smallest signed distance (m) between the two hands (``hands`` geometry) for two 16-value arm
    states (deg), looked for up to ``_FAR``."""
    sm = get_model(model, check_hands(hands))
    _pose_states(sm, left_state, right_state)
    best = _FAR
    for a in sm.hand_geoms["left"]:
        for b in sm.hand_geoms["right"]:
            best = min(best, mujoco.mj_geomDistance(sm.model, sm.data, a, b, best, None))
    return float(best)


def _regions_within(sm: SimModel, tolerance: float) -> set[int]:
    """Regions that contacts closer than ``tolerance`` (m) fall on, current posture: the arms' geoms
    get that margin for one collision pass."""
    m = sm.model
    ids = [g for a in ("left", "right") for g in (*sm.hand_geoms[a], sm.forearm_geom[a])]
    saved = m.geom_margin[ids].copy()
    m.geom_margin[ids] = tolerance
    try:
        sm.collide()
        return skin.contact_regions(sm, tolerance)
    finally:
        m.geom_margin[ids] = saved


def _rates(pred: np.ndarray, truth: np.ndarray) -> dict:
    pos, neg = int(truth.sum()), int((~truth).sum())
    tpr = float((pred & truth).sum() / pos) if pos else None
    tnr = float((~pred & ~truth).sum() / neg) if neg else None
    bal = (tpr + tnr) / 2 if tpr is not None and tnr is not None else None
    return {"balanced_accuracy": bal, "tpr": tpr, "tnr": tnr, "positives": pos}


def hand_contact_agreement(
    recording: str | os.PathLike[str],
    *,
    tolerance: float = TOLERANCE,
    model: str = DEFAULT_MODEL,
    hands: str = DEFAULT_HANDS,
    regions: bool = False,
) -> dict:
    """Compare hand-hand contact in the simulator with a recording's (see the module docstring).

    ``tolerance``: the gap (m) below which the simulator's hands count as in contact (the CLI's
    ``--tolerance`` is in mm).

    Returns ``{"balanced_accuracy", "tpr", "tnr", "n", "positives", "tolerance", "hands"}`` and, with
    ``regions``, ``"regions"``: ``{number: {"name", "balanced_accuracy", "tpr", "tnr", "positives"}}``
    for the regions the recording labels. Lines before both arms' first state are left out.
    """
    check_hands(hands)
    if not np.isfinite(tolerance) or tolerance < 0:
        raise SimError(f"tolerance: expected a distance >= 0 in m, got {tolerance!r}")
    root = Path(recording)
    for name in ("joints_leftArm", "joints_rightArm", "skin_events"):
        if not (root / name / "data.log").is_file():
            raise SimError(f"{root}: no {name}/data.log; expected a recording folder in the dumper layout")
    left = yarp.read_vector_dump(root / "joints_leftArm", stamp="tx")
    right = yarp.read_vector_dump(root / "joints_rightArm", stamp="tx")
    skin_dump = yarp.read_skin_dump(root / "skin_events", stamp="tx")
    for d, name in ((left, "joints_leftArm"), (right, "joints_rightArm")):
        if d.values.shape[1] != body.ARM_STATE_SIZE:
            raise SimError(
                f"{root / name / 'data.log'}: {d.values.shape[1]} values per line, "
                f"expected {body.ARM_STATE_SIZE} (7 arm + 9 hand joints, deg)"
            )
    t = skin_dump.time("tx")
    parts = skin_dump.skin_part
    line = skin_dump.contact_line
    has1 = np.zeros(len(t), bool)
    has4 = np.zeros(len(t), bool)
    has1[line[parts == int(body.SkinPart.LEFT_HAND)]] = True
    has4[line[parts == int(body.SkinPart.RIGHT_HAND)]] = True
    truth = has1 & has4
    il = np.searchsorted(left.time("tx"), t, side="right") - 1
    ir = np.searchsorted(right.time("tx"), t, side="right") - 1
    keep = (il >= 0) & (ir >= 0)
    sm = get_model(model, hands)
    dist = np.empty(int(keep.sum()))
    sim_regions: list[set[int]] = []
    for k, (i, j) in enumerate(zip(il[keep], ir[keep], strict=True)):
        dist[k] = hand_distance(left.values[i], right.values[j], model=model, hands=hands)
        if regions:
            sim_regions.append(_regions_within(sm, tolerance))
    y = truth[keep]
    pred = dist < 0 if tolerance == 0 else dist <= tolerance
    if y.all() or not y.any():
        raise SimError(f"{root}: the recording needs lines with and without hand-hand contact")
    rates = _rates(pred, y)
    out = {
        "balanced_accuracy": rates["balanced_accuracy"],
        "tpr": rates["tpr"],
        "tnr": rates["tnr"],
        "n": int(keep.sum()),
        "positives": rates["positives"],
        "tolerance": tolerance,
        "hands": hands,
    }
    if regions:
        labels = np.zeros((len(t), body.N_REGIONS), dtype=bool)
        per_contact = body.region_numbers(
            np.repeat(parts, np.diff(skin_dump.taxel_offsets)), skin_dump.taxels
        )
        contact_of_taxel = np.repeat(np.arange(len(parts)), np.diff(skin_dump.taxel_offsets))
        hit = per_contact > 0
        labels[line[contact_of_taxel[hit]], per_contact[hit].astype(int) - 1] = True
        labels = labels[keep]
        sim = np.zeros_like(labels)
        for k, rs in enumerate(sim_regions):
            for r in rs:
                sim[k, r - 1] = True
        out["regions"] = {
            int(r): {"name": body.region(int(r)).name, **_rates(sim[:, r - 1], labels[:, r - 1])}
            for r in np.flatnonzero(labels.any(axis=0)) + 1
        }
    return out

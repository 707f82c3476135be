"""The double-touch simulator: iCub self-touch on the official iCub model (icub-models URDF, MuJoCo).

iCub_SIM, which made the thesis data, is gone; this stage makes the same kind of data from the
``icub-models`` URDF in MuJoCo, kinematics only and far faster than real time: the thesis's double-touch
behaviour (:mod:`.behaviour`), the 42 skin regions of Table B.1 on the model's surfaces (:mod:`.skin`,
:mod:`.hand`), recorded as YARP dumps in iCub_SIM's layout (:mod:`.record`).

Two hand geometries (``hands=``): ``"urdf"`` (default, the real robot's hand) and ``"icub_sim"``
(iCub_SIM's own palm box and finger cylinders, placed by iCub_SIM's arm kinematics, with iCub_SIM's
skin emulation of the hands; see :mod:`.hand`, :mod:`.model`, :mod:`.skin`).

Public API: :func:`simulate`, :func:`touch_regions`, :func:`touch_matrix`, :func:`neighbours`,
:func:`render`, :func:`touching_arm`, :func:`hand_contact_agreement` (:mod:`.validate`), :func:`touch_taxels`,
:func:`taxel_positions`, :data:`HANDS`, :class:`SimError`.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported: headless rendering

import numpy as np

from bodyschema import _io, body
from bodyschema.sim import record
from bodyschema.sim.body_error import BodyError
from bodyschema.sim.errors import SimError
from bodyschema.sim.hand import DEFAULT_HANDS, HANDS
from bodyschema.sim.model import DEFAULT_MODEL, get_model
from bodyschema.sim.render import check_touching, pose, render, touching_arm
from bodyschema.sim.skin import check_skin, neighbours, skin_contacts, taxel_contacts, touched
from bodyschema.sim.validate import hand_contact_agreement

__all__ = [
    "HANDS",
    "SimError",
    "hand_contact_agreement",
    "neighbours",
    "render",
    "simulate",
    "taxel_positions",
    "touch_matrix",
    "touch_regions",
    "touch_taxels",
    "touching_arm",
]


def simulate(out: str | os.PathLike[str], *, overwrite: bool = True, **kw: Any) -> dict:
    """:func:`.record.simulate` (its keyword arguments: trajectories, seed, workers, model, progress,
    float_style) into a fresh folder beside ``out``, swapped in for ``out`` once the dumps and the
    manifest are all written (:func:`bodyschema._io.output_dir`): ``out`` never holds half a
    recording. ``out`` may be missing, an empty folder or a recording (replaced only with
    ``overwrite``); anything else is refused with :class:`bodyschema._io.OutputError`."""
    with _io.output_dir(out, "recording", overwrite=overwrite) as tmp:
        return record.simulate(tmp, **kw)


def touch_regions(
    left_q_deg: np.ndarray,
    right_q_deg: np.ndarray,
    *,
    model: str = DEFAULT_MODEL,
    touching: str | None = "auto",
    hands: str = DEFAULT_HANDS,
    true_body: BodyError | None = None,
    skin: str = "region",
) -> set[int]:
    """Regions (1..42) in contact (penetration > 0) for the two arms' 7 joints (deg), with the ``hands``
    geometry (:data:`.hand.HANDS`: ``"urdf"``, the default, or ``"icub_sim"``).

    Hands: ``touching`` ``"left"``/``"right"``: that hand takes the touching posture
    (:func:`.hand.touching_hand_deg`: it points with the URDF hands, as the simulated trajectories'
    touching hand does), the other is open; ``"auto"`` (default, the hands of
    :func:`simulate`'s data): the arm that :func:`touching_arm` picks points; None: both hands open
    (:data:`.hand.DEFAULT_HAND_DEG`, the iCub_SIM recording's hands). ``true_body``: a body that differs
    from the model (:mod:`.body_error`), the joints read as its encoders. ``skin``: what feels the
    contacts (:data:`.skin.SKINS`): whole regions (default) or the taxels, whose regions are touched.
    """
    check_skin(skin, hands)
    sm, _ = pose(left_q_deg, right_q_deg, touching, model, "", hands, true_body)
    sm.collide()
    if not sm.data.ncon:
        return set()
    return touched(taxel_contacts(sm) if skin == "taxel" else skin_contacts(sm))


def _postures(q_deg: np.ndarray) -> np.ndarray:
    """``q_deg`` as (N, 14) joint angles (deg, body.JOINTS order); another shape is a :class:`SimError`."""
    q = np.asarray(q_deg, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(body.JOINTS):
        raise SimError(f"q_deg: expected shape (N, 14) in deg, got {q.shape}")
    return q


def touch_matrix(
    q_deg: np.ndarray,
    *,
    model: str = DEFAULT_MODEL,
    touching: str | None = "auto",
    hands: str = DEFAULT_HANDS,
    true_body: BodyError | None = None,
    skin: str = "region",
) -> np.ndarray:
    """Batched oracle: (N, 14) joint angles (deg, body.JOINTS order) -> (N, 42) uint8 touch vectors
    (column r - 1 for region r); ``touching``: the hand postures, ``hands``: their geometry, ``skin``:
    what feels, as in :func:`touch_regions` (per row for ``"auto"``)."""
    q = _postures(q_deg)
    check_touching(touching)
    out = np.zeros((len(q), body.N_REGIONS), dtype=np.uint8)
    for i, row in enumerate(q):
        for r in touch_regions(
            row[:7], row[7:], model=model, touching=touching, hands=hands, true_body=true_body, skin=skin
        ):
            out[i, r - 1] = 1
    return out


def touch_taxels(
    q_deg: np.ndarray,
    *,
    model: str = DEFAULT_MODEL,
    hands: str = DEFAULT_HANDS,
    true_body: BodyError | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The taxel skin's oracle: (N, 14) joint angles (deg, body.JOINTS order) -> the (N, 42) uint8
    region touch (as :func:`touch_matrix` with ``skin="taxel"``) and the (N, 736) uint8 taxel bits, in
    :data:`bodyschema.body.TAXELS` order, of the taxels that fire (hands as ``touching="auto"``)."""
    q = _postures(q_deg)
    check_skin("taxel", hands)
    regions = np.zeros((len(q), body.N_REGIONS), dtype=np.uint8)
    bits = np.zeros((len(q), body.N_TAXELS), dtype=np.uint8)
    for i, row in enumerate(q):
        sm, _ = pose(row[:7], row[7:], "auto", model, "", hands, true_body)
        sm.collide()
        if not sm.data.ncon:
            continue
        contacts = taxel_contacts(sm)
        for r in touched(contacts):
            regions[i, r - 1] = 1
        for c in contacts:
            cols = body.taxel_columns(int(c.skin_part), np.asarray(c.taxels, dtype=np.int64))
            bits[i, cols[cols >= 0]] = 1
    return regions, bits


def taxel_positions(
    q_deg: np.ndarray, *, model: str = DEFAULT_MODEL, hands: str = DEFAULT_HANDS
) -> tuple[np.ndarray, np.ndarray]:
    """Where the taxels of :data:`bodyschema.body.TAXELS` are, each in its own link's frame (m), for
    postures ``q_deg`` (N, 14) deg: ``(positions, pointing)``.

    The forearm and palm taxels are fixed in their links; the fingertips' follow the hand posture, and
    a posture's hands are those of ``touching="auto"``: the touching arm (:func:`touching_arm`) points,
    the other hand is open. ``positions`` (2, 736, 3): with the left arm pointing, then the right;
    ``pointing`` (N,) int: the row of ``positions`` of each posture (0 left, 1 right).
    """
    from bodyschema.sim import hand as handgeo
    from bodyschema.sim import taxels

    q = _postures(q_deg)
    point, open_ = handgeo.touching_hand_deg(hands), handgeo.DEFAULT_HAND_DEG
    positions = np.full((2, body.N_TAXELS, 3), np.nan)
    for k, pointer in enumerate(body.ARMS):
        for arm in body.ARMS:
            for ts in (
                taxels.forearm_taxels(arm, model),
                taxels.hand_taxels(arm, point if arm == pointer else open_, model),
            ):
                positions[k, body.taxel_columns(int(ts.skin_part), ts.ids)] = ts.pos
    if np.isnan(positions).any():
        raise SimError("taxel_positions: some taxels of body.TAXELS have no position; expected all 736")
    pointing = np.zeros(len(q), dtype=np.int64)
    sm = get_model(model, handgeo.check_hands(hands))
    for i, row in enumerate(q):
        pointing[i] = body.ARMS.index(touching_arm(sm, row[:7], row[7:]))
    return positions, pointing

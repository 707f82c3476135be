"""The simulator's hand geometry against iCub_SIM's hand-hand contacts in the 2015 recording."""

from __future__ import annotations

from bodyschema.sim.validate import TOLERANCE, hand_contact_agreement


def test_hand_contact_agrees_with_icub_sim(real_recording, measure):
    res = hand_contact_agreement(real_recording, tolerance=TOLERANCE)
    measure("sim: balanced accuracy vs iCub_SIM", res["balanced_accuracy"])
    assert res["n"] > 800 and 0 < res["positives"] < res["n"]
    assert res["balanced_accuracy"] >= 0.8

"""The simulator's hand geometries against iCub_SIM's hand-hand contacts in the 2015 recording, and
``bodyschema validate``, the command-line face of :func:`bodyschema.sim.validate.hand_contact_agreement`.

No tolerance here is chosen on the recording: 0 mm is plain penetration; the URDF hands' 10 mm
(:data:`bodyschema.sim.validate.TOLERANCE`) is the earlier test's, kept for comparison.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bodyschema import body, cli
from bodyschema.sim import SimError, behaviour, simulate
from bodyschema.sim.validate import TOLERANCE, hand_contact_agreement

LABELLED = {10, 22, 23, 24, 25}  # the regions whose taxels the recording's contacts carry


def test_hand_contact_agrees_with_icub_sim(real_recording, measure):
    res = hand_contact_agreement(real_recording, tolerance=TOLERANCE)
    measure("sim: balanced accuracy vs iCub_SIM", res["balanced_accuracy"])
    assert res["n"] > 800 and 0 < res["positives"] < res["n"]
    assert res["balanced_accuracy"] >= 0.8


@pytest.mark.parametrize("hands", ["icub_sim", "urdf"])
def test_both_hands_at_0_mm_with_per_region_agreement(real_recording, measure, hands):
    res = hand_contact_agreement(real_recording, tolerance=0.0, hands=hands, regions=True)
    measure(f"sim/{hands} hands, 0 mm: hand-hand balanced accuracy vs iCub_SIM", res["balanced_accuracy"])
    assert res["hands"] == hands and res["tolerance"] == 0.0
    assert set(res["regions"]) == LABELLED
    for r, rec in res["regions"].items():
        measure(f"sim/{hands} hands, 0 mm: region {r} balanced accuracy", rec["balanced_accuracy"])
        assert rec["positives"] > 0 and 0.0 <= rec["tpr"] <= 1.0 and 0.0 <= rec["tnr"] <= 1.0
    # the fingertips whose contacts iCub_SIM reported most cleanly agree in both geometries
    assert res["regions"][24]["balanced_accuracy"] >= 0.9
    assert res["balanced_accuracy"] >= 0.7


def _validate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bodyschema", "validate", *args], capture_output=True, text=True, check=False
    )


def test_validate_prints_the_agreement_as_json(real_recording):
    res = _validate(str(real_recording), "--hands", "icub_sim", "--tolerance", "0", "-q")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    direct = hand_contact_agreement(real_recording, tolerance=0.0, hands="icub_sim", regions=True)
    assert out["balanced_accuracy"] == pytest.approx(direct["balanced_accuracy"])
    assert {"tpr", "tnr", "n", "positives", "tolerance", "hands", "regions"} <= set(out)
    assert set(map(int, out["regions"])) == LABELLED
    res = _validate(str(real_recording), "--tolerance", "10", "-q")  # mm on the command line
    assert json.loads(res.stdout)["tolerance"] == pytest.approx(0.01)


def test_validate_errors_are_one_clear_line(tmp_path: Path):
    res = _validate(str(tmp_path / "nowhere"))
    assert res.returncode == 2 and res.stderr.startswith("bodyschema: error:")
    assert "nowhere" in res.stderr and "Traceback" not in res.stderr
    res = _validate(str(tmp_path), "--tolerance", "-1")
    assert res.returncode == 2 and "--tolerance" in res.stderr
    res = _validate(str(tmp_path), "--hands", "mesh")
    assert res.returncode == 2  # argparse: not a choice
    with pytest.raises(SystemExit) as exc:
        cli.main(["validate", "--help"])
    assert exc.value.code == 0


def test_a_recording_without_hand_hand_contact_is_refused(tmp_path: Path):
    # a tiny simulated run: one forearm touch, so no line holds both hands' contacts
    seed = next(s for s in range(100) if body.region(behaviour.schedule(1, s)[0]).kind == "forearm")
    simulate(tmp_path / "rec", trajectories=1, seed=seed, progress=False)
    with pytest.raises(SimError, match="with and without hand-hand contact"):
        hand_contact_agreement(tmp_path / "rec", tolerance=0.0)
    with pytest.raises(SimError, match="tolerance"):
        hand_contact_agreement(tmp_path / "rec", tolerance=-0.001)

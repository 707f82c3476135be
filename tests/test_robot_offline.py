"""The parts of ``bodyschema.robot`` that need no YARP: the missing-extra message, the record step a
model keeps for ``live``, the state history ``live`` finds a step back in, and bad CLI input."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from bodyschema import cli
from bodyschema.model.data import record_step
from bodyschema.robot import INSTALL_HINT, RobotError, yarp_module
from bodyschema.robot.live import _Arm, _step_of


def test_without_yarp_the_error_names_make_yarp(monkeypatch):
    monkeypatch.setitem(sys.modules, "yarp", None)  # what an interpreter without the extra sees
    with pytest.raises(RobotError, match="make yarp"):
        yarp_module()
    assert "make yarp" in INSTALL_HINT


def test_cli_play_refuses_a_bad_recording_or_port_in_one_line(tmp_path, capsys):
    assert cli.main(["play", str(tmp_path / "missing")]) == 2
    assert "not a recording folder" in capsys.readouterr().err
    assert cli.main(["play", str(tmp_path), "--port", "nonsense"]) == 2
    assert "--port: expected NAME=VALUE, got 'nonsense'" in capsys.readouterr().err


def test_record_step_is_the_median_step_within_trajectories():
    # two trajectories at 0.3 s steps, one odd 0.5 s step, and a jump between trajectories
    t = np.array([0.0, 0.3, 0.6, 1.1, 1.4, 50.0, 50.3, 50.6])
    tr = np.array([0, 0, 0, 0, 0, 1, 1, 1])
    assert record_step(t, tr) == pytest.approx(0.3)
    assert record_step(np.array([1.0]), np.array([0])) is None


def test_state_history_finds_the_latest_state_a_step_back():
    arm = _Arm()
    for i in range(10):
        arm.add(100.0 + 0.01 * i, np.full(7, float(i)))
    assert arm.at(99.0) is None  # before every state
    assert arm.at(100.045)[0] == 4.0  # latest at or before
    assert arm.at(100.05)[0] == 5.0
    arm.add(5.0, np.zeros(7))  # the sender started again: the history with it
    assert arm.at(100.0) is not None and arm.at(4.0) is None and len(arm.t) == 1


def test_step_of_a_model_without_one_asks_for_step(tmp_path):
    class Old:
        def __init__(self) -> None:
            self.config = {"dataset": {}}

    with pytest.raises(RobotError, match="--step"):
        _step_of(Old(), None, tmp_path)
    with pytest.raises(RobotError, match="positive"):
        _step_of(Old(), 0.0, tmp_path)
    assert _step_of(Old(), 0.25, tmp_path) == 0.25

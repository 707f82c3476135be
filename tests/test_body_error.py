"""A true body that differs from the model (``simulate --body-error``): the SPEC, the draws, the
perturbed kinematics, and the recording it makes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bodyschema import body, cli
from bodyschema.sim import ik, record
from bodyschema.sim.body_error import DEFAULTS, BodyError, parse_spec
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import ARM_LINKS, ARM_PREFIX, get_model

HOME = body.HOME_DEG[:7]


def test_specs_read_as_documented() -> None:
    assert parse_spec("default", 3) == BodyError(2.0, 5.0, 1.0, 3)
    assert parse_spec("none", 0).is_nominal
    assert parse_spec("offsets", 1) == BodyError(offsets=DEFAULTS["offsets"], seed=1)
    assert parse_spec(" lengths=3 , angles=0.5", 2) == BodyError(lengths=3.0, angles=0.5, seed=2)


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("offset", "KIND one of"),
        ("offsets=-1", "size >= 0 in deg"),
        ("lengths=nan", "size >= 0 in mm"),
        ("angles=x", "size >= 0 in deg"),
        ("offsets,offsets=1", "given twice"),
        ("", "KIND one of"),
    ],
)
def test_bad_specs_are_refused_naming_the_item(spec: str, words: str) -> None:
    with pytest.raises(SimError, match=words):
        parse_spec(spec, 0)


def test_a_bad_body_seed_is_refused() -> None:
    with pytest.raises(SimError, match="--body-seed"):
        parse_spec("default", -1)


@settings(max_examples=60, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(sorted(DEFAULTS)),
        st.floats(min_value=0.0, max_value=100.0, allow_nan=False, allow_infinity=False),
        min_size=1,
    )
)
def test_written_sizes_read_back(sizes: dict[str, float]) -> None:
    spec = ",".join(f"{k}={v!r}" for k, v in sizes.items())
    got = parse_spec(spec, 7).sizes()
    assert got == {k: sizes.get(k, 0.0) for k in DEFAULTS}


def test_offsets_alone_draw_the_default_specs_offsets() -> None:
    full = get_model(true_body=parse_spec("default", 11)).body_truth
    alone = get_model(true_body=parse_spec("offsets", 11)).body_truth
    other = get_model(true_body=parse_spec("offsets", 12)).body_truth
    for arm in ("left", "right"):
        assert alone["arms"][arm]["offsets_deg"] == full["arms"][arm]["offsets_deg"]
        assert alone["arms"][arm]["offsets_deg"] != other["arms"][arm]["offsets_deg"]
        assert all(abs(o) <= 2.0 for o in full["arms"][arm]["offsets_deg"])
        assert all(r["length_mm"] == 0.0 and r["angle_deg"] == 0.0 for r in alone["arms"][arm]["links"])


def _pose(sm, arm: str, q: np.ndarray, link: str) -> tuple[np.ndarray, np.ndarray]:
    sm.set_arms(*((q, HOME) if arm == "left" else (HOME, q)))
    b = sm.body_id[link]
    return sm.data.xpos[b].copy(), sm.data.xmat[b].reshape(3, 3).copy()


def test_joint_offsets_move_the_true_joints_not_the_encoders() -> None:
    """On a body with offsets alone, the hand at encoder angles q is where the nominal body's is at
    q + the drawn offsets (deg)."""
    nominal, true = get_model(), get_model(true_body=parse_spec("offsets", 5))
    rng = np.random.default_rng(0)
    for arm in ("left", "right"):
        offsets = np.array(true.body_truth["arms"][arm]["offsets_deg"])
        link = f"{ARM_PREFIX[arm]}_hand"
        for q in rng.uniform(*ik.arm_limits(arm), size=(5, 7)):
            p_true, r_true = _pose(true, arm, q, link)
            p_nom, r_nom = _pose(nominal, arm, q + offsets, link)
            assert np.abs(p_true - p_nom).max() < 1e-12 and np.abs(r_true - r_nom).max() < 1e-12
            p_enc, _ = _pose(nominal, arm, q, link)
            assert np.linalg.norm(p_enc - p_true) > 1e-4  # the offsets do move the hand


def test_links_are_lengthened_and_turned_by_what_was_drawn() -> None:
    nominal = get_model()
    true = get_model(true_body=parse_spec("lengths=5,angles=1", 9))
    for arm, p in ARM_PREFIX.items():
        rows = {r["link"]: r for r in true.body_truth["arms"][arm]["links"]}
        assert set(rows) == {f"{p}_{lk}" for lk in ARM_LINKS if f"{p}_{lk}" in nominal.body_id}
        for name, r in rows.items():
            b = nominal.body_id[name]
            t0, t1 = nominal.model.body_pos[b], true.model.body_pos[b]
            if np.linalg.norm(t0) >= 0.001:
                assert np.linalg.norm(t1) - np.linalg.norm(t0) == pytest.approx(
                    r["length_mm"] / 1000, abs=1e-12
                )
                assert np.allclose(np.cross(t0, t1), 0.0, atol=1e-12)  # along itself
            m0, m1 = np.empty(9), np.empty(9)
            mujoco.mju_quat2Mat(m0, nominal.model.body_quat[b])
            mujoco.mju_quat2Mat(m1, true.model.body_quat[b])
            turn = m1.reshape(3, 3) @ m0.reshape(3, 3).T
            angle = math.degrees(math.acos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
            assert angle == pytest.approx(abs(r["angle_deg"]), abs=1e-6)
            assert abs(r["angle_deg"]) <= 1.0 and abs(r["length_mm"]) <= 5.0


def test_many_postures_at_once_agree_with_mujoco_on_a_true_body() -> None:
    sm = get_model(true_body=parse_spec("default", 2))
    qs = np.random.default_rng(1).uniform(*ik.arm_limits("right"), size=(10, 7))
    pos, rot = sm.link_poses("right", qs, "r_hand")
    for k, q in enumerate(qs):
        p, r = _pose(sm, "right", q, "r_hand")
        assert np.abs(p - pos[k]).max() < 1e-14 and np.abs(r - rot[k]).max() < 1e-14


def test_a_recording_of_a_true_body_holds_its_encoders_and_its_truth(tmp_path: Path) -> None:
    kw = {"trajectories": 3, "seed": 6, "progress": False}
    spec = parse_spec("default", 4)
    one = record.simulate(tmp_path / "one", workers=1, true_body=spec, **kw)
    two = record.simulate(tmp_path / "two", workers=2, true_body=spec, **kw)
    assert one == two and one["true_body"] == get_model(true_body=spec).body_truth
    for f in ("joints_leftArm/data.log", "joints_rightArm/data.log", "skin_events/data.log"):
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes()
    assert sum(bool(t["touched_regions"]) for t in one["trajectories"]) >= 2  # it still touches itself
    nominal = record.simulate(tmp_path / "nominal", **kw)
    plain = record.simulate(tmp_path / "none", true_body=parse_spec("none", 4), **kw)
    assert "true_body" not in nominal and plain == nominal
    assert (tmp_path / "none/skin_events/data.log").read_bytes() == (
        tmp_path / "nominal/skin_events/data.log"
    ).read_bytes()
    assert json.loads((tmp_path / "one" / "manifest.json").read_text())["true_body"]["sizes"] == spec.sizes()


def test_the_cli_refuses_a_body_seed_alone_and_icub_sim_hands(tmp_path: Path, capsys) -> None:
    assert (
        cli.main(["simulate", "-o", str(tmp_path / "a"), "--trajectories", "1", "--body-seed", "2", "-q"])
        == 2
    )
    assert "--body-seed needs --body-error" in capsys.readouterr().err
    argv = ["simulate", "-o", str(tmp_path / "b"), "--trajectories", "1", "--body-error", "default"]
    assert cli.main([*argv, "--hands", "icub_sim", "-q"]) == 2
    assert "URDF hands" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()

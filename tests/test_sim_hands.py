"""The two hand geometries: iCub_SIM's own hands (``hands="icub_sim"``) beside the URDF's.

The numbers pinned here are iCub_SIM's, each named with its source (robotology/icub-main):

* ``src/simulators/iCubSimulation/odesdl/iCub.cpp``
  - ``ICubSim::initLeftHandOn`` / ``initRightHandOn``: the palm ``dCreateBox(iCub, 0.022, 0.069, 0.065)``
    and the finger cylinders ``dCreateCylinder(iCub, 0.0065, L)`` with L = 0.012, 0.026, 0.022, 0.02
    (index; the ring the same), 0.012, 0.028, 0.024, 0.02 (middle), 0.012, 0.022, 0.019, 0.02 (little,
    offset 0.002, 0.0055, 0.007 toward the wrist in the ring-and-little bodies), thumb 0.026, 0.022,
    0.016;
  - ``ICubSim::setPosition``: the palm at ``jP[6][2] - 0.5 * |jP[7][2] - jP[6][2]|``, finger bodies
    0.04, 0.059 / 0.060, 0.083 / 0.086, 0.104 / 0.108 below it, forward offsets +0.025 (index), +0.01
    (middle), -0.016125 (ring and little, whose cylinders sit at +/-0.008125), thumb bodies
    ``jP[6][2] - 0.045`` at +0.045, +0.069, +0.088;
  - ``ICubSim::initLeftHandJoints`` / ``initRightHandJoints``: hinge anchors 0.034 (abduction), 0.046,
    0.072 / 0.074 / 0.070 and 0.094 / 0.098 / 0.0905 below the palm centre; stops +/-2.7925 rad;
  - ``ICubSim::loadJointPosition``: the arm laid out by iKin's ``iCubArm`` (v1).
* ``src/libraries/iKin/src/iKinFwd.cpp``, ``iCubArm::allocate``: the v1 DH rows.
* ``app/simConfig/conf/Sim_joints.ini``: the zero-posture joint positions (left shoulder
  (-0.043865, 0.107740, 0.772900), left end-effector (-0.039724, 0.092285, 0.420820)).
* ``src/simulators/iCubSimulation/odesdl/iCub_Sim.cpp``, ``OdeSdlSimulation::mapPositionIntoTaxelList``
  (palm rectangles, margins EXTRA 0.03 m and MORE_EXTRA 0.01 m) and ``mapFingertipIntoTaxelList``
  (fingertip f gives taxels 12f .. 12f + 11).
"""

from __future__ import annotations

import numpy as np
import pytest

from bodyschema import body
from bodyschema.sim import SimError, behaviour, hand, render, simulate, skin, touch_regions
from bodyschema.sim.model import _ikin_chain, get_model, icub_sim_end_effector, segments

HOME = body.HOME_DEG[:7]


def _lengths(arm: str, finger: str) -> list[float]:
    straight = np.zeros(9)
    return [
        round(float(np.linalg.norm(ph.p1 - ph.p0)), 6)
        for ph in hand.icub_sim_segments(arm, straight)
        if ph.finger == finger
    ]


@pytest.mark.parametrize("arm", ["left", "right"])
def test_icub_sim_bodies_have_the_sizes_of_icub_cpp(arm):
    # initLeftHandOn: dCreateBox(iCub, 0.022, 0.069, 0.065) in ODE (x: palm normal, y: along the arm,
    # z: across the palm) -> DH (along the arm, across, thickness)
    assert hand.ICUB_SIM_PALM_SIZE == (0.069, 0.065, 0.022)
    assert hand.ICUB_SIM_FINGER_RADIUS == 0.0065
    assert _lengths(arm, "index") == [0.012, 0.026, 0.022, 0.02]
    assert _lengths(arm, "middle") == [0.012, 0.028, 0.024, 0.02]
    assert _lengths(arm, "ring") == [0.012, 0.026, 0.022, 0.02]
    assert _lengths(arm, "little") == [0.012, 0.022, 0.019, 0.02]
    assert _lengths(arm, "thumb") == [0.026, 0.022, 0.016]
    assert abs(hand.ICUB_SIM_JOINT_STOP_DEG - 160.0) < 0.01  # 2.7925 rad


def test_icub_sim_bodies_sit_where_set_position_puts_them():
    straight = np.zeros(9)
    xc = -hand.ICUB_SIM_WRIST_TO_EE / 2  # palm centre: halfway from the wrist to the end-effector
    np.testing.assert_allclose(hand.icub_sim_palm_centre(), [xc, 0.0, 0.0])
    segs = {(ph.finger, ph.index): ph for ph in hand.icub_sim_segments("right", straight)}
    centre = {k: (ph.p0 + ph.p1) / 2 for k, ph in segs.items()}
    # body centres below the palm centre (setPosition): 0.04, 0.059, 0.083, 0.104 (index, ring)
    for k, off in enumerate((0.04, 0.059, 0.083, 0.104)):
        assert centre[("index", k)][0] - xc == pytest.approx(off, abs=1e-9)
        assert centre[("ring", k)][0] - xc == pytest.approx(off, abs=1e-9)
    for k, off in enumerate((0.04, 0.060, 0.086, 0.108)):
        assert centre[("middle", k)][0] - xc == pytest.approx(off, abs=1e-9)
    for k, off in enumerate((0.04, 0.059 - 0.002, 0.083 - 0.0055, 0.104 - 0.007)):
        assert centre[("little", k)][0] - xc == pytest.approx(off, abs=1e-9)
    # across the palm: forward offsets +0.025, +0.01, -0.016125 +/- 0.008125 (DH y is minus ODE z)
    for finger, y in (("index", -0.025), ("middle", -0.01), ("ring", 0.008), ("little", 0.02425)):
        assert centre[(finger, 0)][1] == pytest.approx(y, abs=1e-9)
        assert centre[(finger, 0)][2] == 0.0  # in the palm's mid-plane
    # the thumb 0.045 below the wrist, its bodies centred 0.045, 0.069, 0.088 toward the thumb side
    for k, y in enumerate((0.045, 0.069, 0.088)):
        assert centre[("thumb", k)][0] == pytest.approx(0.045 - hand.ICUB_SIM_WRIST_TO_EE, abs=1e-9)
        assert centre[("thumb", k)][1] == pytest.approx(-y, abs=1e-9)


def test_icub_sim_arm_is_ikin_v1_as_in_sim_joints_ini():
    # Sim_joints.ini (ODE z, x, y) in the zero posture: the left end-effector 0.35208 m below the
    # shoulder (0.7729 - 0.42082) and 0.016 m off the arm's axis across it (hypot(0.004141, 0.015455)),
    # iKin v1's upper arm 0.15228 + forearm 0.1373 + hand 0.0625 and last link d = 0.016
    base, rows = _ikin_chain("left")
    shoulder = (base @ rows[0])[:3, 3]
    ee = icub_sim_end_effector("left", np.zeros(7))[:3, 3]
    d = ee - shoulder
    assert d[2] == pytest.approx(0.420820 - 0.772900, abs=1e-6)
    assert np.hypot(d[0], d[1]) == pytest.approx(np.hypot(0.039724 - 0.043865, 0.092285 - 0.107740), abs=1e-6)
    # the right arm mirrors it across the sagittal plane
    ee_r = icub_sim_end_effector("right", np.zeros(7))[:3, 3]
    np.testing.assert_allclose(ee_r * [1, -1, 1], ee, atol=1e-9)


def test_icub_sim_hands_follow_icub_sims_end_effector():
    sm = get_model(hands="icub_sim")
    rng = np.random.default_rng(4)
    for _ in range(5):
        ql = rng.uniform(body.JOINT_LO[:7], body.JOINT_HI[:7])
        qr = rng.uniform(body.JOINT_LO[7:], body.JOINT_HI[7:])
        sm.set_arms(ql, qr)
        for arm, q in (("left", ql), ("right", qr)):
            # the palm box's centre is iCub_SIM's end-effector frame's (-0.03125, 0, 0)
            t = icub_sim_end_effector(arm, q)
            want = t[:3, 3] + t[:3, :3] @ hand.icub_sim_palm_centre()
            np.testing.assert_allclose(sm.data.geom_xpos[sm.palm_box[arm]], want, atol=1e-9)
            # and the URDF's DH frame has the same axes as iCub_SIM's end-effector frame
            _, rot = get_model().dh_frame[arm]
            urdf = get_model()
            urdf.set_arms(ql, qr)
            np.testing.assert_allclose(urdf.rot(f"{arm[0]}_hand") @ rot, t[:3, :3], atol=1e-6)
    sm.set_arms(HOME, HOME)


def test_icub_sim_finger_joints_move_the_cylinders_as_icub_sims_hinges():
    q = np.array(hand.DEFAULT_HAND_DEG)
    a = hand.icub_sim_joint_angles(q)
    # each nested hinge takes the full motor angle (OdeLogicalJoint::setPosition passes it on)
    assert a["index"][1:] == pytest.approx(tuple(np.deg2rad([10.0, 10.0, 10.0])))
    assert a["ring"][1:] == a["little"][1:] == pytest.approx(tuple(np.deg2rad([10.0] * 3)))
    # a flexion beyond the stops is held at 160 deg
    curled = hand.icub_sim_joint_angles(np.array([0, 10, 0, 0, 0, 0, 0, 0, 270.0]))
    assert curled["ring"][1] == pytest.approx(np.deg2rad(hand.ICUB_SIM_JOINT_STOP_DEG))
    # flexion curls the fingers toward the palm: +z on the right hand, -z on the left
    for arm, sign in (("right", 1.0), ("left", -1.0)):
        tip = next(ph for ph in hand.icub_sim_segments(arm, q) if ph.finger == "middle" and ph.tip)
        assert sign * tip.p1[2] > 0.015
        straight = next(
            ph for ph in hand.icub_sim_segments(arm, np.zeros(9)) if ph.finger == "middle" and ph.tip
        )
        assert straight.p1[2] == 0.0 and straight.p1[0] > tip.p1[0]
    with pytest.raises(SimError, match="9 finite hand joint angles"):
        hand.icub_sim_joint_angles(np.zeros(8))
    with pytest.raises(SimError, match="hands must be one of"):
        get_model(hands="mesh")


@pytest.mark.parametrize(
    ("arm", "x", "y", "palm"),
    [
        ("right", -0.005, -0.02, 4),  # 120..126, 128
        ("right", -0.005, 0.0, 2),  # 99, 102..106, 127, 129, 130
        ("right", -0.005, 0.02, 1),  # 96..98, 100, 101, 110..112
        ("right", -0.02, 0.0, 3),  # 108, 109, 113..118, 142, 143
        ("right", -0.05, 0.0, 5),  # 132..138, 140, 141
        ("left", -0.005, -0.02, 4),  # 121..128
        ("left", -0.005, 0.0, 1),  # 96..99, 102, 103, 120, 129, 130
        ("left", -0.005, 0.02, 2),  # 100, 101, 104..106, 113, 116, 117
        ("left", -0.05, 0.0, 5),
    ],
)
def test_palm_contacts_map_to_icub_sims_taxel_rectangles(arm, x, y, palm):
    region = skin.icub_sim_palm_region(arm, x, y)
    assert body.region(region).name == f"{arm}_palm_{palm}"
    assert skin.icub_sim_palm_region(arm, 0.02, 0.0) == 0  # beyond the palm: no taxel (10000)


def _hold_posture(hands: str, target: int, seed: int = 2) -> tuple[np.ndarray, np.ndarray, str]:
    sm = get_model(hands=hands)
    plan = behaviour.plan_trajectory(sm, target, np.random.default_rng(seed))
    t = np.array([(plan.touch_start + plan.touch_end) / 2])
    return plan.joints("left", t)[0], plan.joints("right", t)[0], plan.touching_arm


@pytest.mark.parametrize("hands", hand.HANDS)
def test_a_touch_posture_touches_left_hand_and_right_palm(hands):
    # the thesis's double touch: a left fingertip on the right palm; planned and checked in each geometry
    ql, qr, toucher = _hold_posture(hands, 28)  # right_palm_2
    assert toucher == "left"
    got = touch_regions(ql, qr, touching="left", hands=hands)
    assert got & set(range(1, 6)), got  # a left fingertip
    assert got & set(range(27, 32)), got  # a right palm region
    assert touch_regions(HOME, HOME, touching=None, hands=hands) == set()


def test_icub_sim_run_records_its_hands(tmp_path):
    man = simulate(tmp_path / "rec", trajectories=2, seed=3, progress=False, hands="icub_sim")
    assert man["hands"] == "icub_sim"
    assert man["hand_deg"]["touching"] == hand.DEFAULT_HAND_DEG.tolist()  # iCub_SIM's open hand
    assert any(e["touched_regions"] for e in man["trajectories"])
    # the same dumps whatever the workers
    simulate(tmp_path / "rec2", trajectories=2, seed=3, workers=2, progress=False, hands="icub_sim")
    for folder in ("joints_leftArm", "joints_rightArm", "skin_events"):
        a = (tmp_path / "rec" / folder / "data.log").read_bytes()
        assert a == (tmp_path / "rec2" / folder / "data.log").read_bytes()
    with pytest.raises(SimError, match="hands must be one of"):
        simulate(tmp_path / "bad", trajectories=1, progress=False, hands="mesh")


@pytest.mark.parametrize("hands", hand.HANDS)
def test_render_draws_either_hand(tmp_path, hands):
    ql, qr, _ = _hold_posture(hands, 28)
    try:
        path = render(ql, qr, tmp_path / f"{hands}.png", width=160, height=120, hands=hands)
    except SimError as exc:
        if "no OpenGL renderer" not in str(exc):
            raise
        pytest.skip(f"no OpenGL: {exc}")
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.shape[:2] == (120, 160) and img[..., :3].std() > 0.01


def test_segments_dispatch_on_hands():
    assert len(segments("left", hand.DEFAULT_HAND_DEG, "icub_sim")) == 19
    assert len(segments("left", hand.DEFAULT_HAND_DEG, "urdf")) == len(
        hand.phalanges("left", hand.DEFAULT_HAND_DEG)
    )


@pytest.mark.parametrize("hands", hand.HANDS)
def test_hand_postures_set_from_the_cache_match_a_fresh_computation(hands: str) -> None:
    sm = get_model(hands=hands)
    geoms = [g for arm in ("left", "right") for g in sm.finger_geoms[arm]]

    def finger_geometry() -> tuple[np.ndarray, ...]:
        m = sm.model
        return tuple(np.array(a[geoms]) for a in (m.geom_pos, m.geom_quat, m.geom_size, m.geom_rbound))

    sm.set_hands("left")
    sm.set_hands("right")
    sm.set_hands("left")  # the left pointing posture again, now from the cache
    cached = finger_geometry()
    sm.finger_poses.clear()
    sm.hand_deg.clear()  # force a fresh computation of every segment
    sm.set_hands("left")
    for a, b in zip(cached, finger_geometry(), strict=True):
        np.testing.assert_array_equal(a, b)
    assert len(sm.finger_poses) == 2  # one posture per hand: the left points, the right is open

"""Tests of the double-touch simulator (bodyschema.sim) on the icub-models URDF in MuJoCo."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bodyschema import body, yarp
from bodyschema.sim import (
    SimError,
    behaviour,
    hand,
    ik,
    neighbours,
    simulate,
    skin,
    touch_matrix,
    touch_regions,
)
from bodyschema.sim.model import get_model, palm_sign
from bodyschema.sim.record import run_trajectory
from bodyschema.sim.render import default_camera, touching_arm

HOME = body.HOME_DEG[:7]


@pytest.fixture(scope="module")
def sm():
    return get_model()


# ------------------------------------------------------------------------------------------ hand


def test_middle_finger_straight_is_h0_plus_link_lengths():
    # all finger joints at 0: the middle finger's chain is straight along its base frame's x axis,
    # base (0.0178, -0.00830233, -0.0118) in the right hand DH frame, length 0.0285 + 0.024 + 0.0168
    pts = hand.finger_points("right", np.zeros(9))["middle"]
    np.testing.assert_allclose(pts[0], [0.0178, -0.00830233, -0.0118], atol=1e-9)
    np.testing.assert_allclose(pts[-1], [0.0178 + 0.0693, -0.00830233, -0.0118], atol=1e-9)


def test_left_hand_mirrors_right_in_dh_z():
    q = hand.DEFAULT_HAND_DEG
    right, left = hand.finger_points("right", q), hand.finger_points("left", q)
    for f in hand.FINGER_ORDER:
        # the published thumb base keeps one small entry (0.004) unmirrored: 0.2 mm at the tip
        np.testing.assert_allclose(left[f] * [1, 1, -1], right[f], atol=3e-4 if f == "thumb" else 1e-9)


def test_index_flexion_curls_toward_the_palm():
    # flexing index proximal joint (q11) by 90 deg moves the tip toward +z (right hand's palm side)
    q = np.zeros(9)
    tip0 = hand.finger_points("right", q)["index"][-1]
    q[4] = 90.0
    tip1 = hand.finger_points("right", q)["index"][-1]
    assert tip1[2] - tip0[2] > 0.02
    assert tip1[0] < tip0[0] - 0.03


def test_pointing_middle_finger_curls_back_under_the_hand():
    # middle proximal 90, distal 180 (90 at each distal joint): cumulative link angles 90, 180, 270 deg
    # in the finger's base plane, tip (0.0285 cos90 + 0.024 cos180 + 0.0168 cos270,
    # 0.0285 sin90 + 0.024 sin180 + 0.0168 sin270) = (-0.024, 0.0117) m; H0 maps base (x, y) to DH (x, z)
    pts = hand.finger_points("right", hand.POINTING_HAND_DEG)["middle"]
    np.testing.assert_allclose(pts[-1], [0.0178 - 0.024, -0.00830233, -0.0118 + 0.0117], atol=1e-9)


def test_pointing_hand_leaves_only_the_index_tip_in_front():
    q = hand.POINTING_HAND_DEG
    assert np.all(q >= 0) and q[1] >= 10  # within Table A.1 (thumb opposition from 10 deg)
    assert np.all(q <= [60, 90, 90, 180, 90, 180, 90, 180, 270])
    for arm in ("left", "right"):
        pts = hand.finger_points(arm, q)
        u = pts["index"][-1] - pts["index"][-2]
        u /= np.linalg.norm(u)
        tip = pts["index"][-1] + hand.FINGER_RADIUS * u
        for f in ("middle", "ring", "little", "thumb"):
            lead = np.max((pts[f] - tip) @ u) + hand.FINGER_RADIUS
            assert lead < -0.06, (arm, f, lead)  # every other finger > 6 cm behind the index tip


def test_hand_postures_point_the_touching_hand():
    hp = behaviour.hand_postures("left")
    np.testing.assert_array_equal(hp["left"], hand.POINTING_HAND_DEG)
    np.testing.assert_array_equal(hp["right"], hand.DEFAULT_HAND_DEG)
    with pytest.raises(SimError, match="touching arm"):
        behaviour.hand_postures("both")
    with pytest.raises(SimError, match="9 finite hand joint angles"):
        hand.finger_points("left", np.zeros(8))


# ------------------------------------------------------------------------------------- skin/oracle


def test_home_touches_nothing():
    assert touch_regions(HOME, HOME) == set()


def test_modules_missing_from_the_urdf_mirror_across_the_arms(sm):
    """Modules 21 and 26 (no URDF frame) sit two triangle rows (32.8 mm) from modules 29 and 24 toward
    the elbow (the forearm link's origin) on both arms, so the two forearms stay mirror images."""
    for new, ref in ((21, 29), (26, 24)):
        left, right = sm.modules["left"][new], sm.modules["right"][new]
        assert left.synthetic and right.synthetic
        assert left.pos[0] == pytest.approx(-right.pos[0], abs=1e-3)
        for arm in ("left", "right"):
            m, r = sm.modules[arm][new], sm.modules[arm][ref]
            assert abs(m.pos[0]) == pytest.approx(abs(r.pos[0]) - 0.0328, abs=1e-6)
            wrist_x = 0.1035  # the wrist pitch joint along the forearm link's x axis, m
            assert abs(m.pos[0]) < wrist_x - 0.05


def test_neighbours_are_symmetric_and_local():
    for r in body.REGIONS:
        nb = neighbours(r.number)
        assert r.number not in nb
        for s in nb:
            assert r.number in neighbours(s)
            assert body.region(s).arm == r.arm
            assert (body.region(s).kind == "forearm") == (r.kind == "forearm")
    # adjacent palm tiles (the distal row's centre and little-finger side) share an edge
    assert 7 in neighbours(6) and 28 in neighbours(27)
    # forearm regions 1 (modules 24, 25, 29) and 2 (17, 28) lie side by side on the top patch
    assert 12 in neighbours(11)
    with pytest.raises(body.BodyError):
        neighbours(43)


def test_a_palm_tile_feels_on_its_face_only(sm):
    # a URDF palm tile is a slab: its region is felt through the face (outward normal within 60 deg of
    # the palm normal), not through its edges, where the real palm has no skin
    for arm in ("left", "right"):
        rot = sm.dh_frame[arm][1]
        n_palm = rot[:, 2] * palm_sign(arm)
        side = rot[:, 1]  # toward the little finger, across the palm
        assert skin._on_palm_face(sm, arm, n_palm)
        assert not skin._on_palm_face(sm, arm, side) and not skin._on_palm_face(sm, arm, -n_palm)
        for deg, felt in ((59.0, True), (61.0, False)):
            a = np.deg2rad(deg)
            assert skin._on_palm_face(sm, arm, np.cos(a) * n_palm + np.sin(a) * side) == felt
    assert {sm.geom_region[g] for g in sm.palm_tiles} == {6, 7, 8, 9, 10, 27, 28, 29, 30, 31}


def _touch_posture(sm, target: int, left_hand=hand.DEFAULT_HAND_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Left index fingertip pressed 2 mm into the centre of a right-arm region, by the IK; the left hand
    in ``left_hand`` (deg), the right one open."""
    sm.set_hand("left", left_hand)
    sm.set_hand("right", hand.DEFAULT_HAND_DEG)
    rng = np.random.default_rng(3)
    site = skin.region_sites()[target]
    q_right = behaviour._present(sm, "right", "left", site, HOME, rng)
    assert q_right is not None
    sm.set_arms(HOME, q_right)
    p = sm.to_world(site.link, site.centre)
    n = sm.rot(site.link) @ site.normal
    tip_p, tip_u = ik.fingertip_local(sm, "left")
    best = None
    for _ in range(6):
        q0 = behaviour._reach_seed(sm, "left", q_right, "l_hand", tip_p, tip_u, p - 0.002 * n, -n, rng)
        res = ik.solve(sm, "left", q_right, "l_hand", tip_p, tip_u, p - 0.002 * n, -n, q0, iterations=150)
        if best is None or res.pos_err < best.pos_err:
            best = res
    assert best.pos_err < 1e-3
    return best.q, q_right


def test_touch_regions_on_a_constructed_touch(sm):
    q_left, q_right = _touch_posture(sm, 28)  # right_palm_2, both hands open
    got = touch_regions(q_left, q_right, touching=None)
    assert 28 in got  # the target palm tile
    assert 1 in got  # and the touching index fingertip (left_index_tip)
    assert all(r <= 5 or r >= 22 for r in got)  # fingertips and right-hand regions only
    # moving the touching arm back home ends the touch
    assert touch_regions(HOME, q_right, touching=None) == set()


def test_touch_matrix_matches_touch_regions(sm):
    q_left, q_right = _touch_posture(sm, 28, hand.POINTING_HAND_DEG)
    q = np.vstack([np.concatenate([HOME, HOME]), np.concatenate([q_left, q_right])])
    m = touch_matrix(q)  # "auto": the left hand points, as it did in the IK
    assert m.shape == (2, 42) and m.dtype == np.uint8
    assert m[0].sum() == 0
    assert m[1, 0] == 1 and m[1, 27] == 1  # left_index_tip on right_palm_2
    assert set(np.flatnonzero(m[1]) + 1) == touch_regions(q_left, q_right)
    with pytest.raises(SimError, match=r"\(N, 14\)"):
        touch_matrix(np.zeros((3, 7)))
    with pytest.raises(SimError, match="7 finite joint angles"):
        touch_regions(np.zeros(6), HOME)
    with pytest.raises(SimError, match="touching must be"):
        touch_regions(HOME, HOME, touching="both")


def test_touching_arm_finds_the_toucher_and_the_pointing_index_touches(sm):
    q_left, q_right = _touch_posture(sm, 28, hand.POINTING_HAND_DEG)
    assert touching_arm(sm, q_left, q_right) == "left"
    assert touching_arm(sm, q_right, q_left) == "right"  # the mirror posture: the right arm touches
    got = touch_regions(q_left, q_right, touching="left")
    assert {1, 28} <= got and got <= {1, 28} | neighbours(28)  # the index tip on the tile, no other finger
    assert touch_regions(q_left, q_right, touching="auto") == got


def test_skin_contact_values_are_plausible(sm):
    q_left, q_right = _touch_posture(sm, 28)
    sm.set_arms(q_left, q_right)
    sm.collide()
    cs = skin.skin_contacts(sm)
    tile = [c for c in cs if c.region == 28]
    assert len(tile) == 1
    c = tile[0]
    assert c.skin_part == body.SkinPart.RIGHT_HAND and c.link == skin.LINK_HAND
    assert c.taxels == body.region(28).taxels
    assert 0.0 < c.depth <= 0.005
    np.testing.assert_allclose(np.linalg.norm(c.normal), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(c.force), skin.K_CONTACT * c.depth, rtol=1e-6)
    assert float(c.force @ c.normal) < 0  # pushes into the skin
    assert 0.0 < c.pressure < 255.0
    assert np.linalg.norm(c.cop - c.geo_center) < 0.03  # CoP on the tile (link frame, m)


# --------------------------------------------------------------------------------------------- ik


def test_ik_respects_joint_limits_and_reaches(sm):
    rng = np.random.default_rng(0)
    lo, hi = ik.arm_limits("left")
    np.testing.assert_array_equal(lo, body.JOINT_LO[:7])
    np.testing.assert_array_equal(hi, body.JOINT_HI[:7])
    tip_p, tip_u = ik.fingertip_local(sm, "left")
    reached = 0
    for _ in range(12):
        q_true = rng.uniform(lo, hi)
        sm.set_arms(q_true, HOME)
        goal, goal_dir = sm.to_world("l_hand", tip_p), sm.rot("l_hand") @ tip_u
        # a start far outside the limits is clamped, and every step stays inside them
        res = ik.solve(sm, "left", HOME, "l_hand", tip_p, tip_u, goal, goal_dir, hi + 50.0, iterations=150)
        assert np.all(res.q >= lo - 1e-9) and np.all(res.q <= hi + 1e-9)
        reached += res.ok(0.002, 10.0)
    assert reached >= 9


# -------------------------------------------------------------------------------------- behaviour


def test_min_jerk_hand_values():
    q0, q1 = np.zeros(7), np.full(7, 60.0)
    q = behaviour.min_jerk(q0, q1, 2.0, np.array([0.0, 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(q[:, 0], [0.0, 30.0, 60.0, 60.0])
    # peak speed 1.875 * 60 / 2 = 56.25 deg/s at mid-move (numerical derivative)
    v = behaviour.min_jerk(q0, q1, 2.0, np.array([1.0005])) - behaviour.min_jerk(
        q0, q1, 2.0, np.array([0.9995])
    )
    np.testing.assert_allclose(v[0, 0] / 0.001, 56.25, rtol=1e-4)


@settings(max_examples=60, deadline=None)
@given(
    q0=st.lists(st.floats(-90, 90), min_size=7, max_size=7),
    q1=st.lists(st.floats(-90, 90), min_size=7, max_size=7),
    duration=st.floats(0.5, 10.0),
)
def test_min_jerk_stays_between_its_ends_and_is_monotone(q0, q1, duration):
    a, b = np.array(q0), np.array(q1)
    q = behaviour.min_jerk(a, b, duration, np.linspace(0.0, duration, 101))
    np.testing.assert_allclose(q[0], a, atol=1e-9)
    np.testing.assert_allclose(q[-1], b, atol=1e-9)
    assert np.all(q >= np.minimum(a, b) - 1e-9) and np.all(q <= np.maximum(a, b) + 1e-9)
    steps = np.diff(q, axis=0) * np.sign(b - a)
    assert np.all(steps >= -1e-9)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(32, 100))
def test_every_schedule_targets_all_32_regions(seed, n):
    assert set(behaviour.schedule(n, seed)) == set(behaviour.palm_forearm_regions())


def test_schedule_cycles_through_all_32_targets():
    s = behaviour.schedule(200, seed=0)
    assert len(s) == 200
    targets = set(behaviour.palm_forearm_regions())
    assert len(targets) == 32
    assert set(s[:32]) == targets and set(s[32:64]) == targets
    assert behaviour.schedule(200, seed=0) == s and behaviour.schedule(200, seed=1) != s


def test_plan_rejects_a_fingertip_target(sm):
    with pytest.raises(SimError, match="not a palm or forearm region"):
        behaviour.plan_trajectory(sm, 1, np.random.default_rng(0))


@pytest.fixture(scope="module")
def records():
    targets = [28, 7, 13, 40, 31, 9]
    return [run_trajectory(i, 5, t) for i, t in enumerate(targets)]


def test_the_touching_hand_points_and_the_dump_says_so(records):
    for rec in records:
        p = rec.plan
        target_arm = "left" if p.touching_arm == "right" else "right"
        pt = rec.arm_q[p.touching_arm][:, 7:]
        op = rec.arm_q[target_arm][:, 7:]
        np.testing.assert_array_equal(pt, np.tile(hand.POINTING_HAND_DEG, (len(pt), 1)))
        np.testing.assert_array_equal(op, np.tile(hand.DEFAULT_HAND_DEG, (len(op), 1)))
        np.testing.assert_array_equal(p.hand_deg[p.touching_arm], hand.POINTING_HAND_DEG)


def test_trajectories_are_smooth_short_and_touch(sm, records):
    ok = 0
    for rec in records:
        p = rec.plan
        assert p.duration < 20.0
        assert 4.5 <= p.touch_end - p.touch_start <= 5.5
        t = np.arange(0.0, p.duration, 0.005)
        for arm in ("left", "right"):
            q = p.joints(arm, t)
            np.testing.assert_allclose(q[0], HOME)
            np.testing.assert_allclose(p.joints(arm, np.array([p.duration]))[0], HOME, atol=1e-9)
            speed = np.abs(np.diff(q, axis=0)) / 0.005
            assert speed.max() <= 30.5
            assert np.all(q >= body.JOINT_LO[:7] - 1e-9) and np.all(q <= body.JOINT_HI[:7] + 1e-9)
        want = {p.target_region} | neighbours(p.target_region)
        ok += bool(set(rec.touched) & want)
    assert ok >= 5  # small-scale coverage: the default-scale rate is measured by the benchmark


def test_the_body_is_its_own_mirror_image(sm, records):
    """body.MIRROR_JOINTS and MIRROR_REGIONS, measured on the URDF. At the home posture (itself mirror
    symmetric), each region's centre reflected in the sagittal plane (world y -> -y) lies within 2 mm of
    its image's, and forearm regions 1 and 2, which have none, more than 10 mm from every region of the
    other arm. And the simulator's touch of a mirrored posture is the mirrored touch: over the postures
    around the holds of the six trajectories, for at least 95 % of those that touch (99.7 % measured)."""
    sites = skin.region_sites()
    sm.set_arms(HOME, HOME)
    centre = {r: sm.to_world(s.link, s.centre) for r, s in sites.items()}
    for r in body.REGIONS:
        seen = centre[r.number] * np.array([1.0, -1.0, 1.0])
        other = [s for s in body.REGIONS if s.arm != r.arm]
        gaps = {s.number: float(np.linalg.norm(seen - centre[s.number])) for s in other}
        image = int(body.MIRROR_REGIONS[r.number - 1])
        if image:
            assert gaps[image] < 0.002, r.name
        else:
            assert min(gaps.values()) > 0.010, r.name
    q = np.vstack(
        [
            np.hstack([rec.plan.joints("left", t), rec.plan.joints("right", t)])
            for rec in records
            for t in [np.arange(rec.plan.touch_start - 0.5, rec.plan.touch_end + 0.5, 0.1)]
        ]
    )
    touch, touch_of_image = touch_matrix(q), touch_matrix(q[:, body.MIRROR_JOINTS])
    known = body.MIRROR_REGIONS > 0
    touching = touch.any(axis=1)
    assert touching.sum() >= 100
    same = (touch[:, body.MIRROR_REGIONS[known] - 1] == touch_of_image[:, known]).all(axis=1)
    assert same[touching].mean() >= 0.95


def test_no_penetration_deeper_than_5_mm(sm, records):
    worst = 0.0
    for rec in records:
        p = rec.plan
        sm.set_hands(p.touching_arm)  # the hands as the trajectory had them (other tests move them)
        t = np.arange(0.0, p.duration, 0.005)
        target_home = p.segments[-1].t0  # the target arm's return starts once the finger is off
        for tt, a, b in zip(t, p.joints("left", t), p.joints("right", t), strict=True):
            sm.set_arms(a, b)
            sm.collide()
            d = sm.data
            if d.ncon:
                worst = max(worst, -float(np.min(d.contact.dist[: d.ncon])))
                assert p.touch_start - 0.5 <= tt < target_home  # touches only around the hold
    assert 0.0 < worst <= 0.005


# ----------------------------------------------------------------------------------------- record


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out1 = tmp_path_factory.mktemp("sim1")
    out2 = tmp_path_factory.mktemp("sim2")
    m1 = simulate(out1, trajectories=3, seed=7, workers=1, progress=False)
    m2 = simulate(out2, trajectories=3, seed=7, workers=2, progress=False)
    return out1, out2, m1, m2


def test_output_is_identical_whatever_the_workers(tiny_run):
    out1, out2, m1, m2 = tiny_run
    assert m1 == m2
    for folder in ("joints_leftArm", "joints_rightArm", "skin_events"):
        for f in ("data.log", "info.log"):
            assert (out1 / folder / f).read_bytes() == (out2 / folder / f).read_bytes()
    assert json.loads((out1 / "manifest.json").read_text()) == m1


def test_dumps_read_back_with_the_yarp_reader(tiny_run):
    out, _, man, _ = tiny_run
    for folder, port in (("joints_leftArm", "/icubSim/left_arm/state:o"), ("joints_rightArm", None)):
        d = yarp.read_vector_dump(out / folder, expected_size=body.ARM_STATE_SIZE)
        np.testing.assert_array_equal(d.seq, np.arange(len(d)))
        dt = np.diff(d.tx)
        assert dt.min() >= 0.010 - 1e-6 and dt.max() <= 0.030 * 2 + 1e-6  # trajectory joins add < 30 ms
        assert np.all(d.rx > d.tx) and np.all(d.rx - d.tx < 0.005)
        # each trajectory's lines hold its hand posture: pointing for the touching arm, else open
        arm = "left" if folder == "joints_leftArm" else "right"
        for e in man["trajectories"]:
            rows = d.values[(d.tx >= e["start"]) & (d.tx < e["end"]), 7:]
            want = man["hand_deg"]["touching" if e["touching_arm"] == arm else "target"]
            assert len(rows) > 0
            np.testing.assert_allclose(rows, np.tile(want, (len(rows), 1)))
        if port:
            assert d.info is not None and d.info.port == port
    s = yarp.read_skin_dump(out / "skin_events")
    dt = np.diff(s.tx)
    assert dt.min() >= 0.030 - 1e-6 and dt.max() <= 0.070 * 2 + 1e-6
    assert (s.n_contacts == 0).any() and (s.n_contacts > 0).any()
    assert set(np.unique(s.skin_part)) <= {1, 2, 4, 5}
    # every line's taxels map back to the regions the manifest lists for its trajectory's touch
    regions = body.region_numbers(s.skin_part[s.taxel_contact], s.taxels)
    assert set(regions[regions > 0]) >= {r for e in man["trajectories"] for r in e["touched_regions"]}
    assert man["trajectories"][0]["start"] == pytest.approx(man["epoch"])
    for a, b in zip(man["trajectories"], man["trajectories"][1:], strict=False):
        assert b["start"] == pytest.approx(a["end"])
    assert {"id", "start", "end", "touching_arm", "target_region", "touched_regions"} <= set(
        man["trajectories"][0]
    )


def test_simulate_rejects_bad_arguments(tmp_path):
    with pytest.raises(SimError, match="trajectories: expected an integer >= 1"):
        simulate(tmp_path, trajectories=0, progress=False)
    with pytest.raises(SimError, match="workers: expected an integer >= 1"):
        simulate(tmp_path, trajectories=1, workers=0, progress=False)
    with pytest.raises(SimError, match="seed: expected an integer >= 0"):
        simulate(tmp_path, trajectories=1, seed=-1, progress=False)
    with pytest.raises(SimError, match="trajectories: expected an integer"):
        simulate(tmp_path, trajectories=2.5, progress=False)
    with pytest.raises(SimError, match="float_style"):
        simulate(tmp_path, trajectories=1, float_style="yarp9", progress=False)
    with pytest.raises(SimError, match="no model"):
        simulate(tmp_path, trajectories=1, model="iCubNoSuchModel", progress=False)


# ----------------------------------------------------------------------------------------- render


def test_render_writes_a_png(tmp_path, sm):
    from bodyschema.sim import render

    try:
        path = render(HOME, HOME, tmp_path / "home.png", width=160, height=120)
    except SimError as exc:
        if "no OpenGL renderer" not in str(exc):
            raise
        pytest.skip(f"no OpenGL: {exc}")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.shape[:2] == (120, 160)
    assert img[..., :3].std() > 0.01  # not a blank frame
    # the light grey sky: the top-left corner (above the robot's shoulder) is light and grey
    corner = img[:5, :5, :3].reshape(-1, 3)
    assert corner.min() > 0.6 and np.ptp(corner, axis=1).max() < 0.05
    with pytest.raises(SimError, match="touching must be"):
        render(HOME, HOME, tmp_path / "x.png", touching="both")


def test_default_camera_frames_the_contact(sm):
    q_left, q_right = _touch_posture(sm, 28, hand.POINTING_HAND_DEG)
    sm.set_arms(q_left, q_right)
    cam = default_camera(sm, "left")
    tip, _ = ik.fingertip(sm, "left")
    assert np.linalg.norm(cam["lookat"] - tip) < 0.01  # at the contact, by the index tip
    hands = np.linalg.norm(sm.data.xpos[sm.body_id["l_hand"]] - sm.data.xpos[sm.body_id["r_hand"]])
    assert cam["distance"] == pytest.approx(np.clip(1.1 * hands + 0.14, 0.18, 0.6))
    assert -60 <= cam["azimuth"] <= 60 and cam["elevation"] < 0  # from the front, above
    # no contact (home): the hands' midpoint
    sm.set_arms(HOME, HOME)
    mid = (sm.data.xpos[sm.body_id["l_hand"]] + sm.data.xpos[sm.body_id["r_hand"]]) / 2
    np.testing.assert_allclose(default_camera(sm)["lookat"], mid)


_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@given(st.lists(_finite, min_size=3, max_size=3), st.lists(_finite, min_size=3, max_size=3))
@settings(max_examples=300, deadline=None)
def test_the_skins_cross_product_is_numpys_to_the_bit(a: list[float], b: list[float]) -> None:
    from bodyschema.sim.skin import _cross

    np.testing.assert_array_equal(_cross(np.array(a), np.array(b)), np.cross(a, b))


@pytest.mark.parametrize("hands", ["urdf", "icub_sim"])
def test_link_poses_of_many_postures_are_mujocos(hands: str) -> None:
    """``SimModel.link_poses``: the forward kinematics of many postures at once agree with MuJoCo's, one
    posture at a time, to 1e-14 (m and rotation entries), whatever the other arm does."""
    from bodyschema.sim import ik

    sm = get_model(hands=hands)
    rng = np.random.default_rng(3)
    for arm, other in (("left", "right"), ("right", "left")):
        qs = rng.uniform(*ik.arm_limits(arm), size=(25, 7))
        q_other = rng.uniform(*ik.arm_limits(other))
        sm.set_arms(*((qs[0], q_other) if arm == "left" else (q_other, qs[0])))
        for link in (f"{arm[0]}_forearm", sm.hand_body(arm)):
            pos, rot = sm.link_poses(arm, qs, link)
            assert pos.shape == (25, 3) and rot.shape == (25, 3, 3)
            b = sm.body_id[link]
            for k, q in enumerate(qs):
                sm.set_arms(*((q, q_other) if arm == "left" else (q_other, q)))
                assert np.abs(sm.data.xpos[b] - pos[k]).max() < 1e-14
                assert np.abs(sm.data.xmat[b].reshape(3, 3) - rot[k]).max() < 1e-14


def _surface_points(sm, arm: str) -> np.ndarray:
    """World points (m) on the arm's collision geoms: the vertices of a mesh geom's hull, the centre
    and six points of a primitive's bounding sphere."""
    import mujoco

    m, d = sm.model, sm.data
    pts = []
    for g in sm.collision_geoms[arm]:
        rot = d.geom_xmat[g].reshape(3, 3)
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = m.geom_dataid[g]
            local = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        else:
            local = np.vstack([np.zeros(3), np.eye(3), -np.eye(3)]) * m.geom_rbound[g]
        pts.append(d.geom_xpos[g] + local @ rot.T)
    return np.vstack(pts)


@pytest.mark.parametrize("hands", ["urdf", "icub_sim"])
def test_the_sweep_bounds_how_far_every_point_of_the_arm_moves(hands: str) -> None:
    """``SimModel.sweep``: along random minimum-jerk moves, no vertex of the arm's collision geometry
    moves farther from the first posture than the bound; and the bound is not loose: each step's part
    of it is at most three times the farthest vertex's motion in that step."""
    sm = get_model(hands=hands)
    rng = np.random.default_rng(11)
    for arm in ("left", "right"):
        sm.set_hands(arm)
        lo, hi = ik.arm_limits(arm)
        for _ in range(4):
            qs = behaviour.min_jerk(rng.uniform(lo, hi), rng.uniform(lo, hi), 1.0, np.linspace(0, 1, 40))
            bound = sm.sweep(arm, qs)
            points = []
            for q in qs:
                sm.set_arms(*((q, HOME) if arm == "left" else (HOME, q)))
                points.append(_surface_points(sm, arm))
            moved = np.array([np.linalg.norm(p - points[0], axis=1).max() for p in points])
            step = np.array([np.linalg.norm(b - a, axis=1).max() for a, b in itertools.pairwise(points)])
            assert bound[0] == 0.0 and np.all(moved <= bound + 1e-12)
            assert np.all(np.diff(bound) <= 3.0 * step + 1e-12)
    sm.set_hands(None)


def _cut_every_point(sm, toucher, q0, q1, other, start) -> float:
    s = np.linspace(start, 1.0, round((1.0 - start) * behaviour.APPROACH_STEPS) + 1)
    for si, q in zip(s, behaviour.min_jerk(q0, q1, 1.0, s), strict=True):
        sm.set_arms(*behaviour._pair(toucher, q, other))
        sm.collide()
        d = sm.data
        if d.ncon and -np.min(d.contact.dist[: d.ncon]) >= behaviour.TOUCH_DEPTH:
            return float(si)
    return 1.0


def _free_every_point(sm, arm, q0, q1, other, upto) -> bool:
    n = max(2, int(np.ceil(upto * behaviour.CHECK_MOVE / behaviour.CHECK_DT)))
    for q in behaviour.min_jerk(q0, q1, 1.0, np.linspace(0.0, upto, n)):
        sm.set_arms(*behaviour._pair(arm, q, other))
        sm.collide()
        if sm.data.ncon:
            return False
    return True


@pytest.mark.parametrize("hands", ["urdf", "icub_sim"])
def test_the_planning_scans_answer_as_checking_every_point(monkeypatch, hands: str) -> None:
    """The approach and path scans skip the points that their bounds clear (``_approach_cut``,
    ``_path_free``); on every scan of real plans, they answer as checking every point does, and the
    margins they set are gone afterwards."""
    sm = get_model(hands=hands)
    seen = {"cut": [], "free": []}
    cut, free = behaviour._approach_cut, behaviour._path_free

    def checked_cut(sm, *args):
        got = cut(sm, *args)
        assert sm.model.geom_margin.max() == 0.0
        seen["cut"].append(got == _cut_every_point(sm, *args))
        return got

    def checked_free(sm, *args):
        got = free(sm, *args)
        assert sm.model.geom_margin.max() == 0.0
        seen["free"].append((got, got == _free_every_point(sm, *args)))
        return got

    monkeypatch.setattr(behaviour, "_approach_cut", checked_cut)
    monkeypatch.setattr(behaviour, "_path_free", checked_free)
    for k, target in enumerate(behaviour.palm_forearm_regions()[::3]):  # until both answers came up
        behaviour.plan_trajectory(sm, target, np.random.default_rng(k))
        if k >= 3 and len(seen["cut"]) >= 10 and len({got for got, _ in seen["free"]}) == 2:
            break
    assert len(seen["cut"]) >= 10 and all(seen["cut"])
    assert all(same for _, same in seen["free"])
    assert {got for got, _ in seen["free"]} == {True, False}  # both answers were tested


def test_a_urdf_file_of_the_icub_simulates_as_its_model_name(tmp_path) -> None:
    """``--urdf FILE``: a copy of the icub-models URDF elsewhere (its meshes as ``package://iCub/``) makes
    the same dumps as the model's name; a URDF that is not an iCub's, or lacks an arm joint, is refused."""
    import icub_models

    from bodyschema.sim import SimError

    text = Path(icub_models.get_model_file("iCubGazeboV2_5")).read_text()
    (tmp_path / "mine.urdf").write_text(text)
    kw = {"trajectories": 2, "seed": 8, "progress": False}
    by_file = simulate(tmp_path / "file", model=str(tmp_path / "mine.urdf"), **kw)
    simulate(tmp_path / "name", **kw)
    assert by_file["model"] == str(tmp_path / "mine.urdf")
    for f in ("joints_leftArm/data.log", "joints_rightArm/data.log", "skin_events/data.log"):
        assert (tmp_path / "file" / f).read_bytes() == (tmp_path / "name" / f).read_bytes()
    (tmp_path / "other.urdf").write_text('<robot name="x"><link name="a"/></robot>')
    with pytest.raises(SimError, match="hand DH frame"):
        get_model(str(tmp_path / "other.urdf"))
    (tmp_path / "no_elbow.urdf").write_text(text.replace('name="l_elbow"', 'name="l_elbow_renamed"'))
    with pytest.raises(SimError, match=r"no joints \['l_elbow'\]"):
        get_model(str(tmp_path / "no_elbow.urdf"))
    with pytest.raises(SimError, match="no such URDF file"):
        get_model(str(tmp_path / "missing.urdf"))

"""Body facts: joint order and ranges (Table A.1) and the 42 regions (Table B.1)."""

from __future__ import annotations

import numpy as np
import pytest

from bodyschema import body


def test_joint_order_and_ranges() -> None:
    assert len(body.JOINTS) == 14
    assert body.JOINT_NAMES[0] == "left_shoulder_pitch"
    assert body.JOINT_NAMES[3] == "left_elbow"
    assert body.JOINT_NAMES[7] == "right_shoulder_pitch"
    assert body.JOINT_NAMES[-1] == "right_wrist_yaw"
    elbow = body.JOINTS[3]
    assert (elbow.lo, elbow.hi, elbow.range) == (15.5, 106.0, 90.5)
    # Table A.1's printed ranges, except the elbow slip (122) and the code's 160.8 shoulder roll.
    assert [j.range for j in body.JOINTS[:7]] == [105, 160.8, 117, 90.5, 180, 90, 60]
    np.testing.assert_array_equal(body.JOINT_LO[:7], body.JOINT_LO[7:])
    assert np.all((body.HOME_DEG >= body.JOINT_LO) & (body.HOME_DEG <= body.JOINT_HI))


def test_regions_match_table_b1() -> None:
    assert body.N_REGIONS == 42
    assert [r.number for r in body.REGIONS] == list(range(1, 43))
    assert body.region(1).name == "left_index_tip"
    assert body.region(22).name == "right_index_tip"
    assert body.region("left_palm_1").taxels == (96, 97, 98, 99, 102, 103, 120, 129, 130)
    assert body.region(27).taxels == (96, 97, 98, 100, 101, 110, 111, 112)
    # Region 11 (hand-copied from Table B.1, not from the module rule).
    expected_11 = [288, 289, 290, 291, 292, 293, 295, 296, 297, 299, 300, 301, 302, 303, 304, 305]
    expected_11 += [307, 308, 309, 311, 348, 349, 350, 351, 352, 353, 355, 356, 357, 359]
    assert sorted(body.region(11).taxels) == expected_11
    assert body.region(17).taxels[:10] == (132, 133, 134, 135, 136, 137, 139, 140, 141, 143)
    assert body.region(32).taxels == body.region(11).taxels
    kinds = [r.kind for r in body.REGIONS[:21]]
    assert kinds == ["fingertip"] * 5 + ["palm"] * 5 + ["forearm"] * 11
    assert {r.skin_part for r in body.REGIONS[21:]} == {body.SkinPart.RIGHT_HAND, body.SkinPart.RIGHT_FOREARM}


def test_regions_are_disjoint_within_a_skin_part() -> None:
    for part in body.REGION_SKIN_PARTS:
        taxels = [t for r in body.REGIONS if r.skin_part == part for t in r.taxels]
        assert len(taxels) == len(set(taxels))


def test_vectorised_lookup() -> None:
    parts = np.array([1, 1, 2, 4, 5, 3, 2, 1, 1, 2])
    taxels = np.array([0, 130, 187, 140, 359, 0, 10000, 139, -1, 186])
    np.testing.assert_array_equal(body.region_numbers(parts, taxels), [1, 6, 14, 31, 32, 0, 0, 0, 0, 0])
    vec = body.touch_vector(4, np.arange(12, 24))
    assert vec.sum() == 1 and vec[22] == 1  # right middle fingertip is region 23
    assert body.region_numbers(1, np.arange(5)).tolist() == [1] * 5


def test_bad_region_lookup_names_what_was_expected() -> None:
    with pytest.raises(body.BodyError, match=r"1\.\.42"):
        body.region(43)
    with pytest.raises(body.BodyError, match="left_index_tip"):
        body.region("left_pinky")


def test_mirror_images_swap_the_arms_and_keep_the_place() -> None:
    mj = body.MIRROR_JOINTS
    assert [body.JOINTS[i].name for i in mj[:2]] == ["right_shoulder_pitch", "right_shoulder_roll"]
    np.testing.assert_array_equal(mj[mj], np.arange(14))  # the image of the image is the posture
    np.testing.assert_array_equal(body.JOINT_LO[mj], body.JOINT_LO)  # so a joint's range is its image's
    np.testing.assert_array_equal(body.JOINT_HI[mj], body.JOINT_HI)
    image = body.MIRROR_REGIONS
    has = np.flatnonzero(image) + 1
    for r in has:
        m = body.region(int(image[r - 1]))
        assert m.arm != body.region(int(r)).arm and m.kind == body.region(int(r)).kind
        assert image[m.number - 1] == r
    named = {body.region(int(r)).name: body.region(int(image[r - 1])).name for r in has}
    assert named["left_palm_3"] == "right_palm_3" and named["right_thumb_tip"] == "left_thumb_tip"
    # Table B.1 groups the mirror-image palm patches differently: palms 1 and 2 trade places
    assert named["left_palm_1"] == "right_palm_2" and named["left_palm_2"] == "right_palm_1"
    # the forearm modules run round the other way on the image: 4..11 -> 15 - k, 3 -> 3
    assert named["left_forearm_4"] == "right_forearm_11" and named["right_forearm_7"] == "left_forearm_8"
    assert named["left_forearm_3"] == "right_forearm_3"
    none = sorted(body.region(int(r)).name for r in np.flatnonzero(image == 0) + 1)
    assert none == ["left_forearm_1", "left_forearm_2", "right_forearm_1", "right_forearm_2"]

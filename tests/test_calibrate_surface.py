"""The skin's contact points: onto the surface that touches (the lines' intervals in convex geoms, and on
recordings), and only where the skin could locate the contact (enough taxels)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from bodyschema import body, yarp
from bodyschema.calibrate import chain, observe, surface
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.calibrate.run import calibrate
from bodyschema.cli import main
from bodyschema.sim.model import get_model


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _segment_distance(x: np.ndarray, c: np.ndarray, u: np.ndarray, half: float) -> np.ndarray:
    s = np.clip((x - c) @ u, -half, half)
    return np.linalg.norm(x - (c + s[..., None] * u), axis=-1)


def _check_interval(inside, s_in: np.ndarray, s_out: np.ndarray, p: np.ndarray, n: np.ndarray) -> None:
    """Against a brute-force scan of each line: the interval is where the line is inside."""
    s = np.linspace(-0.2, 0.2, 8001)
    for k in range(len(p)):
        on = inside(p[k] + s[:, None] * n[k])
        if not on.any():  # missed, or met on less than the scan's step
            assert np.isnan(s_in[k]) or s_out[k] - s_in[k] < 2 * (s[1] - s[0])
            continue
        assert s[on].min() == pytest.approx(s_in[k], abs=1e-4)
        assert s[on].max() == pytest.approx(s_out[k], abs=1e-4)


_vec = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=25, deadline=None)
@given(u=_vec, half=st.floats(0.0, 0.03), r=st.floats(0.003, 0.02), seed=st.integers(0, 10_000))
def test_a_capsules_and_a_cylinders_interval_is_where_the_line_is_inside(
    u, half: float, r: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    c, u = rng.normal(0, 0.01, 3), _unit(u)
    p, n = rng.normal(0, 0.03, (6, 3)), _unit(rng.normal(size=(6, 3)))
    n[0] = u  # along the axis
    n[1] = _unit(np.cross(u, rng.normal(size=3)))  # normal to it
    p[2] = c + 0.5 * r * n[1]  # on a line along the axis, within the radius
    n[2] = u
    s_in, s_out = surface.capsule_interval(c, u, half, r, p, n)
    _check_interval(lambda x: _segment_distance(x, c, u, half) <= r, s_in, s_out, p, n)

    def in_cylinder(x: np.ndarray) -> np.ndarray:
        axial = (x - c) @ u
        return (np.abs(axial) <= half) & (np.linalg.norm(x - c - axial[..., None] * u, axis=-1) <= r)

    s_in, s_out = surface.cylinder_interval(c, u, half, r, p, n)
    if half < 1e-3:  # the scan cannot resolve a thinner cylinder
        return
    _check_interval(in_cylinder, s_in, s_out, p, n)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_a_polytopes_interval_is_where_the_line_is_inside(seed: int) -> None:
    rng = np.random.default_rng(seed)
    eq = ConvexHull(rng.normal(0, 0.03, (30, 3))).equations
    a, b = eq[:, :3], -eq[:, 3]
    p, n = rng.normal(0, 0.03, (6, 3)), _unit(rng.normal(size=(6, 3)))
    s_in, s_out = surface.halfspace_interval(a, b, p, n)
    _check_interval(lambda x: (x @ a.T <= b).all(-1), s_in, s_out, p, n)


def _inside_geom(m, g: int):
    """Membership of geom ``g`` (body frame), computed without :mod:`.surface`: a box's faces, a
    capsule's segment distance, a mesh's hull by Delaunay triangulation of its vertices."""
    import mujoco
    from scipy.spatial import Delaunay

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    rot, c, size = rot.reshape(3, 3), m.geom_pos[g].copy(), m.geom_size[g].copy()
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return lambda x: (np.abs((x - c) @ rot) <= size).all(-1)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return lambda x: _segment_distance(x, c, rot[:, 2], size[1]) <= size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        u = rot[:, 2]

        def in_cylinder(x: np.ndarray) -> np.ndarray:
            axial = (x - c) @ u
            radial = np.linalg.norm(x - c - axial[..., None] * u, axis=-1)
            return (np.abs(axial) <= size[1]) & (radial <= size[0])

        return in_cylinder
    mesh = m.geom_dataid[g]
    v = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]] @ rot.T + c
    tri = Delaunay(v)
    return lambda x: tri.find_simplex(x) >= 0


@pytest.mark.parametrize("hands", ["urdf", "icub_sim"])
def test_the_simulators_geoms_put_a_point_on_their_surface(hands: str) -> None:
    """Each kind of the hand's and forearm's collision geoms (boxes, the URDF hands' capsules, iCub_SIM's
    cylinders, the forearm's mesh): a point inside, moved onto the surface along any direction, is
    inside just before it and outside just after."""
    import mujoco

    sm = get_model(hands=hands)
    m = sm.model
    rng = np.random.default_rng(0)
    kinds = {}
    for g in [*sm.hand_geoms["left"], sm.forearm_geom["left"]]:
        kinds.setdefault(int(m.geom_type[g]), g)
    finger = mujoco.mjtGeom.mjGEOM_CAPSULE if hands == "urdf" else mujoco.mjtGeom.mjGEOM_CYLINDER
    assert set(kinds) == {mujoco.mjtGeom.mjGEOM_BOX, finger, mujoco.mjtGeom.mjGEOM_MESH}
    for g in kinds.values():
        inside = _inside_geom(m, g)
        p = np.tile(m.geom_pos[g], (20, 1)) + rng.normal(0, 1e-4, (20, 3))
        assert inside(p).all()
        n = _unit(rng.normal(size=(20, 3)))
        t = surface.shift(m, [g], p, n)
        assert np.isfinite(t).all() and (t > 0).all()
        assert inside(p + (t - 1e-6)[:, None] * n).all()
        assert not inside(p + (t + 1e-6)[:, None] * n).any()


@pytest.fixture(scope="module")
def taxel_recording(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("surface") / "rec"
    argv = ["simulate", "-o", str(out), "--trajectories", "24", "--seed", "3", "--workers", "1"]
    assert main(argv) == 0
    return out


def test_the_forearms_skin_points_land_on_the_surface_that_touched(taxel_recording) -> None:
    """On the simulator's taxel skin, each forearm skin point's error from the exact contact point along
    the skin's normal varies from touch to touch (the convex hull stands 0-10 mm above the taxels);
    moved onto the surface, what is left is nearly constant (the contact's half depth)."""
    ideal = observe.from_recording(taxel_recording, "ideal")[0]
    plain, _ = observe.from_recording(taxel_recording, "skin")
    moved, counts = observe.from_recording(taxel_recording, "skin", surface=True)
    assert counts["skin_points_unmoved"] == 0
    assert np.array_equal(plain.line, moved.line)
    _, i_s, i_i = np.intersect1d(plain.line, ideal.line, return_indices=True)
    spread = {}
    for name, t in (("plain", plain), ("moved", moved)):
        along = []
        for arm in ("left", "right"):
            on = t.link[arm][i_s] == chain.FOREARM
            e = t.point[arm][i_s][on] - ideal.point[arm][i_i][on]
            along.append((e * t.normal[arm][i_s][on]).sum(1))
        along = np.concatenate(along)
        assert len(along) >= 5
        spread[name] = along.std()
    assert spread["moved"] < 0.5e-3 < spread["plain"]
    assert spread["moved"] < 0.3 * spread["plain"]


def _taxels_listed(recording, lines: np.ndarray) -> dict[str, np.ndarray]:
    """Per arm, the taxels that the skin dump's ``lines`` list on that arm's hand and forearm."""
    dump = yarp.read_skin_dump(recording / "skin_events")
    row = {int(n): i for i, n in enumerate(dump.line_numbers)}
    starts = np.concatenate([[0], np.cumsum(dump.n_contacts)])
    parts = {"left": (body.SkinPart.LEFT_HAND, body.SkinPart.LEFT_FOREARM),
             "right": (body.SkinPart.RIGHT_HAND, body.SkinPart.RIGHT_FOREARM)}  # fmt: skip
    out = {a: np.zeros(len(lines), int) for a in parts}
    for k, line in enumerate(lines):
        for c in range(starts[row[int(line)]], starts[row[int(line)] + 1]):
            ids = dump.taxels[dump.taxel_offsets[c] : dump.taxel_offsets[c + 1]]
            for a, mine in parts.items():
                if int(dump.contact_ids[c, 3]) in mine and list(ids) != [body.FAKE_TAXEL]:
                    out[a][k] += len(ids)
    return out


def test_touches_that_too_few_taxels_felt_are_dropped(taxel_recording) -> None:
    """With ``min_taxels``, a touch stays when each skin lists at least that many taxels on the line
    observed. The touches dropped are counted, are exactly those missing from the unfiltered ones, and
    were located worse: their points lie farther, across the skin, from the exact contact point."""
    every, c_all = observe.from_recording(taxel_recording, "skin", surface=True)
    kept, c_kept = observe.from_recording(
        taxel_recording, "skin", surface=True, min_taxels=observe.MIN_TAXELS
    )
    assert c_all["skipped_few_taxels"] == 0 and c_all["observations"] == c_all["touches"]
    assert c_kept["observations"] + c_kept["skipped_few_taxels"] == c_kept["touches"] == c_all["touches"]
    assert 0 < c_kept["skipped_few_taxels"] < c_kept["touches"] // 2
    assert np.isin(kept.line, every.line).all()
    dropped = np.setdiff1d(every.line, kept.line)
    assert len(dropped) == c_kept["skipped_few_taxels"]
    listed_kept, listed_dropped = (
        _taxels_listed(taxel_recording, kept.line),
        _taxels_listed(taxel_recording, dropped),
    )
    assert all((listed_kept[a] >= observe.MIN_TAXELS).all() for a in ("left", "right"))
    assert (np.minimum(listed_dropped["left"], listed_dropped["right"]) < observe.MIN_TAXELS).all()
    ideal = observe.from_recording(taxel_recording, "ideal")[0]
    _, i_s, i_i = np.intersect1d(every.line, ideal.line, return_indices=True)
    across = np.zeros(len(i_s))
    for arm in ("left", "right"):
        e = every.point[arm][i_s] - ideal.point[arm][i_i]
        n = every.normal[arm][i_s]
        across = np.maximum(across, np.linalg.norm(e - (e * n).sum(1)[:, None] * n, axis=1))
    gone = np.isin(every.line[i_s], dropped)
    assert np.median(across[gone]) > 1.5 * np.median(across[~gone])
    # the ideal measure has no taxels to count
    assert len(observe.from_recording(taxel_recording, "ideal", min_taxels=3)[0]) == len(ideal)
    with pytest.raises(CalibrateError, match="--min-taxels -1"):
        observe.from_recording(taxel_recording, "skin", min_taxels=-1)


def test_calibrate_moves_skin_points_by_default_with_the_skin_measure(tmp_path, taxel_recording) -> None:
    import json

    out = tmp_path / "cal"
    argv = ["calibrate", str(taxel_recording), "-o", str(out), "--measure", "skin", "--no-curve", "--prior"]
    assert main(argv) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["settings"]["skin_surface"] is True and doc["touches"]["skin_points_unmoved"] == 0
    assert doc["settings"]["min_taxels"] == observe.MIN_TAXELS and doc["touches"]["skipped_few_taxels"] > 0
    c_used = doc["touches"]["pool"]
    with pytest.raises(CalibrateError, match=r"touches asked for.*dropped, with fewer than 3 taxels"):
        calibrate(taxel_recording, tmp_path / "many", measure="skin", touches=c_used + 1, curve=False)
    with pytest.raises(CalibrateError, match=r"no self-touch left of \d+: \d+ dropped, with fewer than 99"):
        calibrate(taxel_recording, tmp_path / "none", measure="skin", min_taxels=99, curve=False)
    assert not (tmp_path / "many").exists() and not (tmp_path / "none").exists()
    assert main([*argv, "--overwrite", "--no-skin-surface", "--min-taxels", "0"]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["settings"]["skin_surface"] is False and "skin_points_unmoved" not in doc["touches"]
    assert doc["settings"]["min_taxels"] == 0 and doc["touches"]["skipped_few_taxels"] == 0

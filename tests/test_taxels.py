"""The skin taxel by taxel: the published geometry, its derived and modelled parts, the firing rule and
the skin events it makes."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from bodyschema import body, yarp
from bodyschema.sim import hand, record, skin, taxels
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import (
    ARM_PREFIX,
    ARMS,
    DEFAULT_MODEL,
    N_FINGERTIPS,
    PALM_FACE_Z,
    PALM_RIMS,
    REGION_OFFSET,
    _fixed_child_poses,
    _urdf_root,
    get_model,
    palm_sign,
    palm_tiles,
)


def _skin_frames(arm: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    root, _ = _urdf_root(DEFAULT_MODEL)
    prefix = f"{ARM_PREFIX[arm]}_forearm_skin_"
    poses = _fixed_child_poses(root, f"{ARM_PREFIX[arm]}_forearm")
    return {int(k[len(prefix) :]): v for k, v in poses.items() if k.startswith(prefix)}


def test_the_package_files_keep_their_provenance() -> None:
    prov = taxels.provenance()
    assert set(prov) == set(taxels.FILES.values())
    for name, p in prov.items():
        assert p["repository"] == "robotology/icub-main"
        assert p["path"] == f"app/skinGui/conf/positions/{name}"
        assert len(p["commit"]) == 40 and int(p["commit"], 16) >= 0


@pytest.mark.parametrize("arm", ARMS)
def test_the_published_modules_are_the_urdf_skin_frames(arm: str) -> None:
    rows = taxels.read_positions(taxels.data_file(arm, "forearm"), 384).rows
    published = {i // 12 for i in np.flatnonzero(np.any(rows != 0.0, axis=1))}
    assert published == set(_skin_frames(arm)) and len(published) == 24


@pytest.mark.parametrize("arm", ARMS)
def test_each_module_centre_taxel_sits_on_its_frame(arm: str, measure) -> None:
    fa = taxels.forearm_taxels(arm)
    frames = _skin_frames(arm)
    worst_mm, worst_deg = 0.0, 0.0
    for m, (origin, rot) in frames.items():
        i = int(np.flatnonzero(fa.ids == 12 * m + taxels.CENTRE_SLOT)[0])
        assert fa.source[i] == "measured"
        worst_mm = max(worst_mm, float(np.linalg.norm(fa.pos[i] - origin)) * 1e3)
        worst_deg = max(worst_deg, float(np.degrees(np.arccos(min(1.0, fa.normal[i] @ rot[:, 2])))))
        # the module's taxels are nearer its own frame than any other's
        mine = fa.pos[(fa.ids // 12) == m].mean(axis=0)
        nearest = min(frames, key=lambda k: float(np.linalg.norm(frames[k][0] - mine)))
        assert nearest == m
    assert worst_mm < 0.5 and worst_deg < 0.1
    measure(f"taxels/{arm} forearm: centre taxel to module frame, worst mm", worst_mm)


@pytest.mark.parametrize("arm", ARMS)
def test_the_derived_taxels_follow_the_module_template(arm: str, measure) -> None:
    fa = taxels.forearm_taxels(arm)
    src = np.array(fa.source)
    assert (src == "measured").sum() == 148 and (src == "derived").sum() == 92
    assert (src == "modelled").sum() == 20  # Table B.1's modules 21 and 26, which the v2 forearm lacks
    res = np.concatenate(
        [v for (a, _), v in taxels.placement_residuals().items() if a == arm]
    )  # the template against every measured taxel, 3-D
    assert np.median(res) < 0.001 and res.max() < 0.006
    measure(f"taxels/{arm} forearm: template on measured taxels, median mm", float(np.median(res)) * 1e3)
    # leave-one-out on the complete modules: fitted on three taxels, the other seven placed
    template = taxels.module_template()
    errs = []
    for md in taxels._forearm_modules(DEFAULT_MODEL, arm)[0]:
        if len(md.measured) == 10:
            few = taxels._Module(md.number, md.origin, md.rot, {s: md.measured[s] for s in (3, 0, 4)})
            proper, mirrored, e0, e1 = taxels._fit_chirality(few, template)
            fit = proper if e0 <= e1 else mirrored
            errs += [np.linalg.norm(fit.place(s) - p) for s, p in md.measured.items() if s not in (3, 0, 4)]
    assert len(errs) == 4 * 7 and np.median(errs) < 0.0015
    # every module's slots are distinct places, about one pitch apart
    assert 0.005 < fa.pitch < 0.008 and len(np.unique(np.round(fa.pos, 4), axis=0)) == len(fa)


@pytest.mark.parametrize("arm", ARMS)
def test_the_palm_taxels_lie_on_the_hand_mesh_and_on_the_palm_tiles(arm: str, measure) -> None:
    sm = get_model()
    sm.set_arms(body.HOME_DEG[:7], body.HOME_DEG[7:])
    palm = taxels.palm_taxels(arm)
    assert len(palm) == 48 and set(palm.source) == {"measured"}
    link = f"{ARM_PREFIX[arm]}_hand"
    bid = sm.body_id[link]
    mesh = [
        g for g in range(sm.model.ngeom) if sm.model.geom_bodyid[g] == bid and sm.model.geom_group[g] == 1
    ]
    groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    groups[1] = 1  # the visual meshes
    dist = []
    for p, n in zip(palm.pos, palm.normal, strict=True):
        best = np.inf
        for sign in (1.0, -1.0):  # along the normal, both ways
            gid = np.array([-1], dtype=np.int32)
            d = mujoco.mj_ray(
                sm.model, sm.data, sm.to_world(link, p), sm.rot(link) @ (sign * n), groups, 1, -1, gid
            )
            if d >= 0 and gid[0] in mesh:
                best = min(best, d)
        dist.append(best)
    dist_mm = np.array(dist) * 1e3
    assert np.median(dist_mm) < 1.0 and dist_mm.max() < 7.0
    measure(
        f"taxels/{arm} palm: distance to the hand mesh along the normal, median mm", float(np.median(dist_mm))
    )
    pos0, rot = sm.dh_frame[arm]
    local = (palm.pos - pos0) @ rot  # hand DH frame
    assert np.abs(local[:, 2] - palm_sign(arm) * PALM_FACE_Z).max() < 1e-4  # on the palm's collision face

    def inside(tile: tuple[float, float, float, float]) -> np.ndarray:
        x0, x1, y0, y1 = tile
        return (local[:, 0] >= x0) & (local[:, 0] <= x1) & (local[:, 1] >= y0) & (local[:, 1] <= y1)

    tiles, first = palm_tiles(arm), REGION_OFFSET[arm] + N_FINGERTIPS + 1
    for i, tile in enumerate(tiles):
        own = palm.regions == first + i
        assert own.sum() >= 8 and inside(tile)[own].all()  # a region's taxels lie in its own tile
        # the planner aims at the tile's centre: within one pitch of one of the region's taxels
        x0, x1, y0, y1 = tile
        gap = np.linalg.norm(local[own, :2] - [(x0 + x1) / 2, (y0 + y1) / 2], axis=1).min()
        assert gap < palm.pitch, (arm, i + 1, gap)
    for rim in PALM_RIMS:  # the skinless rims hold no taxel of a region
        assert not np.any(inside(rim) & (palm.regions > 0))


def test_the_fingertips_are_modelled_on_the_fingertip_pads() -> None:
    for arm in ARMS:
        tips = taxels.fingertip_taxels(arm, tuple(hand.DEFAULT_HAND_DEG))
        assert list(tips.ids) == list(range(60)) and set(tips.source) == {"modelled"}
        pos0, rot = get_model().dh_frame[arm]
        segs = {ph.finger: ph for ph in hand.phalanges(arm, hand.DEFAULT_HAND_DEG) if ph.tip}
        for f, finger in enumerate(hand.FINGER_ORDER):
            p = (tips.pos[12 * f : 12 * f + 12] - pos0) @ rot  # hand DH frame
            centre = segs[finger].p1
            r = np.linalg.norm(p - centre, axis=1)
            assert np.allclose(r, hand.FINGER_RADIUS)  # on the cap's sphere ...
            u = segs[finger].p1 - segs[finger].p0
            assert np.all((p - centre) @ u > 0)  # ... on its distal half
        assert 0.004 < tips.pitch < 0.006


def test_every_region_has_its_taxels() -> None:
    for r in body.REGIONS:
        if r.kind == "forearm":
            ids = set(taxels.forearm_taxels(r.arm).ids.tolist())
        else:
            ids = set(taxels.hand_taxels(r.arm, tuple(hand.DEFAULT_HAND_DEG)).ids.tolist())
        assert set(r.taxels) <= ids, r.name


def test_a_positions_file_is_checked(tmp_path: Path) -> None:
    good = tmp_path / "good.txt"
    good.write_text(
        "# repository: a/b\nname x\ntaxel2Repr ( 0 -1 )\n[calibration]\n0.1 0 0 0 0 1\n0 0 0 0 0 0\n"
    )
    pf = taxels.read_positions(good, 2)
    assert pf.repr == (0, -1) and pf.provenance == {"repository": "a/b"} and pf.rows.shape == (2, 6)
    with pytest.raises(SimError, match=r"good\.txt: 2 taxel rows, but the skin part has 384"):
        taxels.read_positions(good, 384)
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0 0 0 0 1\n0 0 zero 0 0 1\n")
    with pytest.raises(SimError, match=r"bad\.txt:2: expected 6 numbers"):
        taxels.read_positions(bad)
    bad.write_text("0 0 0 0 1\n")
    with pytest.raises(SimError, match=r"bad\.txt:1: expected 6 finite numbers"):
        taxels.read_positions(bad)
    with pytest.raises(SimError, match="cannot read"):
        taxels.read_positions(tmp_path / "missing.txt")


def _line_set(
    pos: np.ndarray, radius: float, part: body.SkinPart = body.SkinPart.LEFT_FOREARM
) -> taxels.TaxelSet:
    n = len(pos)
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    link = "l_forearm" if part == body.SkinPart.LEFT_FOREARM else "l_hand"
    return taxels.TaxelSet(
        "left", part, link, np.arange(n), pos, normal, ("measured",) * n, np.full(n, radius)
    )  # fmt: skip


def test_the_firing_rule_by_hand() -> None:
    # three taxels 6 mm apart on a line, radius 6 mm; a 1 mm press 1.5 mm from the first, 4.5 from the second
    tx = _line_set(np.array([[0.0, 0.0, 0.0], [0.006, 0.0, 0.0], [0.012, 0.0, 0.0]]), 0.006)
    press = 255.0 * (1.0 - np.exp(-0.001 / skin.D_PRESSURE))
    up = np.array([[0.0, 0.0, 1.0]])
    got = skin.taxel_responses(tx, np.array([[0.0015, 0.0, 0.005]]), up, np.array([0.001]))
    assert np.allclose(got, [[press * 0.75, press * 0.25, 0.0]])  # the height (5 mm) does not count
    # its CoP is the response-weighted mean taxel position: 0.75 * 0 + 0.25 * 6 = 1.5 mm, the contact
    w = got[0]
    assert np.isclose((w @ tx.pos / w.sum())[0], 0.0015)
    # facing away, or beyond the reach along the normal: nothing
    assert not skin.taxel_responses(tx, np.array([[0.0015, 0.0, 0.0]]), -up, np.array([0.001])).any()
    far = np.array([[0.0015, 0.0, skin.NORMAL_REACH_FOREARM + 0.001]])
    assert not skin.taxel_responses(tx, far, up, np.array([0.001])).any()
    # on a hand, whose collision surfaces carry the taxels, the reach is a press's depth: the 5 mm
    # above is a finger over the palm, not the palm
    hand = _line_set(tx.pos, 0.006, body.SkinPart.LEFT_HAND)
    assert skin.NORMAL_REACH_HAND < 0.005
    assert not skin.taxel_responses(hand, np.array([[0.0015, 0.0, 0.005]]), up, np.array([0.001])).any()
    near = np.array([[0.0015, 0.0, skin.NORMAL_REACH_HAND - 0.001]])
    assert np.allclose(skin.taxel_responses(hand, near, up, np.array([0.001])), got)


def test_active_taxels_cluster_by_their_reach() -> None:
    pos = np.array([[0.0, 0, 0], [0.005, 0, 0], [0.010, 0, 0], [0.050, 0, 0], [0.054, 0, 0]])
    groups = skin._components(pos, np.full(5, 0.003))
    assert [g.tolist() for g in groups] == [[0, 1, 2], [3, 4]]
    assert [g.tolist() for g in skin._components(pos[:2], np.full(2, 0.003))] == [[0, 1]]


def test_the_skin_setting_is_checked() -> None:
    assert skin.default_skin("urdf") == "taxel" and skin.default_skin("icub_sim") == "region"
    with pytest.raises(SimError, match="needs the URDF hands"):
        skin.check_skin("taxel", "icub_sim")
    with pytest.raises(SimError, match="unknown"):
        skin.check_skin("pixels", "urdf")


def test_a_taxel_recording_reports_taxels_as_the_skin_does(taxel_run: Path) -> None:
    manifest = json.loads((taxel_run / "manifest.json").read_text())
    assert manifest["skin"] == "taxel"
    ev = yarp.read_skin_dump(taxel_run / "skin_events")
    truth = yarp.read_skin_dump(taxel_run / record.TRUTH_FOLDER)
    assert np.array_equal(ev.seq, truth.seq) and np.array_equal(ev.tx, truth.tx)  # line for line
    assert len(ev.contact_ids) > 50
    geometry = {
        int(p): {int(i): k for k, i in enumerate(s.ids)}
        for p, s in (
            (body.SkinPart.LEFT_FOREARM, taxels.forearm_taxels("left")),
            (body.SkinPart.RIGHT_FOREARM, taxels.forearm_taxels("right")),
        )
    }
    checked = 0
    for c in range(len(ev.contact_ids)):
        ids = ev.taxels[ev.taxel_offsets[c] : ev.taxel_offsets[c + 1]]
        part = int(ev.contact_ids[c, 3])
        assert body.FAKE_TAXEL not in ids
        if part in geometry:  # the forearm taxels do not move: the centre is their mean position
            tx = taxels.forearm_taxels("left" if part == body.SkinPart.LEFT_FOREARM else "right")
            rows = [geometry[part][int(i)] for i in ids]
            assert np.allclose(ev.contact_vectors[c, 3], tx.pos[rows].mean(axis=0), atol=1e-9)
            checked += 1
    assert checked > 10
    # the touched regions follow from the taxels
    touched = set().union(*(set(t["touched_regions"]) for t in manifest["trajectories"]))
    assert touched and touched <= set(range(1, 43))


def test_the_taxel_table_is_the_geometry() -> None:
    for arm, hand_part, fore_part in (("left", 1, 2), ("right", 4, 5)):
        fore = sorted(taxels.forearm_taxels(arm).ids.tolist())
        assert body.TAXELS[body.TAXELS[:, 0] == fore_part, 1].tolist() == fore
        ids = sorted(taxels.hand_taxels(arm, tuple(hand.DEFAULT_HAND_DEG)).ids.tolist())
        assert body.TAXELS[body.TAXELS[:, 0] == hand_part, 1].tolist() == ids
    assert sorted({int(i) // 12 for i in taxels.forearm_taxels("left").ids}) == list(body.FOREARM_MODULES)
    assert body.N_TAXELS == 736 and (body.TAXEL_REGIONS > 0).sum() == sum(len(r.taxels) for r in body.REGIONS)


def test_prepare_keeps_the_taxels_and_the_regions_follow_from_them(taxel_run: Path, tmp_path: Path) -> None:
    from bodyschema import dataset

    meta = dataset.prepare(taxel_run, tmp_path / "d.parquet", progress=False, taxels=True)
    df = dataset.load(tmp_path / "d.parquet")
    m = dataset.taxel_matrix(df)
    assert m.shape == (len(df), body.N_TAXELS) and m.sum() > 0
    regions = np.zeros((len(df), body.N_REGIONS), dtype=np.uint8)
    for j in np.flatnonzero(body.TAXEL_REGIONS):
        regions[:, body.TAXEL_REGIONS[j] - 1] |= m[:, j]
    assert np.array_equal(regions, df[list(body.REGION_COLUMNS)].to_numpy())
    bits = meta["taxel_bits"]
    assert bits["bytes_per_record"] == 92 and bits["taxels_touched"] == int(m.any(axis=0).sum())
    assert meta["skin"] == "taxel"
    plain = dataset.load(
        dataset.prepare(taxel_run, tmp_path / "p.parquet", progress=False) and tmp_path / "p.parquet"
    )
    with pytest.raises(dataset.DatasetError, match="prepare it with --taxels"):
        dataset.taxel_matrix(plain)


def test_a_taxel_the_skin_does_not_have_is_refused(taxel_run: Path, tmp_path: Path) -> None:
    from bodyschema import dataset

    bad = tmp_path / "bad"
    shutil.copytree(taxel_run, bad)
    log = bad / "skin_events" / "data.log"
    lines = log.read_text().splitlines(keepends=True)
    # a forearm contact's taxel list: after its ids and its five vectors
    forearm = re.compile(r"(\(\(\d+ \d+ \d+ ([25])\)(?: \([^()]*\)){5} \()")
    k = next(i for i, ln in enumerate(lines) if forearm.search(ln))
    side = forearm.search(lines[k]).group(2)  # type: ignore[union-attr]
    lines[k] = forearm.sub(r"\g<1>6 ", lines[k], count=1)  # module 0's thermal pad slot: no taxel
    log.write_text("".join(lines))
    with pytest.raises(dataset.DatasetError, match=rf"data\.log, line {k + 1}: taxel id 6 of skin part"):
        dataset.prepare(bad, tmp_path / "d.parquet", progress=False, taxels=True)
    meta = dataset.prepare(bad, tmp_path / "d.parquet", progress=False, taxels=True, skip_bad=True)
    assert meta["bad_lines"]["skin_unknown_taxels"] == 1
    dataset.prepare(bad, tmp_path / "r.parquet", progress=False)  # region-level: the id is no region's
    counts = dataset.inspect_path(bad / "skin_events", progress=False)
    assert counts["unknown_taxel_ids"] == {f"{side}:6": 1} and counts["taxels_listed"] > 10


def test_the_real_recording_keeps_working_with_taxels(real_recording: Path, tmp_path: Path) -> None:
    from bodyschema import dataset

    meta = dataset.prepare(real_recording, tmp_path / "d.parquet", progress=False, taxels=True)
    plain = dataset.prepare(real_recording, tmp_path / "p.parquet", progress=False)
    a, b = dataset.load(tmp_path / "d.parquet"), dataset.load(tmp_path / "p.parquet")
    assert a.drop(columns=[dataset.TAXEL_COLUMN]).equals(b) and meta["records"] == plain["records"]
    assert meta["taxel_bits"]["taxels_touched"] > 20  # iCub_SIM lit whole regions


def test_the_exact_contacts_are_the_region_skins_force_weighted() -> None:
    sm = get_model()
    rec = record.run_trajectory(0, 4, 12, skin_mode="taxel")
    t = np.linspace(rec.plan.touch_start, rec.plan.touch_end, 5)
    for arm in ARMS:
        sm.set_hand(arm, rec.plan.hand_deg[arm])
    checked = 0
    for a, b in zip(rec.plan.joints("left", t), rec.plan.joints("right", t), strict=True):
        sm.set_arms(a, b)
        sm.collide()
        _, exact = skin.feel_taxels(sm)
        regions = skin.skin_contacts(sm)
        for e in exact:
            mine = [c for c in regions if c.arm == e.arm and c.skin_part == e.skin_part]
            w = np.array([np.linalg.norm(c.force) for c in mine])
            assert np.allclose(e.cop, w @ np.array([c.cop for c in mine]) / w.sum(), atol=1e-12)
            assert np.isclose(np.linalg.norm(e.force), w.sum())
            checked += 1
    assert checked >= 5


def test_the_oracle_feels_with_the_datasets_skin() -> None:
    from bodyschema import sim
    from bodyschema.evaluate.predictors import Oracle

    rec = record.run_trajectory(1, 4, 30, skin_mode="taxel")
    hold = np.flatnonzero((rec.skin_t >= rec.plan.touch_start) & (rec.skin_t <= rec.plan.touch_end))[::10]
    ql, qr = rec.plan.joints("left", rec.skin_t[hold]), rec.plan.joints("right", rec.skin_t[hold])
    q = np.hstack([ql, qr])
    got = sim.touch_matrix(q, touching=rec.plan.touching_arm, skin="taxel")
    for row, i in zip(got, hold, strict=True):  # the taxel oracle is what the taxel skin recorded
        assert set((np.flatnonzero(row) + 1).tolist()) == skin.touched(rec.skin[i])
    assert got.any()
    oracle = Oracle("urdf", skin="taxel")
    assert "taxel skin" in oracle.notes
    with pytest.raises(SimError, match="needs the URDF hands"):
        sim.touch_matrix(q[:1], hands="icub_sim", skin="taxel")

"""Self-calibration from self-touch: the parameterised chains, the fit, its observability and outputs."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bodyschema import body
from bodyschema.calibrate import chain, observe, score, urdf
from bodyschema.calibrate import fit as fitting
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.calibrate.run import calibrate
from bodyschema.cli import main
from bodyschema.errors import BodyschemaError
from bodyschema.sim.body_error import parse_spec
from bodyschema.sim.model import DEFAULT_MODEL, get_model

CHAINS = chain.nominal(DEFAULT_MODEL)
LIMITS = {"left": (body.JOINT_LO[:7], body.JOINT_HI[:7]), "right": (body.JOINT_LO[7:], body.JOINT_HI[7:])}


def _truth(seed: int = 5) -> tuple[dict, np.ndarray]:
    sm = get_model(DEFAULT_MODEL, true_body=parse_spec("default", seed))
    return sm.body_truth, chain.truth_vector(CHAINS, sm.body_truth)


def test_truth_vector_reproduces_the_perturbed_mujoco_model() -> None:
    err = parse_spec("default", 5)
    sm = get_model(DEFAULT_MODEL, true_body=err)
    x = chain.truth_vector(CHAINS, sm.body_truth)
    rng = np.random.default_rng(0)
    chest = sm.body_id["chest"]
    for _ in range(10):
        q = {a: rng.uniform(*LIMITS[a]) for a in ("left", "right")}
        sm.set_arms(q["left"], q["right"])
        p = rng.normal(size=3) * 0.03
        for arm, pre in (("left", "l"), ("right", "r")):
            for link, name in ((chain.FOREARM, "forearm"), (chain.HAND, "hand")):
                w = sm.data.xmat[chest].reshape(3, 3).T @ (
                    sm.to_world(f"{pre}_{name}", p) - sm.data.xpos[chest]
                )
                got, _ = CHAINS.points(x, arm, q[arm][None], np.array([link]), p[None])
                assert np.abs(got[0] - w * 1000.0).max() < 1e-9
    nominal, _ = CHAINS.points(
        np.zeros(CHAINS.size), "left", q["left"][None], np.array([chain.HAND]), p[None]
    )
    assert np.abs(nominal - got).max() > 1.0  # the perturbation moves the hand by millimetres


def test_analytic_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(1)
    n = 25
    x = rng.normal(size=CHAINS.size) * 10.0  # away from nominal, where J_l matters
    for arm in ("left", "right"):
        q = rng.uniform(*LIMITS[arm], (n, 7))
        link = rng.choice([chain.FOREARM, chain.HAND], n)
        p = rng.normal(size=(n, 3)) * 0.03
        normal = rng.normal(size=(n, 3))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        _, jac = CHAINS.points(x, arm, q, link, p, jacobian=True, normal=normal)
        fd = np.zeros_like(jac)
        for i in range(CHAINS.size):
            d = np.zeros(CHAINS.size)
            d[i] = 1e-5
            fd[:, :, i] = (
                CHAINS.points(x + d, arm, q, link, p, normal=normal)[0]
                - CHAINS.points(x - d, arm, q, link, p, normal=normal)[0]
            ) / 2e-5
        assert np.abs(jac - fd).max() < 1e-6
        assert np.abs(jac[:, :, CHAINS.is_depth]).max() > 0.5  # the depths move the points, mm per mm


def _synthetic_touches(x_true: np.ndarray, n: int, seed: int) -> observe.Touches:
    return fitting.closing_touches(CHAINS, x_true, n, seed)


def test_a_known_perturbation_is_recovered_from_noise_free_touches() -> None:
    _, x_true = _truth(7)
    t = _synthetic_touches(x_true, 150, 0)
    mask = CHAINS.select("dh", "both")
    f = fitting.fit(CHAINS, t, mask, point_mm=0.0, restarts=1)
    assert f.rms_after < 1e-6
    held = _synthetic_touches(x_true, 100, 1)
    tip = score.fingertip(held)
    assert score.touch_region(CHAINS, f.x, x_true, held, tip)["rms_mm"] < 1e-5
    assert score.touch_region(CHAINS, np.zeros(CHAINS.size), x_true, held, tip)["rms_mm"] > 1.0
    # a body with offset errors alone, fitted with offsets: every parameter is observable and exact
    sm = get_model(DEFAULT_MODEL, true_body=parse_spec("offsets", 7))
    x_off = chain.truth_vector(CHAINS, sm.body_truth)
    g = fitting.fit(CHAINS, _synthetic_touches(x_off, 60, 2), CHAINS.select("offsets", "both"), point_mm=0.0)
    assert g.observability.named == []
    assert fitting.group_error(CHAINS, g.x, g.mask, x_off)["offsets"] < 1e-6
    assert np.abs(g.x - x_off).max() < 1e-5


def test_the_error_bound_is_what_noisy_fits_leave() -> None:
    """The first-order error bound (fit.error_covariance, score.touch_region_bound) against repeated fits
    of the same touches under fresh noise (1 mm per point axis, 0.05 deg per joint): without the prior
    on one body, and with it over bodies drawn with the build tolerance's spread."""
    _, x_true = _truth(3)
    draws = 30
    for params, n, prior in (("offsets", 40, False), ("dh", 60, False), ("dh", 40, True)):
        mask = CHAINS.select(params, "both")
        t = _synthetic_touches(np.zeros(CHAINS.size), n, 11)
        held = _synthetic_touches(np.zeros(CHAINS.size), 150, 12)
        tip = score.fingertip(held)
        cov = fitting.error_covariance(CHAINS, t, mask, prior=prior, point_mm=1.0, joint_deg=0.05)
        bound = score.touch_region_bound(CHAINS, cov, mask, held, tip)
        rng = np.random.default_rng(0)
        sizes = fitting._sizes(CHAINS, mask)
        ws_bound = score.workspace_bound(CHAINS, cov, mask, tip, n=300)
        tr, groups, ws = [], [], []
        for _ in range(draws):
            x = np.where(mask, x_true, 0.0)  # a body the whitelist can express
            if prior:  # a body drawn as the prior assumes: uniform within the build tolerance
                x[mask] = rng.uniform(-1.0, 1.0, len(sizes)) * sizes
            noisy = observe.with_noise(_synthetic_touches(x, n, 11), rng, 1.0, 0.05)
            f = fitting.fit(CHAINS, noisy, mask, prior=prior, point_mm=1.0, restarts=1)
            tr.append(score.touch_region(CHAINS, f.x, x, held, tip)["rms_mm"] ** 2)
            groups.append(fitting.group_error(CHAINS, f.x, mask, x)["offsets"] ** 2)
            w = score.workspace(CHAINS, f.x, x, tip, n=300)
            ws.append([w[k]["rms_mm"] ** 2 for k in ("forearm", "hand")])
        measured = np.sqrt(np.mean(tr))
        assert 0.8 < measured / bound < 1.25, (params, prior, measured, bound)
        # the same on the workspace's random postures, in both frames
        for k, ms in zip(("forearm", "hand"), np.mean(ws, axis=0), strict=True):
            assert 0.8 < np.sqrt(ms) / ws_bound[k] < 1.25, (params, prior, k, np.sqrt(ms), ws_bound[k])
        if params == "offsets":  # every offset is observable: the bound is the parameters' too
            rms = np.sqrt(np.mean(groups))
            assert 0.8 < rms / fitting.group_bound(CHAINS, cov, mask)["offsets"] < 1.25
    # the noise's size scales the bound, and the encoders' noise adds to it
    t = _synthetic_touches(np.zeros(CHAINS.size), 60, 11)
    mask = CHAINS.select("dh", "both")
    at = {
        (p, q): score.touch_region_bound(
            CHAINS, fitting.error_covariance(CHAINS, t, mask, point_mm=p, joint_deg=q), mask, held, tip
        )
        for p, q in ((1.0, 0.0), (2.0, 0.0), (1.0, 0.05))
    }
    assert at[2.0, 0.0] == pytest.approx(2.0 * at[1.0, 0.0])
    assert at[1.0, 0.05] > at[1.0, 0.0]
    # and more touches lower it: half of them leave more
    half = fitting.error_covariance(CHAINS, t.subset(np.arange(30)), mask, point_mm=1.0)
    assert score.touch_region_bound(CHAINS, half, mask, held, tip) > 1.2 * at[1.0, 0.0]


def test_the_workspace_bound_splits_into_directions() -> None:
    """score.workspace_directions: its directions, all of them, make the workspace bound squared and the
    touch-region bound squared exactly (they split the covariance); largest first; and touches at one
    wrist posture leave the wrist directions to the workspace."""
    mask = CHAINS.select("dh", "both")
    t = _synthetic_touches(np.zeros(CHAINS.size), 80, 11)
    held = _synthetic_touches(np.zeros(CHAINS.size), 150, 12)
    tip = score.fingertip(held)
    cov = fitting.error_covariance(CHAINS, t, mask, point_mm=1.0, joint_deg=0.05)
    for frame in ("forearm", "hand"):
        dirs = score.workspace_directions(CHAINS, cov, mask, held, tip, frame, k=int(mask.sum()), n=300)
        ws = [d["workspace_rms_mm"] for d in dirs]
        assert ws == sorted(ws, reverse=True)
        assert np.sqrt(np.sum(np.square(ws))) == pytest.approx(
            score.workspace_bound(CHAINS, cov, mask, tip, n=300)[frame]
        )
        assert np.sqrt(sum(d["touch_region_rms_mm"] ** 2 for d in dirs)) == pytest.approx(
            score.touch_region_bound(CHAINS, cov, mask, held, tip)
        )
        assert sum(d["share"] for d in dirs) == pytest.approx(1.0)
    # touches whose wrists turn through 5 % of their range (error_covariance closes them): the hand
    # frame's worst direction is a wrist's, far larger in the workspace than on those touches
    still = t.subset(np.arange(len(t)))
    for a in ("left", "right"):
        still.q[a][:, 4:] *= 0.05
    cov_still = fitting.error_covariance(CHAINS, still, mask, point_mm=1.0)
    top = score.workspace_directions(CHAINS, cov_still, mask, still, tip, "hand", k=1, n=300)[0]
    assert any(name.split(".")[1] in ("forearm", "wrist_1", "hand") for name, _ in top["components"][:1])
    assert top["workspace_rms_mm"] > 5 * top["touch_region_rms_mm"]
    # unseen_covariance: the unobservable directions' own error. Where they are only the structural ones and
    # the rigid motions of both arms (touches at random postures), no relative error moves; where the
    # wrists never turn, their directions are unseen and the workspace bound grows by their tolerance
    cov_all = cov + fitting.unseen_covariance(CHAINS, mask, fitting.observability(CHAINS, t, mask).V)
    assert score.workspace_bound(CHAINS, cov_all, mask, tip, n=300) == pytest.approx(
        score.workspace_bound(CHAINS, cov, mask, tip, n=300)
    )
    fixed = t.subset(np.arange(len(t)))
    for a in ("left", "right"):
        fixed.q[a][:, 4:] = 0.0
    seen = fitting.error_covariance(CHAINS, fixed, mask, point_mm=1.0)
    every = seen + fitting.unseen_covariance(CHAINS, mask, fitting.observability(CHAINS, fixed, mask).V)
    assert fitting.observability(CHAINS, fixed, mask).rank < fitting.observability(CHAINS, t, mask).rank
    wb_seen, wb_every = (score.workspace_bound(CHAINS, c, mask, tip, n=300)["hand"] for c in (seen, every))
    assert wb_every > 2 * wb_seen


def _skin_reported(
    x_true: np.ndarray, t: observe.Touches, depth_mm: dict[int, float], seed: int
) -> observe.Touches:
    """Touches ``t`` as a skin ``depth_mm`` (per link) beneath the surface reports them: at each contact
    a random world normal, outward on the left and inward on the right, each point moved that deep."""
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(len(t), 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    point, normal = {}, {}
    for arm, sign in (("left", 1.0), ("right", -1.0)):
        normal[arm] = np.zeros((len(t), 3))
        for k in (chain.FOREARM, chain.HAND):
            on = t.link[arm] == k
            _, rot = CHAINS.frame(x_true, arm, t.q[arm][on], k)
            normal[arm][on] = np.einsum("nji,nj->ni", rot, sign * w[on])
        h = np.where(t.link[arm] == chain.FOREARM, depth_mm[chain.FOREARM], depth_mm[chain.HAND]) / 1000.0
        point[arm] = t.point[arm] - h[:, None] * normal[arm]
    return replace(t, point=point, normal=normal, measure="skin")


def test_the_skins_depths_are_recovered_with_the_body() -> None:
    _, x_true = _truth(4)
    depth = {chain.FOREARM: 2.5, chain.HAND: -0.8}
    t = _skin_reported(x_true, _synthetic_touches(x_true, 200, 5), depth, 6)
    held = _synthetic_touches(x_true, 100, 1)
    tip = score.fingertip(held)
    with_depth = fitting.fit(CHAINS, t, CHAINS.select("dh", "both", depth=True), point_mm=0.0, restarts=1)
    assert with_depth.rms_after < 1e-6
    assert with_depth.x[CHAINS.depth_index(chain.FOREARM)] == pytest.approx(2.5, abs=1e-5)
    assert with_depth.x[CHAINS.depth_index(chain.HAND)] == pytest.approx(-0.8, abs=1e-5)
    assert score.touch_region(CHAINS, with_depth.x, x_true, held, tip)["rms_mm"] < 1e-4
    assert not any("depth" in c for d in with_depth.observability.named for c, _ in d["components"])
    # held at zero, the depths bias the body
    without = fitting.fit(CHAINS, t, CHAINS.select("dh", "both"), point_mm=0.0, restarts=1)
    assert score.touch_region(CHAINS, without.x, x_true, held, tip)["rms_mm"] > 0.3
    # closed on a body with depths, the touches close exactly
    closed = fitting.closed(CHAINS, with_depth.x, t)
    assert np.abs(fitting.residuals(CHAINS, with_depth.x, closed)[0]).max() < 1e-9
    # ideal points carry no normals: the depths move nothing and are unobservable, never structural
    obs = fitting.observability(CHAINS, replace(t, normal=None), CHAINS.select("dh", "both", depth=True))
    kinds = {d["kind"] for d in obs.named if any("depth" in c for c, _ in d["components"])}
    assert kinds == {"unseen by these touches"}


def test_unobservable_directions_on_constructed_cases() -> None:
    _, x_true = _truth(7)
    t = _synthetic_touches(x_true, 120, 2)
    both = CHAINS.select("dh", "both")
    obs = fitting.observability(CHAINS, t, both)
    structural = fitting.structural_null(CHAINS, both)
    kinds = [d["kind"] for d in obs.named]
    # the parameter set's own redundancy: 5 per arm (a turn of a link about its parent's axis, ...)
    assert structural.shape[1] == 10 == kinds.count("structural")
    # a common shift or turn of both arms relative to the chest moves no residual of a relative measurement
    assert kinds.count("rigid motion of both arms") == 6
    assert obs.rank == int(both.sum()) - len(kinds)
    shift = fitting.rigid_motions(CHAINS, both)
    _, jac = fitting.residuals(
        CHAINS, np.zeros(CHAINS.size), fitting.closed(CHAINS, np.zeros(CHAINS.size), t), True
    )
    assert np.abs(jac.reshape(-1, CHAINS.size)[:, both] @ shift).max() < 1e-9
    # with the right arm known, the left arm's place is seen: no rigid motion is unobservable
    left = CHAINS.select("dh", "left")
    kinds_left = [d["kind"] for d in fitting.observability(CHAINS, t, left).named]
    assert "rigid motion of both arms" not in kinds_left and kinds_left.count("structural") == 5
    # offsets alone are all observable
    assert fitting.observability(CHAINS, t, CHAINS.select("offsets", "both")).named == []


def test_informative_selection_raises_the_observability() -> None:
    _, x_true = _truth(3)
    t = _synthetic_touches(x_true, 300, 3)
    mask = CHAINS.select("dh", "both")
    inf = fitting.select(CHAINS, t, 40, "informative", mask)
    rnd = fitting.select(CHAINS, t, 40, "random", mask, seed=0)
    assert len(set(inf.tolist())) == 40
    o_inf = fitting.observability(CHAINS, t.subset(inf), mask)
    o_rnd = fitting.observability(CHAINS, t.subset(rnd), mask)
    assert o_inf.rank == o_rnd.rank and o_inf.o1 > o_rnd.o1


def test_the_calibrated_urdf_loads_and_places_the_true_fingertips(tmp_path: Path) -> None:
    _, x_true = _truth(11)
    path = urdf.write(CHAINS, x_true, tmp_path / "calibrated.urdf")
    cal = chain.Chains(chain._links_of(get_model(str(path))), str(path))  # MuJoCo compiles it
    rng = np.random.default_rng(4)
    for arm in ("left", "right"):
        q = rng.uniform(*LIMITS[arm], (50, 7))
        p = rng.normal(size=(50, 3)) * 0.03
        for link in (chain.FOREARM, chain.HAND):
            k = np.full(50, link)
            want, _ = CHAINS.points(x_true, arm, q, k, p)
            got, _ = cal.points(np.zeros(cal.size), arm, q, k, p)
            assert np.abs(got - want).max() < 1e-6


def test_bad_input_is_refused(tmp_path: Path, sim_recording: Path) -> None:
    with pytest.raises(CalibrateError, match=r"no joints_leftArm/data\.log"):
        calibrate(tmp_path / "nothing", tmp_path / "cal")
    quiet = tmp_path / "quiet"
    shutil.copytree(sim_recording, quiet)
    for folder in ("skin_events", "skin_truth"):  # the taxel skin's events and their exact points
        log = quiet / folder / "data.log"
        log.write_text("".join(ln for ln in log.read_text().splitlines(keepends=True) if "((" not in ln))
    with pytest.raises(CalibrateError, match="no self-touch"):
        calibrate(quiet, tmp_path / "cal")
    with pytest.raises(CalibrateError, match="need at least 25 touches"):
        calibrate(sim_recording, tmp_path / "cal", touches=3)
    with pytest.raises(CalibrateError, match="--params"):
        CHAINS.select("everything", "both")
    robot = tmp_path / "box.urdf"
    robot.write_text('<robot name="box"><link name="base"/></robot>')
    with pytest.raises(BodyschemaError, match=r"box\.urdf"):
        calibrate(sim_recording, tmp_path / "cal", urdf=robot)
    assert not (tmp_path / "cal").exists()  # nothing written by a refused run


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated recording of a perturbed body."""
    out = tmp_path_factory.mktemp("cal") / "rec"
    argv = [
        "simulate",
        "-o",
        str(out),
        "--trajectories",
        "16",
        "--seed",
        "4",
        "--body-error",
        "offsets",
        "--body-seed",
        "2",
        "--workers",
        "1",
    ]
    assert main(argv) == 0
    return out


def test_cli_calibrates_offsets_and_writes_its_outputs(tmp_path: Path, sim_recording: Path) -> None:
    out = tmp_path / "cal"
    argv = ["calibrate", str(sim_recording), "-o", str(out), "--params", "offsets", "--holdout", "0.25"]
    assert main(argv) == 0
    doc = json.loads((out / "calibration.json").read_text())
    for f in doc["files"]:
        assert (out / f).stat().st_size > 0
    ho = doc["held_out_contact_distance"]
    assert ho["after"]["rms_mm"] < 0.5 * ho["before"]["rms_mm"]
    truth = doc["against_truth"]
    assert truth["after"]["parameter_error"]["offsets"] < truth["before"]["parameter_error"]["offsets"]
    # the noise's bound, without the truth: below the error before, and on the curve beside its fits
    bound = doc["bound"]
    assert 0.0 < bound["touch_region_rms_mm"] < truth["before"]["touch_region"]["rms_mm"]
    assert set(bound["parameter_rms"]) == {"offsets"}
    assert all(r["touch_region_bound_mm"] > 0 for r in doc["calibration_curve"])
    # and in the workspace, split into the directions it lies in, named by the offsets
    for frame in ("forearm", "hand"):
        assert bound["workspace_rms_mm"][frame] > 0
        dirs = bound["workspace_directions"][frame]
        assert len(dirs) == 3 and 0 < sum(d["share"] for d in dirs) <= 1 + 1e-9
        assert all(name.endswith(".offset") for d in dirs for name, _ in d["components"])
    assert "see barely or not at all" in " ".join((out / "report.html").read_text().split())
    assert main(argv) == 2  # an existing output without --overwrite
    assert main([*argv, "--overwrite"]) == 0


def test_skin_touches_carry_the_skins_normals_and_calibrate_fits_its_depths(
    tmp_path: Path, sim_recording: Path
) -> None:
    assert observe.from_recording(sim_recording, "ideal")[0].normal is None
    skin = observe.from_recording(sim_recording, "skin")[0]
    x_true = chain.truth_vector(
        CHAINS, json.loads((sim_recording / "manifest.json").read_text())["true_body"]
    )
    world = {}
    for arm in ("left", "right"):
        assert np.allclose(np.linalg.norm(skin.normal[arm], axis=1), 1.0)
        world[arm] = np.zeros((len(skin), 3))
        for k in (chain.FOREARM, chain.HAND):
            on = skin.link[arm] == k
            _, rot = CHAINS.frame(x_true, arm, skin.q[arm][on], k)
            world[arm][on] = np.einsum("nij,nj->ni", rot, skin.normal[arm][on])
    # the two skins of a touch face each other
    assert np.median(-(world["left"] * world["right"]).sum(1)) > 0.9
    out = tmp_path / "skin"
    argv = ["calibrate", str(sim_recording), "-o", str(out), "--measure", "skin", "--no-curve", "--prior"]
    assert main(argv) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["settings"]["skin_depth"] is True
    depths = [p for p in doc["parameters"] if p["name"].endswith(".depth")]
    assert len(depths) == 2 and all(p["free"] and "true" not in p for p in depths)
    assert doc["skin_depths"] == depths
    assert main([*argv, "--overwrite", "--no-skin-depth"]) == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert not any(p["free"] for p in doc["parameters"] if p["name"].endswith(".depth"))
    assert doc["skin_depths"] == []


def test_touches_of_the_real_recording(real_recording: Path) -> None:
    t, counts = observe.from_recording(real_recording)
    assert counts["touches"] == 3 == len(t)  # three hand-hand self-touches in 28 s
    assert set(t.link["left"]) == {chain.HAND} == set(t.link["right"])
    every, _ = observe.from_recording(real_recording, every_line=True)
    assert len(every) == counts["closing_lines"] and list(np.unique(every.episode)) == [0, 1, 2]
    # iCub_SIM's CoPs are in the DH frames: read as such, the hands' points come within centimetres
    dh, _ = observe.from_recording(real_recording, frames="dh")
    gap_link = np.linalg.norm(fitting.residuals(CHAINS, np.zeros(CHAINS.size), t)[0], axis=1)
    gap_dh = np.linalg.norm(fitting.residuals(CHAINS, np.zeros(CHAINS.size), dh)[0], axis=1)
    assert gap_dh.max() < 50.0 < gap_link.min()
    # iCub_SIM lists a whole region's taxels: every skin line has enough to locate its contact
    skin, c_skin = observe.from_recording(real_recording, "skin", every_line=True, frames="dh", min_taxels=3)
    assert c_skin["skipped_few_taxels"] == 0 and len(skin) == c_skin["closing_lines"] > 0


def test_calibrating_the_real_recording_closes_its_later_touches(
    real_recording: Path, tmp_path: Path
) -> None:
    doc = calibrate(
        real_recording,
        tmp_path / "cal",
        params="offsets",
        prior=True,
        every_line=True,
        fit_episodes=1,
        point_mm=0.0,
        joint_deg=0.0,
        curve=False,
    )
    assert doc["settings"]["frames"] == "dh"  # no simulator manifest: the robot's convention
    ho = doc["held_out_contact_distance"]
    assert ho["after"]["rms_mm"] < 0.5 * ho["before"]["rms_mm"]
    assert "against_truth" not in doc


def test_oracles_on_a_recordings_true_body_and_on_a_calibrated_urdf(
    sim_recording: Path, tmp_path: Path
) -> None:
    from bodyschema import sim
    from bodyschema.evaluate.predictors import oracle_of

    true = oracle_of("true_body", sim_recording, "urdf")
    assert true.name == "true_body" and true.true_body is not None and true.true_body.offsets == 2.0
    manifest = json.loads((sim_recording / "manifest.json").read_text())
    x_true = chain.truth_vector(CHAINS, manifest["true_body"])
    cal = oracle_of("calibrated", urdf.write(CHAINS, x_true, tmp_path / "calibrated.urdf"), "urdf")
    assert cal.true_body is None and cal.model.endswith("calibrated.urdf")
    # the true body's touches are the calibrated URDF's when the calibration is the truth
    t, _ = observe.from_recording(sim_recording)
    q = np.hstack([t.q["left"], t.q["right"]])
    on_true = sim.touch_matrix(q, true_body=true.true_body)
    assert on_true.any()
    assert np.array_equal(sim.touch_matrix(q, model=cal.model), on_true)
    with pytest.raises(Exception, match="manifest"):
        oracle_of("x", tmp_path, "urdf")

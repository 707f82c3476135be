"""evaluate() end to end: a small dataset, a briefly trained model, every artefact and every metric.

Two datasets: one written here in the dataset stage's Parquet format from a documented kinematic rule
(several trajectories, so that touch onsets exist), and one prepared from the genuine iCub_SIM
recording (skipped when it is absent).
"""

from __future__ import annotations

import base64
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from bodyschema import body, dataset, model
from bodyschema.evaluate import FIGURES, EvaluateError, evaluate, load_metrics
from bodyschema.evaluate.figures_run import untrained_network
from bodyschema.model import recipe_config

REQUIRED = (
    "test_mse",
    "joint_rmse_deg",
    "touch_auroc_macro",
    "touch_f1_macro",
    "anticipation_ms_median",
    "predictors",
    "best",
    "onsets",
)
BASELINES = {"no_change", "knn", "sklearn_mlp", "oracle"}


def synthetic_dataset(path: Path, *, trajectories: int = 12, records: int = 40, seed: int = 0) -> Path:
    """Write a dataset of ``trajectories`` reach-and-touch trajectories, 0.1 s per record.

    Rule: each trajectory moves from home (body.HOME_DEG) to a random target posture inside the joint
    limits along a minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 over the first 60 % of its records,
    holds it, and returns over the last 20 %. While s > 0.85 the left index fingertip (region 1) and one
    of the right forearm regions (32..42, by trajectory) touch. Every 4th trajectory is "test".
    """
    rng = np.random.default_rng(seed)
    rows = []
    t0 = 0.0
    for k in range(trajectories):
        target = body.JOINT_LO + rng.uniform(0.2, 0.8, 14) * (body.JOINT_HI - body.JOINT_LO)
        u = np.linspace(0.0, 1.0, records)
        go = np.clip(u / 0.6, 0, 1)
        back = np.clip((u - 0.8) / 0.2, 0, 1)
        mj = lambda x: 10 * x**3 - 15 * x**4 + 6 * x**5  # noqa: E731
        s = mj(go) * (1 - mj(back))
        q = body.HOME_DEG + s[:, None] * (target - body.HOME_DEG)
        touch = np.zeros((records, 42), dtype=np.uint8)
        touching = s > 0.85
        touch[touching, 0] = 1
        touch[touching, 31 + k % 11] = 1
        for i in range(records):
            rows.append(
                {
                    "time": t0 + 0.1 * i,
                    "trajectory": k,
                    "split": "test" if k % 4 == 1 else "train",
                    **dict(zip(body.JOINT_NAMES, q[i], strict=True)),
                    **dict(zip(body.REGION_COLUMNS, touch[i], strict=True)),
                }
            )
        t0 += 0.1 * records + 1.5
    df = pd.DataFrame(rows)
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = {"format": "bodyschema dataset 1", "every": 5, "touch_target": "next", "rule": "synthetic (tests)"}
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), b"bodyschema": json.dumps(meta).encode()}
    )
    pq.write_table(table, path)
    return path


def _numbers(obj: Any, where: str = "") -> list[tuple[str, Any]]:
    """Every leaf of a JSON tree with its path."""
    if isinstance(obj, dict):
        return [x for k, v in obj.items() for x in _numbers(v, f"{where}.{k}")]
    if isinstance(obj, list):
        return [x for i, v in enumerate(obj) for x in _numbers(v, f"{where}[{i}]")]
    return [(where, obj)]


def _check_artefacts(out: Path, metrics: dict[str, Any]) -> None:
    on_disk = json.loads((out / "metrics.json").read_text(encoding="utf-8"), parse_constant=pytest.fail)
    assert on_disk == metrics
    for key in REQUIRED:
        assert key in on_disk, key
    for where, v in _numbers(on_disk):
        if isinstance(v, float):
            assert math.isfinite(v), where
    # every thesis figure and the skin map are written, PNG, and embedded in the report
    html = (out / "report.html").read_text(encoding="utf-8")
    for key, (fname, _) in FIGURES.items():
        if key == "experience" and not on_disk["curve"]:
            assert key not in on_disk["figures"]  # drawn only when a curve was asked for
            continue
        if key == "localization" and not on_disk["taxel_level"]:
            assert key not in on_disk["figures"]  # drawn only for a dataset with per-taxel bits
            continue
        assert on_disk["figures"][key] == fname, (key, on_disk["unavailable"].get(key))
        data = (out / fname).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert base64.b64encode(data).decode("ascii") in html
    # self-contained: no reference to a file outside the document
    assert not re.search(r'src="(?!data:)', html)
    assert "Per-region touch" in html and "left_index_tip" in html
    assert len(on_disk["touch_per_region"]) == 42
    # each predictor's touch by kind of region splits the test's regions and positives among the kinds
    assert "Touch by kind of region" in html
    positives = sum(r["positives"] for r in on_disk["touch_per_region"])
    touched = sum(r["positives"] > 0 for r in on_disk["touch_per_region"])
    for name, e in on_disk["predictors"].items():
        if e.get("available"):
            by = e["touch_by_kind"]
            assert sum(k["positives"] for k in by.values()) == positives, name
            assert sum(k["regions"] for k in by.values()) == touched, name


@pytest.fixture
def jobs_asked(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """(jobs, workers) of each ``run_jobs`` call from here on, the calls carried out as asked."""
    import bodyschema._parallel as par

    asked: list[tuple[int, int]] = []
    real = par.run_jobs

    def spy(jobs, workers, *a, **k):
        asked.append((len(jobs), workers))
        return real(jobs, workers, *a, **k)

    monkeypatch.setattr(par, "run_jobs", spy)
    return asked


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    root = tmp_path_factory.mktemp("evaluate")
    data = synthetic_dataset(root / "synthetic.parquet")
    model.train(data, root / "thesis", recipe="thesis", epochs=30, progress=False)
    model.train(data, root / "fast", recipe="fast", epochs=5, progress=False)
    out = root / "report"
    metrics = evaluate(
        root / "thesis",
        data,
        out,
        others={"fast": root / "fast"},
        variant_epochs=5,
        mlp_max_iter=5,
        progress=False,
    )
    return root, out, metrics


def test_evaluate_writes_every_artefact_and_finite_metrics(synthetic_run) -> None:
    root, out, m = synthetic_run
    _check_artefacts(out, m)
    assert set(m["test_mse"]) == {"all", "joints", "touch"}
    assert all(0.0 <= m["test_mse"][k] <= 1.0 for k in m["test_mse"])
    # the thesis recipe logs the test MSE of its final weights: the evaluation must agree
    assert m["test_mse"]["all"] == pytest.approx(m["history_final_test_mse"], rel=1e-9)
    assert set(m["joint_rmse_deg"]) == {*body.JOINT_NAMES, "mean"}
    # one table: the main model, the further model, the baselines and the oracle
    assert list(m["predictors"])[:2] == ["thesis", "fast"]
    assert set(m["predictors"]) == {"thesis", "fast", *BASELINES}
    for name in ("no_change", "knn", "sklearn_mlp"):
        assert m["predictors"][name]["available"] and m["predictors"][name]["kind"] == "baseline", name
    oracle = m["predictors"]["oracle"]
    assert oracle["available"], oracle.get("reason")  # MuJoCo is a dependency: the oracle always scores
    assert 0.5 <= oracle["touch_auroc_macro"] <= 1.0 and oracle["kind"] == "oracle"
    assert m["predictors"]["fast"]["available"] and m["predictors"]["fast"]["recipe"] == "fast"
    assert m["predictors"]["thesis"]["kind"] == "model"
    assert m["best"] in m["predictors"] and m["best"] != "oracle"
    # the main model's table row is the detail's headline
    assert m["predictors"]["thesis"]["touch_auroc_macro"] == m["touch_auroc_macro"]
    assert m["predictors"]["thesis"]["test_mse"] == m["test_mse"]
    # three test trajectories with one onset each
    assert m["anticipation"]["n_onsets"] == 3
    assert m["zero_action"]["n_postures"] == m["zero_action_postures"] > 0
    # the variants were trained here, 5 epochs each, with the main recipe
    for name in ("gaussian", "bias_both", "bias_none"):
        v = m["variants"][name]
        assert v["trained"] and v["epochs"] == 5 and v["recipe"] == "thesis"
        assert (root / "report" / "variants" / name / "model.json").is_file()


def test_variants_trained_side_by_side_are_the_same_models(synthetic_run, tmp_path: Path, jobs_asked) -> None:
    """With ``workers=2`` the three variants train in two processes at once: the same weights, to the bit,
    and the same record of each as one after another (the module fixture's)."""
    root, out, m1 = synthetic_run
    m2 = evaluate(
        root / "thesis",
        root / "synthetic.parquet",
        tmp_path / "out",
        baselines=False,
        render=False,
        figures=False,
        variant_epochs=5,
        progress=False,
        workers=2,
    )
    assert jobs_asked == [(3, 2)]
    for name in ("gaussian", "bias_both", "bias_none"):
        a, b = m1["variants"][name], m2["variants"][name]
        assert b["trained"] and b["path"] == str(tmp_path / "out" / "variants" / name)
        assert {k: v for k, v in a.items() if k not in ("path", "seconds")} == {
            k: v for k, v in b.items() if k not in ("path", "seconds")
        }
        w1, w2 = (model.load(d / "variants" / name).network.weights for d in (out, tmp_path / "out"))
        assert all(np.array_equal(x, y) for x, y in zip(w1, w2, strict=True))


def test_evaluate_scores_the_no_change_baseline_by_hand(synthetic_run) -> None:
    root, _, m = synthetic_run
    pairs = dataset.learning_pairs(dataset.load(root / "synthetic.parquet"))
    test = pairs.split == "test"
    err = pairs.q[test] - pairs.q_next[test]
    nt = m["predictors"]["no_change"]
    assert nt["joint_rmse_deg_mean"] == pytest.approx(np.mean(np.sqrt(np.mean(err**2, axis=0))))
    assert nt["test_mse"]["touch"] == pytest.approx(np.mean(pairs.touch[test].astype(float) ** 2))
    assert nt["touch_auroc_macro"] == pytest.approx(0.5)  # constant scores: every pair is a tie
    assert nt["touch_f1_micro_at_0.5"] == 0.0


def test_untrained_network_is_the_recipes_initial_draw(synthetic_run) -> None:
    root, _, _ = synthetic_run
    fm = model.load(root / "thesis")
    net = untrained_network(fm)
    assert recipe_config(fm)["name"] == "thesis"
    # the thesis recipe draws U(-1, 1) with RandomState(seed), input layer (bias row first) first
    first = np.random.RandomState(recipe_config(fm)["seed"]).uniform(-1, 1, size=net.weights[0].shape)
    np.testing.assert_array_equal(net.weights[0], first)
    assert [w.shape for w in net.weights] == [w.shape for w in fm.network.weights]
    assert not np.allclose(net.weights[1], fm.network.weights[1])


def test_evaluate_without_variants_baselines_or_renders(synthetic_run, tmp_path: Path) -> None:
    root, _, _ = synthetic_run
    m = evaluate(
        root / "thesis",
        root / "synthetic.parquet",
        tmp_path,
        baselines=False,
        render=False,
        train_variants=False,
        others={"missing": tmp_path / "no-such-model"},
        progress=False,
    )
    assert set(m["predictors"]) == {"thesis", "missing"}
    # a further model that cannot be loaded is scored as unavailable, with the reason naming it
    missing = m["predictors"]["missing"]
    assert not missing["available"] and "no-such-model" in missing["reason"]
    assert m["variants"]["gaussian"]["error"] == "variants not trained"
    assert m["figures"]["fig4_3"] == FIGURES["fig4_3"][0]  # drawn, with the empty panel labelled
    assert m["renders"] == [] and "renders" in m["unavailable"]
    assert load_metrics(tmp_path / "metrics.json") == m


def test_evaluate_given_variants_are_plotted_not_retrained(synthetic_run, tmp_path: Path) -> None:
    root, out, _ = synthetic_run
    given = {name: out / "variants" / name for name in ("gaussian", "bias_both", "bias_none")}
    m = evaluate(
        root / "thesis",
        root / "synthetic.parquet",
        tmp_path,
        variants=given,
        baselines=False,
        render=False,
        progress=False,
    )
    assert {v["source"] for v in m["variants"].values()} == {"given"}
    assert not (tmp_path / "variants").exists()


def test_evaluate_errors_name_the_file(tmp_path: Path, synthetic_run) -> None:
    root, _, _ = synthetic_run
    with pytest.raises(EvaluateError, match="does-not-exist"):
        evaluate(tmp_path / "does-not-exist", root / "synthetic.parquet", tmp_path / "o", progress=False)
    with pytest.raises(EvaluateError, match=r"nothing\.parquet"):
        evaluate(root / "thesis", tmp_path / "nothing.parquet", tmp_path / "o", progress=False)
    bad = tmp_path / "bad.json"
    bad.write_text("{}", encoding="utf-8")
    with pytest.raises(EvaluateError, match=r"bad\.json"):
        load_metrics(bad)


def test_evaluate_on_the_real_recording(real_recording: Path, tmp_path: Path, measure) -> None:
    data = tmp_path / "real.parquet"
    dataset.prepare(real_recording, data, every=5)
    model.train(data, tmp_path / "thesis", recipe="thesis", epochs=50, progress=False)
    m = evaluate(
        tmp_path / "thesis", data, tmp_path / "out", variant_epochs=3, mlp_max_iter=5, progress=False
    )
    _check_artefacts(tmp_path / "out", m)
    measure("evaluate/real recording (thesis, 50 epochs): test MSE", m["test_mse"]["all"])
    measure("evaluate/real recording: touch AUROC macro", m["touch_auroc_macro"])


def test_evaluate_on_simulated_data_the_oracle_is_the_upper_bound(tmp_path: Path) -> None:
    from bodyschema import sim

    rec = tmp_path / "rec"
    sim.simulate(rec, trajectories=8, seed=3, workers=1, progress=False)
    data = tmp_path / "sim.parquet"
    dataset.prepare(rec, data, every=5)
    model.train(data, tmp_path / "fast", recipe="fast", epochs=5, progress=False)
    m = evaluate(
        tmp_path / "fast", data, tmp_path / "out", train_variants=False, mlp_max_iter=5, progress=False
    )
    _check_artefacts(tmp_path / "out", m)
    oracle = m["predictors"]["oracle"]
    assert oracle["available"], oracle["reason"]
    # the simulator's own geometry labelled this data: its oracle must beat every learnt predictor
    assert oracle["touch_auroc_macro"] > 0.9
    assert oracle["touch_auroc_macro"] >= max(
        m["touch_auroc_macro"], m["predictors"]["knn"]["touch_auroc_macro"]
    )
    assert oracle["touch_f1_macro"] > 0.9
    try:  # renders appear exactly when this machine can render
        sim.render(body.HOME_DEG[:7], body.HOME_DEG[7:], tmp_path / "probe.png", width=64, height=48)
    except sim.SimError:
        assert m["renders"] == [] and "sim.render failed" in m["unavailable"]["renders"]
    else:
        assert m["renders"], m["unavailable"].get("renders")
        # each posture is drawn with both hand geometries, the dataset's own (the default, urdf) first
        pairs = sorted({r["pair"] for r in m["renders"]})
        assert [(r["pair"], r["hands"]) for r in m["renders"]] == [
            (p, h) for p in pairs for h in ("urdf", "icub_sim")
        ]
        assert [r["dataset_hands"] for r in m["renders"][:2]] == [True, False]
        html = (tmp_path / "out" / "report.html").read_text()
        assert "icub_sim hands:" in html and "urdf hands (the dataset" in html
    for r in m["renders"]:
        assert (tmp_path / "out" / r["file"]).read_bytes()[:4] == b"\x89PNG"
    assert oracle["notes"].endswith("urdf hands, taxel skin: touch only")  # from the manifest


def test_evaluate_wraps_bad_model_and_dataset_files(tmp_path: Path, synthetic_run) -> None:
    root, _, _ = synthetic_run
    broken = tmp_path / "broken-model"
    broken.mkdir()
    (broken / "model.json").write_text("not json", encoding="utf-8")
    with pytest.raises(EvaluateError, match="broken-model"):
        evaluate(broken, root / "synthetic.parquet", tmp_path / "o", progress=False)
    not_parquet = tmp_path / "table.parquet"
    not_parquet.write_text("time,trajectory\n0,1\n", encoding="utf-8")
    with pytest.raises(EvaluateError, match=r"table\.parquet"):
        evaluate(root / "thesis", not_parquet, tmp_path / "o", progress=False)
    # a dataset without test records
    df = dataset.load(root / "synthetic.parquet")
    df["split"] = "train"
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = json.dumps(df.attrs["bodyschema"]).encode()
    pq.write_table(
        table.replace_schema_metadata({**table.schema.metadata, b"bodyschema": meta}), tmp_path / "t.parquet"
    )
    with pytest.raises(EvaluateError, match=r"t\.parquet.*no test records"):
        evaluate(root / "thesis", tmp_path / "t.parquet", tmp_path / "o", progress=False)


def test_every_predictor_goes_through_the_one_scoring_function(synthetic_run, tmp_path: Path, monkeypatch):
    """The table, the experience curve and the further dataset: each row is made by ``scoring.score``,
    looked up on its module by every caller, so that this one spy sees them all."""
    from bodyschema.evaluate import scoring

    root, _, _ = synthetic_run
    data = root / "synthetic.parquet"
    calls: list[tuple[str, str]] = []
    real = scoring.score

    def spy(predictor, d, codec):
        calls.append((predictor.name, d.path))
        return real(predictor, d, codec)

    monkeypatch.setattr(scoring, "score", spy)
    m = evaluate(
        root / "thesis",
        data,
        tmp_path / "out",
        others={"fast": root / "fast"},
        curve={"fast": [0.003, 0.006]},
        further={"again": data},
        train_variants=False,
        render=False,
        mlp_max_iter=3,
        progress=False,
    )
    table = [n for n, e in m["predictors"].items() if e["available"]]
    assert set(table) >= {"thesis", "fast", "no_change", "knn", "sklearn_mlp"}
    # every available row once on the dataset, the models again on the further one, the curve's points
    curve_names = [f"fast ({h:g} h)" for h in (0.003, 0.006)]
    assert sorted(calls) == sorted(
        [(n, str(data)) for n in table]
        + [(n, str(data)) for n in ("thesis", "fast")]
        + [(n, str(data)) for n in curve_names]
    )
    assert set(m["further"]["again"]["predictors"]) == {"thesis", "fast"}
    # the same model on the same test pairs scores the same, whichever path asked
    assert (
        m["further"]["again"]["predictors"]["fast"]["touch_auroc_macro"]
        == m["predictors"]["fast"]["touch_auroc_macro"]
    )
    # the curve: two retrained points below the model's own experience, then the model itself
    rows = m["curve"]
    assert [r["model"] for r in rows] == ["fast"] * 3
    hours = [r["hours"] for r in rows]
    assert hours == sorted(hours) and hours[0] >= 0.003 and rows[-1]["requested_hours"] is None
    assert [r["train_pairs"] for r in rows] == sorted(r["train_pairs"] for r in rows)
    assert (tmp_path / "out" / "curve.csv").is_file()
    header = (tmp_path / "out" / "curve.csv").read_text().splitlines()[0].split(",")
    assert {"touch_ap_fingertip", "touch_ap_palm", "touch_ap_forearm"} <= set(header)
    # the model's own point: its table row's AP per kind of region
    by_kind = m["predictors"]["fast"]["touch_by_kind"]
    assert [rows[-1][f"touch_ap_{k}"] for k in by_kind] == [e["ap"] for e in by_kind.values()]
    assert m["figures"]["experience"] == FIGURES["experience"][0]
    assert (tmp_path / "out" / FIGURES["experience"][0]).read_bytes()[:4] == b"\x89PNG"


def test_the_curve_is_the_same_with_its_retrainings_side_by_side(synthetic_run, tmp_path: Path, jobs_asked):
    """``workers=2`` hands the curve's retrainings to two processes at once, and gives the same points."""
    root, _, _ = synthetic_run
    data = root / "synthetic.parquet"
    kw = dict(
        curve={"fast": [0.003, 0.006]},
        train_variants=False,
        baselines=False,
        render=False,
        figures=False,
        progress=False,
    )
    points = {}
    for workers in (1, 2):
        m = evaluate(root / "fast", data, tmp_path / f"w{workers}", workers=workers, **kw)
        points[workers] = [{k: v for k, v in r.items() if k not in ("train_s", "path")} for r in m["curve"]]
    assert jobs_asked == [(2, 1), (2, 2)]
    assert len(points[1]) == 3 and points[2] == points[1]
    with pytest.raises(EvaluateError, match="workers"):
        evaluate(root / "fast", data, tmp_path / "w0", workers=0, **kw)


def test_a_curve_that_cannot_be_made_is_refused_before_any_training(synthetic_run, tmp_path: Path) -> None:
    """An unknown model or hours that are not positive: an error naming them, and nothing retrained."""
    root, _, _ = synthetic_run
    kw = dict(train_variants=False, baselines=False, render=False, figures=False, progress=False, workers=2)
    data = root / "synthetic.parquet"
    with pytest.raises(EvaluateError, match=r"no model named 'nope' among \['fast', 'thesis'\]"):
        evaluate(
            root / "thesis", data, tmp_path / "a", others={"fast": root / "fast"}, curve={"nope": [0.1]}, **kw
        )
    with pytest.raises(EvaluateError, match=r"hours must be > 0; got -1\.0 for 'fast'"):
        evaluate(root / "fast", data, tmp_path / "b", curve={"fast": [0.003, -1]}, **kw)
    assert not (tmp_path / "a" / "curve").exists() and not (tmp_path / "b" / "curve").exists()


def test_a_curve_point_is_scored_on_the_models_own_decoding_alone(synthetic_run) -> None:
    """The curve scores its retrainings without the other decoders' joints, and the numbers it keeps
    are those of the full scoring."""
    from bodyschema.coding import DECODERS
    from bodyschema.evaluate import scoring
    from bodyschema.evaluate.curve import SCORED
    from bodyschema.evaluate.loading import Data
    from bodyschema.evaluate.predictors import ModelPredictor

    root, _, _ = synthetic_run
    fm = model.load(root / "thesis")
    data = Data.load(root / "synthetic.parquet")
    full = scoring.score(ModelPredictor("m", fm), data, fm.codec)
    own = scoring.score(ModelPredictor("m", fm, decodings=False), data, fm.codec)
    assert set(full.outputs.decodings) == set(DECODERS) and own.outputs.decodings == {}
    assert "joint_rmse_deg_mean" in SCORED and "touch_ap_macro" in SCORED and "touch_ap_palm" in SCORED
    assert {k: own.metrics.get(k) for k in SCORED} == {k: full.metrics.get(k) for k in SCORED}


def test_further_datasets_are_labelled_with_the_main_models_touch_target(synthetic_run, tmp_path: Path):
    """A model trained on current touch is scored on a further dataset's current touch too, whatever that
    dataset's own metadata says ("next" here)."""
    from bodyschema.evaluate import scoring
    from bodyschema.evaluate.loading import Data
    from bodyschema.evaluate.predictors import ModelPredictor

    root, _, _ = synthetic_run
    data = root / "synthetic.parquet"
    model.train(data, tmp_path / "cur", recipe="fast", epochs=3, touch_target="current", progress=False)
    fm = model.load(tmp_path / "cur")
    assert model.recipe_config(fm)["touch_target"] == "current"
    p = ModelPredictor("cur", fm)
    main = scoring.score(p, Data.load(data, "current"), fm.codec)
    metric = "touch_auroc_macro"
    # the two targets give different scores on this data, so the check below can tell them apart
    nxt = scoring.summary(scoring.score(p, Data.load(data, "next"), fm.codec).metrics)[metric]
    assert nxt != scoring.summary(main.metrics)[metric]
    m = evaluate(
        tmp_path / "cur", data, tmp_path / "out", further={"again": data}, baselines=False,
        train_variants=False, render=False, figures=False, progress=False,
    )  # fmt: skip
    name = m["model"]["name"]
    assert m["further"]["again"]["predictors"][name][metric] == scoring.summary(main.metrics)[metric]
    assert m["further"]["again"]["predictors"][name][metric] == m["predictors"][name][metric]


def test_best_predictor_is_the_best_mean_rank() -> None:
    from bodyschema.evaluate.scoring import best_predictor

    def row(kind, rmse, auc, ap, f1):
        return {"available": True, "kind": kind, "joint_rmse_deg_mean": rmse, "touch_auroc_macro": auc,
                "touch_ap_macro": ap, "touch_f1_macro": f1}  # fmt: skip

    rows = {
        "a": row("model", 1.0, 0.9, 0.5, 0.5),
        "b": row("model", 0.5, 0.95, 0.6, 0.4),  # best on three of four
        "c": row("baseline", 2.0, 0.5, None, 0.0),
        "oracle": row("oracle", None, 1.0, 1.0, 1.0),  # never the best: it sees the answer
    }
    assert best_predictor(rows) == "b"
    assert best_predictor({"x": {"available": False}}) is None


def test_the_experience_curve_writes_a_reference_at_zero_beside_its_log_axis(monkeypatch, tmp_path) -> None:
    """A reference at 0 (the oracle's localization error) cannot be drawn on a log axis: the panel names
    it in its corner, and its y range stays that of the data (the line at 0 stretched it to 1e-16)."""
    from bodyschema.evaluate import figures

    saved = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: saved.setdefault("fig", fig) and Path(path))
    rows = [
        {"model": "schema_taxels", "hours": h, "joint_rmse_deg_mean": 0.3, "touch_auroc_macro": 0.99,
         "touch_ap_macro": 0.6, "touch_f1_macro": 0.5, "localization_mm_median": mm}
        for h, mm in ((1.0, 2.2), (2.0, 1.7), (3.0, 1.5))
    ]  # fmt: skip
    refs = {"knn": {"localization_mm_median": 1.4}, "oracle": {"localization_mm_median": 0.0}}
    figures.fig_experience_curve(rows, refs, tmp_path / "curve.png")
    ax = saved["fig"].axes[4]
    assert ax.get_yscale() == "log" and ax.get_ylim()[0] > 0.1
    assert any("oracle: 0 (off the log axis)" in t.get_text() for t in ax.texts)

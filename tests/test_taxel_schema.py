"""The body schema at taxel resolution: the taxel codec, the taxel model, per-taxel metrics and the
localization error of touches (against hand-computed cases), and the taxel-level peers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bodyschema import body, dataset, model, sim
from bodyschema.coding import CodingError, NetworkCodec
from bodyschema.evaluate import evaluate
from bodyschema.evaluate import taxels as tx
from bodyschema.model.network import ModelError

N_OUT = 14 * 20 + 42


def test_a_taxel_codec_puts_the_taxels_after_the_regions() -> None:
    codec = NetworkCodec(taxels=True)
    assert (codec.n_outputs, codec.n_touch, codec.n_taxels) == (N_OUT + 736, 42, 736)
    q = np.zeros((3, 14))
    touch = np.zeros((3, 42), dtype=np.uint8)
    touch[0, 5] = 1
    bits = np.zeros((3, 736), dtype=np.uint8)
    bits[1, 700] = 1
    y = codec.encode_targets(q, touch, taxels=bits)
    assert y.shape == (3, N_OUT + 736)
    assert np.array_equal(codec.touch(y), touch) and np.array_equal(codec.taxel_touch(y), bits)
    # without the taxels, the joints and regions of the same layout (what every predictor is scored on)
    assert np.array_equal(codec.encode_targets(q, touch), y[:, :N_OUT])
    # the mirror image knows no taxel (a taxel's image is not one taxel)
    _inputs, outputs, known = codec.mirror_layout()
    assert len(outputs) == len(known) == codec.n_outputs and not known[N_OUT:].any()
    assert np.array_equal(outputs[N_OUT:], np.arange(N_OUT, N_OUT + 736))
    # a model file's codec comes back with its taxels; one written before them has none
    assert NetworkCodec.from_config(codec.config()).n_taxels == 736
    old = {k: v for k, v in NetworkCodec().config().items() if k != "taxels"}
    assert NetworkCodec.from_config(old).n_outputs == N_OUT
    assert codec.regions_only().n_outputs == N_OUT and NetworkCodec().taxel_touch(y[:, :N_OUT]) is None
    with pytest.raises(CodingError, match="taxels: expected shape"):
        codec.encode_targets(q, touch, taxels=bits[:, :10])
    with pytest.raises(CodingError, match="values in"):
        codec.encode_targets(q, touch, taxels=bits * 2)
    with pytest.raises(CodingError, match="no taxel outputs"):
        NetworkCodec().encode_targets(q, touch, taxels=bits)


def _two_region_geometry() -> tuple[tx.Geometry, np.ndarray, np.ndarray]:
    """Two left forearm regions A and B: every taxel of A at the origin, of B at x = 40 mm; the rest of
    the skin 1 m away. Returns the geometry and the columns of A and B."""
    cols = tx.part_columns()["left_forearm"]
    regions = body.TAXEL_REGIONS[cols]
    a_reg, b_reg = np.unique(regions[regions > 0])[:2]
    pos = np.full((1, body.N_TAXELS, 3), 1.0)
    a, b = cols[regions == a_reg], cols[regions == b_reg]
    pos[0, a] = 0.0
    pos[0, b] = [0.04, 0.0, 0.0]
    return tx.Geometry(pos, np.zeros(2, dtype=np.int64)), a, b


def test_the_localization_error_by_hand() -> None:
    geo, a, b = _two_region_geometry()
    truth = np.zeros((2, body.N_TAXELS), dtype=np.uint8)
    truth[0, [a[0], b[0]]] = 1  # pair 0: one taxel of A and one of B fire: the centre is at x = 20 mm
    truth[1, b[1]] = 1  # pair 1: B alone, already touched at t (not an onset)
    now = np.zeros_like(truth)
    now[1, b[1]] = 1
    # per-taxel scores: 0.25 on A's taxel, 0.75 on B's -> predicted x = 30 mm, 10 mm off; pair 1: none
    scores = np.zeros((2, body.N_TAXELS))
    scores[0, a[0]], scores[0, b[0]] = 0.25, 0.75
    t = tx.touch_errors(geo, truth, now, taxel_scores=scores)
    assert np.allclose(t["error_mm"], [10.0, np.inf]) and t["onset"].tolist() == [True, False]
    loc = tx.localization(geo, truth, now, taxel_scores=scores)
    assert loc["all"]["n"] == 2 and loc["all"]["undefined"] == 1
    assert loc["all"]["p50_mm"] == pytest.approx(10.0) and loc["all"]["p90_mm"] is None  # inf: undefined
    assert loc["onset"]["n"] == 1 and loc["onset"]["p50_mm"] == pytest.approx(10.0)
    assert loc["parts"]["left_forearm"]["n"] == 2 and loc["parts"]["right_hand"]["n"] == 0
    # per-region scores: A at its centre (0 mm) with 1, B at 40 mm with 0.5 -> 40 * 0.5 / 1.5 = 13.33 mm,
    # 6.67 mm from 20; pair 1: B alone (1) -> its centre, 40 mm: exact
    rs = np.zeros((2, body.N_REGIONS))
    ra, rb = body.TAXEL_REGIONS[a[0]] - 1, body.TAXEL_REGIONS[b[0]] - 1
    rs[0, ra], rs[0, rb] = 1.0, 0.5
    rs[1, rb] = 1.0
    t = tx.touch_errors(geo, truth, now, region_scores=rs)
    assert np.allclose(t["error_mm"], [20.0 / 3.0, 0.0])
    with pytest.raises(tx.mt.EvaluateError, match="exactly one"):
        tx.touch_errors(geo, truth, now)


def test_the_per_taxel_metrics() -> None:
    labels = np.zeros((6, body.N_TAXELS), dtype=np.uint8)
    labels[[0, 1], 3] = 1
    labels[[2], 400] = 1
    scores = np.zeros((6, body.N_TAXELS))
    scores[[0, 1], 3] = 0.9  # taxel 3 ranked perfectly
    scores[[2, 3], 400] = 0.5  # taxel 400: its positive tied with one negative -> AUROC (4 + 0.5) / 5
    m = tx.taxel_metrics(scores, labels)
    assert m["n_touched"] == 2 and m["per_taxel"]["columns"] == [3, 400]
    assert m["per_taxel"]["auroc"] == pytest.approx([1.0, 0.9])
    assert m["auroc_macro"] == pytest.approx(0.95) and m["auroc_min"] == pytest.approx(0.9)
    assert m["per_taxel"]["ap"][0] == pytest.approx(1.0) and m["per_taxel"]["ap"][1] == pytest.approx(0.5)


@pytest.fixture(scope="module")
def taxel_dataset(taxel_run: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("taxel_schema") / "d.parquet"
    dataset.prepare(taxel_run, out, progress=False, taxels=True, seed=1)
    return out


def test_the_oracle_feels_the_taxels_the_recording_has(taxel_dataset: Path) -> None:
    pairs = dataset.learning_pairs(dataset.load(taxel_dataset), taxels=True)
    rows = np.flatnonzero(pairs.taxels.any(axis=1))[:40]
    regions, bits = sim.touch_taxels(pairs.q_next[rows])
    assert np.array_equal(regions, pairs.touch[rows])
    assert (bits == pairs.taxels[rows]).all(axis=1).mean() >= 0.9  # a contact at a taxel's edge may differ


def test_a_taxel_model_trains_predicts_and_is_scored_at_taxel_resolution(
    taxel_dataset: Path, tmp_path: Path
) -> None:
    out = tmp_path / "m"
    model.train(taxel_dataset, out, recipe="schema", epochs=3, taxels=True, progress=False, refit=False)
    fm = model.load(out)
    assert fm.codec.n_taxels == 736 and fm.network.sizes[-1] == N_OUT + 736
    p = fm.predict(np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7)), np.zeros((2, 7)))
    assert p.taxels.shape == (2, 736) and p.touch.shape == (2, 42)
    assert np.array_equal(p.taxels, p.raw[:, N_OUT:]) and ((p.taxels >= 0) & (p.taxels <= 1)).all()
    # a region-level model beside it: its touches are localized at its regions' centres
    region = tmp_path / "r"
    model.train(taxel_dataset, region, recipe="schema", epochs=3, progress=False, refit=False)
    m = evaluate(
        out, taxel_dataset, tmp_path / "ev", others={"region": region}, train_variants=False, render=False,
        progress=False, mlp_max_iter=3,
    )  # fmt: skip
    rows = m["predictors"]
    level = m["taxel_level"]
    for name in ("schema", "knn", "oracle"):
        assert 0.0 <= rows[name]["taxel_auroc_macro"] <= 1.0, name
        loc = level[name]["localization"]["all"]
        assert loc["n"] == level["region"]["region_localization"]["all"]["n"] > 0, name
    # k-NN's neighbours may all be untouched (an undefined prediction); a model's scores never are
    assert level["schema"]["localization"]["all"]["undefined"] == 0
    assert "taxel_auroc_macro" not in rows["region"] and rows["region"]["region_localization_mm_median"] > 0
    assert rows["oracle"]["localization_mm_median"] == pytest.approx(0.0, abs=1e-9)
    assert set(level) >= {"schema", "region", "knn", "oracle"}
    assert len(level["schema"]["taxels"]["per_taxel"]["columns"]) == level["schema"]["taxels"]["n_touched"]
    assert "per_taxel" not in level["knn"]["taxels"]
    assert m["figures"]["localization"] == "localization.png"
    assert (tmp_path / "ev" / "localization.png").is_file()
    html = (tmp_path / "ev" / "report.html").read_text(encoding="utf-8")
    assert "Touch at taxel resolution" in html
    assert json.loads((tmp_path / "ev" / "metrics.json").read_text())["taxel_level"]["oracle"]


def test_a_taxel_model_needs_a_taxel_dataset(taxel_run: Path, tmp_path: Path) -> None:
    plain = tmp_path / "plain.parquet"
    dataset.prepare(taxel_run, plain, progress=False)
    with pytest.raises(ModelError, match=r"plain\.parquet.*prepare it with --taxels"):
        model.train(plain, tmp_path / "m", recipe="schema", epochs=1, taxels=True, progress=False)

"""From a recording to a Parquet dataset and learning pairs: merge, trajectories, split, metadata."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bodyschema import body, dataset, yarp
from bodyschema.dataset import DatasetError
from bodyschema.yarp import Contact

Z3 = (0.0, 0.0, 0.0)


def _contact(skin_part: int, taxels: tuple[int, ...], cid: int = 1, body_part: int = 4) -> Contact:
    return Contact(cid, body_part, 6, skin_part, Z3, (1.0, 2.0, 3.0), Z3, Z3, (0.0, 0.0, 1.0), taxels, 100.0)


RIGHT_MIDDLE_TIP = _contact(4, tuple(range(12, 24)))  # region 23
LEFT_FOREARM_M24 = _contact(2, (288, 289), body_part=3)  # module 24 -> region 11 (left forearm_1)
FAKE = _contact(1, (body.FAKE_TAXEL,), body_part=3)  # no region, counted
TORSO = _contact(7, (3, 4))  # skin part without regions, counted


def _arm_rows(arm: str, i: np.ndarray | int) -> np.ndarray:
    """Arm state rows ``i`` (16 values, deg), inside every joint's range: the home posture plus 0.25 deg
    per row (cycling every 20 rows) plus 0.01 deg per value index; the right arm 0.125 deg further."""
    i = np.atleast_1d(np.asarray(i))
    home = np.concatenate([body.ARM_HOME_DEG, np.zeros(9)])
    return home + 0.25 * (i % 20)[:, None] + 0.01 * np.arange(16) + (0.125 if arm == "right" else 0.0)


def _arms(folder: Path, t_left: np.ndarray, t_right: np.ndarray) -> None:
    """Both arm dumps, row i of each as :func:`_arm_rows`."""
    for name, t, arm in (("joints_leftArm", t_left, "left"), ("joints_rightArm", t_right, "right")):
        values = _arm_rows(arm, np.arange(len(t)))
        yarp.write_vector_dump(folder / name, np.arange(len(t)), t - 1e-3, t, values, port=f"/{name}:o")


def _skin(folder: Path, t: np.ndarray, events: list[tuple[Contact, ...]]) -> None:
    yarp.write_skin_dump(folder / "skin_events", np.arange(len(t)), t - 1e-3, t, events, port="/skin:o")


def _small(folder: Path) -> Path:
    _arms(folder, np.array([1.00, 1.10, 1.20, 1.30, 1.40, 1.50]), np.array([1.05, 1.15, 1.25, 1.35, 1.45]))
    t_skin = np.array([1.02, 1.07, 1.12, 1.20, 1.26, 1.41])
    events = [(RIGHT_MIDDLE_TIP,), (RIGHT_MIDDLE_TIP, FAKE), (), (LEFT_FOREARM_M24, TORSO), (FAKE,), ()]
    _skin(folder, t_skin, events)
    return folder


def test_merge_takes_latest_arm_states_at_or_before_each_event(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    # the event at 1.02 s comes before the right arm's first state (1.05 s): dropped
    assert meta["events_dropped_before_arms"] == 1
    assert df["time"].tolist() == [1.07, 1.12, 1.20, 1.26, 1.41]
    left_rows = [0, 1, 2, 2, 4]  # latest left state at or before each event (1.20 is at 1.20 itself)
    right_rows = [0, 0, 1, 2, 3]
    for k, (il, ir) in enumerate(zip(left_rows, right_rows, strict=True)):
        assert df.loc[k, list(body.JOINT_NAMES[:7])].tolist() == _arm_rows("left", il)[0, :7].tolist()
        assert df.loc[k, list(body.JOINT_NAMES[7:])].tolist() == _arm_rows("right", ir)[0, :7].tolist()
    touch = df[list(body.REGION_COLUMNS)].to_numpy()
    assert touch.dtype == np.uint8
    hits = [sorted(np.flatnonzero(row) + 1) for row in touch]
    assert hits == [[23], [], [11], [], []]
    # contact counts are over the whole skin dump, dropped events included
    assert meta["fake_taxel_contacts"] == 2
    assert meta["ignored_skin_part_contacts"] == 1
    assert meta["contacts"] == 6 and meta["records"] == 5 and meta["records_merged"] == 5


def test_every_k_keeps_every_kth_record(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    dataset.prepare(rec, tmp_path / "d.parquet", every=2, progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    assert df["time"].tolist() == [1.07, 1.20, 1.41]
    assert df.attrs["bodyschema"]["every"] == 2


def test_single_trajectory_is_cut_into_four_blocks(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    t = np.arange(0, 20, 0.02) + 100.0
    _arms(rec, t, t + 0.005)
    ts = np.arange(0.5, 19.5, 0.05) + 100.0
    _skin(rec, ts, [()] * len(ts))
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, seed=3, progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    assert meta["trajectory_method"] == "single"
    assert meta["split_method"].startswith("one trajectory cut into 4")
    n = len(df)
    sizes = df.groupby("trajectory").size().tolist()
    assert sizes == [len(b) for b in np.array_split(np.arange(n), 4)]
    assert df["trajectory"].is_monotonic_increasing
    assert df.groupby("trajectory")["split"].nunique().max() == 1
    assert (df["split"] == "test").sum() == sizes[df.loc[df["split"] == "test", "trajectory"].iloc[0]]
    assert set(df["split"]) == {"train", "test"}


def test_gaps_over_one_second_split_trajectories(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    t = np.concatenate([np.arange(0, 3, 0.1), np.arange(5, 8, 0.1), np.arange(9.5, 12, 0.1)]) + 50.0
    _arms(rec, t, t)
    ts = np.concatenate([np.arange(0.05, 3, 0.2), np.arange(5.05, 8, 0.2), np.arange(9.55, 12, 0.2)]) + 50.0
    _skin(rec, ts, [()] * len(ts))
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    assert meta["trajectory_method"].startswith("gaps")
    assert meta["trajectories"] == 3
    expected = np.searchsorted([55.0, 59.5], df["time"].to_numpy(), side="right")
    assert df["trajectory"].tolist() == expected.tolist()
    assert meta["split_records"]["test"] == int(
        (df["trajectory"] == meta["split_trajectories"]["test"][0]).sum()
    )
    pairs = dataset.learning_pairs(df)
    assert len(pairs) == len(df) - 3  # no pair crosses a trajectory boundary


def test_manifest_trajectories_and_seeded_split(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    t = np.arange(0, 40, 0.05)
    _arms(rec, t, t)
    ts = np.arange(0.01, 40, 0.1)
    _skin(rec, ts, [()] * len(ts))
    trajs = [
        {"id": 10 + i, "start": 5.0 * i, "end": 5.0 * i + 4.0, "touching_arm": "left"}
        | {"target_region": 27 + i % 2, "touched_regions": [1, 27 + i % 3]}
        for i in range(8)
    ]
    (rec / "manifest.json").write_text(json.dumps({"seed": 1, "model": "m", "trajectories": trajs}))
    m1 = dataset.prepare(rec, tmp_path / "a.parquet", every=1, seed=5, progress=False)
    m2 = dataset.prepare(rec, tmp_path / "b.parquet", every=1, seed=5, progress=False)
    df = dataset.load(tmp_path / "a.parquet")
    assert m1["trajectory_method"] == "manifest"
    assert sorted(df["trajectory"].unique()) == list(range(10, 18))
    # records between a trajectory's end and the next start (4..5 s, ...) belong to none
    t_rec = ts[(ts % 5.0) <= 4.0]
    assert m1["events_dropped_outside_trajectories"] == len(ts) - len(t_rec)
    assert np.allclose(df["time"], t_rec)
    assert len(m1["split_trajectories"]["test"]) == 2 and len(m1["split_trajectories"]["train"]) == 6
    assert m1["split_trajectories"] == m2["split_trajectories"]  # same seed, same split
    splits = set()
    for seed in range(6):
        m = dataset.prepare(rec, tmp_path / "c.parquet", seed=seed, progress=False)
        splits.add(tuple(m["split_trajectories"]["test"]))
    assert len(splits) > 1  # the seed does choose
    summary = dataset.inspect_path(rec, progress=False)["manifest"]
    assert summary["trajectories"] == 8
    assert summary["target_region_counts"][27] == 4 and summary["target_region_counts"][28] == 4
    assert summary["touched_region_counts"][1] == 8
    assert [summary["touched_region_counts"][r] for r in (27, 28, 29)] == [3, 3, 2]
    assert summary["reached_target"] == 4  # i = 0, 6 touch their target 27; i = 1, 7 their 28
    assert sum(summary["target_region_counts"].values()) == 8


def test_learning_pairs_hand_values() -> None:
    n = 5
    data = {
        "time": [0.0, 0.1, 0.2, 0.3, 0.4],
        "trajectory": [0, 0, 0, 1, 1],
        "split": ["train"] * 3 + ["test"] * 2,
    }
    for j, name in enumerate(body.JOINT_NAMES):
        data[name] = [float(i * i + j) for i in range(n)]  # q_t[j] = t^2 + j
    for r, col in enumerate(body.REGION_COLUMNS):
        data[col] = [1 if (r == 0 and i in (1, 4)) else 0 for i in range(n)]
    df = pd.DataFrame(data)
    p = dataset.learning_pairs(df)
    assert p.time.tolist() == [0.0, 0.1, 0.3]  # (0,1), (1,2), (3,4): none across trajectories
    assert p.q[:, 0].tolist() == [0.0, 1.0, 9.0]
    assert p.q_next[:, 0].tolist() == [1.0, 4.0, 16.0]
    assert p.action[:, 3].tolist() == [1.0, 3.0, 7.0]  # (t+1)^2 - t^2
    assert p.touch[:, 0].tolist() == [1, 0, 1]  # touch at t+1
    assert p.touch_now[:, 0].tolist() == [0, 1, 0]
    assert p.split.tolist() == ["train", "train", "test"]
    assert p.trajectory.tolist() == [0, 0, 1]
    cur = dataset.learning_pairs(df, touch_target="current")
    assert cur.touch[:, 0].tolist() == [0, 1, 0]
    df.attrs["bodyschema"] = {"touch_target": "current"}
    assert dataset.learning_pairs(df).touch_target == "current"
    assert len(p.select("test")) == 1
    with pytest.raises(DatasetError, match="touch_target"):
        dataset.learning_pairs(df, touch_target="later")


def test_parquet_metadata_and_plain_pandas(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    meta = dataset.prepare(
        rec, tmp_path / "d.parquet", every=1, seed=7, touch_target="current", progress=False
    )
    df = pd.read_parquet(tmp_path / "d.parquet")  # pandas alone
    assert list(df.columns) == ["time", "trajectory", "split", *body.JOINT_NAMES, *body.REGION_COLUMNS]
    import pyarrow.parquet as pq

    stored = json.loads(pq.read_schema(tmp_path / "d.parquet").metadata[b"bodyschema"])
    assert stored == meta
    keys = (
        "sources stamps every touch_target seed skipped_lines fake_taxel_contacts ignored_skin_part_contacts"
    )
    for key in [*keys.split(), "events_dropped_before_arms", "records", "bodyschema_version"]:
        assert key in meta
    assert meta["touch_target"] == "current" and meta["seed"] == 7
    assert meta["sources"]["skin"]["bytes"]["data.log"] == (rec / "skin_events" / "data.log").stat().st_size
    assert meta["stamps"] == {"left": "rx", "right": "rx", "skin": "rx"}
    assert dataset.learning_pairs(dataset.load(tmp_path / "d.parquet")).touch_target == "current"
    assert not list(tmp_path.glob(".d.parquet*"))  # no temporary file left behind


def test_tx_stamp_choice(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, stamp="tx", progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    assert meta["stamps"]["skin"] == "tx"
    assert np.allclose(df["time"], [1.069, 1.119, 1.199, 1.259, 1.409])


def test_bad_arm_line_names_file_and_line(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    path = rec / "joints_leftArm" / "data.log"
    lines = path.read_text().splitlines()
    lines[2] = lines[2].replace(lines[2].split()[5], "oops")
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"joints_leftArm/data.log, line 3: non-numeric field 'oops'"):
        dataset.prepare(rec, tmp_path / "d.parquet", progress=False)
    assert not (tmp_path / "d.parquet").exists()
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, skip_bad=True, progress=False)
    assert meta["skipped_lines"]["left"] == 1


def test_prepare_argument_errors(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="recording folder not found"):
        dataset.prepare(tmp_path / "none", tmp_path / "d.parquet", progress=False)
    rec = _small(tmp_path / "rec")
    with pytest.raises(DatasetError, match="every=0"):
        dataset.prepare(rec, tmp_path / "d.parquet", every=0, progress=False)
    with pytest.raises(DatasetError, match="unknown stream"):
        dataset.prepare(rec, tmp_path / "d.parquet", folders={"head": "x"}, progress=False)
    (rec / "manifest.json").write_text('{"trajectories": [{"id": 0, "start": 3}]}')
    with pytest.raises(DatasetError, match=r"manifest.json: trajectory 0"):
        dataset.prepare(rec, tmp_path / "d.parquet", progress=False)
    for bad in (
        {"target_region": "x"},
        {"touched_regions": ["a"]},
        {"touched_regions": 5},
        {"target_region": 43},
    ):
        trajs = [{"id": 0, "start": 0.0, "end": 1.0}, {"id": 1, "start": 1.0, "end": 2.0, **bad}]
        (rec / "manifest.json").write_text(json.dumps({"trajectories": trajs}))
        for run in (
            lambda: dataset.prepare(rec, tmp_path / "d.parquet", progress=False),
            lambda: dataset.inspect_path(rec, progress=False),
        ):
            with pytest.raises(DatasetError, match=r"manifest.json: trajectory 1 has target_region"):
                run()


def test_custom_folder_names(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    (rec / "skin_events").rename(rec / "touch")
    meta = dataset.prepare(rec, tmp_path / "d.parquet", every=1, folders={"skin": "touch"}, progress=False)
    assert meta["records"] == 5 and meta["sources"]["skin"]["path"].endswith("touch")


def test_load_rejects_wrong_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="not found"):
        dataset.load(tmp_path / "none.parquet")
    (tmp_path / "text.parquet").write_text("hello")
    with pytest.raises(DatasetError, match="not a Parquet file"):
        dataset.load(tmp_path / "text.parquet")
    pd.DataFrame({"a": [1, 2]}).to_parquet(tmp_path / "plain.parquet")
    with pytest.raises(DatasetError, match="without 'bodyschema' metadata"):
        dataset.load(tmp_path / "plain.parquet")


def test_load_names_a_bad_metadata_or_column(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rec = _small(tmp_path / "rec")
    dataset.prepare(rec, tmp_path / "d.parquet", every=1, progress=False)
    good = pq.read_table(tmp_path / "d.parquet")

    def write(table: pa.Table, name: str, meta: bytes | None = None) -> Path:
        if meta is not None:
            table = table.replace_schema_metadata({b"bodyschema": meta})
        pq.write_table(table, tmp_path / name)
        return tmp_path / name

    cases = {
        "list.parquet": (write(good, "list.parquet", b"[1, 2]"), "metadata is a JSON list"),
        "latin.parquet": (write(good, "latin.parquet", b'{"caf\xe9": 1}'), "metadata is not JSON"),
    }
    i = good.column_names.index("left_elbow")
    text = good.set_column(i, "left_elbow", pa.array(["x"] * len(good)))
    cases["text.parquet"] = (
        write(text, "text.parquet"),
        r"column 'left_elbow' holds (large_)?string; expected numbers",
    )
    i = good.column_names.index("trajectory")
    gaps = pa.array([None, *good.column("trajectory").to_pylist()[1:]], type=pa.int64())
    cases["null.parquet"] = (write(good.set_column(i, "trajectory", gaps), "null.parquet"), "1 empty")
    floats = good.set_column(i, "trajectory", pa.array(np.full(len(good), 0.5)))
    cases["float.parquet"] = (write(floats, "float.parquet"), "column 'trajectory' holds double")
    for name, (path, message) in cases.items():
        with pytest.raises(DatasetError, match=message) as err:
            dataset.load(path)
        assert str(path) in str(err.value), name
    assert len(dataset.load(tmp_path / "d.parquet")) == len(good)  # the good one still loads


def test_inspect_kinds(tmp_path: Path) -> None:
    rec = _small(tmp_path / "rec")
    arm = dataset.inspect_path(rec / "joints_leftArm" / "data.log", progress=False)
    assert arm["kind"] == "vector" and arm["lines"] == 6 and arm["joints_per_line"] == 16
    assert arm["stamps_per_line"] == 2 and arm["time_span_s"] == [1.0, 1.5]
    skin = dataset.inspect_path(rec / "skin_events", progress=False)
    assert skin["lines"] == 6 and skin["lines_with_contacts"] == 4
    assert skin["contacts_per_skin_part"] == {1: 2, 2: 1, 4: 2, 7: 1}
    assert (
        skin["region_counts"][23] == 2
        and skin["region_counts"][11] == 1
        and sum(skin["region_counts"].values()) == 3
    )
    assert skin["fake_taxel_contacts"] == 2 and skin["skipped_lines"] == []
    whole = dataset.inspect_path(rec, progress=False)
    assert whole["kind"] == "recording" and set(whole["ports"]) == {
        "joints_leftArm",
        "joints_rightArm",
        "skin_events",
    }
    dataset.prepare(rec, tmp_path / "d.parquet", every=1, progress=False)
    ds = dataset.inspect_path(tmp_path / "d.parquet")
    assert ds["records"] == 5 and sum(ds["split_records"].values()) == 5
    assert ds["touch_rate"][body.REGION_COLUMNS[22]] == pytest.approx(1 / 5)
    assert json.loads(json.dumps(ds))["records"] == 5 and json.loads(json.dumps(whole))["kind"] == "recording"
    with pytest.raises(DatasetError, match="not found or not recognised"):
        dataset.inspect_path(tmp_path / "nothing")


# ------------------------------------------------------------------------------------ real recording


def _independent_rx(path: Path) -> list[float]:
    return [float(line.split()[2]) for line in path.read_text().splitlines() if line.strip()]


def test_real_recording_inspect(real_recording: Path) -> None:
    text = (real_recording / "skin_events" / "data.log").read_text()
    lines = [line for line in text.split("\n") if line.strip()]
    out = dataset.inspect_path(real_recording, progress=False)
    skin = out["ports"]["skin_events"]
    assert skin["lines"] == len(lines) == 864
    assert skin["lines_with_contacts"] == sum(1 for line in lines if "((" in line)
    parts: dict[int, int] = {}
    regions = dict.fromkeys(range(1, 43), 0)
    for line in lines:
        touched: set[int] = set()
        for part, taxels in re.findall(r"\(\(\d+ \d+ \d+ (\d+)\)(?: \([^()]*\)){5} \(([\d ]*)\)", line):
            parts[int(part)] = parts.get(int(part), 0) + 1
            ids = np.array([int(x) for x in taxels.split()])
            touched |= {int(r) for r in body.region_numbers(int(part), ids) if r}
        for r in touched:
            regions[r] += 1
    assert skin["contacts_per_skin_part"] == parts
    assert skin["region_counts"] == regions
    assert skin["fake_taxel_contacts"] == text.count("(10000)")
    arm = out["ports"]["joints_rightArm"]
    rx = _independent_rx(real_recording / "joints_rightArm" / "data.log")
    assert arm["lines"] == len(rx) and arm["joints_per_line"] == 16 and arm["stamps_per_line"] == 2
    assert arm["time_span_s"] == [rx[0], rx[-1]]


def test_real_recording_prepare(real_recording: Path, tmp_path: Path, measure) -> None:
    meta = dataset.prepare(real_recording, tmp_path / "real.parquet", progress=False)
    df = dataset.load(tmp_path / "real.parquet")
    skin_rx = np.array(_independent_rx(real_recording / "skin_events" / "data.log"))
    first_arm = max(
        _independent_rx(real_recording / f"joints_{a}Arm" / "data.log")[0] for a in ("left", "right")
    )
    dropped = int((skin_rx < first_arm).sum())
    assert meta["events_dropped_before_arms"] == dropped
    assert meta["records"] == len(df) == math.ceil((len(skin_rx) - dropped) / 5)
    assert np.array_equal(df["time"].to_numpy(), skin_rx[dropped::5])
    assert meta["fake_taxel_contacts"] == 2918 and meta["skipped_lines"] == {
        "left": 0,
        "right": 0,
        "skin": 0,
        "torso": 0,
    }
    assert set(df["split"]) == {"train", "test"} and df["trajectory"].nunique() == 4
    assert meta["split_records"]["test"] == int((df["split"] == "test").sum())
    # the touch of each record is that of its skin line
    text_lines = (real_recording / "skin_events" / "data.log").read_text().splitlines()
    kept = text_lines[dropped::5]
    for k in (0, len(kept) // 2, len(kept) - 1):
        got = set(np.flatnonzero(df.loc[k, list(body.REGION_COLUMNS)].to_numpy()) + 1)
        want: set[int] = set()
        for part, taxels in re.findall(r"\(\(\d+ \d+ \d+ (\d+)\)(?: \([^()]*\)){5} \(([\d ]*)\)", kept[k]):
            want |= {int(r) for r in body.region_numbers(int(part), np.array(taxels.split(), dtype=int)) if r}
        assert got == want
    pairs = dataset.learning_pairs(df)
    assert len(pairs) == len(df) - 4
    measure("dataset/real recording records", meta["records"])
    measure(
        "dataset/real recording touch rate",
        float(df[list(body.REGION_COLUMNS)].to_numpy().any(axis=1).mean()),
    )

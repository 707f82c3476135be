"""Fault injection: each ordinary fault of a recording gives one clear error line naming the file (and
the line or time span), or a counted skip with ``--skip-bad``; and the staleness bound."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from bodyschema import body, cli, dataset, yarp
from bodyschema._io import write_json
from bodyschema.yarp import Contact

ARM_HZ, SKIN_HZ, TRAJ_S, N_TRAJ = 50.0, 20.0, 10.0, 3
T0 = 1450000000.0
HAND = Contact(
    1, 4, 6, 4, (0.0, 0.0, 0.0), (1.0, 2.0, 3.0), (0.0,) * 3, (0.0,) * 3, (0, 0, 1), tuple(range(12)), 9.0
)


def _recording(folder: Path, seed: int = 0) -> Path:
    """A small recording: two arms at 50 Hz, skin at 20 Hz (every 4th line a right-hand contact) and a
    manifest of three 10 s trajectories; joints move within their ranges (deg)."""
    rng = np.random.default_rng(seed)
    n_arm, n_skin = int(N_TRAJ * TRAJ_S * ARM_HZ), int(N_TRAJ * TRAJ_S * SKIN_HZ)
    mid = np.array([(lo + hi) / 2 for lo, hi in body.ARM_LIMITS_DEG] + [20.0] * 9)
    for name in ("joints_leftArm", "joints_rightArm"):
        t = T0 + np.arange(n_arm) / ARM_HZ + rng.uniform(0, 2e-3, n_arm)
        q = mid + 10.0 * np.sin(0.3 * (t - T0)[:, None] + rng.uniform(0, 3, 16))
        yarp.write_vector_dump(folder / name, np.arange(n_arm), t, t + 4e-4, q, port=f"/{name}:o")
    t = T0 + 0.011 + np.arange(n_skin) / SKIN_HZ
    events = [(HAND,) if i % 4 == 0 else () for i in range(n_skin)]
    yarp.write_skin_dump(folder / "skin_events", np.arange(n_skin), t, t + 1e-3, events, port="/skin:o")
    write_json(
        folder / "manifest.json",
        {
            "trajectories": [
                {"id": i, "start": T0 + TRAJ_S * i, "end": T0 + TRAJ_S * (i + 1) - 1e-3}
                for i in range(N_TRAJ)
            ]
        },
    )
    return folder


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _recording(tmp_path_factory.mktemp("faults") / "clean")


@pytest.fixture
def rec(clean: Path, tmp_path: Path) -> Path:
    out = tmp_path / "rec"
    shutil.copytree(clean, out)
    return out


def _prepare(rec: Path, *extra: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(["prepare", str(rec), "-o", str(rec.parent / "d.parquet"), "-q", "--overwrite", *extra])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _one_error_line(code: int, err: str, *needles: str) -> str:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bodyschema: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


def test_clean_recording_prepares_without_drops(rec: Path, capsys) -> None:
    code, out, err = _prepare(rec, capsys=capsys)
    assert code == 0, err
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert meta["staleness"]["dropped"] == 0 and meta["skipped_lines"] == {"left": 0, "right": 0, "skin": 0}
    assert abs(meta["staleness"]["bound_s"]["left"] - 5 / ARM_HZ) < 1e-3  # 5 x the 20 ms period
    assert len(out.splitlines()) <= 6 and "records" in out and "{" not in out  # a summary, not the JSON


def test_truncated_last_line_is_a_counted_skip(rec: Path, capsys) -> None:
    path = rec / "joints_leftArm" / "data.log"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])  # the dumper stopped in the middle of its last line
    code, out, err = _prepare(rec, capsys=capsys)
    assert code == 0, err
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert meta["skipped_lines"]["left"] == 1 and "skipped lines: left 1" in out


def test_stream_that_stops_early_is_named_with_its_span(rec: Path, capsys) -> None:
    path = rec / "joints_rightArm" / "data.log"
    path.write_bytes(b"".join(_lines(path)[:500]))  # 10 s of 30
    code, _, err = _prepare(rec, capsys=capsys)
    line = _one_error_line(code, err, "joints_rightArm ends early", "--skip-bad", "staleness bound")
    ends = [float(x) for x in re.findall(r"\(([0-9.]+) s into the recording\)", line)]
    assert abs(ends[0] - 10.0) < 0.05 and abs(ends[1] - 30.0) < 0.1  # last state, last skin event
    code, out, err = _prepare(rec, "--skip-bad", capsys=capsys)
    assert code == 0, err
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    n_after = int(N_TRAJ * TRAJ_S * SKIN_HZ) - int(10.0 * SKIN_HZ) - 2  # events after its last state + bound
    assert (
        abs(meta["events_dropped_stale"]["right"] - n_after) <= 2
        and meta["events_dropped_stale"]["left"] == 0
    )
    assert "stale" in out and "joints_rightArm ends early" in out
    df = dataset.load(rec.parent / "d.parquet")
    assert df["time"].max() < T0 + 10.0 + 0.1  # no record paired with a state older than the bound


def test_gap_inside_a_trajectory_is_named_with_its_span(rec: Path, clean: Path, capsys) -> None:
    path = rec / "joints_leftArm" / "data.log"
    lines = _lines(clean / "joints_leftArm" / "data.log")
    path.write_bytes(b"".join(lines[:600] + lines[700:]))  # 2 s missing at 12 s: trajectory 1
    code, _, err = _prepare(rec, capsys=capsys)
    line = _one_error_line(code, err, "joints_leftArm has a gap of 2.0", "inside trajectory 1")
    assert abs(float(re.search(r"\(([0-9.]+) s into the recording\)", line).group(1)) - 12.0) < 0.05
    meta = dataset.prepare(rec, rec.parent / "d.parquet", skip_bad=True, progress=False)
    assert 36 <= meta["events_dropped_stale"]["left"] <= 40  # 2 s of 20 Hz, less the bound
    # a short gap (< 1 % of the events) is dropped and counted without --skip-bad
    path.write_bytes(b"".join(lines[:600] + lines[603:]))  # 80 ms without a state: within the bound
    meta = dataset.prepare(rec, rec.parent / "d.parquet", progress=False)
    assert meta["events_dropped_stale"]["left"] == 0
    path.write_bytes(b"".join(lines[:600] + lines[610:]))
    meta = dataset.prepare(rec, rec.parent / "d.parquet", progress=False)
    assert 1 <= meta["events_dropped_stale"]["left"] <= 3 and meta["staleness"]["spans"][0]["kind"] == "gap"


def test_max_staleness_sets_the_bound(rec: Path, capsys) -> None:
    path = rec / "joints_leftArm" / "data.log"
    lines = _lines(path)
    path.write_bytes(b"".join(lines[:600] + lines[610:]))  # 0.2 s gap
    code, _, err = _prepare(rec, "--max-staleness", "500", capsys=capsys)
    assert code == 0, err
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert meta["staleness"]["bound_s"] == {"left": 0.5, "right": 0.5} and meta["staleness"]["dropped"] == 0
    code, _, err = _prepare(rec, "--max-staleness", "50", capsys=capsys)
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert code == 0 and 2 <= meta["staleness"]["dropped"] <= 4
    code, _, err = _prepare(rec, "--max-staleness", "-3", capsys=capsys)
    _one_error_line(code, err, "max_staleness")


def test_repeated_lines_are_counted_and_repeated_envelopes_kept(rec: Path, capsys) -> None:
    path = rec / "skin_events" / "data.log"
    clean = dataset.prepare(rec, rec.parent / "clean.parquet", progress=False, every=1)
    lines = _lines(path)
    # line 100 again, byte for byte; then line 200's envelope with another payload (a second message)
    head = b" ".join(lines[199].split()[:3])
    twice = head + b" " + lines[200].split(b" ", 3)[3]
    path.write_bytes(b"".join(lines[:100] + lines[99:200] + [twice] + lines[200:]))
    code, out, err = _prepare(rec, "--every", "1", capsys=capsys)
    assert code == 0, err
    assert "repeated lines (the line before, again; dropped): skin 1" in out and "skipped lines" not in out
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert meta["repeated_lines"] == {"left": 0, "right": 0, "skin": 1}
    assert meta["skin_lines"] == clean["skin_lines"] + 1  # the second message of line 200's envelope
    info = dataset.inspect_path(rec / "skin_events", progress=False)
    assert info["repeated"] == 1 and info["repeated_lines"] == [101] and info["skipped"] == 0
    assert info["lines"] == len(lines) + 2 and info["parsed_lines"] == len(lines) + 1


def test_stream_from_another_recording(rec: Path, clean: Path, capsys) -> None:
    other = rec.parent / "other"
    _recording(other, seed=1)
    path = rec / "joints_leftArm"
    shutil.rmtree(path)
    # the same dump an hour later: another session's stream
    d = yarp.read_vector_dump(other / "joints_leftArm")
    yarp.write_vector_dump(path, d.seq, d.tx + 3600, d.rx + 3600, d.values, port="/l:o")
    code, _, err = _prepare(rec, capsys=capsys)
    _one_error_line(code, err, "joints_leftArm spans", "no time in common")
    code, _, err = _prepare(rec, "--skip-bad", capsys=capsys)
    _one_error_line(code, err, "no time in common")


def test_joints_in_radians_are_refused(rec: Path, capsys) -> None:
    d = yarp.read_vector_dump(rec / "joints_rightArm")
    values = d.values.copy()
    values[300:, :7] = np.radians(values[300:, :7])  # a units mistake from line 301 on
    yarp.write_vector_dump(rec / "joints_rightArm", d.seq, d.tx, d.rx, values, port="/r:o")
    code, _, err = _prepare(rec, capsys=capsys)
    line = _one_error_line(code, err, str(rec / "joints_rightArm" / "data.log"), "Table A.1", "deg")
    assert ", line 3" in line  # the first out-of-range line at or after 301
    meta = dataset.prepare(rec, rec.parent / "d.parquet", skip_bad=True, max_staleness_s=60.0, progress=False)
    assert meta["bad_lines"]["right_out_of_range"] >= 1 and meta["skipped_lines"]["right"] >= 1


@pytest.mark.parametrize(("field", "value", "what"), [(1, 9, "body part 9"), (3, 42, "skin part 42")])
def test_unknown_part_ids_are_refused(rec: Path, capsys, field: int, value: int, what: str) -> None:
    path = rec / "skin_events" / "data.log"
    lines = _lines(path)
    head = lines[40].split(b"((", 1)
    ids = head[1].split(b")", 1)
    parts = ids[0].split()
    parts[field] = str(value).encode()
    lines[40] = head[0] + b"((" + b" ".join(parts) + b")" + ids[1]
    path.write_bytes(b"".join(lines))
    code, _, err = _prepare(rec, capsys=capsys)
    _one_error_line(code, err, str(path), "line 41", what, "does not exist")
    code, out, err = _prepare(rec, "--skip-bad", capsys=capsys)
    assert code == 0 and "skin_unknown_ids 1" in out


def test_empty_data_log(rec: Path, capsys) -> None:
    (rec / "joints_leftArm" / "data.log").write_bytes(b"")
    code, _, err = _prepare(rec, capsys=capsys)
    _one_error_line(code, err, str(rec / "joints_leftArm" / "data.log"), "empty file")


def test_missing_info_log(rec: Path, capsys) -> None:
    (rec / "skin_events" / "info.log").unlink()
    code, _, err = _prepare(rec, capsys=capsys)
    _one_error_line(code, err, str(rec / "skin_events" / "info.log"), "file not found")
    code, out, err = _prepare(rec, "--skip-bad", capsys=capsys)
    assert code == 0 and "no info.log for: skin" in out
    meta = dataset.load(rec.parent / "d.parquet").attrs["bodyschema"]
    assert meta["missing_info_log"] == ["skin"]


@pytest.mark.parametrize("name", ["data.log", "info.log"])
def test_file_that_is_not_text(rec: Path, capsys, name: str) -> None:
    path = rec / "joints_rightArm" / name
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    code, _, err = _prepare(rec, capsys=capsys)
    line = _one_error_line(code, err, str(path))
    assert (
        ("binary garbage" in line and ", line " in line)
        or "not text" in line
        or "cannot read as text" in line
    )


def test_issue_truncation_case_on_the_real_recording(real_recording: Path, tmp_path: Path, measure) -> None:
    rec = tmp_path / "real"
    shutil.copytree(real_recording, rec)
    for p in rec.rglob("*"):
        p.chmod(0o755 if p.is_dir() else 0o644)
    left = rec / "joints_leftArm" / "data.log"
    left.write_bytes(left.read_bytes()[:5000])  # 0.5 s of its 27 s
    with pytest.raises(dataset.DatasetError, match="joints_leftArm ends early") as err:
        dataset.prepare(rec, tmp_path / "d.parquet", progress=False)
    assert "\n" not in str(err.value)
    meta = dataset.prepare(rec, tmp_path / "d.parquet", skip_bad=True, progress=False)
    full = dataset.prepare(real_recording, tmp_path / "full.parquet", progress=False)
    df = dataset.load(tmp_path / "d.parquet")
    last_left = yarp.read_vector_dump(left).time()[-1]
    assert (df["time"] - last_left <= meta["staleness"]["bound_s"]["left"]).all()
    measure("faults/truncated real recording: stale events dropped", meta["events_dropped_stale"]["left"])
    measure(
        "faults/truncated real recording: records kept (of the full run's)",
        f"{meta['records']} of {full['records']}",
    )
    assert json.loads(json.dumps(meta)) == meta  # the metadata stays JSON, every value as it was

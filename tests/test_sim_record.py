"""Tests of the simulator's recording layer: stamps of long runs, and experience given in hours."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bodyschema import yarp
from bodyschema.sim import SimError, record, simulate
from bodyschema.sim.record import ARM_DT, LATENCY, SKIN_DT, _write, receive_stamps, run_trajectory

latencies = st.floats(min_value=LATENCY[0], max_value=LATENCY[1])


@settings(max_examples=300, deadline=None)
@given(
    gaps=st.lists(st.floats(min_value=0.0, max_value=0.05), min_size=1, max_size=200),
    lat=st.data(),
)
def test_receive_stamps_never_go_back_and_never_precede_their_latency(gaps, lat):
    # tx non-decreasing from the dump clock's epoch; a latency per message in the simulator's range
    tx = 1450000000.0 + np.cumsum(gaps)
    latency = np.array(lat.draw(st.lists(latencies, min_size=len(tx), max_size=len(tx))))
    rx = receive_stamps(tx, latency)
    assert np.all(np.diff(rx) >= 0.0)
    assert np.all(rx >= tx + latency - 1e-9)
    # and a message is never held for longer than the latest latency of the messages up to it
    assert np.all(rx - tx <= np.maximum.accumulate(latency + tx) - tx + 1e-9)
    # the %.6f stamps that the dump holds never go back either
    printed = np.array([float(f"{v:.6f}") for v in rx])
    assert np.all(np.diff(printed) >= 0.0)


def test_receive_stamps_hold_back_a_message_sent_just_after_a_slow_one():
    # a last sample 0.1 ms before a trajectory's end, 3 ms late; the next trajectory's first sample at
    # its very start, 0.2 ms late: it is received after the slow one, not 2.7 ms before it
    tx = np.array([9.9999, 10.0])
    rx = receive_stamps(tx, np.array([0.003, 0.0002]))
    np.testing.assert_allclose(rx, [10.0029, 10.0029])


def test_a_trajectory_boundary_with_the_worst_latencies_reads_back_strictly(tmp_path):
    """Lay two trajectories end to end so that the first ends with its slowest possible sample and the
    second starts with its fastest, on every stream: the dumps must pass the strict reader (rx never goes
    back), as a long simulation's thousands of boundaries must."""
    first, second = run_trajectory(0, 5, 12), run_trajectory(1, 5, 33)
    d = first.plan.duration

    def worst_end(rec):
        arm_t = {a: np.append(t[t < d - 1e-4], d - 1e-4) for a, t in rec.arm_t.items()}
        n = {a: len(t) for a, t in arm_t.items()}
        return dataclasses.replace(
            rec,
            arm_t=arm_t,
            arm_q={a: np.resize(q, (n[a], q.shape[1])) for a, q in rec.arm_q.items()},
            arm_lat={a: np.full(n[a], LATENCY[1]) for a in arm_t},
            skin_lat=np.full(len(rec.skin_t), LATENCY[1]),
        )

    def fastest_start(rec):
        return dataclasses.replace(
            rec,
            arm_t={a: t - t[0] for a, t in rec.arm_t.items()},
            arm_lat={a: np.full(len(t), LATENCY[0]) for a, t in rec.arm_t.items()},
            skin_t=rec.skin_t - rec.skin_t[0],
            skin_lat=np.full(len(rec.skin_t), LATENCY[0]),
        )

    # the skin stream too: its last sample moved to just before the end
    a = worst_end(first)
    a = dataclasses.replace(a, skin_t=np.append(a.skin_t[:-1], d - 1e-4))
    _write(tmp_path, [a, fastest_start(second)], "yarp3", None)
    for folder in ("joints_leftArm", "joints_rightArm"):
        dump = yarp.read_vector_dump(tmp_path / folder)  # strict: raises if rx goes backwards
        assert np.all(np.diff(dump.rx) >= 0)
        assert np.all(np.diff(dump.tx) > 0)
    skin = yarp.read_skin_dump(tmp_path / "skin_events")
    assert np.all(np.diff(skin.time("rx")) >= 0)
    assert ARM_DT[0] > LATENCY[1] and SKIN_DT[0] > LATENCY[1]  # within a trajectory, no hold-back needed


def _same_files(a, b) -> int:
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    for f in files:
        assert (b / f).read_bytes() == (a / f).read_bytes(), f
    return len(files)


def test_a_run_written_in_batches_is_the_same_bytes_as_in_one(tmp_path, monkeypatch):
    """A run is written :data:`record.WRITE_BATCH` trajectories at a time, so that a long one needs no
    more memory than a short one: seq, the receive stamps' running maximum and the contact ids carry on
    from batch to batch, and the dumps do not depend on the batch size (nor, with hours, on where the
    last batch is cut)."""
    kw = {"seed": 2, "progress": False}
    record.simulate(tmp_path / "one", trajectories=5, **kw)
    hours = record.simulate(tmp_path / "one_h", hours=0.02, **kw)
    monkeypatch.setattr(record, "WRITE_BATCH", 2)
    record.simulate(tmp_path / "two", trajectories=5, workers=2, **kw)
    assert record.simulate(tmp_path / "two_h", hours=0.02, **kw) == hours
    assert record.simulate(tmp_path / "two_h2", hours=0.02, workers=2, **kw) == hours
    # the three dumps and the taxel skin's truth dump (data.log, info.log each), and the manifest
    assert _same_files(tmp_path / "one", tmp_path / "two") == 9
    assert _same_files(tmp_path / "one_h", tmp_path / "two_h") == 9
    assert _same_files(tmp_path / "one_h", tmp_path / "two_h2") == 9
    skin = yarp.read_skin_dump(tmp_path / "two" / "skin_events")  # strict: seq and rx in order
    ids = skin.contact_ids[:, 0]  # numbered on from batch to batch
    assert np.all(np.diff(skin.seq) == 1) and len(ids) > 0 and np.array_equal(ids, np.arange(len(ids)))


def test_the_next_batch_is_handed_over_before_a_batch_is_taken(tmp_path, monkeypatch):
    """The workers never wait for the writer: batch k + 1 goes to the executor before the first record
    of batch k is taken (and so before batch k is written); no more than two batches are out at once."""
    events: list[tuple[str, int]] = []

    def executor(jobs):
        events.append(("handed", jobs[0][0]))

        def records():
            for job in jobs:
                events.append(("taken", job[0]))
                yield record.run_trajectory(*job)

        return records()

    monkeypatch.setattr(record, "WRITE_BATCH", 2)
    record.simulate(tmp_path / "r", trajectories=5, seed=1, executor=executor, progress=False)
    assert events == [
        ("handed", 0), ("handed", 2), ("taken", 0), ("taken", 1),
        ("handed", 4), ("taken", 2), ("taken", 3), ("taken", 4),
    ]  # fmt: skip


def test_hours_gives_the_fewest_trajectories_that_reach_it(tmp_path):
    m = simulate(tmp_path / "h", hours=0.02, seed=4, progress=False)  # 72 s of robot time
    durations = [t["end"] - t["start"] for t in m["trajectories"]]
    assert sum(durations) >= 72.0
    assert sum(durations[:-1]) < 72.0
    assert m["hours_requested"] == 0.02
    # the same run as asking for that many trajectories
    n = simulate(tmp_path / "n", trajectories=len(durations), seed=4, progress=False)
    assert [t["end"] for t in n["trajectories"]] == [t["end"] for t in m["trajectories"]]
    for f in ("joints_leftArm/data.log", "skin_events/data.log"):
        assert (tmp_path / "h" / f).read_bytes() == (tmp_path / "n" / f).read_bytes()


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"hours": 0}, "hours"),
        ({"hours": -1.0}, "hours"),
        ({"hours": float("nan")}, "hours"),
        ({"hours": True}, "hours"),
        ({"hours": 1.0, "trajectories": 5}, "not both"),
    ],
)
def test_simulate_rejects_bad_hours(tmp_path, kw, word):
    with pytest.raises(SimError, match=word):
        simulate(tmp_path / "x", progress=False, **kw)


def test_records_run_elsewhere_are_written_by_the_given_writers_as_by_a_pool(tmp_path):
    """An executor's records, written with the arm dumps in ``writers``' processes or all here, give the
    same bytes as a ``workers`` pool."""
    import multiprocessing as mp

    kw = {"trajectories": 3, "seed": 5, "progress": False}
    record.simulate(tmp_path / "pool", workers=2, **kw)
    with mp.get_context("fork").Pool(record.WRITE_PROCESSES) as writers:
        record.simulate(tmp_path / "w", executor=record.pool_executor(None), writers=writers, **kw)
    record.simulate(tmp_path / "here", executor=record.pool_executor(None), **kw)
    files = sorted(p.relative_to(tmp_path / "pool") for p in (tmp_path / "pool").rglob("*") if p.is_file())
    assert len(files) >= 7
    for f in files:
        assert (tmp_path / "w" / f).read_bytes() == (tmp_path / "pool" / f).read_bytes(), f
        assert (tmp_path / "here" / f).read_bytes() == (tmp_path / "pool" / f).read_bytes(), f

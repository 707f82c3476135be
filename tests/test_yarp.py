"""YARP dump reading and writing: formats, the real iCub_SIM recording, and every class of bad input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from bodyschema import yarp
from bodyschema.yarp import Contact, YarpError

PORTS = ("joints_leftArm", "joints_rightArm", "joints_torso", "skin_events")

# Two real lines of the 2015 recording (left arm) and one skin line made of its first contact.
ARM_LINE_1 = (
    "2006 1428071322.112779 1428071322.118267 -47.664723 21.784778 56.179673 55.237595 13.915191 "
    "-81.085514 0.7286 59.0 20.0 75.0 20.0 10.0 10.0 10.0 10.0 10.0"
)
CONTACT_TEXT = (
    "((10367 4 6 4) (0.05478 -0.016621 0.005421) (-36.109324 173.224348 -40.33275) "
    "(-0.731571 0.149861 -1.786777) (0.05478 -0.016621 0.005421) (0.189562 0.550594 -1.000573) "
    "(12 13 14 15 16 17 18 19 20 21 22 23) 180.799847)"
)
FAKE_CONTACT_TEXT = (
    "((10368 3 6 1) (-0.056906 -0.019599 -0.006548) (166.265873 -67.992315 12.126566) "
    "(-1.872899 -1.26136 7.393757) (-0.056906 -0.019599 -0.006548) (-0.730163 0.123835 -0.943604) "
    "(10000) 180.799847)"
)


def _dump(folder: Path, lines: list[str] | bytes, info: str | None = None, newline: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if isinstance(lines, bytes):
        data = lines
    else:
        data = ("\n".join(lines) + ("\n" if newline and lines else "")).encode()
    (folder / "data.log").write_bytes(data)
    if info is not None:
        (folder / "info.log").write_text(info)
    return folder


def _arm_lines(n: int, size: int = 16, t0: float = 10.0) -> list[str]:
    return [
        f"{i} {t0 + 0.02 * i:.6f} {t0 + 0.02 * i + 0.001:.6f} "
        + " ".join(f"{i + j / 10:.1f}" for j in range(size))
        for i in range(n)
    ]


# ------------------------------------------------------------------------------------------- floats


@pytest.mark.parametrize(
    ("x", "text"),
    [
        (59.0, "59.0"),
        (0.7286, "0.7286"),
        (-25.62372, "-25.62372"),
        (0.0, "0.0"),
        (-0.0, "-0.0"),
        (-1e-7, "-0.0"),
        (1.0000004, "1.0"),
        (1.0000005e3, "1000.0005"),
        (123456.5, "123456.5"),
        (float("inf"), "inf"),
    ],
)
def test_format_float_yarp2_is_percent_f_trimmed(x: float, text: str) -> None:
    assert yarp.format_float(x, "yarp2") == text


@pytest.mark.parametrize(
    ("x", "text"),
    [
        (59.0, "59.0"),
        (0.5, "0.5"),
        (-0.0, "-0.0"),
        (0.1, "0.100000000000000005551"),
        (100000.0, "100000.0"),
        (1e20, "100000000000000000000.0"),
        (1e21, "1e+21"),
        (1.5e-5, "1.500000000000000038e-05"),
        (float("nan"), "nan"),
        (float("-inf"), "-inf"),
    ],
)
def test_format_float_yarp3_is_g21_with_point_zero(x: float, text: str) -> None:
    assert yarp.format_float(x, "yarp3") == text


def test_format_float_yarp3_round_trips_exactly() -> None:
    for x in (0.1, 1 / 3, -47.664723, 1428071322.118267, 5e-324, 1.7976931348623157e308):
        assert float(yarp.format_float(x)) == x


def test_envelope_times_are_what_yarp3_carries() -> None:
    # measured on YARP 3.5's ports: a Stamp's time arrives with 15 significant digits
    got = yarp.envelope_times(np.array([1450000000.027288, 12.3456789012345678, 0.1, 123456789.123456789]))
    assert got.tolist() == [1450000000.02729, 12.3456789012346, 0.1, 123456789.123457]
    assert yarp.envelope_times(got).tolist() == got.tolist()  # on the grid already: unchanged
    assert yarp.envelope_times(np.zeros((0,))).shape == (0,)


def test_simulated_tx_stamps_lie_on_the_envelope_grid(taxel_run: Path) -> None:
    """A YARP 3 style recording's tx is what YARP 3 would have carried: replays through YARP keep it."""
    d = yarp.read_vector_dump(taxel_run / "joints_leftArm")
    assert np.array_equal(yarp.envelope_times(d.tx), d.tx)
    assert not np.array_equal(yarp.envelope_times(d.rx), d.rx)  # rx is the dumper's clock: microseconds


def test_format_float_rejects_unknown_style() -> None:
    with pytest.raises(YarpError, match="float style"):
        yarp.format_float(1.0, "yarp4")


# ------------------------------------------------------------------------------------ real recording


def test_real_info_log(real_recording: Path) -> None:
    info = yarp.read_info(real_recording / "joints_leftArm")
    assert info.type == "Bottle"
    assert info.stamps is None  # a YARP 2 dumper wrote no Stamp line
    assert info.port == "/icubSim/left_arm/state:o"
    assert info.events == [
        (1428071322.103051, "/icubSim/left_arm/state:o", "connected"),
        (1428071350.632720, "/icubSim/left_arm/state:o", "disconnected"),
    ]


@pytest.mark.parametrize(
    ("port", "size"), [("joints_leftArm", 16), ("joints_rightArm", 16), ("joints_torso", 3)]
)
def test_real_vector_dumps(real_recording: Path, port: str, size: int) -> None:
    text = (real_recording / port / "data.log").read_text()
    lines = text.splitlines()
    d = yarp.read_vector_dump(real_recording / port, expected_size=size)
    assert d.values.shape == (len(lines), size)
    assert d.stamps == ("tx", "rx")
    assert d.skipped == 0
    first = lines[0].split()
    assert d.seq[0] == int(first[0])
    assert d.tx[0] == float(first[1])
    assert d.rx[0] == float(first[2])
    assert d.values[-1].tolist() == [float(x) for x in lines[-1].split()[3:]]
    assert np.array_equal(d.time(), d.rx)
    assert np.array_equal(d.time("tx"), d.tx)


def test_real_left_arm_first_line(real_recording: Path) -> None:
    d = yarp.read_vector_dump(real_recording / "joints_leftArm" / "data.log")
    assert (real_recording / "joints_leftArm" / "data.log").read_text().splitlines()[0] == ARM_LINE_1
    assert d.seq[:2].tolist() == [2006, 2007]
    assert d.tx[0] == 1428071322.112779
    assert d.values[0, :8].tolist() == [
        -47.664723,
        21.784778,
        56.179673,
        55.237595,
        13.915191,
        -81.085514,
        0.7286,
        59.0,
    ]


def test_real_skin_dump_counts(real_recording: Path) -> None:
    text = (real_recording / "skin_events" / "data.log").read_text()
    lines = text.splitlines()
    d = yarp.read_skin_dump(real_recording / "skin_events")
    assert len(d) == len(lines) and d.skipped == 0
    assert d.stamps == ("tx", "rx")
    assert len(d.pressure) == text.count("((")
    assert d.n_contacts.tolist() == [line.count("((") for line in lines]
    assert int((d.taxels == 10000).sum()) == text.count("(10000)")
    heads = re.findall(r"\(\((-?\d+) (-?\d+) (-?\d+) (-?\d+)\)", text)
    assert d.contact_ids.tolist() == [[int(x) for x in h] for h in heads]
    taxel_lists = re.findall(r"\) \(([\d ]*)\) [-\d.e+]+\)", text)
    assert d.taxels.tolist() == [int(t) for s in taxel_lists for t in s.split()]
    assert d.events[0][0] == yarp.parse_skin_payload(CONTACT_TEXT)[0]


@pytest.mark.parametrize("port", PORTS)
def test_real_recording_rewrites_byte_for_byte(real_recording: Path, tmp_path: Path, port: str) -> None:
    src = real_recording / port
    out = tmp_path / port
    if port == "skin_events":
        d = yarp.read_skin_dump(src)
        yarp.write_skin_dump(
            out,
            d.seq,
            d.tx,
            d.rx,
            d.events,
            port=d.info.port,
            float_style="yarp2",
            info_events=d.info.events,
            stamp_line=False,
        )
    else:
        d = yarp.read_vector_dump(src)
        yarp.write_vector_dump(
            out,
            d.seq,
            d.tx,
            d.rx,
            d.values,
            port=d.info.port,
            float_style="yarp2",
            info_events=d.info.events,
            stamp_line=False,
        )
    assert (out / "data.log").read_bytes() == (src / "data.log").read_bytes()
    assert (out / "info.log").read_bytes() == (src / "info.log").read_bytes()


# ---------------------------------------------------------------------------------- writer & stamps


def test_vector_round_trip_yarp3_with_stamp_line(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(0, 50, (20, 16))
    tx = 100.0 + np.arange(20) * 0.02
    yarp.write_vector_dump(tmp_path / "a", np.arange(-1, 19), tx, tx + 0.001, values, port="/p:o")
    info = (tmp_path / "a" / "info.log").read_text().splitlines()
    assert info == [
        "Type: Bottle;",
        "Stamp: tx+rx;",
        "[100.001000] /p:o [connected]",
        "[100.381000] /p:o [disconnected]",
    ]
    d = yarp.read_vector_dump(tmp_path / "a", expected_size=16)
    assert d.stamps == ("tx", "rx")
    assert d.seq[0] == -1  # an invalid envelope's counter
    assert np.array_equal(d.values, values)  # 21 significant digits round-trip every double
    assert np.allclose(d.tx, tx, atol=5e-7, rtol=0)


@pytest.mark.parametrize("which", ["tx", "rx"])
def test_one_stamp_dump_named_by_stamp_line(tmp_path: Path, which: str) -> None:
    t = np.array([1.0, 2.0, 3.0])
    yarp.write_vector_dump(
        tmp_path,
        [1, 2, 3],
        t if which == "tx" else None,
        t if which == "rx" else None,
        np.ones((3, 2)),
        port="/p",
    )
    assert (tmp_path / "data.log").read_text().splitlines()[0] == "1 1.000000 1.0 1.0"
    assert (tmp_path / "info.log").read_text().splitlines()[1] == f"Stamp: {which};"
    d = yarp.read_vector_dump(tmp_path)
    assert d.stamps == (which,)
    assert d.time().tolist() == [1.0, 2.0, 3.0]
    other = "rx" if which == "tx" else "tx"
    with pytest.raises(YarpError, match=f"no {other} stamp"):
        d.time(other)


def test_stamps_from_line_structure_without_info(tmp_path: Path) -> None:
    two = yarp.read_vector_dump(_dump(tmp_path / "two", _arm_lines(5, size=3)))
    assert two.stamps == ("tx", "rx") and two.values.shape == (5, 3)
    one_lines = [f"{i} {10 + i:.6f} -30.5 {i}.25 7.0" for i in range(5)]
    one = yarp.read_vector_dump(_dump(tmp_path / "one", one_lines))
    assert one.stamps == ("tx",) and one.values.shape == (5, 3)
    assert one.values[:, 1].tolist() == [0.25, 1.25, 2.25, 3.25, 4.25]
    # an expected size settles it whatever the values look like
    forced = yarp.read_vector_dump(tmp_path / "two", expected_size=4)
    assert forced.stamps == ("tx",) and forced.values.shape == (5, 4)


def test_stamp_choice_checks_order_of_that_stamp(tmp_path: Path) -> None:
    lines = ["1 5.000000 5.001000 1.0", "2 4.900000 5.002000 2.0", "3 5.100000 5.101000 3.0"]
    info = "Type: Bottle;\nStamp: tx+rx;\n"
    d = yarp.read_vector_dump(_dump(tmp_path, lines, info))  # rx is in order
    assert d.stamp == "rx" and len(d) == 3
    with pytest.raises(YarpError) as err:
        yarp.read_vector_dump(tmp_path, stamp="tx")
    assert err.value.line == 2 and "backwards" in str(err.value)


def test_skin_round_trip_and_flat_arrays(tmp_path: Path) -> None:
    c1 = yarp.parse_skin_payload(CONTACT_TEXT)[0]
    c2 = yarp.parse_skin_payload(FAKE_CONTACT_TEXT)[0]
    c3 = Contact(5, 1, 2, 7, (0.0,) * 3, (1.0,) * 3, (2.0,) * 3, (3.0,) * 3, (0.0, 0.0, 1.0), (), 2.5)
    events = [(), (c1, c2), (c3,), ()]
    yarp.write_skin_dump(
        tmp_path, [7, 8, 9, 10], [1.0, 1.05, 1.1, 1.15], None, events, port="/s:o", float_style="yarp2"
    )
    lines = (tmp_path / "data.log").read_text().split("\n")
    assert lines[0] == "7 1.000000 "  # the dumper's space before an empty payload
    assert lines[1] == f"8 1.050000 {CONTACT_TEXT} {FAKE_CONTACT_TEXT}"
    d = yarp.read_skin_dump(tmp_path)
    assert d.events == [tuple(e) for e in events]
    assert d.n_contacts.tolist() == [0, 2, 1, 0]
    assert d.contact_line.tolist() == [1, 1, 2]
    assert d.taxel_offsets.tolist() == [0, 12, 13, 13]
    assert d.taxel_line.tolist() == [1] * 13
    assert d.skin_part.tolist() == [4, 1, 7]
    assert d.contact_vectors[0, 1].tolist() == [-36.109324, 173.224348, -40.33275]
    assert d.pressure.tolist() == [180.799847, 180.799847, 2.5]


def test_parse_skin_payload_fields() -> None:
    assert yarp.parse_skin_payload("") == ()
    assert yarp.parse_skin_payload("   ") == ()
    (c,) = yarp.parse_skin_payload(CONTACT_TEXT)
    assert (c.contact_id, c.body_part, c.link, c.skin_part) == (10367, 4, 6, 4)
    assert c.cop == (0.05478, -0.016621, 0.005421)
    assert c.normal == (0.189562, 0.550594, -1.000573)
    assert c.taxels == tuple(range(12, 24))
    assert c.pressure == 180.799847
    # spacing differences that YARP never writes are still read
    (c2,) = yarp.parse_skin_payload(CONTACT_TEXT.replace(" ", "  ").replace("((", "( ("))
    assert c2 == c


def test_writer_rejects_inconsistent_arrays(tmp_path: Path) -> None:
    with pytest.raises(YarpError, match="2 entries for 3 lines"):
        yarp.write_vector_dump(tmp_path, [1, 2], [0.0, 1.0, 2.0], None, np.zeros((3, 2)), port="/p")
    with pytest.raises(YarpError, match="neither tx nor rx"):
        yarp.write_vector_dump(tmp_path, [1], None, None, np.zeros((1, 2)), port="/p")
    assert not (tmp_path / "data.log").exists()


# ------------------------------------------------------------------------------------------ bad input


def test_error_names_file_line_and_expectation(tmp_path: Path) -> None:
    lines = _arm_lines(4)
    lines[2] = lines[2].replace(" 2.3 ", " 2.3x ")
    _dump(tmp_path, lines)
    with pytest.raises(YarpError) as err:
        yarp.read_vector_dump(tmp_path)
    e = err.value
    assert e.path == str(tmp_path / "data.log") and e.line == 3 and e.expected
    assert str(tmp_path / "data.log") in str(e) and "line 3" in str(e) and "non-numeric" in str(e)
    assert "expected" in str(e)
    d = yarp.read_vector_dump(tmp_path, skip_bad=True)
    assert d.skipped == 1 and d.skipped_lines == [3] and d.seq.tolist() == [0, 1, 3]


def test_truncated_last_vector_line_is_a_counted_skip(tmp_path: Path) -> None:
    lines = _arm_lines(4)
    data = ("\n".join(lines[:3]) + "\n" + lines[3][:40]).encode()
    d = yarp.read_vector_dump(_dump(tmp_path, data), expected_size=16)
    assert len(d) == 3 and d.skipped == 1 and d.skipped_lines == [4]
    # cut payload with its newline: fewer values on the last line only
    _dump(tmp_path, [*lines[:3], lines[3][:60].rstrip()])
    d2 = yarp.read_vector_dump(tmp_path, expected_size=16)
    assert len(d2) == 3 and d2.skipped_lines == [4]


def test_truncated_last_skin_line_is_a_counted_skip(tmp_path: Path) -> None:
    good = f"1 1.000000 1.001000 {CONTACT_TEXT}"
    cut = f"2 1.050000 1.051000 {CONTACT_TEXT}"[:150]
    d = yarp.read_skin_dump(_dump(tmp_path, [good, cut], newline=False))
    assert len(d) == 1 and d.skipped_lines == [2]
    d2 = yarp.read_skin_dump(_dump(tmp_path, [good, cut], newline=True))  # cut, but the newline written
    assert len(d2) == 1 and d2.skipped_lines == [2]


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (CONTACT_TEXT[:-1], "not closed"),
        (CONTACT_TEXT + ")", "')' without '('"),
        (CONTACT_TEXT.replace("(12 13", "((12 13"), "not closed"),
    ],
)
def test_unbalanced_parentheses(tmp_path: Path, payload: str, message: str) -> None:
    lines = [f"1 1.000000 {CONTACT_TEXT}", f"2 1.100000 {payload}", "3 1.200000 "]
    _dump(tmp_path, lines)
    with pytest.raises(YarpError, match=re.escape(message)) as err:
        yarp.read_skin_dump(tmp_path)
    assert err.value.line == 2 and "unbalanced parentheses" in str(err.value)
    d = yarp.read_skin_dump(tmp_path, skip_bad=True)
    assert d.skipped_lines == [2] and d.seq.tolist() == [1, 3] and d.n_contacts.tolist() == [1, 0]


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (CONTACT_TEXT.replace("180.799847", "high"), "pressure is 'high'"),
        (CONTACT_TEXT.replace("(10367 4 6 4)", "(10367 4 6)"), "bad id group"),
        (CONTACT_TEXT.replace("(12 13", "(12.5 13"), "taxel id is '12.5'"),
        (CONTACT_TEXT.replace("0.189562 0.550594", "0.189562"), "bad normal"),
        ("(1 2 3)", "contact 1 has 3 fields"),
        ("hello", "non-numeric field 'hello' before the payload"),
        (CONTACT_TEXT + " x", "contact 2 has 'x'"),
    ],
)
def test_skin_field_errors(tmp_path: Path, payload: str, message: str) -> None:
    _dump(tmp_path, [f"1 1.000000 1.000100 {payload}", "2 1.100000 1.100100 "])
    with pytest.raises(YarpError, match=re.escape(message)) as err:
        yarp.read_skin_dump(tmp_path)
    assert err.value.line == 1 and "expected" in str(err.value)


def test_skin_line_with_three_stamps_is_a_bad_line(tmp_path: Path) -> None:
    # a number glued to the payload ("0((") reads as a third stamp: that line is bad, the others stand
    lines = [f"0 1.000000 1.000100 0{CONTACT_TEXT}", f"1 1.100000 1.100100 {CONTACT_TEXT}", "2 1.2 1.2001 "]
    _dump(tmp_path, lines)
    with pytest.raises(YarpError, match="3 numbers between seq and the payload") as err:
        yarp.read_skin_dump(tmp_path)
    assert err.value.line == 1 and "1 or 2 time stamps" in str(err.value)
    d = yarp.read_skin_dump(tmp_path, skip_bad=True)
    assert d.skipped_lines == [1] and d.seq.tolist() == [1, 2] and d.stamps == ("tx", "rx")


def test_non_numeric_stamp_and_seq(tmp_path: Path) -> None:
    _dump(tmp_path / "a", ["1 1.000000 ", "x 1.100000 "])
    with pytest.raises(YarpError, match="sequence number 'x'") as err:
        yarp.read_skin_dump(tmp_path / "a")
    assert err.value.line == 2
    lines = _arm_lines(3)
    lines[1] = lines[1].replace(lines[1].split()[1], "noon")
    _dump(tmp_path / "b", lines)
    with pytest.raises(YarpError, match="non-numeric field 'noon'") as err:
        yarp.read_vector_dump(tmp_path / "b")
    assert err.value.line == 2


@pytest.mark.parametrize("seq", ["500.0", "5e2", "+"])
def test_vector_seq_must_be_an_integer_on_every_line(tmp_path: Path, seq: str) -> None:
    # line 801, over 64 KiB into the file, is checked like the first one
    lines = _arm_lines(900)
    lines[800] = seq + lines[800][3:]
    assert sum(len(x) + 1 for x in lines[:800]) > 1 << 16
    _dump(tmp_path, lines)
    with pytest.raises(YarpError, match="is not an integer") as err:
        yarp.read_vector_dump(tmp_path)
    assert err.value.line == 801
    d = yarp.read_vector_dump(tmp_path, skip_bad=True)
    assert d.skipped_lines == [801] and len(d) == 899


@pytest.mark.parametrize("seq", ["9007199254740993", "-12345678901234567890", "9" * 5000])
def test_a_seq_too_large_to_read_exactly_is_refused(tmp_path: Path, seq: str) -> None:
    # beyond 2**53 the Vector reader's float64 matrix would round it (two lines reading alike), and
    # beyond 64 bits the skin reader's int64 array would overflow: both are refused by line
    lines = _arm_lines(4)
    lines[2] = seq + lines[2][1:]
    _dump(tmp_path / "v", lines)
    with pytest.raises(YarpError, match=r"sequence number .* is out of range") as err:
        yarp.read_vector_dump(tmp_path / "v")
    assert err.value.line == 3
    d = yarp.read_vector_dump(tmp_path / "v", skip_bad=True)
    assert d.skipped_lines == [3] and d.seq.tolist() == [0, 1, 3]
    _dump(tmp_path / "s", ["1 1.000000 ", f"{seq} 1.100000 ", "3 1.200000 "])
    with pytest.raises(YarpError, match=r"sequence number .* is out of range") as err:
        yarp.read_skin_dump(tmp_path / "s")
    assert err.value.line == 2
    assert yarp.read_skin_dump(tmp_path / "s", skip_bad=True).skipped_lines == [2]


def test_the_largest_exact_seq_is_read(tmp_path: Path) -> None:
    big = 2**53 - 1
    lines = _arm_lines(3)
    lines[1] = str(big) + lines[1][1:]
    _dump(tmp_path, lines)
    assert yarp.read_vector_dump(tmp_path).seq.tolist() == [0, big, 2]


def test_a_dump_written_in_parts_is_the_dump_written_at_once(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    n = 50
    tx = 10.0 + 0.02 * np.arange(n)
    rx = tx + rng.uniform(0.0002, 0.003, n)
    vals = rng.uniform(-90, 90, (n, 16))
    port = "/icubSim/left_arm/state:o"
    yarp.write_vector_dump(tmp_path / "whole", np.arange(n), tx, rx, vals, port=port)
    with yarp.DumpWriter(tmp_path / "parts", port=port) as w:
        for s, e in ((0, 7), (7, 7), (7, 50)):  # an empty part too
            w.write(yarp.vector_lines(np.arange(s, e), tx[s:e], rx[s:e], vals[s:e]))
    for name in ("data.log", "info.log"):
        assert (tmp_path / "parts" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()
    # parts with other stamps are refused, and a failure keeps the folder's files as they were
    before = {p.name: p.read_bytes() for p in (tmp_path / "whole").iterdir()}
    refused = pytest.raises(YarpError, match=r"lines with stamps tx after lines with tx\+rx")
    with refused, yarp.DumpWriter(tmp_path / "whole", port=port) as w:
        w.write(yarp.vector_lines([0], tx[:1], rx[:1], vals[:1]))
        w.write(yarp.vector_lines([1], tx[1:2], None, vals[1:2]))
    assert {p.name: p.read_bytes() for p in (tmp_path / "whole").iterdir()} == before
    with (
        pytest.raises(YarpError, match="no lines were written"),
        yarp.DumpWriter(tmp_path / "none", port=port),
    ):
        pass
    assert not list((tmp_path / "none").iterdir())


def test_wrong_joint_count(tmp_path: Path) -> None:
    lines = _arm_lines(5)
    lines[3] = lines[3].rsplit(" ", 1)[0]  # 15 values
    _dump(tmp_path, lines, "Type: Bottle;\nStamp: tx+rx;\n")
    with pytest.raises(YarpError, match="wrong joint count: 15 values") as err:
        yarp.read_vector_dump(tmp_path, expected_size=16)
    assert err.value.line == 4 and "16 values" in str(err.value)
    d = yarp.read_vector_dump(tmp_path, expected_size=16, skip_bad=True)
    assert d.skipped_lines == [4] and len(d) == 4
    # every line with 3 values where 16 are expected: the first line is named
    _dump(tmp_path / "torso", _arm_lines(3, size=3), "Type: Bottle;\nStamp: tx+rx;\n")
    with pytest.raises(YarpError, match="wrong joint count: 3 values") as err:
        yarp.read_vector_dump(tmp_path / "torso", expected_size=16)
    assert err.value.line == 1


def test_timestamps_going_backwards(tmp_path: Path) -> None:
    lines = _arm_lines(6)
    lines[4] = lines[4].replace(lines[4].split()[2], "9.000000")  # rx jumps back
    _dump(tmp_path, lines, "Type: Bottle;\nStamp: tx+rx;\n")
    with pytest.raises(YarpError, match="backwards") as err:
        yarp.read_vector_dump(tmp_path)
    assert err.value.line == 5 and "non-decreasing" in str(err.value)
    d = yarp.read_vector_dump(tmp_path, skip_bad=True, stamp="rx")
    assert d.skipped_lines == [5] and d.seq.tolist() == [0, 1, 2, 3, 5]
    skin = [f"{i} {2.0 - i:.6f} " for i in range(3)]
    _dump(tmp_path / "skin", skin)
    with pytest.raises(YarpError, match="backwards") as err:
        yarp.read_skin_dump(tmp_path / "skin")
    assert err.value.line == 2


def test_empty_file(tmp_path: Path) -> None:
    for reader in (yarp.read_vector_dump, yarp.read_skin_dump):
        _dump(tmp_path, b"")
        with pytest.raises(YarpError, match="empty file") as err:
            reader(tmp_path)
        assert err.value.line is None and err.value.path == str(tmp_path / "data.log")
        _dump(tmp_path, b"\n\n  \n")
        with pytest.raises(YarpError, match="empty file"):
            reader(tmp_path)


def test_missing_file(tmp_path: Path) -> None:
    for reader in (yarp.read_vector_dump, yarp.read_skin_dump, yarp.read_info):
        with pytest.raises(YarpError, match="file not found") as err:
            reader(tmp_path / "nowhere")
        assert "nowhere" in str(err.value)


def test_binary_garbage(tmp_path: Path) -> None:
    lines = [line.encode() for line in _arm_lines(4)]
    lines[1] = b"1 \x00\xff\xfe\x81 garbage \x07"
    _dump(tmp_path, b"\n".join(lines) + b"\n")
    with pytest.raises(YarpError, match="binary garbage") as err:
        yarp.read_vector_dump(tmp_path)
    assert err.value.line == 2
    assert yarp.read_vector_dump(tmp_path, skip_bad=True).skipped_lines == [2]
    rng = np.random.default_rng(0)
    _dump(tmp_path / "noise", rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    for reader in (yarp.read_vector_dump, yarp.read_skin_dump):
        with pytest.raises(YarpError):
            reader(tmp_path / "noise")


def test_bad_info_log(tmp_path: Path) -> None:
    _dump(tmp_path, _arm_lines(2), "Type: Bottle;\nsomething else\n")
    with pytest.raises(YarpError, match="unrecognised line") as err:
        yarp.read_info(tmp_path)
    assert err.value.line == 2 and err.value.path == str(tmp_path / "info.log")
    _dump(tmp_path, _arm_lines(2), "Type: Bottle;\nStamp: tx+tx;\n")
    with pytest.raises(YarpError, match="bad Stamp line"):
        yarp.read_info(tmp_path)
    _dump(tmp_path, ["1 1.000000 1.000100 ", "2 1.1 1.2 "], "Type: Bottle;\nStamp: rx;\n")
    with pytest.raises(YarpError, match="2 time stamp") as err:  # info says one stamp, lines have two
        yarp.read_skin_dump(tmp_path)
    assert err.value.line == 1 and "1 stamp(s)" in str(err.value)


def test_irregular_spacing_takes_the_line_path(tmp_path: Path) -> None:
    lines = _arm_lines(3)
    lines[1] = lines[1].replace(" ", "  ", 3) + " "
    d = yarp.read_vector_dump(_dump(tmp_path, ["", *lines]))
    assert d.seq.tolist() == [0, 1, 2] and d.line_numbers.tolist() == [2, 3, 4]
    assert d.values.shape == (3, 16)


def test_progress_bar_goes_to_stderr_and_can_be_silenced(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(yarp.core, "_PROGRESS_MIN_BYTES", 0)
    _dump(tmp_path, _arm_lines(3))
    yarp.read_vector_dump(tmp_path, progress=False)
    assert capsys.readouterr().err == ""
    yarp.read_vector_dump(tmp_path, progress=True)
    captured = capsys.readouterr()
    assert captured.out == "" and "B" in captured.err


def test_mixed_regular_and_irregular_skin_lines_keep_their_order(tmp_path: Path) -> None:
    c1 = yarp.parse_skin_payload(CONTACT_TEXT)[0]
    c2 = yarp.parse_skin_payload(FAKE_CONTACT_TEXT)[0]
    odd = CONTACT_TEXT.replace(" (12 13", "  ( 12 13")  # spacing YARP never writes: the line-by-line path
    lines = [
        f"1 1.000000 {FAKE_CONTACT_TEXT}",
        f"2 1.100000 {odd} {FAKE_CONTACT_TEXT}",
        f"3 1.200000 {CONTACT_TEXT}",
        "4 1.300000 ",
        f"5 1.400000 {FAKE_CONTACT_TEXT}  {odd}",
    ]
    d = yarp.read_skin_dump(_dump(tmp_path, lines))
    assert d.events == [(c2,), (c1, c2), (c1,), (), (c2, c1)]
    assert d.contact_line.tolist() == [0, 1, 1, 2, 4, 4]
    assert d.taxels.tolist() == [10000, *range(12, 24), 10000, *range(12, 24), 10000, *range(12, 24)]
    assert d.taxel_offsets.tolist() == [0, 1, 13, 14, 26, 27, 39]


def test_skipping_a_backwards_skin_line_drops_its_contacts(tmp_path: Path) -> None:
    c1 = yarp.parse_skin_payload(CONTACT_TEXT)[0]
    c2 = yarp.parse_skin_payload(FAKE_CONTACT_TEXT)[0]
    lines = [
        f"1 1.000000 {CONTACT_TEXT}",
        f"2 0.900000 {FAKE_CONTACT_TEXT} {CONTACT_TEXT}",
        f"3 1.200000 {FAKE_CONTACT_TEXT}",
    ]
    d = yarp.read_skin_dump(_dump(tmp_path, lines), skip_bad=True)
    assert d.skipped_lines == [2] and d.seq.tolist() == [1, 3]
    assert d.events == [(c1,), (c2,)]
    assert d.contact_line.tolist() == [0, 1] and d.taxels.tolist() == [*range(12, 24), 10000]


# ------------------------------------------------------------------------------------------ blocks


def _same_vector(a: yarp.VectorDump, b: yarp.VectorDump) -> None:
    assert a.seq.tolist() == b.seq.tolist() and a.line_numbers.tolist() == b.line_numbers.tolist()
    assert np.array_equal(a.values, b.values) and a.values.shape == b.values.shape
    for s in ("tx", "rx"):
        x, y = getattr(a, s), getattr(b, s)
        assert (x is None and y is None) or np.array_equal(x, y)
    assert a.skipped_lines == b.skipped_lines and a.stamps == b.stamps and a.stamp == b.stamp
    assert a.repeated_lines == b.repeated_lines


def _same_skin(a: yarp.SkinDump, b: yarp.SkinDump) -> None:
    assert a.seq.tolist() == b.seq.tolist() and a.line_numbers.tolist() == b.line_numbers.tolist()
    assert np.array_equal(a.time(), b.time()) and a.skipped_lines == b.skipped_lines
    assert a.repeated_lines == b.repeated_lines
    assert a.events == b.events and a.n_contacts.tolist() == b.n_contacts.tolist()
    assert a.taxel_line.tolist() == b.taxel_line.tolist()


@pytest.mark.parametrize("block_bytes", [1, 257, 4096])
def test_block_reads_equal_whole_reads(real_recording: Path, block_bytes: int) -> None:
    for port in PORTS[:3]:
        whole = yarp.read_vector_dump(real_recording / port)
        blocks = list(yarp.iter_vector_dump(real_recording / port, block_bytes=block_bytes))
        assert len(blocks) > 1
        _same_vector(yarp.vectors._concat_vectors(blocks), whole)
    whole = yarp.read_skin_dump(real_recording / "skin_events")
    blocks = list(yarp.iter_skin_dump(real_recording / "skin_events", block_bytes=block_bytes))
    assert len(blocks) > 1
    _same_skin(yarp.skin._concat_skin(blocks), whole)


def test_block_reads_of_irregular_and_truncated_files(tmp_path: Path) -> None:
    lines = _arm_lines(40)
    lines[7] = lines[7].replace(" ", "  ", 2)  # this block takes the line path
    lines.insert(20, "")
    data = ("\n".join(lines) + "\n").encode() + lines[3].encode()[:30]  # a cut last line
    _dump(tmp_path / "v", data)
    whole = yarp.read_vector_dump(tmp_path / "v", expected_size=16)
    assert whole.skipped_lines == [42] and len(whole) == 40
    for bb in (1, 100, 1000):
        _same_vector(
            yarp.vectors._concat_vectors(
                list(yarp.iter_vector_dump(tmp_path / "v", expected_size=16, block_bytes=bb))
            ),
            whole,
        )
    skin = [f"{i} {1.0 + i:.6f} {1.001 + i:.6f} {CONTACT_TEXT if i % 3 else ''}" for i in range(30)]
    _dump(tmp_path / "s", [*skin, skin[0][:60]], newline=False)
    whole_s = yarp.read_skin_dump(tmp_path / "s")
    assert whole_s.skipped_lines == [31] and len(whole_s) == 30
    for bb in (1, 333):
        _same_skin(yarp.skin._concat_skin(list(yarp.iter_skin_dump(tmp_path / "s", block_bytes=bb))), whole_s)


def test_blocks_check_order_and_repeats_across_block_edges(tmp_path: Path) -> None:
    lines = _arm_lines(30)
    lines[15] = lines[15].replace(lines[15].split()[2], "9.000000")  # rx jumps back
    _dump(tmp_path / "a", lines)
    for bb in (1, 64, 1 << 20):
        with pytest.raises(YarpError, match="backwards") as err:
            list(yarp.iter_vector_dump(tmp_path / "a", block_bytes=bb))
        assert err.value.line == 16
    lines = _arm_lines(30)
    lines.insert(11, lines[10])
    _dump(tmp_path / "b", lines)
    for bb in (1, 64, 1 << 20):
        for skip_bad in (False, True):
            d = yarp.vectors._concat_vectors(
                list(yarp.iter_vector_dump(tmp_path / "b", block_bytes=bb, skip_bad=skip_bad))
            )
            assert d.repeated_lines == [12] and d.skipped_lines == [] and d.seq.tolist() == list(range(30))
    skin = [f"{i} {1.0 + i:.6f} {1.001 + i:.6f} {CONTACT_TEXT}" for i in range(10)]
    skin.insert(5, skin[4])
    _dump(tmp_path / "s", skin)
    for bb in (1, 200, 1 << 20):
        d = yarp.skin._concat_skin(list(yarp.iter_skin_dump(tmp_path / "s", block_bytes=bb)))
        assert d.repeated_lines == [6] and d.skipped_lines == [] and len(d) == 10 and len(d.pressure) == 10


# skinManager on the robot writes each skinContactList it builds; two written before its envelope's
# stamp moves carry one envelope (seq, tx, rx) with different contacts. Lines of that shape, with the
# 2015 recording's contacts (body part 4, skin part 4: the right forearm; body part 3, skin part 1: the
# left hand):
SKIN_MANAGER_LINES = [
    f"4810 1589962021.254601 1589962021.254770 {CONTACT_TEXT}",
    f"4810 1589962021.254601 1589962021.254770 {FAKE_CONTACT_TEXT}",  # the same envelope, a new payload
    f"4810 1589962021.254601 1589962021.254770 {FAKE_CONTACT_TEXT}",  # the line before, again
    f"4811 1589962021.304650 1589962021.304801 {CONTACT_TEXT} {FAKE_CONTACT_TEXT}",
    "4811 1589962021.304650 1589962021.304801 ",  # the same envelope, the contacts gone
    f"4812 1589962021.354712 1589962021.354893 {CONTACT_TEXT}",
]


def test_repeated_envelopes_of_skin_manager_are_messages(tmp_path: Path) -> None:
    _dump(tmp_path, SKIN_MANAGER_LINES, info="Type: Bottle;\nStamp: tx+rx;\n")
    c1 = yarp.parse_skin_payload(CONTACT_TEXT)[0]
    c2 = yarp.parse_skin_payload(FAKE_CONTACT_TEXT)[0]
    d = yarp.read_skin_dump(tmp_path)
    assert d.line_numbers.tolist() == [1, 2, 4, 5, 6] and d.repeated_lines == [3] and d.skipped == 0
    assert d.seq.tolist() == [4810, 4810, 4811, 4811, 4812]
    assert d.events == [(c1,), (c2,), (c1, c2), (), (c1,)]
    rx = [1589962021.25477, 1589962021.25477, 1589962021.304801, 1589962021.304801, 1589962021.354893]
    assert d.time().tolist() == rx
    # a whole repeat is dropped in the line path too (irregular spacing sends the block there)
    _dump(tmp_path / "irregular", [line.replace(" ((", "  ((", 1) for line in SKIN_MANAGER_LINES])
    assert yarp.read_skin_dump(tmp_path / "irregular").repeated_lines == [3]


def test_repeated_envelopes_of_arm_states_are_messages(tmp_path: Path) -> None:
    lines = _arm_lines(5)
    head = " ".join(lines[2].split()[:3])
    lines.insert(3, head + " " + " ".join(["7.5"] * 16))  # the envelope of line 3, other values
    lines.insert(4, lines[3])  # and that line again
    lines += ["9 10.500000 10.500500" + " nan" * 16] * 2  # a repeat with NaN values (NaN equals NaN)
    _dump(tmp_path, lines)
    d = yarp.read_vector_dump(tmp_path)
    assert d.line_numbers.tolist() == [1, 2, 3, 4, 6, 7, 8] and d.repeated_lines == [5, 9]
    assert d.values[3].tolist() == [7.5] * 16 and d.skipped == 0

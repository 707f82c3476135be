"""Property tests of the skin-event parser and the dump writers/readers.

Only :class:`YarpError` may escape the parser, whatever the text; what the writer writes reads back as
the same contacts (floats compared after formatting in the written style).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bodyschema import yarp
from bodyschema.yarp import Contact, YarpError

SETTINGS = settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])

VALID_LINE = (
    "((10367 4 6 4) (0.05478 -0.016621 0.005421) (-36.109324 173.224348 -40.33275) "
    "(-0.731571 0.149861 -1.786777) (0.05478 -0.016621 0.005421) (0.189562 0.550594 -1.000573) "
    "(12 13 14 15 16 17 18 19 20 21 22 23) 180.799847) ((10368 3 6 1) (-0.056906 -0.019599 -0.006548) "
    "(166.265873 -67.992315 12.126566) (-1.872899 -1.26136 7.393757) (-0.056906 -0.019599 -0.006548) "
    "(-0.730163 0.123835 -0.943604) (10000) 180.799847)"
)
FAKE_LINE = (
    "((10368 3 6 1) (-0.056906 -0.019599 -0.006548) (166.265873 -67.992315 12.126566) "
    "(-1.872899 -1.26136 7.393757) (-0.056906 -0.019599 -0.006548) (-0.730163 0.123835 -0.943604) "
    "(10000) 180.799847)"
)
SKIN_ALPHABET = st.sampled_from(list("()  0123456789.-+eE\n\tnaifx")) | st.characters()


def _parse_only_yarp_errors(text: str) -> tuple[Contact, ...] | None:
    try:
        out = yarp.parse_skin_payload(text, path="fuzz.log", line=7)
    except YarpError as exc:
        assert exc.path == "fuzz.log" and exc.line == 7
        assert "fuzz.log, line 7" in str(exc)
        return None
    assert isinstance(out, tuple) and all(isinstance(c, Contact) for c in out)
    return out


@SETTINGS
@given(st.text(alphabet=SKIN_ALPHABET, max_size=300))
def test_random_text_raises_only_yarp_errors(text: str) -> None:
    _parse_only_yarp_errors(text)


@st.composite
def mutated(draw: st.DrawFn) -> str:
    text = VALID_LINE
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["delete", "insert", "replace", "cut"]))
        ch = draw(SKIN_ALPHABET)
        if op == "delete":
            text = text[:pos] + text[pos + 1 :]
        elif op == "insert":
            text = text[:pos] + ch + text[pos:]
        elif op == "replace":
            text = text[:pos] + ch + text[pos + 1 :]
        else:
            text = text[:pos]
    return text


@SETTINGS
@given(mutated())
def test_mutated_valid_lines_raise_only_yarp_errors(text: str) -> None:
    out = _parse_only_yarp_errors(text)
    if out is not None:
        assert len(out) <= 2 + text.count("((")


def test_valid_line_parses() -> None:
    out = _parse_only_yarp_errors(VALID_LINE)
    assert out is not None and [c.taxels for c in out] == [tuple(range(12, 24)), (10000,)]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(mutated(), min_size=1, max_size=4), st.booleans(), st.booleans())
def test_mutated_dump_files_raise_only_yarp_errors(
    payloads: list[str], skip_bad: bool, newline: bool
) -> None:
    text = "\n".join(f"{i} {1.0 + i:.6f} {1.0 + i:.6f} {p}" for i, p in enumerate(payloads))
    lines = [line for line in text.split("\n") if line.strip()]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "data.log"
        path.write_bytes((text + ("\n" if newline else "")).encode("utf-8", errors="surrogatepass"))
        try:
            d = yarp.read_skin_dump(path, skip_bad=skip_bad)
        except YarpError:
            assert not skip_bad
            return
        assert len(d) + d.skipped == len(lines)
        assert len(d.events) == len(d)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anyfloat = st.floats(width=64)
vec3 = st.tuples(anyfloat, anyfloat, anyfloat)
ints = st.integers(-(2**31), 2**31 - 1)
contacts = st.builds(
    Contact,
    ints,
    ints,
    ints,
    ints,
    vec3,
    vec3,
    vec3,
    vec3,
    vec3,
    st.lists(ints, max_size=14).map(tuple),
    anyfloat,
)


def _formatted(c: Contact, style: str) -> tuple:
    f = lambda v: tuple(yarp.format_float(x, style) for x in v)  # noqa: E731
    return (
        (c.contact_id, c.body_part, c.link, c.skin_part),
        f(c.cop), f(c.force), f(c.moment), f(c.geo_center), f(c.normal),
        c.taxels, yarp.format_float(c.pressure, style),
    )  # fmt: skip


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.lists(contacts, max_size=3), min_size=1, max_size=5),
    st.sampled_from(["yarp2", "yarp3"]),
    st.sampled_from(["tx", "rx", "both"]),
)
def test_skin_write_read_round_trip(events: list[list[Contact]], style: str, stamps: str) -> None:
    n = len(events)
    t = 1000.0 + 0.05 * np.arange(n)
    tx = t if stamps in ("tx", "both") else None
    rx = t + 0.001 if stamps in ("rx", "both") else None
    with tempfile.TemporaryDirectory() as tmp:
        yarp.write_skin_dump(tmp, np.arange(n) - 1, tx, rx, events, port="/fuzz:o", float_style=style)
        d = yarp.read_skin_dump(tmp)
    assert d.skipped == 0 and d.seq.tolist() == list(range(-1, n - 1))
    assert d.stamps == (("tx", "rx") if stamps == "both" else (stamps,))
    assert [[_formatted(c, style) for c in line] for line in d.events] == [
        [_formatted(c, style) for c in line] for line in events
    ]
    if style == "yarp3":  # 21 significant digits: every finite double comes back exactly
        got = np.array([c.pressure for line in d.events for c in line])
        want = np.array([c.pressure for line in events for c in line])
        assert np.array_equal(got, want, equal_nan=True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(1, 6).flatmap(
        lambda m: st.lists(st.lists(finite, min_size=m, max_size=m), min_size=1, max_size=6)
    ),
    st.sampled_from(["yarp2", "yarp3"]),
)
def test_vector_write_read_round_trip(rows: list[list[float]], style: str) -> None:
    values = np.array(rows)
    t = 5.0 + 0.02 * np.arange(len(rows))
    with tempfile.TemporaryDirectory() as tmp:
        yarp.write_vector_dump(tmp, np.arange(len(rows)), t, t + 1e-3, values, port="/v:o", float_style=style)
        d = yarp.read_vector_dump(tmp, expected_size=values.shape[1])
    assert d.values.shape == values.shape
    got = [[yarp.format_float(x, style) for x in r] for r in d.values.tolist()]
    assert got == [[yarp.format_float(x, style) for x in r] for r in rows]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400) | st.text(alphabet=st.sampled_from(list("0123456789. -\n()e")), max_size=400))
def test_readers_raise_only_yarp_errors_on_any_file(content: bytes | str) -> None:
    data = content if isinstance(content, bytes) else content.encode()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "data.log"
        path.write_bytes(data)
        for reader in (yarp.read_vector_dump, yarp.read_skin_dump):
            for skip_bad in (False, True):
                try:
                    d = reader(path, skip_bad=skip_bad)
                except YarpError:
                    continue
                assert len(d) + d.skipped <= data.count(b"\n") + 1


def _outcome(read, *args, **kw):
    """What a read gives: ("error", line, message) or ("ok", line numbers, skipped lines, repeated lines,
    times, stamps)."""
    try:
        d = read(*args, **kw)
    except YarpError as exc:
        return ("error", exc.line, exc.message)
    return ("ok", d.line_numbers.tolist(), d.skipped_lines, d.repeated_lines, d.time().tolist(), d.stamps)


def _same_outcome(blocks: tuple, whole: tuple) -> None:
    """Block reads give what the whole read gives; of several bad lines, the whole read reports its
    first parse error before any order error, a block read the first bad line of the first block that
    has one, so never a later line."""
    assert blocks[0] == whole[0], (blocks, whole)
    if whole[0] == "ok":
        assert blocks == whole
    else:
        assert (blocks[1] is None and whole[1] is None) or blocks[1] <= whole[1], (blocks, whole)


GOOD = "{i} {t:.6f} {r:.6f} 1.5 -2.0 3.25"
OTHER_SHAPES = [
    "{i} {t:.6f} {r:.6f}  1.5 -2.0 3.25",  # irregular spacing: the line path
    "{i} {t:.6f} {r:.6f} 1.5 -2.0",  # a wrong count
    "{i} {t:.6f} {r:.6f} 1.5 x 3.25",  # non-numeric
    "",
    "{i} 1.000000 1.000100 1.5 -2.0 3.25",  # backwards after the first lines
]


@st.composite
def vector_lines(draw: st.DrawFn) -> list[str]:
    """Line shapes of a vector dump whose first line, and a strict majority, have the right layout.

    The majority is built in, not filtered for: ``n_other`` other shapes take ``n_other`` places among
    ``2 * n_other + 1 + extra`` lines, the rest are good, and the first line is always good.
    """
    others = draw(st.lists(st.sampled_from(OTHER_SHAPES), max_size=14))
    n = 2 * len(others) + 1 + draw(st.integers(0, 8))
    places = draw(st.permutations(range(1, n)))[: len(others)]
    shapes = [GOOD] * n
    for place, shape in zip(places, others, strict=True):
        shapes[place] = shape
    return shapes


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vector_lines(), st.integers(1, 300), st.booleans(), st.booleans(), st.booleans())
def test_vector_blocks_read_as_the_whole_file(
    shapes: list[str], block: int, skip_bad: bool, dup: bool, cut: bool
) -> None:
    # the first line, and most lines, have the right layout: the whole read settles the field count by
    # the majority of the lines, a block read by its first block
    assert shapes[0] == GOOD and 2 * sum(s == GOOD for s in shapes) > len(shapes)
    lines = [s.format(i=i, t=2.0 + 0.02 * i, r=2.0005 + 0.02 * i) for i, s in enumerate(shapes)]
    if dup and lines:
        lines.insert(len(lines) // 2, lines[len(lines) // 2])
    data = "\n".join(lines).encode() + (b"" if cut else b"\n")
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "data.log").write_bytes(data)
        # the info.log's Stamp line settles the stamp count: without it a line of the wrong count can
        # also read as a line of the other stamp layout, and a whole read settles that by the majority of
        # the file, a block read by its first block (the same for files under a block, 8 MiB)
        (Path(tmp) / "info.log").write_text("Type: Bottle;\nStamp: tx+rx;\n", encoding="utf-8")
        whole = _outcome(yarp.read_vector_dump, tmp, skip_bad=skip_bad, expected_size=3)
        blocks = _outcome(
            lambda: yarp.vectors._concat_vectors(
                list(yarp.iter_vector_dump(tmp, skip_bad=skip_bad, expected_size=3, block_bytes=block))
            )
        )
    _same_outcome(blocks, whole)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.sampled_from(["ok", "empty", "bad", "back", "dup", "twice", "blank"]), min_size=1, max_size=25
    ),
    st.integers(1, 900),
    st.booleans(),
)
def test_skin_blocks_read_as_the_whole_file(kinds: list[str], block: int, skip_bad: bool) -> None:
    lines = []
    for i, k in enumerate(kinds):
        t = 3.0 + 0.05 * i
        head = f"{i} {t:.6f} {t + 0.001:.6f} "
        lines.append(
            {
                "ok": head + VALID_LINE,
                "empty": head,
                "bad": head + VALID_LINE[:-9],
                "back": f"{i} 1.000000 1.001000 " + VALID_LINE,
                "dup": lines[-1] if lines else head,
                # the envelope of the line before with another payload: a second message
                "twice": (lines[-1].split("(", 1)[0] if lines and lines[-1] else head) + FAKE_LINE,
                "blank": "",
            }[k]
        )
    data = ("\n".join(lines) + "\n").encode()
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "data.log").write_bytes(data)
        whole = _outcome(yarp.read_skin_dump, tmp, skip_bad=skip_bad)
        blocks = _outcome(
            lambda: yarp.skin._concat_skin(
                list(yarp.iter_skin_dump(tmp, skip_bad=skip_bad, block_bytes=block))
            )
        )
    _same_outcome(blocks, whole)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.sampled_from(["new", "same_envelope", "repeat"]), min_size=1, max_size=30),
    st.integers(1, 700),
)
def test_repeated_envelopes_are_messages_and_whole_repeats_are_counted(kinds: list[str], block: int) -> None:
    """skinManager's pattern: a new envelope, the same envelope with another payload (a message), or the
    line before again byte for byte (a repeat). Every message is kept in order, every repeat counted, for
    any block size; the arm-state reader follows the same rule."""
    payloads = [VALID_LINE, FAKE_LINE, ""]
    skin, arm, messages, repeats = [], [], [], []
    seq, t, p = 0, 5.0, 0
    for no, kind in enumerate(["new", *kinds], start=1):
        if kind == "repeat":
            skin.append(skin[-1])
            arm.append(arm[-1])
            repeats.append(no)
            continue
        if kind == "new":
            seq, t = seq + 1, t + 0.01
        p += 1
        head = f"{seq} {t:.6f} {t + 0.0005:.6f}"
        skin.append(f"{head} {payloads[p % 3]}")
        arm.append(f"{head} {p}.5 -2.0 3.25")
        messages.append(no)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "s").mkdir()
        (Path(tmp) / "a").mkdir()
        (Path(tmp) / "s" / "data.log").write_text("\n".join(skin) + "\n")
        (Path(tmp) / "a" / "data.log").write_text("\n".join(arm) + "\n")
        for info in ("s", "a"):
            (Path(tmp) / info / "info.log").write_text("Type: Bottle;\nStamp: tx+rx;\n")
        d = yarp.skin._concat_skin(list(yarp.iter_skin_dump(Path(tmp) / "s", block_bytes=block)))
        v = yarp.vectors._concat_vectors(list(yarp.iter_vector_dump(Path(tmp) / "a", block_bytes=block)))
    for dump in (d, v):
        assert dump.line_numbers.tolist() == messages
        assert dump.repeated_lines == repeats and dump.skipped_lines == []
    assert d.n_contacts.tolist() == [(2, 1, 0)[(i + 1) % 3] for i in range(len(messages))]
    assert v.values[:, 0].tolist() == [i + 1.5 for i in range(len(messages))]


_DOUBLES = st.one_of(
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 59.0, 1e21, float("nan"), float("inf"), -float("inf")]),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    runs=st.lists(
        st.tuples(st.lists(_DOUBLES, min_size=3, max_size=3), st.integers(1, 60)), min_size=1, max_size=8
    ),
    varying=st.integers(0, 3),
    style=st.sampled_from(yarp.FLOAT_STYLES),
    seed=st.integers(0, 2**32 - 1),
)
def test_columns_of_runs_read_as_every_value_formatted_alone(runs, varying, style, seed) -> None:
    """A Vector dump's columns that hold runs of one double (the hand joints) are formatted a run at a
    time: the lines are the same bytes as with every value formatted alone (-0.0 beside 0.0 included)."""
    const = np.vstack([np.tile(np.array(v, dtype=np.float64), (k, 1)) for v, k in runs])
    vals = np.hstack([np.random.default_rng(seed).normal(size=(len(const), varying)) * 100, const])
    n = len(vals)
    lines = yarp.vector_lines(np.arange(n), 1.5e9 + np.arange(n) * 0.01, None, vals, float_style=style)
    want = [" ".join(yarp.format_float(x, style) for x in row) for row in vals.tolist()]
    assert [ln.split(" ", 2)[2] for ln in lines.text.splitlines()] == want

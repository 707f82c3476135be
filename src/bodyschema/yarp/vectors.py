"""Vector dumps (an arm's or the torso's joint state, deg): read in blocks, read whole, write.

The layout and its checks are described in :mod:`bodyschema.yarp`.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from bodyschema.yarp.core import (
    _FLOAT_RE,
    _MAX_LATENCY_S,
    _SEQ_EXPECTED,
    BLOCK_BYTES,
    DumpInfo,
    DumpWriter,
    Lines,
    VectorDump,
    YarpError,
    _bad_text,
    _cat,
    _check_order,
    _data_path,
    _format_many,
    _headers,
    _info_for,
    _joined,
    _last_key,
    _line_blocks,
    _repeats,
    _resolve_stamps,
    _seq_problem,
)


def _fast_matrix(raw: bytes) -> np.ndarray | None:
    """All lines as one (n, nf) float matrix, when every line is ``tok tok ... tok`` with single spaces and
    the same field count and every token a number; else None (the caller parses line by line)."""
    if not raw or raw[0] in b" \n" or b"\r" in raw or b"\t" in raw:
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    nl = np.flatnonzero(buf == 10)
    sp = np.flatnonzero(buf == 32)
    if len(nl) == 0 or nl[-1] != len(buf) - 1:
        return None
    # no double spaces, no blank lines, no space at a line's start or end
    if (np.diff(sp) == 1).any() or (np.diff(nl) == 1).any() or (buf[nl - 1] == 32).any():
        return None
    if (buf[nl[:-1] + 1] == 32).any():
        return None
    per_line = np.diff(np.searchsorted(sp, nl), prepend=0) + 1
    nf = int(per_line[0])
    if nf < 2 or not (per_line == nf).all():
        return None
    # seq, the first field of every line, must be written as an integer of at most 15 characters (exact
    # in float64; longer ones take the line-by-line path)
    starts = np.concatenate([[0], nl[:-1] + 1])
    width = sp[:: nf - 1] - starts  # the first space of line i is space i * (nf - 1)
    if width.max() > 15:
        return None
    cols = np.arange(int(width.max()))
    inside = cols < width[:, None]
    chars = buf[np.minimum(starts[:, None] + cols, len(buf) - 1)]
    digit = (chars >= 48) & (chars <= 57)
    sign = (cols == 0) & ((chars == 45) | (chars == 43)) & (width[:, None] > 1)
    if not np.all(digit | sign | ~inside):
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            flat = np.fromstring(raw, dtype=np.float64, sep=" ")
        except (ValueError, DeprecationWarning):
            return None
    if flat.size != len(nl) * nf:
        return None
    return flat.reshape(len(nl), nf)


def _guess_two_stamps(mat: np.ndarray) -> bool:
    """Whether the 2nd and 3rd fields look like (tx, rx): on at least 90 % of the lines
    0 <= rx - tx < 5 s, and the 2nd field never decreases."""
    if mat.shape[1] < 3 or len(mat) == 0:
        return False
    a, b = mat[:, 1], mat[:, 2]
    lat = b - a
    close = np.isfinite(lat) & (lat >= 0) & (lat < _MAX_LATENCY_S)
    return bool(close.mean() >= 0.9 and np.all(np.diff(a) >= 0))


def iter_vector_dump(
    folder_or_data_path: str | os.PathLike[str],
    *,
    stamp: str | None = None,
    expected_size: int | None = None,
    skip_bad: bool = False,
    progress: bool = False,
    block_bytes: int = BLOCK_BYTES,
) -> Iterator[VectorDump]:
    """Read a Vector dump in blocks of about ``block_bytes`` of text, in constant memory.

    Each yielded :class:`VectorDump` holds the next lines (``line_numbers`` of the whole file) and the
    lines skipped among them. The checks are those of :func:`read_vector_dump`, across blocks: the
    field and stamp counts are settled on the first block with a parsed line, time stamps must not go
    backwards from one block to the next, and a line that repeats the line before it whole (the same
    seq, stamps and values) is dropped and counted in ``repeated_lines``.
    """
    path = _data_path(folder_or_data_path)
    info = _info_for(path)
    base = 0  # lines before the current block
    nf: int | None = None  # fields per line, once settled
    ns = 0
    stamps: tuple[str, ...] = ()
    all_bad = False
    runmax = -np.inf
    prev: tuple[float, ...] | None = None  # the envelope of the last kept line so far
    prev_values: np.ndarray | None = None  # and its values
    with _line_blocks(path, block_bytes, progress) as blocks:
        for raw, end, truncated, last in blocks:
            n_lines = raw.count(b"\n", 0, end)
            skipped: list[int] = [base + n_lines + 1] if truncated else []
            mat = _fast_matrix(raw[:end])
            if mat is not None and (nf is None or mat.shape[1] == nf):
                line_numbers = base + np.arange(1, len(mat) + 1, dtype=np.int64)
            else:
                text = raw[:end].decode("utf-8", errors="replace")
                mat, line_numbers, bad = _slow_matrix(
                    text, path, info, expected_size, skip_bad, nf=nf, base=base, last_block=last
                )
                skipped.extend(bad)
            base += n_lines
            if nf is None:
                bnf = mat.shape[1] if mat.ndim == 2 else 0
                ns = _count_stamps(mat, bnf, info, expected_size)
                stamps = _resolve_stamps(info, ns, path, int(line_numbers[0]) if len(line_numbers) else None)
                m = bnf - 1 - ns
                if len(mat):  # the first block with parsed lines settles the layout
                    nf = bnf
                    all_bad = m < 0 or (expected_size is not None and m != expected_size)
                    if all_bad and not skip_bad:
                        first = int(line_numbers[0])
                        if m < 0:
                            raise YarpError(
                                "line has no time stamp",
                                path=path,
                                line=first,
                                expected="'seq stamp [stamp] values'",
                            )
                        raise YarpError(
                            f"wrong joint count: {m} values",
                            path=path,
                            line=first,
                            expected=f"{expected_size} values",
                        )
                else:
                    width = expected_size if expected_size is not None else max(m, 0)
                    mat = np.zeros((0, 1 + ns + width))
            if all_bad:  # every line has the wrong layout: each is a counted skip
                skipped.extend(int(x) for x in line_numbers)
                mat = np.zeros((0, 1 + ns + (expected_size if expected_size is not None else 0)))
                line_numbers = line_numbers[:0]
            cols = {s: mat[:, 1 + i] for i, s in enumerate(stamps)}
            chosen, keep, back, runmax = _check_order(cols, stamp, line_numbers, path, skip_bad, runmax)
            skipped.extend(back)
            if len(keep) != len(mat):
                mat, line_numbers = mat[keep], line_numbers[keep]
                cols = {s: mat[:, 1 + i] for i, s in enumerate(stamps)}
            values = mat[:, 1 + ns :]
            same = functools.partial(_same_rows, values, first_before=prev_values)
            keep, repeated = _repeats(mat[:, 0], cols, line_numbers, prev, same)
            if repeated:
                mat, line_numbers = mat[keep], line_numbers[keep]
                cols = {s: mat[:, 1 + i] for i, s in enumerate(stamps)}
            if len(mat):
                prev, prev_values = _last_key(mat[:, 0], cols), mat[-1, 1 + ns :]
            yield VectorDump(
                path=str(path),
                seq=mat[:, 0].astype(np.int64),
                tx=np.ascontiguousarray(cols["tx"]) if "tx" in cols else None,
                rx=np.ascontiguousarray(cols["rx"]) if "rx" in cols else None,
                values=np.ascontiguousarray(mat[:, 1 + ns :]),
                skipped=len(skipped),
                skipped_lines=sorted(skipped),
                stamps=stamps,
                stamp=chosen,
                line_numbers=line_numbers,
                info=info,
                repeated_lines=repeated,
            )


def _same_rows(values: np.ndarray, idx: np.ndarray, first_before: np.ndarray | None) -> np.ndarray:
    """Whether row ``i`` of ``values`` equals the row before (row 0: ``first_before``), for each ``i`` in
    ``idx``; NaN equals NaN (a dumper writes both ``nan``)."""
    if first_before is None:
        first_before = np.full(values.shape[1], np.nan)
    rows = values[idx]
    before = np.where((idx > 0)[:, None], values[np.maximum(idx - 1, 0)], first_before[None, :])
    return np.all((rows == before) | (np.isnan(rows) & np.isnan(before)), axis=1)


def read_vector_dump(
    folder_or_data_path: str | os.PathLike[str],
    *,
    stamp: str | None = None,
    expected_size: int | None = None,
    skip_bad: bool = False,
    progress: bool = False,
) -> VectorDump:
    """Read a dump of Vector messages (e.g. an arm state, 16 values in deg) into arrays.

    ``stamp``: which stamp must not go backwards and :meth:`VectorDump.time` returns (None: rx when
    present, else the only one). ``expected_size``: the number of values per line (None: whatever the
    lines agree on). Raises :class:`YarpError` on a bad line unless ``skip_bad``. The whole dump is held
    in memory; :func:`iter_vector_dump` reads it block by block.
    """
    blocks = list(
        iter_vector_dump(
            folder_or_data_path,
            stamp=stamp,
            expected_size=expected_size,
            skip_bad=skip_bad,
            progress=progress,
        )
    )
    return _concat_vectors(blocks)


def _concat_vectors(blocks: list[VectorDump]) -> VectorDump:
    """One :class:`VectorDump` of consecutive blocks of a dump."""
    full, shared = _joined(blocks)
    return VectorDump(**shared, values=_cat([b.values for b in full]))


def _known_stamps(info: DumpInfo | None, nf: int, expected_size: int | None) -> int | None:
    """Stamps per line of ``nf`` fields, where info.log's ``Stamp:`` line or ``expected_size`` settles
    it; else None."""
    if info is not None and info.stamps is not None:
        return len(info.stamps)
    if expected_size is not None and nf - 1 - expected_size in (1, 2):
        return nf - 1 - expected_size
    return None


def _count_stamps(mat: np.ndarray, nf: int, info: DumpInfo | None, expected_size: int | None) -> int:
    """Stamps per line: settled by :func:`_known_stamps`, else guessed from the line structure."""
    known = _known_stamps(info, nf, expected_size)
    if known is not None:
        return known
    return 2 if _guess_two_stamps(mat) else 1


def _slow_matrix(
    body: str,
    path: Path,
    info: DumpInfo | None,
    expected_size: int | None,
    skip_bad: bool,
    *,
    nf: int | None = None,
    base: int = 0,
    last_block: bool = True,
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Line-by-line parse: the matrix of good lines, their numbers and the numbers of skipped ones.

    ``nf``: fields per line when earlier blocks settled it (else the lines' majority); ``base``: lines
    before this block; ``last_block``: the block holds the file's last line (which may be cut short)."""
    lines = body.split("\n")[:-1]
    tokens: list[tuple[int, list[str]]] = []
    bad: list[int] = []

    def fail(no: int, message: str, expected: str) -> None:
        if not skip_bad:
            raise YarpError(message, path=path, line=no, expected=expected)
        bad.append(no)

    for no, line in enumerate(lines, start=base + 1):
        if not line.strip():
            continue
        garbage = _bad_text(line)
        if garbage:
            fail(no, garbage, "a text line 'seq stamp [stamp] values...'")
            continue
        toks = line.split()
        problem = _seq_problem(toks[0])
        if problem:
            fail(no, problem, _SEQ_EXPECTED)
            continue
        wrong = next((t for t in toks[1:] if not _FLOAT_RE.fullmatch(t)), None)
        if wrong is not None:
            fail(no, f"non-numeric field {wrong[:40]!r}", "numbers only (a Vector of doubles)")
            continue
        tokens.append((no, toks))
    if not tokens:
        return np.zeros((0, 1 + (expected_size or 0) + 2)), np.zeros(0, dtype=np.int64), bad
    counts = np.array([len(t) for _, t in tokens])
    if nf is None and info is not None and info.stamps is not None and expected_size is not None:
        nf = 1 + len(info.stamps) + expected_size
    elif nf is None and expected_size is not None:
        cands = [1 + s + expected_size for s in (2, 1)]
        nf = max(cands, key=lambda c: int((counts == c).sum()))
    elif nf is None:
        values, freq = np.unique(counts, return_counts=True)
        nf = int(values[np.argmax(freq)])
    good: list[tuple[int, list[str]]] = []
    last_no = tokens[-1][0]
    ns = _known_stamps(info, nf, expected_size)
    for no, toks in tokens:
        if len(toks) != nf:
            if last_block and no == last_no and len(toks) < nf:
                bad.append(no)  # the dumper was stopped in the middle of this line
                continue
            if ns is not None:
                fail(no, f"wrong joint count: {len(toks) - 1 - ns} values", f"{nf - 1 - ns} values")
            else:
                fail(no, f"wrong field count: {len(toks)} fields", f"{nf} fields, as on the other lines")
            continue
        good.append((no, toks))
    mat = np.array([[float(x) for x in toks] for _, toks in good], dtype=np.float64).reshape(len(good), nf)
    return mat, np.array([no for no, _ in good], dtype=np.int64), bad


def vector_lines(
    seq: Sequence[int] | np.ndarray,
    tx: Sequence[float] | np.ndarray | None,
    rx: Sequence[float] | np.ndarray | None,
    values: np.ndarray,
    *,
    float_style: str = "yarp3",
    folder: object = None,
) -> Lines:
    """Vector dump lines ``seq tx rx v_1 ... v_m``: ``seq`` (n,), ``tx``/``rx`` (n,) stamps in s (either
    may be None: one-stamp lines), ``values`` (n, m) written with ``float_style``. ``folder`` names the
    dump in errors."""
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 2:
        raise YarpError(f"values have shape {vals.shape}", path=folder, expected="an (n, m) array")
    headers, stamps, first, last = _headers(folder, seq, tx, rx, len(vals))
    rows = _value_texts(vals, float_style)
    text = "".join(h + " ".join(row) + "\n" for h, row in zip(headers, rows, strict=True))
    return Lines(text, stamps, first, last)


#: A column whose runs of one double are at most this share of its rows is formatted a run at a time.
RUN_SHARE = 0.125


def _value_texts(vals: np.ndarray, style: str) -> list[list[str]]:
    """The (n, m) doubles ``vals`` as text, row by row (:func:`~bodyschema.yarp.core.format_float`). A
    column made of few runs of one double (a hand joint, constant over a trajectory) is formatted once
    per run; the other columns together, value by value. A double's text depends on its 64 bits alone,
    so the text is the same either way (runs are compared bit for bit: ``-0.0`` and ``0.0`` differ)."""
    n, m = vals.shape
    out = np.empty((n, m), dtype=object)
    varying = []
    for j in range(m):
        col = np.ascontiguousarray(vals[:, j])
        bits = col.view(np.uint64)
        starts = np.flatnonzero(np.concatenate([[True], bits[1:] != bits[:-1]])) if n else np.arange(0)
        if n and len(starts) <= RUN_SHARE * n:
            texts = np.array(_format_many(col[starts], style), dtype=object)
            out[:, j] = np.repeat(texts, np.diff(np.append(starts, n)))
        else:
            varying.append(j)
    if varying:
        out[:, varying] = np.array(_format_many(vals[:, varying], style), dtype=object).reshape(
            n, len(varying)
        )
    return out.tolist()


def write_vector_dump(
    folder: str | os.PathLike[str],
    seq: Sequence[int] | np.ndarray,
    tx: Sequence[float] | np.ndarray | None,
    rx: Sequence[float] | np.ndarray | None,
    values: np.ndarray,
    *,
    port: str,
    float_style: str = "yarp3",
    info_events: Sequence[tuple[float, str, str]] | None = None,
    stamp_line: bool = True,
) -> None:
    """Write ``data.log`` and ``info.log`` of a Vector dump into ``folder``, atomically: the lines of
    :func:`vector_lines`; ``info_events`` and ``stamp_line`` as :class:`~bodyschema.yarp.core.DumpWriter`
    takes them. A long dump can be written in parts with a ``DumpWriter`` instead."""
    lines = vector_lines(seq, tx, rx, values, float_style=float_style, folder=folder)
    with DumpWriter(folder, port=port, info_events=info_events, stamp_line=stamp_line) as w:
        w.write(lines)

"""``skinContactList`` dumps (skin events): parse one payload, read in blocks, read whole, write.

The layout and its checks are described in :mod:`bodyschema.yarp`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bodyschema.yarp.core import (
    _FLOAT_RE,
    _SEQ_EXPECTED,
    BLOCK_BYTES,
    Contact,
    DumpInfo,
    DumpWriter,
    Lines,
    SkinDump,
    Vec3,
    YarpError,
    _bad_text,
    _cat,
    _check_order,
    _data_path,
    _float,
    _format_many,
    _headers,
    _info_for,
    _int,
    _joined,
    _last_key,
    _line_blocks,
    _repeats,
    _resolve_stamps,
    _seq_problem,
    _show,
    _UnclosedError,
)

_I = r"-?[0-9]{1,15}"  # up to 15 digits: exact through float64; longer ones take the line path
_F = r"-?(?:[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?|inf|nan)"
_V3 = rf"\({_F} {_F} {_F}\)"


def _contact_pattern(capture: bool) -> str:
    """Regex of one contact exactly as YARP writes it; with ``capture``: groups ids, the 5 vectors,
    taxel ids, pressure."""
    g = "(" if capture else "(?:"
    ids = rf"{g}{_I} {_I} {_I} {_I})"
    vectors = rf"{g}{_V3} {_V3} {_V3} {_V3} {_V3})"
    taxels = rf"{g}(?:{_I}(?: {_I})*)?)"
    return rf"\(\({ids}\) {vectors} \({taxels}\) {g}{_F})\)"


_CONTACT = _contact_pattern(True)
_CONTACT_NG = _contact_pattern(False)
_CONTACT_RE = re.compile(_CONTACT)
_SKIN_LINE_RE = re.compile(rf"({_I}) ({_F})(?: ({_F}))? ((?:{_CONTACT_NG}(?: {_CONTACT_NG})*)?)")
_PAREN_TABLE = str.maketrans("()", "  ")


def _tokenize(text: str, path: object, line: int | None) -> list[object]:
    """Nested lists of atom strings from a Bottle's text; raises on unbalanced parentheses."""
    stack: list[list[object]] = [[]]
    for tok in re.findall(r"\(|\)|[^\s()]+", text):
        if tok == "(":
            stack.append([])
        elif tok == ")":
            if len(stack) == 1:
                raise YarpError(
                    "unbalanced parentheses: ')' without '('",
                    path=path,
                    line=line,
                    expected="balanced '(' ')'",
                )
            inner = stack.pop()
            stack[-1].append(inner)
        else:
            stack[-1].append(tok)
    if len(stack) != 1:
        raise _UnclosedError(
            f"unbalanced parentheses: {len(stack) - 1} '(' not closed",
            path=path,
            line=line,
            expected="balanced '(' ')'",
        )
    return stack[0]


_CONTACT_SHAPE = (
    "((contactId bodyPart linkNumber skinPart) (CoP x y z) (F x y z) (M x y z) (geoCenter x y z) "
    "(normal x y z) (taxelId ...) pressure)"
)


_VEC_NAMES = ("CoP", "force", "moment", "geoCenter", "normal")


def parse_skin_payload(
    text: str, *, path: str | os.PathLike[str] | None = None, line: int | None = None
) -> tuple[Contact, ...]:
    """Parse the text of a ``skinContactList`` (zero or more contacts; empty text = no contact).

    Every problem raises :class:`YarpError` naming ``path``/``line`` and the expected contact shape.
    """
    try:
        items = _tokenize(text, path, line)
    except RecursionError as exc:  # pragma: no cover - the tokenizer is iterative
        raise YarpError("nesting too deep", path=path, line=line, expected=_CONTACT_SHAPE) from exc
    contacts: list[Contact] = []
    for k, item in enumerate(items, start=1):
        where = f"contact {k}"
        if not isinstance(item, list) or len(item) != 8:
            got = f"{len(item)} fields" if isinstance(item, list) else repr(str(item)[:40])
            raise YarpError(f"{where} has {got}", path=path, line=line, expected=_CONTACT_SHAPE)
        head, *vecs, tax, press = item
        if not isinstance(head, list) or len(head) != 4:
            raise YarpError(
                f"{where}: bad id group",
                path=path,
                line=line,
                expected="(contactId bodyPart linkNumber skinPart)",
            )
        ids = [_int(t, f"{where} id field", path, line) for t in head]
        v3: list[Vec3] = []
        for name, v in zip(_VEC_NAMES, vecs, strict=True):
            if not isinstance(v, list) or len(v) != 3:
                raise YarpError(f"{where}: bad {name}", path=path, line=line, expected=f"({name} x y z)")
            x, y, z = (_float(t, f"{where} {name}", path, line) for t in v)
            v3.append((x, y, z))
        if not isinstance(tax, list):
            raise YarpError(
                f"{where}: taxel ids are {_show(tax)}", path=path, line=line, expected="(taxelId ...)"
            )
        taxels = tuple(_int(t, f"{where} taxel id", path, line) for t in tax)
        pressure = _float(press, f"{where} pressure", path, line)
        contacts.append(Contact(ids[0], ids[1], ids[2], ids[3], *v3, taxels, pressure))
    return tuple(contacts)


@dataclass
class _SkinParts:
    """Collected per-line results before they become flat arrays."""

    rows: list[tuple[int, int, tuple[float, ...]]] = field(default_factory=list)  # (line no, seq, stamps)
    payloads: list[str] = field(default_factory=list)  # per row, its payload text
    fast: list[tuple[int, str]] = field(default_factory=list)  # (row, payload)
    slow: list[tuple[int, tuple[Contact, ...]]] = field(default_factory=list)


def _skin_header(line: str, path: Path, no: int) -> tuple[int, tuple[float, ...], str]:
    cut = line.find("(")
    head, payload = (line, "") if cut < 0 else (line[:cut], line[cut:])
    toks = head.split()
    if len(toks) < 2:
        raise YarpError("line has no time stamp", path=path, line=no, expected="'seq stamp [stamp] payload'")
    problem = _seq_problem(toks[0])
    if problem:
        raise YarpError(problem, path=path, line=no, expected=_SEQ_EXPECTED)
    for t in toks[1:]:
        if not _FLOAT_RE.fullmatch(t):
            raise YarpError(
                f"non-numeric field {t[:40]!r} before the payload",
                path=path,
                line=no,
                expected="1 or 2 numeric time stamps, then '((' contacts",
            )
    if len(toks) > 3:
        raise YarpError(
            f"{len(toks) - 1} numbers between seq and the payload",
            path=path,
            line=no,
            expected="1 or 2 time stamps, then '((' contacts",
        )
    return int(toks[0]), tuple(float(t) for t in toks[1:]), payload


def _skin_lines(
    lines: list[str],
    base: int,
    last: int | None,
    path: Path,
    ns_expected: int | None,
    skip_bad: bool,
    skipped: list[int],
) -> tuple[_SkinParts, int | None]:
    """Parse a block of skin lines (numbered from ``base + 1``; ``last``: the file's last line number when
    the block holds it) into :class:`_SkinParts`, appending the numbers of skipped lines to ``skipped``.
    Returns the parts and the stamps per line, once known."""
    parts = _SkinParts()
    for no, line in enumerate(lines, start=base + 1):
        m = _SKIN_LINE_RE.fullmatch(line)
        if m is not None:
            stamps = (float(m.group(2)),) if m.group(3) is None else (float(m.group(2)), float(m.group(3)))
            if ns_expected is None:
                ns_expected = len(stamps)
            if len(stamps) == ns_expected:
                parts.fast.append((len(parts.rows), m.group(4)))
                parts.rows.append((no, int(m.group(1)), stamps))
                parts.payloads.append(m.group(4))
                continue
        if not line.strip():
            continue
        try:
            garbage = _bad_text(line)
            if garbage:
                raise YarpError(
                    garbage, path=path, line=no, expected="a text line 'seq stamp [stamp] contacts'"
                )
            seq, stamps, payload = _skin_header(line, path, no)
            if ns_expected is None:
                ns_expected = len(stamps)
            if len(stamps) != ns_expected:
                raise YarpError(
                    f"{len(stamps)} time stamp(s)",
                    path=path,
                    line=no,
                    expected=f"{ns_expected} stamp(s), as on the other lines",
                )
            contacts = parse_skin_payload(payload, path=path, line=no)
        except YarpError as exc:
            # an unclosed last line: the dumper was stopped in the middle of it, always a counted skip
            if not skip_bad and not (no == last and isinstance(exc, _UnclosedError)):
                raise
            skipped.append(no)
            continue
        parts.slow.append((len(parts.rows), contacts))
        parts.rows.append((no, seq, stamps))
        parts.payloads.append(payload.strip())
    return parts, ns_expected


def iter_skin_dump(
    folder_or_data_path: str | os.PathLike[str],
    *,
    stamp: str | None = None,
    skip_bad: bool = False,
    progress: bool = False,
    block_bytes: int = BLOCK_BYTES,
) -> Iterator[SkinDump]:
    """Read a ``skin_events`` dump in blocks of about ``block_bytes`` of text, in constant memory.

    Each yielded :class:`SkinDump` holds the next lines (``line_numbers`` of the whole file) and the lines
    skipped among them; the checks are those of :func:`read_skin_dump`, across blocks (stamps never go
    backwards; a line repeating the previous one's seq and stamps is a duplicated line).
    """
    path = _data_path(folder_or_data_path)
    info = _info_for(path)
    ns_expected = len(info.stamps) if info is not None and info.stamps is not None else None
    base = 0
    runmax = -np.inf
    prev: tuple[tuple[float, ...], str] | None = None
    with _line_blocks(path, block_bytes, progress) as blocks:
        for raw, end, truncated, last in blocks:
            lines = raw[:end].decode("utf-8", errors="replace").split("\n")[:-1]
            skipped: list[int] = [base + len(lines) + 1] if truncated else []
            last_no = base + len(lines) if last else None
            parts, ns_expected = _skin_lines(lines, base, last_no, path, ns_expected, skip_bad, skipped)
            del lines
            base += raw.count(b"\n", 0, end)
            d, runmax, prev = _skin_arrays(
                path, info, parts, skipped, stamp, skip_bad, ns_expected, runmax, prev
            )
            yield d


def read_skin_dump(
    folder_or_data_path: str | os.PathLike[str],
    *,
    stamp: str | None = None,
    skip_bad: bool = False,
    progress: bool = False,
) -> SkinDump:
    """Read a ``skin_events`` dump (``skinContactList`` per line) into flat arrays (see :class:`SkinDump`).

    ``stamp`` as in :func:`read_vector_dump`. Fake-taxel contacts (id 10000) and contacts on skin parts
    without regions are kept as they are: counting or ignoring them is the caller's choice. The whole
    dump is held in memory; :func:`iter_skin_dump` reads it block by block.
    """
    return _concat_skin(
        list(iter_skin_dump(folder_or_data_path, stamp=stamp, skip_bad=skip_bad, progress=progress))
    )


def _concat_skin(blocks: list[SkinDump]) -> SkinDump:
    """One :class:`SkinDump` of consecutive blocks of a dump."""
    full, shared = _joined(blocks)
    rows = np.cumsum([0] + [len(b) for b in full])[:-1]
    taxels = np.cumsum([0] + [len(b.taxels) for b in full])[:-1]
    return SkinDump(
        **shared,
        n_contacts=_cat([b.n_contacts for b in full]),
        contact_line=_cat([b.contact_line + r for b, r in zip(full, rows, strict=True)]),
        contact_ids=_cat([b.contact_ids for b in full]),
        contact_vectors=_cat([b.contact_vectors for b in full]),
        pressure=_cat([b.pressure for b in full]),
        taxel_offsets=np.concatenate(
            [[0], *(b.taxel_offsets[1:] + t for b, t in zip(full, taxels, strict=True))]
        ).astype(np.int64),
        taxels=_cat([b.taxels for b in full]),
    )


def _skin_arrays(
    path: Path,
    info: DumpInfo | None,
    parts: _SkinParts,
    skipped: list[int],
    stamp: str | None,
    skip_bad: bool,
    ns_expected: int | None = None,
    before: float = -np.inf,
    prev: tuple[tuple[float, ...], str] | None = None,
) -> tuple[SkinDump, float, tuple[tuple[float, ...], str] | None]:
    """The flat arrays of one block of parsed lines, with the order check and the repeats dropped
    (``before``, ``prev``: the latest stamp, and the last kept line's envelope ``(seq, *stamps)`` and
    payload, of the blocks before). Returns the dump, the latest stamp and the last line so far."""
    n = len(parts.rows)
    ns = len(parts.rows[0][2]) if n else (ns_expected or (len(info.stamps) if info and info.stamps else 2))
    stamps = _resolve_stamps(info, ns, path, parts.rows[0][0] if n else None)
    line_numbers = np.array([r[0] for r in parts.rows], dtype=np.int64)
    seq = np.array([r[1] for r in parts.rows], dtype=np.int64)
    st = np.array([r[2] for r in parts.rows], dtype=np.float64).reshape(n, ns)

    # fast lines: one regex pass over all their payloads, then numbers by numpy
    fast_rows = np.array([r for r, _ in parts.fast], dtype=np.int64)
    payloads = [p for _, p in parts.fast]
    fast_counts = np.array([p.count("((") for p in payloads], dtype=np.int64)
    found = _CONTACT_RE.findall("\n".join(payloads))
    nc_fast = len(found)
    if nc_fast:
        ids_f = np.fromstring(" ".join(f[0] for f in found), dtype=np.float64, sep=" ").reshape(nc_fast, 4)
        vec_f = np.fromstring(
            " ".join(f[1] for f in found).translate(_PAREN_TABLE), dtype=np.float64, sep=" "
        ).reshape(nc_fast, 5, 3)
        press_f = np.fromstring(" ".join(f[3] for f in found), dtype=np.float64, sep=" ")
        tax_strs = [f[2] for f in found]
        tax_counts_f = np.array([s.count(" ") + 1 if s else 0 for s in tax_strs], dtype=np.int64)
        joined = " ".join(s for s in tax_strs if s)
        tax_f = np.fromstring(joined, dtype=np.float64, sep=" ") if joined else np.zeros(0)
    else:
        ids_f, vec_f, press_f = np.zeros((0, 4)), np.zeros((0, 5, 3)), np.zeros(0)
        tax_counts_f, tax_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    # slow lines: from Contact objects
    slow_rows = np.array([r for r, _ in parts.slow], dtype=np.int64)
    slow_counts = np.array([len(c) for _, c in parts.slow], dtype=np.int64)
    slow_contacts = [c for _, cs in parts.slow for c in cs]
    ids_s = np.array(
        [(c.contact_id, c.body_part, c.link, c.skin_part) for c in slow_contacts], dtype=np.int64
    ).reshape(-1, 4)
    vec_s = np.array(
        [(c.cop, c.force, c.moment, c.geo_center, c.normal) for c in slow_contacts], dtype=np.float64
    ).reshape(-1, 5, 3)
    press_s = np.array([c.pressure for c in slow_contacts], dtype=np.float64)
    tax_counts_s = np.array([len(c.taxels) for c in slow_contacts], dtype=np.int64)
    tax_s = np.array([t for c in slow_contacts for t in c.taxels], dtype=np.int64)

    n_contacts = np.zeros(n, dtype=np.int64)
    n_contacts[fast_rows] = fast_counts
    n_contacts[slow_rows] = slow_counts
    contact_line_f = np.repeat(fast_rows, fast_counts)
    contact_line_s = np.repeat(slow_rows, slow_counts)
    contact_line = np.concatenate([contact_line_f, contact_line_s])
    order = np.argsort(contact_line, kind="stable")
    ids = np.concatenate([ids_f.astype(np.int64), ids_s])[order]
    vecs = np.concatenate([vec_f, vec_s])[order]
    press = np.concatenate([press_f, press_s])[order]
    tax_counts = np.concatenate([tax_counts_f, tax_counts_s])
    tax_all = np.concatenate([tax_f.astype(np.int64), tax_s])
    contact_line = contact_line[order]
    tax_all, offsets = _reorder_runs(tax_all, tax_counts, order)

    cols = {s: st[:, i] for i, s in enumerate(stamps)}
    chosen, keep, back, before = _check_order(cols, stamp, line_numbers, path, skip_bad, before)
    skipped.extend(back)
    prev_key, prev_payload = prev if prev is not None else (None, None)

    def same_payload(idx: np.ndarray) -> np.ndarray:
        text = parts.payloads
        return np.array(
            [text[keep[i]] == (text[keep[i - 1]] if i else prev_payload) for i in idx], dtype=bool
        )

    kept, repeated = _repeats(
        seq[keep], {k: v[keep] for k, v in cols.items()}, line_numbers[keep], prev_key, same_payload
    )
    keep = keep[kept]
    if len(keep):
        last_key = _last_key(seq[keep], {k: v[keep] for k, v in cols.items()})
        prev = (last_key, parts.payloads[int(keep[-1])]) if last_key is not None else prev
    d = SkinDump(
        path=str(path),
        seq=seq,
        tx=cols.get("tx"),
        rx=cols.get("rx"),
        skipped=0,
        skipped_lines=[],
        stamps=stamps,
        stamp=chosen,
        line_numbers=line_numbers,
        n_contacts=n_contacts,
        contact_line=contact_line,
        contact_ids=ids,
        contact_vectors=vecs,
        pressure=press,
        taxel_offsets=offsets,
        taxels=tax_all,
        info=info,
    )
    if len(keep) != n:
        d = _select_lines(d, keep)
    d.skipped_lines = sorted(skipped)
    d.skipped = len(skipped)
    d.repeated_lines = repeated
    return d, before, prev


def _reorder_runs(values: np.ndarray, counts: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reorder variable-length runs (run i = ``counts[i]`` consecutive values) to ``order``; return the
    values and the new (len(order) + 1,) offsets."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])[:-1].astype(np.int64)
    new_counts = counts[order]
    offsets = np.concatenate([[0], np.cumsum(new_counts)]).astype(np.int64)
    if values.size == 0:
        return values.astype(np.int64), offsets
    shift = np.repeat(starts[order] - offsets[:-1], new_counts)
    return values[np.arange(offsets[-1], dtype=np.int64) + shift], offsets


def _select_lines(d: SkinDump, keep: np.ndarray) -> SkinDump:
    """The dump restricted to the rows ``keep`` (sorted indices)."""
    n = len(d.seq)
    mask = np.zeros(n, dtype=bool)
    mask[keep] = True
    new_row = np.cumsum(mask) - 1
    cmask = mask[d.contact_line]
    counts = np.diff(d.taxel_offsets)
    tmask = np.repeat(cmask, counts)
    new_counts = counts[cmask]
    return SkinDump(
        path=d.path,
        seq=d.seq[keep],
        tx=None if d.tx is None else d.tx[keep],
        rx=None if d.rx is None else d.rx[keep],
        skipped=d.skipped,
        skipped_lines=d.skipped_lines,
        repeated_lines=d.repeated_lines,
        stamps=d.stamps,
        stamp=d.stamp,
        line_numbers=d.line_numbers[keep],
        n_contacts=d.n_contacts[keep],
        contact_line=new_row[d.contact_line[cmask]],
        contact_ids=d.contact_ids[cmask],
        contact_vectors=d.contact_vectors[cmask],
        pressure=d.pressure[cmask],
        taxel_offsets=np.concatenate([[0], np.cumsum(new_counts)]).astype(np.int64),
        taxels=d.taxels[tmask],
        info=d.info,
    )


def skin_lines(
    seq: Sequence[int] | np.ndarray,
    tx: Sequence[float] | np.ndarray | None,
    rx: Sequence[float] | np.ndarray | None,
    events: Sequence[Sequence[Contact]],
    *,
    float_style: str = "yarp3",
    folder: object = None,
) -> Lines:
    """``skinContactList`` dump lines: ``events`` holds the contacts of each line (an empty one gives an
    empty payload); ids and taxel ids are written as integers, the 15 vector components and the pressure
    with ``float_style``; ``seq``, ``tx``, ``rx`` as :func:`~bodyschema.yarp.vectors.vector_lines` takes
    them."""
    headers, stamps, first, last = _headers(folder, seq, tx, rx, len(events))
    flat: list[float] = []
    for contacts in events:
        for c in contacts:
            flat.extend((*c.cop, *c.force, *c.moment, *c.geo_center, *c.normal, c.pressure))
    toks = _format_many(np.asarray(flat, dtype=np.float64), float_style) if flat else []
    lines: list[str] = []
    k = 0
    for h, contacts in zip(headers, events, strict=True):
        out: list[str] = []
        for c in contacts:
            f = toks[k : k + 16]
            k += 16
            out.append(
                f"(({int(c.contact_id)} {int(c.body_part)} {int(c.link)} {int(c.skin_part)}) "
                f"({f[0]} {f[1]} {f[2]}) ({f[3]} {f[4]} {f[5]}) ({f[6]} {f[7]} {f[8]}) "
                f"({f[9]} {f[10]} {f[11]}) ({f[12]} {f[13]} {f[14]}) "
                f"({' '.join(str(int(t)) for t in c.taxels)}) {f[15]})"
            )
        lines.append(h + " ".join(out) + "\n")
    return Lines("".join(lines), stamps, first, last)


def write_skin_dump(
    folder: str | os.PathLike[str],
    seq: Sequence[int] | np.ndarray,
    tx: Sequence[float] | np.ndarray | None,
    rx: Sequence[float] | np.ndarray | None,
    events: Sequence[Sequence[Contact]],
    *,
    port: str,
    float_style: str = "yarp3",
    info_events: Sequence[tuple[float, str, str]] | None = None,
    stamp_line: bool = True,
) -> None:
    """Write ``data.log`` and ``info.log`` of a ``skin_events`` dump into ``folder``, atomically: the lines
    of :func:`skin_lines`; ``info_events`` and ``stamp_line`` as :class:`~bodyschema.yarp.core.DumpWriter`
    takes them."""
    lines = skin_lines(seq, tx, rx, events, float_style=float_style, folder=folder)
    with DumpWriter(folder, port=port, info_events=info_events, stamp_line=stamp_line) as w:
        w.write(lines)

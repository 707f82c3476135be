"""The parts that the Vector and skin dump readers and writers share: the error type, the dump records,
YARP's float formats, ``info.log``, reading a dump in blocks of whole lines, the time-order check, the rule
for repeated lines, and the writer of a dump folder. The formats are described in :mod:`bodyschema.yarp`."""

from __future__ import annotations

import contextlib
import functools
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema._io import atomic_open
from bodyschema.errors import BodyschemaError

#: Significant digits of YARP 3's ``%.*g`` for doubles: ``DECIMAL_DIG`` of x86-64 Linux.
YARP3_DIGITS = 21
#: Port names of the 2015 iCub_SIM recording, by dump folder.
DEFAULT_PORTS = {
    "joints_leftArm": "/icubSim/left_arm/state:o",
    "joints_rightArm": "/icubSim/right_arm/state:o",
    "joints_torso": "/icubSim/torso/state:o",
    "skin_events": "/icubSim/skinManager/skin_events:o",
}
FLOAT_STYLES = ("yarp2", "yarp3")
#: Significant digits of the time in an envelope as YARP 3 sends it (:func:`envelope_times`).
ENVELOPE_DIGITS = 15
STAMP_NAMES = ("tx", "rx")
#: Largest rx - tx (s) accepted when guessing from the line structure that a line carries two stamps.
_MAX_LATENCY_S = 5.0
_PROGRESS_MIN_BYTES = 4 << 20
#: Bytes of text the streaming readers parse at a time (whole lines).
BLOCK_BYTES = 8 << 20


class YarpError(BodyschemaError):
    """A YARP dump that does not read as the dumper writes it.

    ``path`` is the file, ``line`` the 1-based line number (None when the problem is the whole file) and
    ``expected`` what the reader expected there; ``str()`` names all three.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | os.PathLike[str] | None = None,
        line: int | None = None,
        expected: str | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else str(path)
        self.line = line
        self.expected = expected
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = self.path if self.path is not None else "<text>"
        if self.line is not None:
            where += f", line {self.line}"
        text = f"{where}: {self.message}"
        if self.expected:
            text += f"; expected {self.expected}"
        return text


class _UnclosedError(YarpError):
    """A payload whose parentheses are not all closed (on a last line: cut short by a stopped dumper)."""


Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Contact:
    """One ``skinContact``: ids, then CoP (m), force (N), moment (N m), geometric centre (m), normal
    (unit vector), the activated taxel ids and the pressure (skin units)."""

    contact_id: int
    body_part: int
    link: int
    skin_part: int
    cop: Vec3
    force: Vec3
    moment: Vec3
    geo_center: Vec3
    normal: Vec3
    taxels: tuple[int, ...]
    pressure: float


@dataclass
class DumpInfo:
    """The content of ``info.log``: ``type`` (``"Bottle"``), ``stamps`` from its ``Stamp:`` line (None when
    absent), ``port`` (the source port of the first event) and ``events`` as ``(stamp s, port, status)``
    with status ``"connected"`` or ``"disconnected"``."""

    type: str
    stamps: tuple[str, ...] | None
    port: str | None
    events: list[tuple[float, str, str]] = field(default_factory=list)
    path: str | None = None


def _time(tx: np.ndarray | None, rx: np.ndarray | None, stamp: str | None, path: object) -> np.ndarray:
    if stamp is None:
        stamp = "rx" if rx is not None else "tx"
    if stamp not in STAMP_NAMES:
        raise YarpError(f"unknown stamp {stamp!r}", path=path, expected="'tx', 'rx' or None")
    arr = tx if stamp == "tx" else rx
    if arr is None:
        have = "tx" if tx is not None else "rx"
        raise YarpError(f"the dump has no {stamp} stamp", path=path, expected=f"stamp={have!r} or None")
    return arr


@dataclass
class VectorDump:
    """A dump of Vector messages: per kept line ``seq`` (int64), ``tx``/``rx`` stamps (s, float64, or None
    when the dump lacks them), ``values`` (n, m) float64 (deg for joint states) and ``line_numbers``
    (1-based); ``skipped`` lines (1-based numbers in ``skipped_lines``); ``repeated_lines``, the line
    numbers of lines dropped as repeats of the line before (:mod:`bodyschema.yarp`); ``stamps`` present,
    in line order; ``stamp`` the one the reader checked for order, which :meth:`time` returns by
    default."""

    path: str
    seq: np.ndarray
    tx: np.ndarray | None
    rx: np.ndarray | None
    values: np.ndarray
    skipped: int
    skipped_lines: list[int]
    stamps: tuple[str, ...]
    stamp: str = "rx"
    line_numbers: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    info: DumpInfo | None = None
    repeated_lines: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.seq)

    def time(self, stamp: str | None = None) -> np.ndarray:
        """Time of each line in s: ``stamp`` ``"tx"`` or ``"rx"``; None = the reader's choice."""
        return _time(self.tx, self.rx, stamp or self.stamp, self.path)


@dataclass
class SkinDump:
    """A dump of ``skinContactList`` messages, as flat arrays (one row per kept line, per contact, per
    taxel) with :attr:`events` (a tuple of :class:`Contact` per line) built from them on first use.

    Per line: ``seq``, ``tx``/``rx`` (s), ``line_numbers`` (1-based), ``n_contacts``; the numbers of the
    ``skipped_lines`` and of the ``repeated_lines`` (dropped as repeats of the line before).
    Per contact (in line order): ``contact_line`` (row index of its line), ``contact_ids`` (C, 4) int64
    as ``(contactId, bodyPart, linkNumber, skinPart)``, ``contact_vectors`` (C, 5, 3) float64 as CoP, F,
    M, geoCenter, normal, ``pressure`` (C,), ``taxel_offsets`` (C + 1,) into ``taxels``.
    Per taxel: ``taxels`` (T,) int64, ``taxel_contact`` (T,) its contact index.
    """

    path: str
    seq: np.ndarray
    tx: np.ndarray | None
    rx: np.ndarray | None
    skipped: int
    skipped_lines: list[int]
    stamps: tuple[str, ...]
    stamp: str
    line_numbers: np.ndarray
    n_contacts: np.ndarray
    contact_line: np.ndarray
    contact_ids: np.ndarray
    contact_vectors: np.ndarray
    pressure: np.ndarray
    taxel_offsets: np.ndarray
    taxels: np.ndarray
    info: DumpInfo | None = None
    repeated_lines: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.seq)

    def time(self, stamp: str | None = None) -> np.ndarray:
        """Time of each line in s: ``stamp`` ``"tx"`` or ``"rx"``; None = the reader's choice."""
        return _time(self.tx, self.rx, stamp or self.stamp, self.path)

    @property
    def skin_part(self) -> np.ndarray:
        """SkinPart id of each contact, (C,) int64."""
        return self.contact_ids[:, 3]

    @functools.cached_property
    def taxel_contact(self) -> np.ndarray:
        """Contact index of each taxel id in :attr:`taxels`, (T,) int64."""
        counts = np.diff(self.taxel_offsets)
        return np.repeat(np.arange(len(counts), dtype=np.int64), counts)

    @functools.cached_property
    def taxel_line(self) -> np.ndarray:
        """Row (line) index of each taxel id in :attr:`taxels`, (T,) int64."""
        return self.contact_line[self.taxel_contact]

    @functools.cached_property
    def events(self) -> list[tuple[Contact, ...]]:
        """One tuple of :class:`Contact` per kept line."""
        ids = self.contact_ids.tolist()
        vecs = self.contact_vectors.tolist()
        press = self.pressure.tolist()
        tax = self.taxels.tolist()
        off = self.taxel_offsets.tolist()
        contacts = [
            Contact(*ids[c], *(tuple(v) for v in vecs[c]), tuple(tax[off[c] : off[c + 1]]), press[c])
            for c in range(len(ids))
        ]
        starts = np.concatenate([[0], np.cumsum(self.n_contacts)]).tolist()
        return [tuple(contacts[starts[i] : starts[i + 1]]) for i in range(len(self.seq))]


# ----------------------------------------------------------------------------------------- floats


_INT_PAT = r"[-+]?[0-9]+"
_FLOAT_PAT = r"[-+]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|inf|nan)"
_INT_RE = re.compile(_INT_PAT)
_FLOAT_RE = re.compile(_FLOAT_PAT, re.IGNORECASE)
# "%f" output with its trailing zeros: keep the first decimal, drop the zeros after the last non-zero one.
_TRIM_RE = re.compile(r"(\.[0-9]*?[0-9])0+(?![0-9])")


def _format_many(values: np.ndarray | Sequence[float], style: str) -> list[str]:
    """Format doubles as YARP's Bottle does (see :func:`format_float`), many at once."""
    if style not in FLOAT_STYLES:
        raise YarpError(f"unknown float style {style!r}", expected="'yarp2' or 'yarp3'")
    flat = np.asarray(values, dtype=np.float64).ravel().tolist()
    out: list[str] = []
    chunk = 200_000
    for start in range(0, len(flat), chunk):
        part = flat[start : start + chunk]
        if style == "yarp2":
            text = _TRIM_RE.sub(r"\1", ("%f\n" * len(part)) % tuple(part))
            out.extend(text.split("\n")[:-1])
        else:
            strs = ((f"%.{YARP3_DIGITS}g\n" * len(part)) % tuple(part)).split("\n")[:-1]
            # "%g" writes an integral double below 1e21 without a point: YARP appends ".0"
            arr = np.asarray(part)
            with np.errstate(invalid="ignore"):
                integral = np.isfinite(arr) & (arr == np.trunc(arr)) & (np.abs(arr) < 1e21)
            for i in np.flatnonzero(integral).tolist():
                strs[i] += ".0"
            out.extend(strs)
    return out


def format_float(x: float, style: str = "yarp3") -> str:
    """A double as a YARP Bottle writes it.

    ``"yarp2"``: ``%f`` (6 decimals), then trailing zeros trimmed down to one decimal:
    59 -> ``59.0``, 0.7286 -> ``0.7286``, -1e-7 -> ``-0.0``.
    ``"yarp3"``: ``%.21g`` (``DECIMAL_DIG`` digits), plus ``.0`` when that reads as an integer:
    59 -> ``59.0``, 0.5 -> ``0.5``, 0.1 -> ``0.100000000000000005551``, 1e21 -> ``1e+21``.
    """
    return _format_many([float(x)], style)[0]


def envelope_times(t: np.ndarray | Sequence[float]) -> np.ndarray:
    """Sender times (s) as a YARP 3 envelope carries them to its reader: ``float("%.15g" % t)``.

    YARP 3 sends a ``Stamp`` as text with :data:`ENVELOPE_DIGITS` significant digits, so a reader, and
    a dumper's tx column, gets the time rounded to them: a Unix time (about 1.45e9 s) on a 10 us grid.
    Measured on YARP 3.5's own ports: 1450000000.027288 is sent, 1450000000.02729 arrives. (The
    dumper's rx is its own clock and is not rounded.)"""
    flat = np.asarray(t, dtype=np.float64).ravel().tolist()
    if not flat:
        return np.zeros(np.shape(t))
    text = (f"%.{ENVELOPE_DIGITS}g " * len(flat)) % tuple(flat)
    return np.array(text.split(), dtype=np.float64).reshape(np.shape(t))


def _format_stamp(x: float) -> str:
    """A time stamp (s) as the dumper writes it: ``%.6f``."""
    return f"{x:.6f}"


# ------------------------------------------------------------------------------------------ files


def _data_path(folder_or_path: str | os.PathLike[str]) -> Path:
    p = Path(folder_or_path)
    if p.is_dir():
        p = p / "data.log"
    if not p.is_file():
        raise YarpError("file not found", path=p, expected="a yarpdatadumper data.log (or its folder)")
    return p


def _info_for(data_path: Path) -> DumpInfo | None:
    info = data_path.parent / "info.log"
    return read_info(info) if info.is_file() else None


def read_info(folder_or_info_path: str | os.PathLike[str]) -> DumpInfo:
    """Parse a dumper's ``info.log`` (a folder, its ``info.log`` or a ``data.log`` beside it)."""
    p = Path(folder_or_info_path)
    if p.is_dir() or p.name == "data.log":
        p = (p if p.is_dir() else p.parent) / "info.log"
    if not p.is_file():
        raise YarpError("file not found", path=p, expected="a yarpdatadumper info.log")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise YarpError(f"cannot read as text: {exc}", path=p, expected="a UTF-8 info.log") from exc
    dtype: str | None = None
    stamps: tuple[str, ...] | None = None
    events: list[tuple[float, str, str]] = []
    for no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("Type:"):
            dtype = line[5:].strip().rstrip(";").strip()
        elif line.startswith("Stamp:"):
            value = line[6:].strip().rstrip(";").strip()
            parts = tuple(s for s in re.split(r"[+ ,]+", value) if s)
            if not parts or any(s not in STAMP_NAMES for s in parts) or len(set(parts)) != len(parts):
                raise YarpError(f"bad Stamp line {raw!r}", path=p, line=no, expected="'Stamp: tx+rx;'")
            stamps = tuple(s for s in STAMP_NAMES if s in parts)
        else:
            m = re.fullmatch(r"\[([^\]]*)\]\s+(\S+)\s+\[(connected|disconnected)\]", line)
            if m is None or not _FLOAT_RE.fullmatch(m.group(1).strip()):
                raise YarpError(
                    f"unrecognised line {raw[:80]!r}",
                    path=p,
                    line=no,
                    expected="'Type: ...;', 'Stamp: ...;' or '[stamp] /port [connected|disconnected]'",
                )
            events.append((float(m.group(1)), m.group(2), m.group(3)))
    if dtype is None:
        raise YarpError("no 'Type:' line", path=p, expected="'Type: Bottle;' first")
    return DumpInfo(dtype, stamps, events[0][1] if events else None, events, str(p))


def _complete_lines(data: bytes) -> tuple[int, bool]:
    """(Byte length of the complete lines, whether a truncated last line follows them): a dumper killed
    mid-write leaves a last line without its newline."""
    end = data.rfind(b"\n") + 1
    return end, end < len(data) and bool(data[end:].strip())


def _bad_text(line: str) -> str | None:
    if "\ufffd" in line or any(ord(c) < 32 and c not in "\t\r" for c in line):
        return "binary garbage (bytes that are not text)"
    return None


def _progress(path: Path, total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="B",
        unit_scale=True,
        desc=path.parent.name or path.name,
        file=sys.stderr,
        disable=not enabled or total < _PROGRESS_MIN_BYTES,
        leave=False,
    )


def _check_order(
    cols: dict[str, np.ndarray],
    stamp: str | None,
    lines: np.ndarray,
    path: Path,
    skip_bad: bool,
    before: float = -np.inf,
) -> tuple[str, np.ndarray, list[int], float]:
    """(The stamp checked, indices of rows to keep, line numbers of the others, the latest stamp so far).

    ``cols``: stamp name -> stamps (s) per row; ``stamp`` None picks rx when present, else the only one.
    The checked stamps must be finite and never decrease (a backwards one is bad), also against
    ``before``, the latest stamp of the lines read before these.
    """
    stamp = stamp if stamp is not None else ("rx" if "rx" in cols else next(iter(cols)))
    t = _time(cols.get("tx"), cols.get("rx"), stamp, path)
    bad_finite = ~np.isfinite(t)
    if bad_finite.any():
        i = int(np.flatnonzero(bad_finite)[0])
        if not skip_bad:
            raise YarpError(
                f"{stamp} stamp is {t[i]}", path=path, line=int(lines[i]), expected="a finite time"
            )
    tt = np.where(bad_finite, -np.inf, t)
    runmax = np.maximum.accumulate(np.concatenate([[before], tt]))
    back = tt < runmax[:-1]
    bad = back | bad_finite
    if back.any() and not skip_bad:
        i = int(np.flatnonzero(back)[0])
        raise YarpError(
            f"time stamps go backwards: {stamp} {t[i]:.6f} after {runmax[i]:.6f}",
            path=path,
            line=int(lines[i]),
            expected="non-decreasing time stamps",
        )
    return stamp, np.flatnonzero(~bad), [int(x) for x in lines[bad]], float(runmax[-1])


def _resolve_stamps(info: DumpInfo | None, ns: int, path: Path, line: int | None) -> tuple[str, ...]:
    if info is not None and info.stamps is not None:
        if len(info.stamps) != ns:
            raise YarpError(
                f"line has {ns} time stamp(s), info.log says {'+'.join(info.stamps)}",
                path=path,
                line=line,
                expected=f"{len(info.stamps)} stamp(s)",
            )
        return info.stamps
    if ns == 2:
        return ("tx", "rx")
    if ns == 1:
        return ("tx",)
    raise YarpError(f"{ns} time stamps", path=path, line=line, expected="1 or 2 stamps after seq")


# ------------------------------------------------------------------ blocks of lines, order, repeats


def _blocks(path: Path, block_bytes: int) -> Iterator[tuple[bytes, bool]]:
    """The file as blocks of whole lines, about ``block_bytes`` each: ``(bytes, is_last)``. Only the last
    block may end without a newline (the truncated line of a stopped dumper)."""
    held: bytes | None = None
    pending = b""
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(block_bytes):
                data = pending + chunk if pending else chunk
                cut = data.rfind(b"\n") + 1
                if cut == 0:
                    pending = data
                    continue
                if held is not None:
                    yield held, False
                held, pending = data[:cut], data[cut:]
    except OSError as exc:
        raise YarpError(f"cannot read: {exc.strerror}", path=path, expected="a readable file") from exc
    yield (held or b"") + pending, True


@contextlib.contextmanager
def _line_blocks(
    path: Path, block_bytes: int, progress: bool
) -> Iterator[Iterator[tuple[bytes, int, bool, bool]]]:
    """:func:`_blocks` of ``path`` as ``(bytes, end, truncated, is_last)``, ``bytes[:end]`` its whole
    lines (a last line without a newline is ``truncated``), behind a progress bar; a file with no text is
    an error."""
    bar = _progress(path, path.stat().st_size, progress)

    def gen() -> Iterator[tuple[bytes, int, bool, bool]]:
        seen_text = False
        for raw, last in _blocks(path, block_bytes):
            bar.update(len(raw))
            seen_text = seen_text or _not_empty(raw)
            if last and not seen_text:
                raise _empty_error(path)
            end, truncated = _complete_lines(raw) if last else (len(raw), False)
            yield raw, end, truncated, last

    try:
        yield gen()
    finally:
        bar.close()


def _not_empty(raw: bytes) -> bool:
    return bool(raw) and not raw.isspace()


def _empty_error(path: Path) -> YarpError:
    return YarpError("empty file", path=path, expected="at least one line 'seq stamp [stamp] payload'")


def _same_envelope(
    seq: np.ndarray, cols: dict[str, np.ndarray], prev: tuple[float, ...] | None
) -> np.ndarray:
    """(n,) bool: rows whose envelope (seq and every stamp) equals the row before (``prev``: the envelope
    of the previous block's last row, as ``(seq, *stamps)``, None when there is none)."""
    n = len(seq)
    if n == 0:
        return np.zeros(0, dtype=bool)
    keys = [seq.astype(np.float64), *cols.values()]
    same = np.ones(n, dtype=bool)
    for i, k in enumerate(keys):
        before = np.concatenate([[np.nan if prev is None else prev[i]], k[:-1]])
        same &= k == before
    return same


def _repeats(
    seq: np.ndarray,
    cols: dict[str, np.ndarray],
    lines: np.ndarray,
    prev: tuple[float, ...] | None,
    same_payload: Callable[[np.ndarray], np.ndarray],
) -> tuple[np.ndarray, list[int]]:
    """(Indices of rows to keep, line numbers of repeated lines).

    A repeated line repeats the line before it whole: the same envelope and the same payload. A sender
    that writes twice before its envelope's stamp moves (iCub's skinManager does) gives lines with one
    envelope and new payloads: those are messages, and are kept. ``same_payload(i)`` takes the indices
    of the rows whose envelope repeats and says, for each, whether its payload equals the row before's
    (row 0: the previous block's last). Never an error: a repeat is dropped and counted.
    """
    rep = _same_envelope(seq, cols, prev)
    if rep.any():
        idx = np.flatnonzero(rep)
        rep[idx] = same_payload(idx)
    return np.flatnonzero(~rep), [int(x) for x in lines[rep]]


def _last_key(seq: np.ndarray, cols: dict[str, np.ndarray]) -> tuple[float, ...] | None:
    if len(seq) == 0:
        return None
    return (float(seq[-1]), *(float(c[-1]) for c in cols.values()))


def _joined(blocks: Sequence[VectorDump] | Sequence[SkinDump]) -> tuple[list[Any], dict[str, Any]]:
    """Consecutive blocks of one dump (:class:`VectorDump` or :class:`SkinDump`): those with lines (or
    the last, when none has) and the fields that both kinds share, joined: path, seq, stamps, skipped
    and repeated lines, line numbers, info."""
    last = blocks[-1]
    full = [b for b in blocks if len(b)] or [last]
    skipped = [x for b in blocks for x in b.skipped_lines]
    repeated = [x for b in blocks for x in b.repeated_lines]
    shared = {
        "path": last.path,
        "seq": _cat([b.seq for b in full]),
        "tx": _cat([b.tx for b in full]),
        "rx": _cat([b.rx for b in full]),
        "skipped": len(skipped),
        "skipped_lines": skipped,
        "repeated_lines": repeated,
        "stamps": last.stamps,
        "stamp": last.stamp,
        "line_numbers": _cat([b.line_numbers for b in full]),
        "info": last.info,
    }
    return full, shared


def _cat(arrays: list[np.ndarray | None]) -> np.ndarray | None:
    if any(a is None for a in arrays):
        return None
    return np.concatenate(arrays) if len(arrays) > 1 else arrays[0]


# ---------------------------------------------------------------------------------------- writing


@dataclass
class Lines:
    """Lines of a dump's ``data.log``, formatted: ``text`` (each line ending in a newline), the stamps
    they carry (``("tx", "rx")``, ``("tx",)`` or ``("rx",)``), and the first and last stamp (s; rx where
    the lines carry it, else tx: the times of ``info.log``'s default connection events), None when empty."""

    text: str
    stamps: tuple[str, ...]
    first: float | None
    last: float | None


def _headers(
    folder: object, seq: object, tx: object, rx: object, n: int
) -> tuple[list[str], tuple[str, ...], float | None, float | None]:
    """``"seq stamp [stamp] "`` of each of ``n`` lines, the stamps' names, and the first and last stamp
    (:class:`Lines`)."""
    seq_a = np.asarray(seq, dtype=np.int64).ravel()
    cols = [
        (name, np.asarray(a, dtype=np.float64).ravel())
        for name, a in (("tx", tx), ("rx", rx))
        if a is not None
    ]
    if not cols:
        raise YarpError("neither tx nor rx given", path=folder, expected="at least one stamp array")
    for name, a in [("seq", seq_a), *cols]:
        if len(a) != n:
            raise YarpError(f"{name} has {len(a)} entries for {n} lines", path=folder, expected=f"{n}")
    stamp_text = [[_format_stamp(x) for x in a.tolist()] for _, a in cols]
    headers = [" ".join((str(s), *st)) + " " for s, *st in zip(seq_a.tolist(), *stamp_text, strict=True)]
    t = cols[-1][1]
    ends = (float(t[0]), float(t[-1])) if n else (None, None)
    return headers, tuple(name for name, _ in cols), *ends


class DumpWriter:
    """A dump folder written in parts: :meth:`write` appends :class:`Lines` to ``data.log`` (a temporary
    file until the end), in line order; closing (the end of a ``with`` block) puts ``data.log`` in place
    and writes ``info.log``. A failure inside the block leaves the folder's files as they were.

    ``info_events``: ``info.log``'s connection events ``(stamp s, port, status)`` (default: connected at
    the first and disconnected at the last stamp written); ``stamp_line`` writes ``Stamp: tx+rx;`` (or
    ``tx;``/``rx;``), as newer dumpers do (YARP 2 ones did not).
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        *,
        port: str,
        info_events: Sequence[tuple[float, str, str]] | None = None,
        stamp_line: bool = True,
    ) -> None:
        self.folder = Path(folder)
        self.port, self.info_events, self.stamp_line = port, info_events, stamp_line
        self.stamps: tuple[str, ...] | None = None
        self.first: float | None = None
        self.last: float | None = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> DumpWriter:
        self.folder.mkdir(parents=True, exist_ok=True)
        self._fh = self._stack.enter_context(atomic_open(self.folder / "data.log", newline="\n"))
        return self

    def write(self, lines: Lines) -> None:
        """Append ``lines`` after those written before."""
        if self.stamps is not None and lines.stamps != self.stamps:
            raise YarpError(
                f"lines with stamps {'+'.join(lines.stamps)} after lines with {'+'.join(self.stamps)}",
                path=self.folder,
                expected="the same stamps on every line of a dump",
            )
        self.stamps = lines.stamps
        if lines.first is not None:
            self.first = lines.first if self.first is None else self.first
            self.last = lines.last
        self._fh.write(lines.text)

    def __exit__(self, *exc: Any) -> None:
        if exc[0] is None:
            try:
                info = self._info()
            except YarpError:
                self._stack.__exit__(*sys.exc_info())  # data.log removed: nothing half-written
                raise
        self._stack.__exit__(*exc)  # data.log: in place, or (after a failure) removed
        if exc[0] is None:
            with atomic_open(self.folder / "info.log", newline="\n") as fh:
                fh.write("".join(line + "\n" for line in info))

    def _info(self) -> list[str]:
        """The lines of ``info.log``."""
        events = self.info_events
        if events is None and self.first is not None:
            events = [(self.first, self.port, "connected"), (self.last, self.port, "disconnected")]
        info = ["Type: Bottle;"]
        if self.stamp_line:
            if self.stamps is None:
                raise YarpError("no lines were written", path=self.folder, expected="at least one write")
            info.append(f"Stamp: {'+'.join(self.stamps)};")
        return info + [f"[{_format_stamp(t)}] {p} [{status}]" for t, p, status in events or ()]


# ---------------------------------------------------------------------------------------- tokens


#: Sequence numbers must lie in (-SEQ_LIMIT, SEQ_LIMIT): exact through the float64 matrices that Vector
#: lines are parsed into (YARP's own envelope counter is a 32-bit int).
SEQ_LIMIT = 2**53
_SEQ_EXPECTED = "an integer seq first, of magnitude below 2**53"


def _seq_problem(tok: str) -> str | None:
    """Why ``tok`` cannot be a line's sequence number, or None when it can."""
    if not _INT_RE.fullmatch(tok):
        return f"sequence number {tok[:40]!r} is not an integer"
    if len(tok.lstrip("+-")) > len(str(SEQ_LIMIT)) or abs(int(tok)) >= SEQ_LIMIT:
        return f"sequence number {tok[:40]}{'...' if len(tok) > 40 else ''} is out of range"
    return None


def _int(tok: object, what: str, path: object, line: int | None) -> int:
    if not isinstance(tok, str) or not _INT_RE.fullmatch(tok) or not -(2**63) <= int(tok) < 2**63:
        raise YarpError(f"{what} is {_show(tok)}", path=path, line=line, expected=f"a 64-bit integer {what}")
    return int(tok)


def _float(tok: object, what: str, path: object, line: int | None) -> float:
    if not isinstance(tok, str) or not _FLOAT_RE.fullmatch(tok):
        raise YarpError(
            f"non-numeric field: {what} is {_show(tok)}",
            path=path,
            line=line,
            expected=f"a number for {what}",
        )
    return float(tok)


def _show(tok: object) -> str:
    if isinstance(tok, list):
        return "a list"
    return repr(str(tok)[:40])

"""Read and write YARP port dumps exactly as ``yarpdatadumper`` lays them out.

Layout. The dumper writes one folder per port, holding

* ``info.log``: ``Type: Bottle;``, optionally ``Stamp: tx+rx;`` (also ``Stamp: tx;`` / ``Stamp: rx;``;
  newer dumpers write it, YARP 2 ones did not), then one ``[stamp] /source/port [connected]`` or
  ``[disconnected]`` line per connection event (stamp in s, ``%.6f``);
* ``data.log``: one line per received message, ``seq stamp [stamp] payload``. ``seq`` is the sender's
  envelope counter (may be -1). With ``--txTime --rxTime`` there are two stamps, the sender's (tx) and
  then the receiver's (rx) time, in s, each written ``%.6f``. The payload is the Bottle's text form
  (``Bottle::toString``), and the dumper writes a single space after the stamps even when it is empty.

Stamps are taken from the ``Stamp:`` line when there is one; otherwise from the line structure: skin
lines have everything before the first ``(`` as header; for Vector lines, two stamps are assumed when the
2nd field never decreases and 0 <= rx - tx < 5 s on at least 90 % of the lines (or when an
``expected_size`` settles it). One stamp without a ``Stamp:`` line is taken as tx, the dumper's default.

Payloads handled here: a bare Vector of doubles (an arm state: 16 joint values in deg; the torso: 3), and
a ``skinContactList`` of iCub's skin software, zero or more contacts, each
``((contactId bodyPart linkNumber skinPart) (CoP x y z) (F x y z) (M x y z) (geoCenter x y z)
(normal x y z) (taxelId ...) pressure)``; CoP and geoCenter in m, force in N, moment in N m.

Floats. YARP 2 wrote a double with ``%f`` and trimmed trailing zeros, keeping one decimal (``59.0``,
``0.7286``); YARP 3 writes ``%.*g`` with ``DECIMAL_DIG`` digits (21 on x86-64 Linux) and appends ``.0``
when the result reads as an integer (not for exponent forms, ``inf`` or ``nan``). See :func:`format_float`.
Rewriting a parsed YARP 2 dump with ``float_style="yarp2"`` reproduces it byte for byte.

Bad lines raise :class:`YarpError` naming the file, the 1-based line and what was expected;
``skip_bad=True`` skips and counts them instead. A truncated last line (no trailing newline, or a payload
cut short) is always a counted skip: it is what a dumper killed mid-write leaves behind. A line with
the same seq and time stamps as the line before is a duplicated line (a dumper writes each message once).

Memory. :func:`iter_vector_dump` and :func:`iter_skin_dump` read a dump in blocks of whole lines
(:data:`BLOCK_BYTES` of text each), so a long recording is read in constant memory; the checks hold
across blocks. :func:`read_vector_dump` and :func:`read_skin_dump` join the blocks into one dump.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bodyschema._io import atomic_open
from bodyschema.errors import BodyschemaError

__all__ = [
    "BLOCK_BYTES",
    "DEFAULT_PORTS",
    "FLOAT_STYLES",
    "YARP3_DIGITS",
    "Contact",
    "DumpInfo",
    "SkinDump",
    "VectorDump",
    "YarpError",
    "format_float",
    "iter_skin_dump",
    "iter_vector_dump",
    "parse_skin_payload",
    "read_info",
    "read_skin_dump",
    "read_vector_dump",
    "write_skin_dump",
    "write_vector_dump",
]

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
    (1-based); ``skipped`` lines (1-based numbers in ``skipped_lines``); ``stamps`` present, in line
    order; ``stamp`` the one the reader checked for order, which :meth:`time` returns by default."""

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

    def __len__(self) -> int:
        return len(self.seq)

    def time(self, stamp: str | None = None) -> np.ndarray:
        """Time of each line in s: ``stamp`` ``"tx"`` or ``"rx"``; None = the reader's choice."""
        return _time(self.tx, self.rx, stamp or self.stamp, self.path)


@dataclass
class SkinDump:
    """A dump of ``skinContactList`` messages, as flat arrays (one row per kept line, per contact, per
    taxel) with :attr:`events` (a tuple of :class:`Contact` per line) built from them on first use.

    Per line: ``seq``, ``tx``/``rx`` (s), ``line_numbers`` (1-based), ``n_contacts``.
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


# ---------------------------------------------------------------------------------------- vectors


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


def _duplicates(seq: np.ndarray, cols: dict[str, np.ndarray], prev: tuple[float, ...] | None) -> np.ndarray:
    """(n,) bool: rows whose seq and every stamp equal the row before (``prev``: the last row of the
    previous block, as ``(seq, *stamps)``). A dumper writes each envelope once: such a row is a
    duplicated line."""
    n = len(seq)
    if n == 0:
        return np.zeros(0, dtype=bool)
    keys = [seq.astype(np.float64), *cols.values()]
    dup = np.ones(n, dtype=bool)
    for i, k in enumerate(keys):
        before = np.concatenate([[np.nan if prev is None else prev[i]], k[:-1]])
        dup &= k == before
    return dup


def _drop_duplicates(
    seq: np.ndarray,
    cols: dict[str, np.ndarray],
    lines: np.ndarray,
    prev: tuple[float, ...] | None,
    path: Path,
    skip_bad: bool,
) -> tuple[np.ndarray, list[int]]:
    """(Indices of rows to keep, line numbers of duplicated lines); raises on one unless ``skip_bad``."""
    dup = _duplicates(seq, cols, prev)
    if dup.any() and not skip_bad:
        i = int(np.flatnonzero(dup)[0])
        raise YarpError(
            "duplicated line: the same seq and time stamps as the line before",
            path=path,
            line=int(lines[i]),
            expected="each message once (a new seq or stamp on every line)",
        )
    return np.flatnonzero(~dup), [int(x) for x in lines[dup]]


def _last_key(seq: np.ndarray, cols: dict[str, np.ndarray]) -> tuple[float, ...] | None:
    if len(seq) == 0:
        return None
    return (float(seq[-1]), *(float(c[-1]) for c in cols.values()))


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
    backwards from one block to the next, and a line repeating the previous one's seq and stamps is a
    duplicated line (an error, or a counted skip with ``skip_bad``).
    """
    path = _data_path(folder_or_data_path)
    info = _info_for(path)
    base = 0  # lines before the current block
    nf: int | None = None  # fields per line, once settled
    ns = 0
    stamps: tuple[str, ...] = ()
    all_bad = False
    runmax = -np.inf
    prev: tuple[float, ...] | None = None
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
            keep, dups = _drop_duplicates(mat[:, 0], cols, line_numbers, prev, path, skip_bad)
            if dups:
                skipped.extend(dups)
                mat, line_numbers = mat[keep], line_numbers[keep]
                cols = {s: mat[:, 1 + i] for i, s in enumerate(stamps)}
            prev = _last_key(mat[:, 0], cols) or prev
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
            )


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


def _cat(arrays: list[np.ndarray | None]) -> np.ndarray | None:
    if any(a is None for a in arrays):
        return None
    return np.concatenate(arrays) if len(arrays) > 1 else arrays[0]


def _concat_vectors(blocks: list[VectorDump]) -> VectorDump:
    """One :class:`VectorDump` of consecutive blocks of a dump."""
    last = blocks[-1]
    full = [b for b in blocks if len(b)] or [last]
    skipped = [x for b in blocks for x in b.skipped_lines]
    return VectorDump(
        path=last.path,
        seq=_cat([b.seq for b in full]),
        tx=_cat([b.tx for b in full]),
        rx=_cat([b.rx for b in full]),
        values=_cat([b.values for b in full]),
        skipped=len(skipped),
        skipped_lines=skipped,
        stamps=last.stamps,
        stamp=last.stamp,
        line_numbers=_cat([b.line_numbers for b in full]),
        info=last.info,
    )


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
        if not _INT_RE.fullmatch(toks[0]):
            fail(no, f"sequence number {toks[0][:40]!r} is not an integer", "an integer seq first")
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
    """Write ``data.log`` and ``info.log`` of a Vector dump into ``folder``, atomically.

    ``seq`` (n,), ``tx``/``rx`` (n,) stamps in s (either may be None: one-stamp lines), ``values`` (n, m).
    ``info_events``: info.log's connection events ``(stamp s, port, status)`` (default: connected at
    the first and disconnected at the last stamp); ``stamp_line`` writes ``Stamp: tx+rx;`` (or
    ``tx;``/``rx;``), as newer dumpers do (YARP 2 ones did not).
    """
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 2:
        raise YarpError(f"values have shape {vals.shape}", path=folder, expected="an (n, m) array")
    headers, stamps_used = _headers(folder, seq, tx, rx, len(vals))
    m = vals.shape[1]
    toks = _format_many(vals, float_style)
    lines = [h + " ".join(toks[i * m : (i + 1) * m]) for i, h in enumerate(headers)]
    _write(folder, lines, port, stamps_used, tx, rx, info_events, stamp_line)


def _headers(
    folder: object, seq: object, tx: object, rx: object, n: int
) -> tuple[list[str], tuple[str, ...]]:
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
    return headers, tuple(name for name, _ in cols)


def _write(
    folder: str | os.PathLike[str],
    lines: list[str],
    port: str,
    stamps: tuple[str, ...],
    tx: object,
    rx: object,
    events: Sequence[tuple[float, str, str]] | None,
    stamp_line: bool,
) -> None:
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    if events is None:
        t = np.asarray(rx if rx is not None else tx, dtype=np.float64).ravel()
        events = [(float(t[0]), port, "connected"), (float(t[-1]), port, "disconnected")] if len(t) else []
    info = ["Type: Bottle;"]
    if stamp_line:
        info.append(f"Stamp: {'+'.join(stamps)};")
    info += [f"[{_format_stamp(t)}] {p} [{status}]" for t, p, status in events]
    with atomic_open(out / "data.log", newline="\n") as fh:
        fh.write("".join(line + "\n" for line in lines))
    with atomic_open(out / "info.log", newline="\n") as fh:
        fh.write("".join(line + "\n" for line in info))


# ------------------------------------------------------------------------------------------- skin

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
    fast: list[tuple[int, str]] = field(default_factory=list)  # (row, payload)
    slow: list[tuple[int, tuple[Contact, ...]]] = field(default_factory=list)


def _skin_header(line: str, path: Path, no: int) -> tuple[int, tuple[float, ...], str]:
    cut = line.find("(")
    head, payload = (line, "") if cut < 0 else (line[:cut], line[cut:])
    toks = head.split()
    if len(toks) < 2:
        raise YarpError("line has no time stamp", path=path, line=no, expected="'seq stamp [stamp] payload'")
    if not _INT_RE.fullmatch(toks[0]):
        raise YarpError(
            f"sequence number {toks[0][:40]!r} is not an integer",
            path=path,
            line=no,
            expected="an integer seq first",
        )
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
    prev: tuple[float, ...] | None = None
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
    last = blocks[-1]
    full = [b for b in blocks if len(b)] or [last]
    skipped = [x for b in blocks for x in b.skipped_lines]
    rows = np.cumsum([0] + [len(b) for b in full])[:-1]
    taxels = np.cumsum([0] + [len(b.taxels) for b in full])[:-1]
    return SkinDump(
        path=last.path,
        seq=_cat([b.seq for b in full]),
        tx=_cat([b.tx for b in full]),
        rx=_cat([b.rx for b in full]),
        skipped=len(skipped),
        skipped_lines=skipped,
        stamps=last.stamps,
        stamp=last.stamp,
        line_numbers=_cat([b.line_numbers for b in full]),
        n_contacts=_cat([b.n_contacts for b in full]),
        contact_line=_cat([b.contact_line + r for b, r in zip(full, rows, strict=True)]),
        contact_ids=_cat([b.contact_ids for b in full]),
        contact_vectors=_cat([b.contact_vectors for b in full]),
        pressure=_cat([b.pressure for b in full]),
        taxel_offsets=np.concatenate(
            [[0], *(b.taxel_offsets[1:] + t for b, t in zip(full, taxels, strict=True))]
        ).astype(np.int64),
        taxels=_cat([b.taxels for b in full]),
        info=last.info,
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
    prev: tuple[float, ...] | None = None,
) -> tuple[SkinDump, float, tuple[float, ...] | None]:
    """The flat arrays of one block of parsed lines, with the order and duplicate checks (``before``,
    ``prev``: the latest stamp and the last ``(seq, *stamps)`` of the blocks before). Returns the dump,
    the latest stamp and the last key so far."""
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
    kept, dups = _drop_duplicates(
        seq[keep], {k: v[keep] for k, v in cols.items()}, line_numbers[keep], prev, path, skip_bad
    )
    skipped.extend(dups)
    keep = keep[kept]
    prev = _last_key(seq[keep], {k: v[keep] for k, v in cols.items()}) or prev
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
    """Write ``data.log`` and ``info.log`` of a ``skin_events`` dump into ``folder``, atomically.

    ``events``: the contacts of each line (an empty one writes an empty payload). Ids and taxel ids are
    written as integers, the 15 vector components and the pressure with ``float_style``. ``info_events``
    and ``stamp_line`` as in :func:`write_vector_dump`.
    """
    headers, stamps_used = _headers(folder, seq, tx, rx, len(events))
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
        lines.append(h + " ".join(out))
    _write(folder, lines, port, stamps_used, tx, rx, info_events, stamp_line)

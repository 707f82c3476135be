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

Envelopes. YARP 3 sends an envelope's time as text with 15 significant digits, so a YARP 3 dump's tx
stamps lie on a 10 us grid at Unix times (:func:`envelope_times`); YARP 2 kept the microseconds.

Bad lines raise :class:`YarpError` naming the file, the 1-based line and what was expected;
``skip_bad=True`` skips and counts them instead. A truncated last line (no trailing newline, or a payload
cut short) is always a counted skip: it is what a dumper killed mid-write leaves behind.

Repeated envelopes. A sender that writes twice before its envelope's stamp moves gives two lines with the
same seq and stamps: iCub's skinManager does this on ``skin_events:o``. When the payloads differ, both
lines are messages and both are kept. A line that repeats the line before it whole (the same envelope,
and the same values or payload text) is a *repeated line*: dropped, its number kept in the dump's
``repeated_lines``, and never an error.

Memory. :func:`iter_vector_dump` and :func:`iter_skin_dump` read a dump in blocks of whole lines
(:data:`BLOCK_BYTES` of text each), so a long recording is read in constant memory; the checks hold
across blocks. :func:`read_vector_dump` and :func:`read_skin_dump` join the blocks into one dump.

Modules: :mod:`.core` (what both kinds of dump share), :mod:`.vectors` and :mod:`.skin`.
"""

from __future__ import annotations

from bodyschema.yarp.core import (
    BLOCK_BYTES,
    DEFAULT_PORTS,
    FLOAT_STYLES,
    YARP3_DIGITS,
    Contact,
    DumpInfo,
    DumpWriter,
    Lines,
    SkinDump,
    VectorDump,
    YarpError,
    envelope_times,
    format_float,
    read_info,
)
from bodyschema.yarp.skin import (
    iter_skin_dump,
    parse_skin_payload,
    read_skin_dump,
    skin_lines,
    write_skin_dump,
)
from bodyschema.yarp.vectors import iter_vector_dump, read_vector_dump, vector_lines, write_vector_dump

__all__ = [
    "BLOCK_BYTES",
    "DEFAULT_PORTS",
    "FLOAT_STYLES",
    "YARP3_DIGITS",
    "Contact",
    "DumpInfo",
    "DumpWriter",
    "Lines",
    "SkinDump",
    "VectorDump",
    "YarpError",
    "envelope_times",
    "format_float",
    "iter_skin_dump",
    "iter_vector_dump",
    "parse_skin_payload",
    "read_info",
    "read_skin_dump",
    "read_vector_dump",
    "skin_lines",
    "vector_lines",
    "write_skin_dump",
    "write_vector_dump",
]

"""Small file helpers shared by every stage: atomic writes, and the kinds of output.

Nothing a stage writes is ever left half-written: output goes to a temporary file (or folder) beside
the target, which is renamed over it only once complete (``os.replace`` is atomic on POSIX). A
temporary's name carries its writer's process id, so that the next writer removes what a killed one
left (:func:`clean_stale`).

Each command's output carries a marker of its kind (:data:`KINDS`); :func:`check_output` refuses to
write over anything else, and over the same kind without ``overwrite``; :func:`is_complete` says
whether an output is whole.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from bodyschema.errors import BodyschemaError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``, on error delete it."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the file the mode that a plain open() would have.
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` that only replaces ``path`` once the ``with`` block completes."""
    if "w" not in mode:
        raise ValueError(f"atomic_open writes only; got mode {mode!r}")
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as fh:
        yield fh


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path``, atomically."""
    with atomic_open(path) as fh:
        json.dump(obj, fh, indent=2, sort_keys=False)
        fh.write("\n")


def json_safe(obj: Any) -> Any:
    """A copy of ``obj`` fit for strict JSON: mappings with ``str`` keys, lists for tuples and arrays,
    Python scalars for numpy ones, ``None`` for NaN and infinities, ``str(obj)`` for anything else."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, str) or obj is None:
        return obj
    return str(obj)


# ------------------------------------------------------------------------------------- output kinds

#: The kinds of output a command writes, and the marker that says what a path holds:
#: ``recording`` (a folder with ``manifest.json``, from ``simulate``), ``dataset`` (a Parquet file with
#: ``bodyschema`` key-value metadata, from ``prepare``), ``model`` (a folder whose ``model.json`` has
#: format ``bodyschema-forward-model``, from ``train``), ``report`` (a folder with
#: ``bodyschema-report.json``, from ``evaluate``) and ``calibration`` (a folder whose
#: ``calibration.json`` has format ``bodyschema-calibration``, from ``calibrate``).
KINDS = ("recording", "dataset", "model", "report", "calibration")
MANIFEST = "manifest.json"
DATASET_KEY = "bodyschema"
MODEL_JSON = "model.json"
MODEL_FORMAT = "bodyschema-forward-model"
REPORT_MARKER = "bodyschema-report.json"
REPORT_FORMAT = "bodyschema-report"
CALIBRATION_JSON = "calibration.json"
CALIBRATION_FORMAT = "bodyschema-calibration"
#: The dump folders a complete simulated recording holds.
RECORDING_PORTS = ("joints_leftArm", "joints_rightArm", "skin_events")
_WHAT = {
    "recording": "a recording folder (with manifest.json)",
    "dataset": "a dataset file (Parquet with bodyschema metadata)",
    "model": "a model folder (with model.json)",
    "report": f"a report folder (with {REPORT_MARKER})",
    "calibration": f"a calibration folder (with {CALIBRATION_JSON})",
}


class OutputError(BodyschemaError):
    """An output path that holds something a command must not replace (or not without ``overwrite``)."""


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def _parquet_meta(path: Path) -> dict[bytes, bytes] | None:
    """The key-value metadata of a Parquet file (footer only), or None when it is not one."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return dict(pq.read_schema(path).metadata or {})
    except (pa.ArrowException, OSError, ValueError):
        return None


def kind_of(path: str | os.PathLike[str]) -> str:
    """What ``path`` holds: ``"missing"``, ``"empty"`` (an empty folder), one of :data:`KINDS` (by its
    marker, whole or not), or ``"other"``."""
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return "missing"
    if p.is_dir():
        if not any(p.iterdir()):
            return "empty"
        if (p / REPORT_MARKER).is_file():
            return "report"
        if (p / CALIBRATION_JSON).is_file():
            doc = _json(p / CALIBRATION_JSON)
            if isinstance(doc, dict) and doc.get("format") == CALIBRATION_FORMAT:
                return "calibration"
        if (p / MODEL_JSON).is_file():
            doc = _json(p / MODEL_JSON)
            if isinstance(doc, dict) and doc.get("format") == MODEL_FORMAT:
                return "model"
        if (p / MANIFEST).is_file():
            doc = _json(p / MANIFEST)
            if isinstance(doc, dict) and isinstance(doc.get("trajectories"), list):
                return "recording"
        return "other"
    if p.is_file():
        meta = _parquet_meta(p)
        if meta is not None and DATASET_KEY.encode() in meta:
            return "dataset"
    return "other"


def describe(path: str | os.PathLike[str]) -> str:
    """A phrase naming what ``path`` holds, for an error message."""
    p = Path(path)
    kind = kind_of(p)
    if kind in _WHAT:
        return "a bodyschema " + _WHAT[kind].removeprefix("a ")
    if kind in ("missing", "empty"):
        return "nothing" if kind == "missing" else "an empty folder"
    if p.is_dir():
        names = sorted(c.name for c in p.iterdir())
        shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
        if any((p / n / "data.log").is_file() for n in names):
            return f"a folder of dumps without a simulator manifest ({shown})"
        return f"a folder that is not a bodyschema output ({len(names)} entries: {shown})"
    parent = kind_of(p.parent)
    if parent in _WHAT:
        return f"a file ({p.stat().st_size} bytes) of the bodyschema {parent} in {p.parent}"
    if p.is_file() and _parquet_meta(p) is not None:
        return "a Parquet file without bodyschema metadata"
    return (
        f"a file ({p.stat().st_size} bytes) that is not a bodyschema output" if p.is_file() else "not a file"
    )


def check_output(path: str | os.PathLike[str], kind: str, *, overwrite: bool) -> None:
    """Refuse to write output ``kind`` (one of :data:`KINDS`) at ``path`` when something else is there,
    or an output of the same kind without ``overwrite``. Nothing is always fine, and so is an empty folder
    for the kinds that are folders."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}; expected one of {KINDS}")
    there = kind_of(path)
    if there == "missing" or (there == "empty" and kind != "dataset"):
        return
    if there != kind:
        raise OutputError(
            f"{path} holds {describe(path)}; expected {_WHAT[kind]}, nothing or an empty folder there, "
            "so it is not replaced (choose another output path)"
        )
    if not overwrite:
        raise OutputError(f"{path} already holds {describe(path)}; --overwrite replaces it")


def is_complete(path: str | os.PathLike[str], kind: str) -> bool:
    """Whether ``path`` holds a whole output of ``kind``: a recording whose manifest reads and whose three
    dump folders each have ``data.log`` and ``info.log``; a dataset whose Parquet footer reads and holds
    the ``bodyschema`` metadata; a model whose ``model.json`` has the model format and whose weights
    match the SHA-256 it records; a report whose marker reads and whose listed files all exist."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}; expected one of {KINDS}")
    p = Path(path)
    if kind_of(p) != kind:
        return False
    if kind == "recording":
        return all((p / port / f).is_file() for port in RECORDING_PORTS for f in ("data.log", "info.log"))
    if kind == "dataset":
        return True  # kind_of read the footer, which Parquet writes last
    if kind == "model":
        doc = _json(p / MODEL_JSON)
        files = doc.get("files") if isinstance(doc, dict) else None
        if not isinstance(files, dict):
            return False
        weights = p / str(files.get("weights", "weights.npz"))
        if not weights.is_file():
            return False
        return not files.get("weights_sha256") or sha256(weights) == files["weights_sha256"]
    if kind == "calibration":
        doc = _json(p / CALIBRATION_JSON)
        return all((p / str(f)).is_file() for f in doc.get("files", []))
    doc = _json(p / REPORT_MARKER)
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT:
        return False
    return all((p / str(f)).is_file() for f in doc.get("files", []))


def sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_report_marker(folder: str | os.PathLike[str]) -> None:
    """Write the report marker into ``folder``, listing every file under it (relative paths)."""
    p = Path(folder)
    files = sorted(str(f.relative_to(p)) for f in p.rglob("*") if f.is_file() and f.name != REPORT_MARKER)
    write_json(p / REPORT_MARKER, {"format": REPORT_FORMAT, "version": 1, "files": files})


# --------------------------------------------------------------------------- temporaries and swaps


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def clean_stale(target: str | os.PathLike[str]) -> None:
    """Remove what a killed writer of ``target`` left beside it: temporaries
    ``.{name}.{pid}.*.tmp`` of processes that no longer run. An old output set aside for a swap
    (``.{name}.{pid}.old``) is put back when ``target`` is missing, else removed."""
    t = Path(target)
    if not t.parent.is_dir():
        return
    pat = re.compile(rf"\.{re.escape(t.name)}\.(\d+)\.(?:.*\.tmp|old)")
    for p in t.parent.iterdir():
        m = pat.fullmatch(p.name)
        if m is None or int(m.group(1)) == os.getpid() or _alive(int(m.group(1))):
            continue
        if p.name.endswith(".old") and not t.exists():
            os.rename(p, t)
        else:
            _remove(p)


def _swap_in(new: Path, target: Path) -> None:
    """Put ``new`` (beside ``target``) in place of ``target``: one rename when nothing is there, else
    the old one is set aside, the new one renamed in and the old one removed (a kill between the two
    renames leaves the old one set aside, which :func:`clean_stale` puts back)."""
    if not target.exists() and not target.is_symlink():
        os.rename(new, target)
        return
    old = target.with_name(f".{target.name}.{os.getpid()}.old")
    _remove(old)
    os.rename(target, old)
    os.rename(new, target)
    _remove(old)


@contextlib.contextmanager
def output_dir(path: str | os.PathLike[str], kind: str, *, overwrite: bool) -> Iterator[Path]:
    """Write an output folder atomically: check ``path`` (:func:`check_output`), yield a fresh empty
    folder beside it, and on success swap it in for ``path``; on any error (or a kill) ``path`` keeps
    what it held and the temporary folder is removed (now, or by the next writer: :func:`clean_stale`)."""
    target = Path(path)
    check_output(target, kind, overwrite=overwrite)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(target)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        check_output(target, kind, overwrite=overwrite)  # nothing else appeared there meanwhile
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def retarget(folder: str | os.PathLike[str], old: str, new: str) -> None:
    """Replace the name ``old`` by ``new`` in the JSON and HTML files under ``folder`` that mention it
    (paths recorded while an output was written under its temporary name)."""
    for f in Path(folder).rglob("*"):
        if f.suffix not in (".json", ".html") or not f.is_file():
            continue
        text = f.read_text(encoding="utf-8")
        if old in text:
            with atomic_open(f) as fh:
                fh.write(text.replace(old, new))


def replace_in(obj: Any, old: str, new: str) -> Any:
    """A copy of a JSON-like ``obj`` with ``old`` replaced by ``new`` in every string."""
    if isinstance(obj, str):
        return obj.replace(old, new)
    if isinstance(obj, dict):
        return {k: replace_in(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [replace_in(v, old, new) for v in obj]
    return obj

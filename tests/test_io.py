"""Atomic writes: a failed write leaves the old file whole, a good one has ordinary permissions."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from bodyschema import _io


def test_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), _io.atomic_open(target) as fh:
        fh.write("half")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_written_file_has_umask_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        _io.write_json(tmp_path / "a" / "m.json", {"x": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "a" / "m.json").read_text() == '{\n  "x": 1\n}\n'
    assert (tmp_path / "a" / "m.json").stat().st_mode & 0o777 == 0o644


def test_atomic_open_refuses_read_modes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="writes only"), _io.atomic_open(tmp_path / "x", "r"):
        pass

"""The pipeline flows one way: no stage imports a later one (body -> yarp -> sim -> dataset -> coding ->
model -> evaluate -> sweep -> cli)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "bodyschema"
STAGES = ["body", "yarp", "sim", "dataset", "coding", "model", "evaluate", "sweep", "cli"]


def _stage_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "bodyschema" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in STAGES else None


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def _files_of(stage: str) -> list[Path]:
    return [SRC / f"{stage}.py"] if (SRC / f"{stage}.py").exists() else sorted((SRC / stage).rglob("*.py"))


@pytest.mark.parametrize("stage", STAGES)
def test_stage_imports_no_later_stage(stage: str) -> None:
    files = _files_of(stage)
    assert files, f"stage {stage} has no source files"
    later = set(STAGES[STAGES.index(stage) + 1 :])
    for path in files:
        bad = {m for m in _imports(path) if _stage_of(m) in later}
        assert not bad, f"{path.relative_to(SRC)} imports later stage(s): {sorted(bad)}"

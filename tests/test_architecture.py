"""The pipeline flows one way: no stage imports a later one (body -> yarp -> sim -> dataset -> coding ->
model -> robot -> calibrate -> evaluate -> pipeline -> sweep -> cli), and no modules import each other,
round a circle of any length (imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "bodyschema"
STAGES = [
    "body",
    "yarp",
    "sim",
    "dataset",
    "coding",
    "model",
    "robot",
    "calibrate",
    "evaluate",
    "pipeline",
    "sweep",
    "cli",
]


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


def _modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its ``__init__``)."""
    out = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _targets(module: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[str]:
    """The dotted names an import statement of ``module`` may load: the module and each imported name."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    head = node.module or ""
    if node.level:  # relative: from the module's package, up level - 1 more
        base = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        head = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
    return [head, *(f"{head}.{a.name}" for a in node.names)]


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports: for each target, the longest module name it starts
    with, leaving out the module itself and the packages it lies in (which Python has loaded first)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target in _targets(m, path, node):
                while target and target not in mods:
                    target = target.rpartition(".")[0]
                if target and target != m and not m.startswith(target + "."):
                    graph[m].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan's algorithm, iterative)."""
    order: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in order:
            continue
        work = [(root, iter(sorted(graph[root])))]
        order[root] = low[root] = len(order)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, edges = work[-1]
            w = next(edges, None)
            if w is not None:
                if w not in order:
                    order[w] = low[w] = len(order)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], order[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == order[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_cycle_finder_finds_a_circle_and_only_a_circle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set(), "c": {"b"}}) == []


def test_no_module_imports_one_that_imports_it_back() -> None:
    graph = import_graph()
    assert "bodyschema.pipeline.chain" in graph and "bodyschema.evaluate" in graph
    assert "bodyschema.pipeline.steps" in graph["bodyschema.pipeline.chain"]  # the graph sees imports
    found = cycles(graph)
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)

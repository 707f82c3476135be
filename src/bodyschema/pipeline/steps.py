"""Steps, their keys, and the one rule by which a step is run or its output reused.

A step makes one output (a recording, a dataset, a model, a report: a kind of
:data:`bodyschema._io.KINDS`) at a path, from its settings and the outputs of earlier steps (its
inputs). Its **key** names what it makes, not where::

    key = SHA-256( JSON{ "stage": stage, "settings": settings, "inputs": {role: key of that input} } )

with the JSON's keys sorted: two steps of the same stage, settings and inputs make the same output,
wherever it goes. A run folder (``ROOT``) keeps an index, ``ROOT/steps.json``, of the outputs its steps
made: for each output path (relative to ``ROOT``), the key and name of the step that made it.

**The rule.** A step is reused, not run, when the index names an output with the step's key that is
whole (:func:`bodyschema._io.is_complete`): its own path first, then any other. Otherwise it runs: its
path's entry is first dropped from the index (its old output is about to be replaced), and the new one
is entered once the step has finished. A killed step therefore leaves its path unindexed (and its
output, by the stages' atomic writes, old or absent), and a rerun runs it again. Later steps read the
output where it was found, so a sweep trial in a demo's folder reads the demo's recording.

Steps that may run at once in several processes on one machine (sweep trials that need one recording)
take a lock on their key (``ROOT/.locks/KEY``) while they look and run: one makes the output, the
others then find it. The index itself is rewritten, atomically, under ``ROOT/.locks/steps``.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import itertools
import json
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bodyschema import _io
from bodyschema.errors import BodyschemaError

INDEX = "steps.json"
INDEX_FORMAT = "bodyschema-steps"
INDEX_VERSION = 1


class PipelineError(BodyschemaError):
    """A plan of steps is inconsistent (a duplicate name, an input that is no earlier step), or its run
    folder is not a folder."""


#: ``make(out, inputs, progress=..., **settings)``: makes the output at ``out`` from ``inputs`` (role ->
#: path of that input's output); returns anything (the demo keeps what ``evaluate`` returns).
Make = Callable[..., Any]


@dataclass(frozen=True)
class Step:
    """One step (module docstring). ``make`` is a :func:`functools.partial` of a module-level function,
    so that a ``group`` of consecutive independent steps (the demo's trainings) can run side by side in
    worker processes, each without progress bars; ``memory_gb`` is a step's estimated peak memory (GB)."""

    name: str
    stage: str
    what: str
    path: Path
    kind: str
    settings: Mapping[str, Any]
    make: Make
    key: str
    inputs: Mapping[str, str] = field(default_factory=dict)  #: role -> name of an earlier step
    group: str | None = None
    memory_gb: float = 0.0


def step_key(stage: str, settings: Mapping[str, Any], input_keys: Mapping[str, str]) -> str:
    """The key of a step (module docstring), 64 hex digits."""
    doc = {"stage": stage, "settings": settings, "inputs": dict(input_keys)}
    text = json.dumps(_io.json_safe(doc), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class Plan:
    """The steps of a run, in order; each step's key is computed as it is added."""

    def __init__(self) -> None:
        self.steps: list[Step] = []
        self._by_name: dict[str, Step] = {}

    def key(self, stage: str, settings: Mapping[str, Any], inputs: Mapping[str, str] = ()) -> str:
        """The key that a step of ``stage``, ``settings`` and ``inputs`` (role -> step name) will have:
        for an output path named after it (a sweep's ``recordings/KEY``)."""
        missing = [n for n in dict(inputs).values() if n not in self._by_name]
        if missing:
            raise PipelineError(f"inputs {missing} are not earlier steps of the plan")
        return step_key(stage, settings, {r: self._by_name[n].key for r, n in dict(inputs).items()})

    def add(
        self,
        name: str,
        stage: str,
        what: str,
        path: Path,
        kind: str,
        settings: Mapping[str, Any],
        make: Make,
        inputs: Mapping[str, str] | None = None,
        **kw: Any,
    ) -> Step:
        """Add a step (:class:`Step`; ``kw``: ``group``, ``memory_gb``) and return it."""
        if name in self._by_name:
            raise PipelineError(f"two steps named {name!r}")
        inputs = dict(inputs or {})
        group = kw.get("group")
        # the steps just before this one in its group run at the same time: it cannot read them
        together = {s.name for s in itertools.takewhile(lambda s: s.group == group, reversed(self.steps))}
        if group is not None and together & set(inputs.values()):
            raise PipelineError(f"step {name!r} reads a step of its own group {group!r}: they run at once")
        key = self.key(stage, settings, inputs)
        step = Step(name, stage, what, Path(path), kind, dict(settings), make, key, inputs, **kw)
        self.steps.append(step)
        self._by_name[name] = step
        return step

    def upto(self, name: str) -> Plan:
        """The plan of the steps before ``name`` and ``name`` itself (to run a chain part of the way)."""
        if name not in self._by_name:
            raise PipelineError(f"no step named {name!r}; the plan has {list(self._by_name)}")
        part = Plan()
        for step in self.steps[: self.steps.index(self._by_name[name]) + 1]:
            part.steps.append(step)
            part._by_name[step.name] = step
        return part


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """An exclusive lock on the file ``path`` (created, with its folder) for the ``with`` block."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


class Index:
    """``ROOT/steps.json``: output path (relative to ``ROOT`` where it lies inside) -> ``{"key",
    "step"}``. A file that does not read as an index counts as empty: every step then runs again."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.path = root / INDEX
        self._lock = root / ".locks" / "steps"

    def _read(self) -> dict[str, dict[str, str]]:
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        ok = (
            isinstance(doc, dict)
            and doc.get("format") == INDEX_FORMAT
            and isinstance(doc.get("outputs"), dict)
        )
        return {k: v for k, v in doc["outputs"].items() if isinstance(v, dict)} if ok else {}

    def _name(self, path: Path) -> str:
        p = Path(os.path.abspath(path))
        root = Path(os.path.abspath(self.root))
        return str(p.relative_to(root)) if p.is_relative_to(root) else str(p)

    def find(self, step: Step) -> Path | None:
        """Where an output made by a step of ``step``'s key lies whole: its own path first."""
        outputs = self._read()
        own = self._name(step.path)
        names = [own, *sorted(n for n in outputs if n != own)]
        for n in names:
            entry = outputs.get(n)
            path = self.root / n
            if entry and entry.get("key") == step.key and _io.is_complete(path, step.kind):
                return step.path if n == own else path
        return None

    def update(self, step: Step, made: bool) -> None:
        """Drop ``step``'s path from the index (before it runs), or enter it (``made``)."""
        with locked(self._lock):
            outputs = self._read()
            outputs.pop(self._name(step.path), None)
            if made:
                outputs[self._name(step.path)] = {"key": step.key, "step": step.name}
            self.root.mkdir(parents=True, exist_ok=True)
            _io.write_json(
                self.path,
                {"format": INDEX_FORMAT, "version": INDEX_VERSION, "outputs": dict(sorted(outputs.items()))},
            )


def _silent(msg: str) -> None:
    pass


def run(
    plan: Plan,
    root: str | os.PathLike[str],
    *,
    workers: int = 1,
    progress: bool = True,
    say: Callable[[str], None] = _silent,
) -> tuple[dict[str, Path], dict[str, Any]]:
    """Run ``plan`` in the run folder ``root`` by the rule of the module docstring; return where each
    step's output lies (name -> path) and what the steps that ran here returned (name -> value).

    Consecutive steps of one group run on ``workers`` processes (:func:`bodyschema._parallel.run_jobs`;
    with one, in order, here): their locks are held together, taken in the order of their keys. ``say``
    gets one line per step: what it does, then "already done, kept" or how long it took. ``progress``:
    the stages' progress bars (never in steps side by side)."""
    from bodyschema._parallel import Job, run_jobs

    root = Path(root)
    index = Index(root)
    where: dict[str, Path] = {}
    results: dict[str, Any] = {}
    number = {s.name: i for i, s in enumerate(plan.steps, 1)}
    label = {name: f"step {i}/{len(plan.steps)}" for name, i in number.items()}

    def finished(step: Step, seconds: float) -> None:
        index.update(step, made=True)
        where[step.name] = step.path
        say(f"{label[step.name]} done in {seconds:.1f} s")

    todo = list(plan.steps)
    while todo:
        batch = [todo.pop(0)]
        while workers > 1 and batch[0].group is not None and todo and todo[0].group == batch[0].group:
            batch.append(todo.pop(0))
        with contextlib.ExitStack() as stack:
            for key in sorted({s.key for s in batch}):
                stack.enter_context(locked(root / ".locks" / key))
            now = []
            for s in batch:
                if (found := index.find(s)) is not None:
                    where[s.name] = found
                    say(f"{label[s.name]}: {s.what}: already done, kept")
                else:
                    now.append(s)
                    say(f"{label[s.name]}: {s.what}")
                    index.update(s, made=False)
            calls = {
                s.name: functools.partial(
                    s.make, s.path, {r: where[i] for r, i in s.inputs.items()}, **s.settings
                )
                for s in now
            }
            if len(now) == 1:
                t0 = time.perf_counter()
                results[now[0].name] = calls[now[0].name](progress=progress)
                finished(now[0], time.perf_counter() - t0)
            elif now:
                which = ", ".join(str(number[s.name]) for s in now)
                say(f"steps {which} run side by side on {workers} processes")
                t0 = time.perf_counter()
                jobs = [
                    Job(s.name, functools.partial(calls[s.name], progress=False), s.memory_gb) for s in now
                ]
                by_name = {s.name: s for s in now}
                run_jobs(jobs, workers, lambda job, sec, steps=by_name: finished(steps[job.name], sec))
                say(f"steps {which} done in {time.perf_counter() - t0:.1f} s")
    return where, results

"""The pipeline's one rule: a step runs unless an output of its key is whole in the run folder; the demo
and a sweep trial are plans of the same steps, and share an output when their settings agree."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import pytest

from bodyschema import _io
from bodyschema.pipeline import chain
from bodyschema.pipeline.steps import INDEX, PipelineError, Plan, run, step_key


def _report(out: Path, inputs: dict[str, Path], *, progress: bool, calls: list[str], **settings: Any) -> str:
    """A stand-in stage: a whole report folder holding its settings and what it read."""
    out.mkdir(parents=True, exist_ok=True)
    read = {role: (p / "made.json").read_text() for role, p in inputs.items()}
    (out / "made.json").write_text(json.dumps({"settings": settings, "read": read}, sort_keys=True))
    _io.write_report_marker(out)
    calls.append(out.name)
    return out.name


def _plan(root: Path, calls: list[str], a: int = 1, b: int = 2, b_path: str = "b") -> Plan:
    make = functools.partial(_report, calls=calls)
    plan = Plan()
    plan.add("a", "make", "make a", root / "a", "report", {"n": a}, make)
    plan.add("b", "make", "make b from a", root / b_path, "report", {"n": b}, make, {"in": "a"})
    return plan


def test_a_key_names_what_is_made_not_where() -> None:
    k = step_key("train", {"recipe": "schema", "epochs": 3}, {"dataset": "x" * 64})
    assert k == step_key("train", {"epochs": 3, "recipe": "schema"}, {"dataset": "x" * 64})  # key order
    assert k != step_key("train", {"recipe": "schema", "epochs": 4}, {"dataset": "x" * 64})
    assert k != step_key("train", {"recipe": "schema", "epochs": 3}, {"dataset": "y" * 64})
    assert k != step_key("evaluate", {"recipe": "schema", "epochs": 3}, {"dataset": "x" * 64})
    plan1, plan2 = _plan(Path("/one"), []), _plan(Path("/two"), [])
    assert [s.key for s in plan1.steps] == [s.key for s in plan2.steps]
    assert plan1.steps[0].key != plan1.steps[1].key


def test_steps_run_once_and_rerun_when_their_settings_or_inputs_change(tmp_path: Path) -> None:
    calls: list[str] = []
    where, results = run(_plan(tmp_path, calls), tmp_path)
    assert calls == ["a", "b"] and results == {"a": "a", "b": "b"}
    assert where == {"a": tmp_path / "a", "b": tmp_path / "b"}
    index = json.loads((tmp_path / INDEX).read_text())["outputs"]
    assert set(index) == {"a", "b"}
    # a rerun keeps both
    said: list[str] = []
    _, results = run(_plan(tmp_path, calls), tmp_path, say=said.append)
    assert calls == ["a", "b"] and results == {}
    assert sum("already done, kept" in s for s in said) == 2
    # a setting of b changes: only b runs
    run(_plan(tmp_path, calls, b=3), tmp_path)
    assert calls == ["a", "b", "b"]
    # a setting of a changes: a runs, and so does b, whose input changed
    run(_plan(tmp_path, calls, a=5, b=3), tmp_path)
    assert calls == ["a", "b", "b", "a", "b"]
    assert json.loads((tmp_path / "b" / "made.json").read_text())["read"]["in"].count('"n": 5') == 1


def test_an_output_that_is_not_whole_or_not_indexed_is_made_again(tmp_path: Path) -> None:
    calls: list[str] = []
    run(_plan(tmp_path, calls), tmp_path)
    (tmp_path / "b" / "made.json").unlink()  # a listed file gone: not whole
    run(_plan(tmp_path, calls), tmp_path)
    assert calls == ["a", "b", "b"]
    (tmp_path / INDEX).write_text("not json")  # an index that does not read: everything again
    run(_plan(tmp_path, calls), tmp_path)
    assert calls == ["a", "b", "b", "a", "b"]


def test_a_step_reuses_an_output_of_its_key_made_at_another_path(tmp_path: Path) -> None:
    calls: list[str] = []
    run(_plan(tmp_path, calls), tmp_path)
    where, _ = run(_plan(tmp_path, calls, b_path="elsewhere"), tmp_path)
    assert calls == ["a", "b"] and where["b"] == tmp_path / "b"
    assert not (tmp_path / "elsewhere").exists()


def test_a_plan_refuses_names_and_inputs_it_does_not_have(tmp_path: Path) -> None:
    plan = _plan(tmp_path, [])
    make = functools.partial(_report, calls=[])
    with pytest.raises(PipelineError, match="two steps named 'a'"):
        plan.add("a", "make", "again", tmp_path / "c", "report", {}, make)
    with pytest.raises(PipelineError, match="not earlier steps"):
        plan.add("c", "make", "c", tmp_path / "c", "report", {}, make, {"in": "nowhere"})
    plan.add("g1", "make", "g1", tmp_path / "g1", "report", {}, make, group="g")
    with pytest.raises(PipelineError, match="its own group"):
        plan.add("g2", "make", "g2", tmp_path / "g2", "report", {}, make, {"in": "g1"}, group="g")
    assert [s.name for s in plan.upto("b").steps] == ["a", "b"]
    with pytest.raises(PipelineError, match="no step named"):
        plan.upto("z")


def test_a_sweep_trial_with_the_demos_settings_reuses_the_demos_outputs(tmp_path: Path) -> None:
    """The demo's first steps (simulate, prepare, train schema) in a folder; then a sweep trial there
    with the same settings: it makes only its evaluation, from the demo's recording, dataset and model."""
    out = tmp_path / "run"
    demo = chain.demo_plan(out, trajectories=3, workers=1, epochs=1, variants=False, curve=False)
    assert [s.name for s in demo.steps][:3] == ["simulate", "prepare", "train schema"]
    run(demo.upto("train schema"), out)
    made = json.loads((out / INDEX).read_text())["outputs"]
    assert set(made) == {"recording", "dataset.parquet", "models/schema"}
    trial = {"id": "t1", "settings": {"trajectories": 3, "recipe": "schema", "epochs": 1}}
    plan = chain.trial_plan(out, "t1", trial["settings"])
    assert [s.key for s in plan.steps[:3]] == [s.key for s in demo.steps[:3]]
    row = chain.run_trial(trial, out)
    assert not (out / "recordings").exists() and not (out / "datasets").exists()
    assert not (out / "trials" / "t1" / "model").exists()
    assert _io.is_complete(out / "trials" / "t1" / "report", "report")
    model = json.loads((out / "models" / "schema" / "model.json").read_text())
    assert row["train_hours"] == model["summary"]["train_hours"] > 0
    assert row["trial"] == "t1" and row["recipe"] == "schema"
    made = json.loads((out / INDEX).read_text())["outputs"]
    assert set(made) == {"recording", "dataset.parquet", "models/schema", "trials/t1/report"}


def test_a_sweep_may_vary_the_true_body(tmp_path: Path) -> None:
    from bodyschema import sweep

    spec = tmp_path / "s.toml"
    spec.write_text(
        '[fixed]\ntrajectories = 2\n[grid]\nbody_error = ["none", "offsets=1"]\nbody_seed = [3]\n'
    )
    s = sweep.load_spec(spec)
    plans = [chain.trial_plan(tmp_path, t["id"], t["settings"]) for t in s.trials]
    assert [p.steps[0].settings["body_error"] for p in plans] == ["none", "offsets=1"]
    assert plans[0].steps[0].key != plans[1].steps[0].key
    rec, _ = chain.shared_inputs(tmp_path, s.trials[1]["settings"])
    truth = json.loads((rec / "manifest.json").read_text())["true_body"]
    assert truth["sizes"]["offsets"] == 1.0 and truth["seed"] == 3
    spec.write_text('[fixed]\nbody_error = "offsets=-2"\n')
    with pytest.raises(sweep.SweepError, match=r"line 2: fixed\.body_error: expected a body error SPEC"):
        sweep.load_spec(spec)


def test_a_demo_into_a_file_is_refused_with_one_line(tmp_path: Path) -> None:
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(PipelineError, match="expected a run folder"):
        chain.run_demo(f, trajectories=1)
    assert f.read_text() == "x"


def test_a_sweep_may_vary_the_skin(tmp_path: Path) -> None:
    from bodyschema import sweep

    spec = tmp_path / "s.toml"
    spec.write_text('[fixed]\ntrajectories = 2\n[grid]\nskin = ["taxel", "region"]\n')
    s = sweep.load_spec(spec)
    plans = [chain.trial_plan(tmp_path, t["id"], t["settings"]) for t in s.trials]
    assert [p.steps[0].settings["skin_mode"] for p in plans] == ["taxel", "region"]
    assert plans[0].steps[0].key != plans[1].steps[0].key
    # without the setting, the URDF hands' default: the taxels (as the demo's)
    default = chain.trial_plan(tmp_path, "d", {"trajectories": 2})
    assert default.steps[0].settings["skin_mode"] == "taxel" == plans[0].steps[0].settings["skin_mode"]
    assert default.steps[0].key == plans[0].steps[0].key
    spec.write_text('[fixed]\nskin = "pixels"\n')
    with pytest.raises(sweep.SweepError, match=r"line 2: fixed\.skin"):
        sweep.load_spec(spec)

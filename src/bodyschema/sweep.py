"""Sweeps: many simulate -> prepare -> train -> evaluate runs from one TOML spec, scheduled by Ray Tune.

A spec (``bodyschema sweep SPEC -o DIR``) names settings, each of one stage (:data:`SETTINGS`)::

    samples = 2            # random draws per grid point (optional; needs [random])
    sample_seed = 0        # seed of those draws (optional; the trials are the same on every run)
    max_failures = 2       # retries of a trial whose worker dies (optional; default 2)

    [fixed]                # one value each
    recipe = "fast"
    trajectories = 40

    [grid]                 # a list each; every combination is a trial
    hidden = [16, 32]
    hours = [0.1, 0.2]
    seed = [1, 2]

    [random]               # per sample: {uniform = [lo, hi]}, {log_uniform = [lo, hi]}, {choice = [...]}
    lr = { log_uniform = [1e-4, 1e-2] }

Trials: every combination of ``[grid]`` (in the order written) times ``samples`` draws of ``[random]``
(one trial when there is neither), each the settings ``[fixed]`` + its grid point + its draw. A trial's id
is a hash of its settings, so a rerun of the same spec finds its finished trials (``DIR/trials/ID/
result.json``) and skips them; only the rest go to Ray. Each trial is a plan of the pipeline's steps
(:func:`bodyschema.pipeline.chain.trial_plan`), run by its one rule of reuse: its recording
(``DIR/recordings/KEY``) and dataset (``DIR/datasets/KEY.parquet``), KEY the step's key, are made once
for every trial of the same simulator and dataset settings; it trains into ``DIR/trials/ID/model`` and
evaluates into ``DIR/trials/ID/report`` (no baselines, renders or figures), unless an output of the
same key is already in the folder (``DIR/steps.json``). Results: ``DIR/results.parquet`` and
``DIR/results.csv``, one row per trial (its settings, :data:`METRICS`, ``train_hours``, ``wall_s``; a
calibration trial's, :data:`CALIBRATION_METRICS` in place of the training's), and
``DIR/figures/``: each metric against each swept setting, and the experience curve (each metric against
the hours of training experience) when ``hours`` or ``trajectories`` is swept.

Scheduling: Ray Tune, one CPU per trial, on the cluster at ``address`` or an embedded local Ray. A trial
whose worker process dies is run again (up to ``max_failures`` times); results come back through Ray and
the driver writes them, as each trial finishes. Every write is atomic: an interrupted sweep leaves
finished trials finished, and rerunning the command completes it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import numbers
import os
import re
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import _io, _ray
from bodyschema.errors import BodyschemaError
from bodyschema.model import CODEC_SETTINGS
from bodyschema.pipeline.chain import metric_values, run_trial
from bodyschema.pipeline.defaults import CALIBRATION_METRICS, METRICS
from bodyschema.pipeline.settings import SETTINGS, TRAIN_ARGS, integer, positive

__all__ = ["METRICS", "SETTINGS", "Spec", "SweepError", "load_spec", "metric_values", "run_trial", "sweep"]


class SweepError(BodyschemaError):
    """A sweep spec is invalid, or a sweep could not run or finish every trial."""


TOP_KEYS = ("samples", "sample_seed", "max_failures", "fixed", "grid", "random")
DISTRIBUTIONS = ("uniform", "log_uniform", "choice")


# ---------------------------------------------------------------------------------------------------
# the spec


def _line_of(text: str, section: str, key: str | None) -> int | None:
    """The line (1-based) of ``key`` in ``[section]`` ("" for the top level) of a TOML text, or of the
    section header itself when ``key`` is None; None if not found (e.g. an inline table)."""
    current = ""
    pat = None if key is None else re.compile(rf"""^\s*["']?{re.escape(key)}["']?\s*=""")
    for n, line in enumerate(text.splitlines(), 1):
        m = re.match(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$", line)
        if m:
            current = m.group(1).strip().strip("\"'")
            if key is None and current == section:
                return n
            continue
        if pat is not None and current == section and pat.match(line):
            return n
    return None


class Spec:
    """A parsed and checked sweep spec (module docstring): its trials, in order."""

    def __init__(self, trials: list[dict[str, Any]], swept: list[str], max_failures: int, source: str):
        self.trials = trials  #: [{"id", "settings"}], in order, without duplicates
        self.swept = swept  #: the settings that vary between trials, in the spec's order
        self.max_failures = max_failures
        self.source = source  #: the spec's text


def _draw(rng: np.random.Generator, dist: Mapping[str, Any]) -> Any:
    ((kind, arg),) = dist.items()
    if kind == "choice":
        return arg[int(rng.integers(len(arg)))]
    lo, hi = float(arg[0]), float(arg[1])
    if kind == "uniform":
        return float(rng.uniform(lo, hi))
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def trial_id(settings: Mapping[str, Any]) -> str:
    """A trial's id: the first 12 hex digits of the SHA-256 of its settings as sorted JSON."""
    return hashlib.sha256(json.dumps(dict(settings), sort_keys=True).encode()).hexdigest()[:12]


def load_spec(path: str | os.PathLike[str]) -> Spec:
    """Read and check a sweep spec (TOML, module docstring) and expand its trials. Everything is
    checked before any trial runs: an unknown key, an empty grid, a bad value, a random draw without
    ``samples`` (or the reverse) and a setting the trial's recipe does not take are each refused with
    :class:`SweepError` naming the file, line and key."""
    from bodyschema.model.recipes import RECIPE_SETTINGS

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{p}: cannot read the sweep spec: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise SweepError(
            f"{p}: byte {exc.start} is not UTF-8 text; expected a TOML sweep spec (UTF-8)"
        ) from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not a TOML sweep spec: {exc}") from exc

    def fail(section: str, key: str | None, what: str) -> SweepError:
        line = _line_of(text, section, key) or _line_of(text, section, None)
        where = f"{p}: line {line}" if line else str(p)
        name = ".".join(x for x in (section, key) if x)
        return SweepError(f"{where}: {name}: {what}")

    for k in doc:
        if k not in TOP_KEYS:
            raise fail("", k, f"unknown key; expected one of {list(TOP_KEYS)}")
    tables = {}
    for sec in ("fixed", "grid", "random"):
        t = doc.get(sec, {})
        if not isinstance(t, dict):
            raise fail("", sec, "expected a table ([" + sec + "])")
        for k in t:
            if k not in SETTINGS:
                raise fail(sec, k, f"unknown setting; expected one of {sorted(SETTINGS)}")
        tables[sec] = t
    dup = [k for k in tables["grid"] if k in tables["fixed"] or k in tables["random"]]
    dup += [k for k in tables["random"] if k in tables["fixed"]]
    if dup:
        raise fail("grid" if dup[0] in tables["grid"] else "random", dup[0], "given in more than one table")

    def check(sec: str, key: str, value: Any, what: str = "") -> None:
        problem = SETTINGS[key][1](value)
        if problem is not None:
            raise fail(sec, key, f"{what}expected {problem}, got {value!r}")

    for k, v in tables["fixed"].items():
        check("fixed", k, v)
    for k, vs in tables["grid"].items():
        if not isinstance(vs, list):
            raise fail("grid", k, f"expected a list of values, got {vs!r}")
        if not vs:
            raise fail("grid", k, "empty grid: expected at least one value")
        for v in vs:
            check("grid", k, v, "every value: ")
    for k, d in tables["random"].items():
        if not (isinstance(d, dict) and len(d) == 1 and next(iter(d)) in DISTRIBUTIONS):
            raise fail("random", k, f"expected one of {{uniform = [lo, hi]}}, {{log_uniform = [lo, hi]}}, "
                       f"{{choice = [...]}}, got {d!r}")  # fmt: skip
        ((kind, arg),) = d.items()
        if not isinstance(arg, list) or not arg:
            raise fail("random", k, f"{kind}: expected a non-empty list, got {arg!r}")
        if kind == "choice":
            for v in arg:
                check("random", k, v, "every choice: ")
        else:
            if SETTINGS[k][1](0.5) is not None:
                raise fail("random", k, f"{kind}: not a real-valued setting; it takes {{choice = [...]}}")
            if len(arg) != 2 or not all(positive(x) is None for x in arg) or arg[0] > arg[1]:
                raise fail("random", k, f"{kind}: expected [lo, hi] with 0 < lo <= hi, got {arg!r}")
            for x in arg:
                check("random", k, x, f"{kind} bounds: ")
    samples = doc.get("samples", 0)
    if integer(0)(samples) is not None:
        raise fail("", "samples", f"expected an integer >= 0, got {samples!r}")
    if bool(samples) != bool(tables["random"]):
        what = "samples > 0 needs a [random] table" if samples else "[random] needs samples >= 1"
        raise fail("", "samples", what) if samples else fail("random", None, what)
    sample_seed = doc.get("sample_seed", 0)
    if integer(0)(sample_seed) is not None:
        raise fail("", "sample_seed", f"expected an integer >= 0, got {sample_seed!r}")
    max_failures = doc.get("max_failures", 2)
    if integer(0)(max_failures) is not None:
        raise fail("", "max_failures", f"expected an integer >= 0, got {max_failures!r}")

    rng = np.random.default_rng(sample_seed)
    grid = tables["grid"]
    trials: list[dict[str, Any]] = []
    seen: set[str] = set()
    for point in itertools.product(*grid.values()):
        for _ in range(max(1, samples)):
            draw = {k: _draw(rng, d) for k, d in tables["random"].items()}
            settings = {**tables["fixed"], **dict(zip(grid, point, strict=True)), **draw}
            recipe = settings.get("recipe", "thesis")
            for k in settings:
                own = SETTINGS[k][0] == "train" and k not in TRAIN_ARGS and k not in CODEC_SETTINGS
                if own and k not in RECIPE_SETTINGS[recipe]:
                    sec = next(s for s in ("fixed", "grid", "random") if k in tables[s])
                    takes = sorted(set(RECIPE_SETTINGS[recipe]) - {"callback"})
                    raise fail(sec, k, f"recipe {recipe!r} does not take it; it takes {takes}")
            calibrating = any(SETTINGS[k][0] == "calibrate" for k in settings)
            trains = [k for k in settings if SETTINGS[k][0] in ("prepare", "train")]
            if calibrating and trains:
                sec = next(s for s in ("fixed", "grid", "random") if trains[0] in tables[s])
                raise fail(
                    sec, trains[0], "a calibration trial (calibrate_* settings) takes no training setting"
                )
            if settings.get("touch_loss") == "bce" and recipe not in ("fast", "schema"):
                sec = next(s for s in ("fixed", "grid", "random") if "touch_loss" in tables[s])
                raise fail(sec, "touch_loss", f"'bce' needs recipe 'fast' or 'schema', not {recipe!r}")
            tid = trial_id(settings)
            if tid not in seen:
                seen.add(tid)
                trials.append({"id": tid, "settings": settings})
    swept = [k for k in (*grid, *tables["random"]) if len({json.dumps(t["settings"][k]) for t in trials}) > 1]
    return Spec(trials, swept, int(max_failures), text)


# ---------------------------------------------------------------------------------------------------
# the sweep (the driver)


def _result_path(root: Path, tid: str) -> Path:
    return root / "trials" / tid / "result.json"


def finished(root: Path, tid: str) -> dict[str, Any] | None:
    """The result row of a finished trial, or None if it has none that reads."""
    try:
        row = json.loads(_result_path(root, tid).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("trial") == tid else None


def _tune_trainable(config: dict[str, Any], root: str, on_start: Callable[[str], None] | None) -> None:
    from ray import tune

    row = run_trial(config["trial"], root, on_start)
    tune.report({"row": json.dumps(row)})


def _run_on_ray(
    pending: list[dict[str, Any]],
    root: Path,
    address: str | None,
    max_failures: int,
    max_concurrent: int | None,
    on_start: Callable[[str], None] | None,
    say: Callable[[str], None],
) -> list[str]:
    """Run ``pending`` trials with Ray Tune; each result is written as its trial finishes. Returns the
    ids of the trials that failed for good."""
    ray = _ray.require(SweepError, "sweep")
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard/CSV/JSON per trial
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    from ray import tune

    class Collect(tune.Callback):  # on the driver: results come back through Ray, not a shared disk
        def on_trial_result(
            self, iteration: int, trials: list, trial: Any, result: dict, **info: Any
        ) -> None:
            if "row" in result:
                row = json.loads(result["row"])
                _io.write_json(_result_path(root, row["trial"]), row)
                say(f"trial {row['trial']} done in {row['wall_s']:.1f} s")

    started = _ray.connect(ray, address, SweepError)
    try:
        trainable = tune.with_resources(
            tune.with_parameters(_tune_trainable, root=str(root), on_start=on_start), {"cpu": 1}
        )
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(pending)},
            tune_config=tune.TuneConfig(
                num_samples=1, max_concurrent_trials=max_concurrent, reuse_actors=True
            ),
            run_config=tune.RunConfig(
                name=f"sweep-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}",
                storage_path=str((root / "tune").resolve()),
                failure_config=tune.FailureConfig(max_failures=max_failures),
                callbacks=[Collect()],
                verbose=0,
            ),
        )
        tuner.fit()
    finally:
        if started:
            ray.shutdown()
    return [t["id"] for t in pending if finished(root, t["id"]) is None]


def _write_table(root: Path, rows: list[dict[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    with _io.atomic_path(root / "results.parquet") as tmp:
        df.to_parquet(tmp, index=False)
    with _io.atomic_open(root / "results.csv") as fh:
        df.to_csv(fh, index=False)
    return df


def write_figures(root: Path, df: pd.DataFrame, swept: Sequence[str]) -> list[Path]:
    """``figures/<metric>.png``: each metric against each swept setting (points: trials; line: the mean
    per value); ``figures/experience_curve.png`` when ``hours`` or ``trajectories`` is swept: each metric
    against the trial's hours of training experience (h). Returns the files written."""
    # the object API on the Agg canvas: no pyplot state, and no GUI backend to import
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = root / "figures"
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def panels(n: int, width: float) -> tuple[Any, Any]:
        fig = Figure(figsize=(width * n, 3.2))
        FigureCanvasAgg(fig)
        # fixed margins (0.75 in left, 0.35 in right, as figure fractions): measuring the text for a tight
        # layout costs more than drawing the figure
        w = width * n
        fig.subplots_adjust(left=0.75 / w, right=1 - 0.35 / w, bottom=0.16, top=0.88, wspace=0.45)
        return fig, fig.subplots(1, n, squeeze=False)

    def save(fig: Any, name: str) -> None:
        with _io.atomic_path(out / name) as tmp:
            fig.savefig(tmp, format="png", dpi=90)
        written.append(out / name)

    axes_of = [k for k in swept if k in df.columns]
    metrics = [c for c in (*METRICS, *CALIBRATION_METRICS) if c in df.columns and df[c].notna().any()]
    for col in metrics:
        if not axes_of:
            break
        fig, axs = panels(len(axes_of), 3.6)
        for ax, k in zip(axs[0], axes_of, strict=True):
            values = sorted(df[k].dropna().unique(), key=lambda v: (isinstance(v, str), v))
            numeric = all(isinstance(v, numbers.Real) for v in values)
            pos = {v: (float(v) if numeric else i) for i, v in enumerate(values)}
            x = df[k].map(pos)
            ax.plot(x, df[col], "o", alpha=0.6, label="trial")
            means = df.groupby(k)[col].mean()
            ax.plot([pos[v] for v in values], [means[v] for v in values], "-", label="mean")
            if not numeric:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            ax.set_xlabel(k)
            ax.set_ylabel(col)
        axs[0][0].legend(fontsize=7)
        save(fig, f"{col}.png")
    trained = [c for c in METRICS if c in metrics]
    if any(k in swept for k in ("hours", "trajectories")) and trained and "train_hours" in df.columns:
        fig, axs = panels(len(trained), 3.4)
        for ax, col in zip(axs[0], trained, strict=True):
            ax.plot(df["train_hours"], df[col], "o", alpha=0.6)
            means = df.groupby("train_hours")[col].mean()
            ax.plot(means.index, means.to_numpy(), "-")
            ax.set_xlabel("training experience (h)")
            ax.set_ylabel(col)
        fig.suptitle("experience curve")
        save(fig, "experience_curve.png")
    return written


def sweep(
    spec: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    address: str | None = None,
    max_concurrent: int | None = None,
    on_start: Callable[[str], None] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the sweep of ``spec`` (:func:`load_spec`) into folder ``out`` (module docstring), with Ray
    Tune on the cluster at ``address`` (``"auto"``: this node's) or on an embedded local Ray (None).

    Finished trials (a ``result.json`` under ``out/trials``) are skipped; Ray is not started when
    nothing is left to run. ``max_concurrent``: trials at a time (None: as many as there are CPUs).
    ``on_start(trial_id)``: called where each trial runs, before its work. Returns ``{"trials", "ran",
    "skipped", "failed", "results", "figures"}``; raises :class:`SweepError` after writing the results
    of the others when a trial did not finish (it failed more than the spec's ``max_failures`` times, or
    the sweep was interrupted: Ray Tune stops on Ctrl-C).
    """
    _ray.require(SweepError, "sweep")  # before anything is read or written
    s = load_spec(spec)
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise SweepError(f"{root}: expected a sweep folder (or nothing) there, found a file")
    root.mkdir(parents=True, exist_ok=True)
    if max_concurrent is not None and integer(1)(max_concurrent) is not None:
        raise SweepError(f"max_concurrent: expected an integer >= 1, got {max_concurrent!r}")

    def say(msg: str) -> None:
        if progress:
            print(f"[bodyschema sweep] {msg}", flush=True)

    with _io.atomic_open(root / "spec.toml") as fh:
        fh.write(s.source)
    pending = [t for t in s.trials if finished(root, t["id"]) is None]
    say(f"{len(s.trials)} trials: {len(s.trials) - len(pending)} finished, {len(pending)} to run")
    failed = (
        _run_on_ray(pending, root, address, s.max_failures, max_concurrent, on_start, say) if pending else []
    )
    rows = [r for t in s.trials if (r := finished(root, t["id"])) is not None]
    df = _write_table(root, rows)
    figures = write_figures(root, df, s.swept) if len(df) else []
    result = {
        "trials": len(s.trials),
        "ran": len(pending) - len(failed),
        "skipped": len(s.trials) - len(pending),
        "failed": failed,
        "results": str(root / "results.parquet"),
        "figures": [str(f) for f in figures],
    }
    if failed:
        raise SweepError(
            f"{len(failed)} of {len(s.trials)} trials did not finish (failed {s.max_failures + 1} times, or "
            f"the sweep was interrupted): {failed}; the others' results are in {root / 'results.parquet'}; "
            "rerun the command to run them"
        )
    return result

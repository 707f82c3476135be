"""The chain as steps: simulate -> prepare -> train -> evaluate, each run once and reused after.

- :mod:`.defaults`: the demo's scale, curve and variants, and a sweep trial's stage defaults;
- :mod:`.settings`: every setting a sweep may vary, with its stage and its check;
- :mod:`.steps`: a step (its inputs, settings, output path and kind), its key, and the rule by which a
  step is run or its output reused (``ROOT/steps.json``);
- :mod:`.chain`: the stages as steps, the demo (:func:`run_demo`) and a sweep's trial
  (:func:`run_trial`).

A new step (calibration, say) is an ``add_*`` function in :mod:`.chain` and a line in the plans that
use it; the demo and the sweep then resume it, key it and share its outputs alike. The names below are
imported on first use, so that ``bodyschema.pipeline.defaults`` loads without the stages.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "demo_plan": "chain",
    "shared_inputs": "chain",
    "metric_values": "chain",
    "run_demo": "chain",
    "run_trial": "chain",
    "trial_plan": "chain",
    "METRICS": "defaults",
    "SETTINGS": "settings",
    "PipelineError": "steps",
    "Plan": "steps",
    "Step": "steps",
    "run": "steps",
    "step_key": "steps",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'bodyschema.pipeline' has no attribute {name!r}")
    return getattr(importlib.import_module(f"bodyschema.pipeline.{_WHERE[name]}"), name)

"""Every setting a sweep may vary, with its stage and the check of its value.

Each setting belongs to one stage (:data:`SETTINGS`), which decides the step it keys: a sweep trial that
varies only a training setting reuses the recording and the dataset of the trials beside it. A
setting's check returns None for a good value and otherwise what was expected, in words.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

from bodyschema.coding import JOINT_TARGETS
from bodyschema.dataset import TOUCH_TARGETS
from bodyschema.model.network import BIAS_MODES
from bodyschema.model.recipes import RECIPES, TOUCH_LOSSES
from bodyschema.pipeline.defaults import METRICS, PREPARE_DEFAULTS, SIM_DEFAULTS
from bodyschema.sim.hand import HANDS
from bodyschema.sim.skin import SKINS

__all__ = [
    "METRICS",
    "PREPARE_DEFAULTS",
    "SETTINGS",
    "SIM_DEFAULTS",
    "TRAIN_ARGS",
    "integer",
    "of_stage",
    "positive",
]

Check = Callable[[Any], "str | None"]

# ---------------------------------------------------------------------------------------------------
# the checks of a setting's value


def integer(least: int) -> Check:
    """The check of an integer >= ``least`` (not a bool)."""

    def check(v: Any) -> str | None:
        ok = isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= least
        return None if ok else f"an integer >= {least}"

    return check


def finite(v: Any) -> bool:
    """Whether ``v`` is a finite real number (not a bool)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def positive(v: Any) -> str | None:
    """The check of a finite number > 0."""
    return None if finite(v) and v > 0 else "a number > 0"


def _range(v: Any) -> str | None:
    ok = isinstance(v, list) and len(v) == 2 and all(map(finite, v)) and v[0] < v[1]
    return None if ok else "a range [lo, hi] of two finite numbers with lo < hi (deg)"


def _unit(v: Any) -> str | None:
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and 0 <= v < 1
    return None if ok else "a number in [0, 1)"


def _one_of(*names: str) -> Check:
    return lambda v: None if v in names else f"one of {list(names)}"


def _body_error(v: Any) -> str | None:
    from bodyschema.sim.body_error import parse_spec
    from bodyschema.sim.errors import SimError

    expected = "a body error SPEC: 'default', 'none', or KIND=SIZE items (offsets, lengths, angles)"
    if not isinstance(v, str):
        return expected
    try:
        parse_spec(v, 0)
    except SimError:
        return expected
    return None


def _hidden(v: Any) -> str | None:
    units = v if isinstance(v, list) else [v]
    ok = bool(units) and all(integer(1)(u) is None for u in units)
    return None if ok else "a number of hidden units >= 1, or a list of them (one per layer)"


# ---------------------------------------------------------------------------------------------------
# the settings a sweep may vary

#: Every setting a sweep may name: its stage and the check of its value. Simulator (``simulate``):
#: ``trajectories``, ``sim_seed``, ``hands``, ``skin``, ``body_error`` and ``body_seed`` (a true body,
#: :mod:`bodyschema.sim.body_error`; the body seed defaults to ``sim_seed``); dataset (``prepare``):
#: ``every``, ``split_seed``, ``touch_target``; training (``train``): the rest, with ``hours`` the hours
#: of training experience (the first ``hours`` h of the dataset's training trajectories), and the
#: codec's settings.
SETTINGS: dict[str, tuple[str, Check]] = {
    "trajectories": ("simulate", integer(1)),
    "sim_seed": ("simulate", integer(0)),
    "hands": ("simulate", _one_of(*HANDS)),
    "skin": ("simulate", _one_of(*SKINS)),
    "body_error": ("simulate", _body_error),
    "body_seed": ("simulate", integer(0)),
    "every": ("prepare", integer(1)),
    "split_seed": ("prepare", integer(0)),
    "touch_target": ("prepare", _one_of(*TOUCH_TARGETS)),
    "recipe": ("train", _one_of(*RECIPES)),
    "hidden": ("train", _hidden),
    "seed": ("train", integer(0)),
    "epochs": ("train", integer(1)),
    "hours": ("train", positive),
    "bias": ("train", _one_of(*BIAS_MODES)),
    "joint_target": ("train", _one_of(*JOINT_TARGETS)),
    "touch_loss": ("train", _one_of(*TOUCH_LOSSES)),
    "lr": ("train", positive),
    "batch_size": ("train", integer(1)),
    "patience": ("train", integer(1)),
    "alpha": ("train", positive),
    "momentum": ("train", _unit),
    "joint_neurons": ("train", integer(2)),
    "action_neurons": ("train", integer(2)),
    "action_range": ("train", _range),
    "slope": ("train", positive),
    "taxels": ("train", lambda v: None if isinstance(v, bool) else "true or false"),
    "calibrate_params": ("calibrate", _one_of("offsets", "dh", "all")),
    "calibrate_touches": ("calibrate", integer(1)),
    "calibrate_select": ("calibrate", _one_of("random", "informative")),
    "calibrate_prior": ("calibrate", lambda v: None if isinstance(v, bool) else "true or false"),
    "calibrate_seed": ("calibrate", integer(0)),
}
#: ``model.train``'s own keyword arguments among :data:`SETTINGS` (the rest go to the recipe or codec).
TRAIN_ARGS = ("recipe", "hidden", "seed", "epochs", "hours", "bias", "joint_target", "touch_loss")


def of_stage(settings: dict[str, Any], stage: str, defaults: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``settings`` of one ``stage`` (:data:`SETTINGS`) over that stage's ``defaults``."""
    return {**(defaults or {}), **{k: v for k, v in settings.items() if SETTINGS[k][0] == stage}}

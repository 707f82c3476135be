"""Loading what an evaluation reads: a trained model, and a dataset's learning pairs split into train/test.

:func:`load_model` reads a model directory, :class:`Data` a prepared dataset (its learning pairs, all
angles deg and times s), :func:`load_inputs` both for the evaluated model; :func:`model_history` is a
model's per-epoch training history where it has one. Every failure to read is an :class:`EvaluateError`
naming the path.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema.errors import BodyschemaError
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.model import recipe_config


def load_model(path: str | os.PathLike[str]) -> Any:
    """A model directory as a :class:`bodyschema.model.ForwardModel`; any failure is an
    :class:`EvaluateError` naming the path."""
    from bodyschema import model

    if not Path(path).exists():
        raise EvaluateError(f"model {path} does not exist; expected a model directory from model.train")
    try:
        return model.load(path)
    except (BodyschemaError, OSError) as exc:
        raise EvaluateError(f"cannot load the model at {path}: {exc}") from exc


def model_history(fm: Any) -> pd.DataFrame | None:
    """``fm``'s training history (one row an epoch: ``epoch``, ``train_mse``, and ``test_mse`` where it
    was measured; MSE per output neuron, eq. 4.2), or None when it has no rows of that shape."""
    hist = fm.history
    if {"epoch", "train_mse"} <= set(hist.columns) and len(hist):
        return hist
    return None


class Data:
    """The learning pairs of a dataset, split into train and test (all angles deg, times s)."""

    def __init__(self, df: pd.DataFrame, path: str, touch_target: str | None = None) -> None:
        from bodyschema import dataset

        self.df = df
        self.path = path
        #: The touch target the pairs are labelled with (``dataset.TOUCH_TARGETS``; None: the dataset's own).
        self.touch_target = touch_target
        has_taxels = dataset.TAXEL_COLUMN in df.columns
        p = dataset.learning_pairs(df, touch_target=touch_target, taxels=has_taxels)
        self.q = np.asarray(p.q, dtype=np.float64)
        self.action = np.asarray(p.action, dtype=np.float64)
        self.q_next = np.asarray(p.q_next, dtype=np.float64)
        self.touch = np.asarray(p.touch, dtype=np.float64)
        self.touch_now = np.asarray(p.touch_now, dtype=np.float64)
        self.split = np.asarray(p.split).astype(str)
        self.trajectory = np.asarray(p.trajectory)
        self.time = np.asarray(p.time, dtype=np.float64)
        #: The per-taxel bits (N, 736) uint8 at the target record and at t, of a dataset prepared with
        #: ``--taxels``; None otherwise.
        self.taxels: np.ndarray | None = p.taxels
        self.taxels_now: np.ndarray | None = p.taxels_now
        meta = df.attrs.get("bodyschema") or {}
        #: The simulator's hand geometry that labelled a simulated dataset (``sim.HANDS``); None for a
        #: real recording (and datasets prepared before it was recorded).
        self.hands: str | None = meta.get("hands") if isinstance(meta, dict) else None
        #: The simulator's skin that labelled it (``"taxel"``, ``"region"``); None for a real recording
        #: (and datasets prepared before the taxel skin).
        self.skin: str | None = meta.get("skin") if isinstance(meta, dict) else None
        self.train = np.flatnonzero(self.split == "train")
        self.test = np.flatnonzero(self.split == "test")
        for name, idx in (("test", self.test), ("training", self.train)):
            if idx.size == 0:
                raise EvaluateError(
                    f"{path}: the dataset has no {name} records (column 'split' == "
                    f"'{'test' if name == 'test' else 'train'}'); expected some"
                )

    @functools.cached_property
    def taxel_geometry(self) -> Any:
        """Where the test pairs' taxels are (:class:`bodyschema.evaluate.taxels.Geometry`, from the
        simulator), for localizing their touches; None without per-taxel bits. Computed once."""
        from bodyschema.evaluate.taxels import Geometry

        if self.taxels is None:
            return None
        return Geometry.of(self.q_next[self.test], self.taxels[self.test], self.hands)

    @classmethod
    def load(cls, path: str | os.PathLike[str], touch_target: str | None = None) -> Data:
        """The dataset at ``path``; a missing or bad file is an :class:`EvaluateError` naming it."""
        from bodyschema import dataset

        if not Path(path).exists():
            raise EvaluateError(
                f"dataset {path} does not exist; expected a Parquet file from dataset.prepare"
            )
        try:
            df = dataset.load(path)
        except BodyschemaError as exc:
            raise EvaluateError(f"cannot load the dataset at {path}: {exc}") from exc
        return cls(df, str(path), touch_target)


def load_inputs(model_path: str | os.PathLike[str], dataset_path: str | os.PathLike[str]) -> tuple[Any, Data]:
    """The main model and the dataset's pairs (with the touch target the model was trained on)."""
    fm = load_model(model_path)
    return fm, Data.load(dataset_path, recipe_config(fm)["touch_target"])

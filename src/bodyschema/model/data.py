"""From a dataset to the network's arrays, encoded exactly as the trainers see them.

A dataset (Parquet path or DataFrame, see :mod:`bodyschema.dataset`) gives learning pairs
``(q, action) -> (q_next, touch)`` (deg; action = next - current, eq. 4.1). They are encoded by a
:class:`bodyschema.coding.NetworkCodec`: inputs (N, 490), targets (N, 322), or (N, 1058) for a codec
with taxel outputs (the per-taxel bits of a dataset prepared with ``--taxels``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import body
from bodyschema import dataset as ds
from bodyschema.coding import CodingError, NetworkCodec
from bodyschema.model.network import ModelError

#: Learning pairs encoded at a time by :func:`encode_dataset` (bounds its temporaries).
ENCODE_ROWS = 65536


@dataclass
class Encoded:
    """Encoded learning pairs of one dataset, split into train and test rows."""

    X_train: np.ndarray
    Y_train: np.ndarray
    X_test: np.ndarray
    Y_test: np.ndarray
    #: Trajectory id and time (s) of each training row (for a validation split by trajectory).
    trajectory_train: np.ndarray
    time_train: np.ndarray
    #: Next joint angles (deg) of the test rows, before encoding.
    q_next_test: np.ndarray
    fingerprint: str
    source: str
    attrs: dict[str, Any]
    clipped: dict[str, int]
    #: Robot time (h) of the training trajectories.
    train_hours: float = 0.0
    #: The record step (s): the median time between a pair's record and the next pair's in one
    #: trajectory, i.e. the span of one action (None with fewer than two pairs in a trajectory).
    step_s: float | None = None


def read_dataset(dataset: str | os.PathLike[str] | pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The dataset as a DataFrame and a description of where it came from; a file that is not a dataset
    raises :class:`bodyschema.dataset.DatasetError` (naming the file)."""
    if isinstance(dataset, pd.DataFrame):
        return dataset, "DataFrame"
    path = Path(dataset)
    if not path.exists():
        raise ModelError(f"dataset {path} does not exist; expected a Parquet dataset or a DataFrame")
    return ds.load(path), str(path)


def trajectory_hours(df: pd.DataFrame) -> pd.Series:
    """Robot time (h) of each trajectory of a dataset, by trajectory id in order of first appearance.

    A trajectory's time is the span of its records' times plus one median record interval (the records
    sample it; the span alone misses the time after its last record), in s / 3600.
    """
    t = df["time"].to_numpy(dtype=np.float64)
    traj = df["trajectory"].to_numpy()
    g = pd.DataFrame({"t": t, "traj": traj}).groupby("traj", sort=False)["t"]
    span = g.max() - g.min()
    step = g.apply(lambda x: float(np.median(np.diff(np.sort(x.to_numpy())))) if len(x) > 1 else 0.0)
    return (span + step) / 3600.0


def training_hours(df: pd.DataFrame) -> float:
    """Robot time (h) of a dataset's training trajectories (``split`` "train"; :func:`trajectory_hours`)."""
    return float(trajectory_hours(df[df["split"].astype(str) == "train"]).sum()) if len(df) else 0.0


def experience_subset(df: pd.DataFrame, hours: float) -> tuple[pd.DataFrame, float]:
    """The dataset with only the first ``hours`` h of training experience, and that experience (h).

    Training trajectories are taken in the order they were recorded (their first record's time) until
    their robot time (:func:`trajectory_hours`) reaches ``hours``; every test trajectory is kept, so that
    models trained on different amounts of experience are scored on the same test pairs.
    """
    if not hours > 0:
        raise ModelError(f"expected hours of training experience > 0; got {hours!r}")
    per = trajectory_hours(df)
    first = df.groupby("trajectory", sort=False)["time"].min()
    split = df.groupby("trajectory", sort=False)["split"].first().astype(str)
    train_ids = first[split == "train"].sort_values(kind="stable").index
    cum = per[train_ids].cumsum()
    n = min(len(cum), int(np.searchsorted(cum.to_numpy(), hours - 1e-9)) + 1)
    keep = set(train_ids[:n].tolist()) | set(split.index[split == "test"].tolist())
    sub = df[df["trajectory"].isin(keep)].reset_index(drop=True)
    sub.attrs = dict(df.attrs)
    return sub, float(cum.iloc[n - 1]) if n else 0.0


def _fingerprint(pairs: Any) -> str:
    """SHA-256 of the learning pairs (q, action, q_next, touch as float64; split labels)."""
    h = hashlib.sha256()
    for name in ("q", "action", "q_next", "touch"):
        h.update(np.ascontiguousarray(np.asarray(getattr(pairs, name), dtype=np.float64)).tobytes())
    h.update("\n".join(map(str, np.asarray(pairs.split))).encode())
    return h.hexdigest()


def encode_dataset(
    dataset: str | os.PathLike[str] | pd.DataFrame,
    codec: NetworkCodec,
    *,
    dtype: Any = np.float64,
    touch_target: str | None = None,
    hours: float | None = None,
    store: Any = None,
) -> Encoded:
    """Learning pairs of ``dataset`` encoded by ``codec``; train and test rows by the ``split`` column.
    ``hours``: keep only the first ``hours`` h of training experience (:func:`experience_subset`).
    The codes are computed in ``dtype`` and kept in ``store`` (None: ``dtype``), :data:`ENCODE_ROWS` rows
    at a time: ``store=np.float32`` with ``dtype=np.float64`` gives float64 codes rounded to float32, in
    half the memory, with no float64 copy of the whole set."""
    df, source = read_dataset(dataset)
    experience = training_hours(df)
    if hours is not None:
        df, experience = experience_subset(df, hours)
        source = f"{source}, first {experience:.3g} h of training experience"
    try:
        pairs = ds.learning_pairs(df, touch_target=touch_target, taxels=bool(codec.n_taxels))
    except ds.DatasetError as exc:
        raise ModelError(f"dataset {source}: {exc}") from exc
    split = np.asarray(pairs.split).astype(str)
    train, test = split == "train", split == "test"
    if not train.any() or not test.any():
        raise ModelError(
            f"dataset {source} has {int(train.sum())} training and {int(test.sum())} test pairs; "
            "expected both splits to be non-empty"
        )
    for name in ("q", "q_next"):
        bad = ~np.isfinite(np.asarray(getattr(pairs, name), dtype=np.float64))
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ModelError(
                f"dataset {source}: learning pair {i} (trajectory {pairs.trajectory[i]}, time "
                f"{pairs.time[i]:.3f} s) has a non-finite {name} for joint {body.JOINT_NAMES[j]}; "
                "expected finite angles in deg"
            )
    n = len(split)
    store = dtype if store is None else store
    X = np.empty((n, codec.n_inputs), dtype=store)
    Y = np.empty((n, codec.n_outputs), dtype=store)
    clipped = {"q": 0, "action": 0, "q_next": 0}
    try:
        for s in range(0, n, ENCODE_ROWS):
            e = min(s + ENCODE_ROWS, n)
            X[s:e] = codec.encode_inputs(pairs.q[s:e], pairs.action[s:e], dtype)
            clipped["q"] += codec.joint_in.clipped
            clipped["action"] += codec.action_in.clipped
            taxels = None if pairs.taxels is None else pairs.taxels[s:e]
            Y[s:e] = codec.encode_targets(pairs.q_next[s:e], pairs.touch[s:e], dtype, taxels)
            clipped["q_next"] += codec.joint_out.clipped
    except CodingError as exc:
        raise ModelError(f"dataset {source}: {exc}") from exc
    attrs = df.attrs.get(ds.METADATA_KEY, {})
    return Encoded(
        X_train=X[train],
        Y_train=Y[train],
        X_test=X[test],
        Y_test=Y[test],
        trajectory_train=np.asarray(pairs.trajectory)[train],
        time_train=np.asarray(pairs.time, dtype=np.float64)[train],
        q_next_test=np.asarray(pairs.q_next, dtype=np.float64)[test],
        fingerprint=_fingerprint(pairs),
        source=source,
        attrs=attrs if isinstance(attrs, dict) else {},
        clipped=clipped,
        train_hours=experience,
        step_s=record_step(pairs.time, pairs.trajectory),
    )


def record_step(time: np.ndarray, trajectory: np.ndarray) -> float | None:
    """The median step (s) between consecutive pairs ``time`` of one ``trajectory``: the span of one
    action ``a_t = q_{t+1} - q_t``; None when no trajectory has two pairs."""
    t = np.asarray(time, dtype=np.float64)
    tr = np.asarray(trajectory)
    dt = np.diff(t)[(tr[1:] == tr[:-1]) & (np.diff(t) > 0)]
    return float(np.median(dt)) if len(dt) else None


def learning_arrays(
    df: str | os.PathLike[str] | pd.DataFrame,
    *,
    joint_target: str = "sigmoid",
    dtype: Any = np.float64,
    touch_target: str | None = None,
    **codec_kw: Any,
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``((X_train, Y_train), (X_test, Y_test))``: inputs (N, 490) and targets (N, 322) of a dataset.

    Encoded exactly as :func:`bodyschema.model.train` encodes them (default: the thesis codec, 20 Gaussian
    neurons per joint, 15 per action over [-25, 25] deg, 20 sigmoidal neurons per target joint, slope
    1/deg). ``codec_kw`` goes to :class:`bodyschema.coding.NetworkCodec`. ``dtype``: float64 as the thesis
    recipes see them, ``np.float32`` as ``fast`` sees them. ``df`` may also be a Parquet path.
    """
    try:
        codec = NetworkCodec(joint_target=joint_target, **codec_kw)
    except (CodingError, TypeError) as exc:
        raise ModelError(f"bad codec settings: {exc}") from exc
    enc = encode_dataset(df, codec, dtype=dtype, touch_target=touch_target)
    return (enc.X_train, enc.Y_train), (enc.X_test, enc.Y_test)

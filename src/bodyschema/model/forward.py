"""A trained forward model: joint angles and an action in, the next joint angles and touch out.

``ForwardModel.predict`` runs the whole chain of thesis Fig. 4.4 on batches: Gaussian population coding
of the current angles and the action (deg), the network, and decoding of the joint outputs back to
angles (deg; §4.2.3 or least squares, see :mod:`bodyschema.coding`). The 42 touch outputs are the
network's activations in [0, 1], read as touch probabilities; ``touched`` is the decision
``p_r > t_r`` at the model's per-region thresholds (:mod:`bodyschema.model.thresholds`).
"""

from __future__ import annotations

import os
import queue
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import body
from bodyschema._parallel import in_threads
from bodyschema.coding import DECODERS, CodingError, NetworkCodec
from bodyschema.model.network import CHUNK, ModelError, Network, blas_threads

#: Threads of :meth:`ForwardModel.predict` (env ``BODYSCHEMA_PREDICT_WORKERS``; default: up to 2 cores).
#: Each thread runs whole blocks (encode, network with one BLAS thread, decode); numpy releases the GIL.
PREDICT_WORKERS = int(os.environ.get("BODYSCHEMA_PREDICT_WORKERS", "0")) or min(2, os.cpu_count() or 1)


@dataclass
class Prediction:
    """Predictions for N records.

    ``q_next`` (N, 14) deg, decoded; ``touch`` (N, 42) activations in [0, 1] (a view of ``raw``);
    ``touched`` (N, 42) bool, ``touch > thresholds`` per region; ``raw`` (N, 322) the network's output
    code; ``clipped`` how many input values lay outside their coding range (clipped before encoding);
    ``taxels`` (N, 736) the taxel outputs in [0, 1] of a model with them (a view of ``raw``), else None.
    """

    q_next: np.ndarray
    touch: np.ndarray
    raw: np.ndarray
    touched: np.ndarray
    clipped: dict[str, int] = field(default_factory=dict)
    taxels: np.ndarray | None = None


class ForwardModel:
    """A network with the codec it was trained with, its configuration and its training history."""

    def __init__(
        self,
        network: Network,
        codec: NetworkCodec,
        config: dict[str, Any] | None = None,
        history: pd.DataFrame | None = None,
        *,
        decoder: str = "thesis",
        thresholds: Any = None,
    ) -> None:
        if network.sizes[0] != codec.n_inputs or network.sizes[-1] != codec.n_outputs:
            raise ModelError(
                f"network layers {network.sizes} do not fit the codec ({codec.n_inputs} inputs, "
                f"{codec.n_outputs} outputs)"
            )
        self.network = network
        self.codec = codec
        #: The model's ``model.json`` content (recipe, hyperparameters, codec, dataset fingerprint).
        self.config: dict[str, Any] = config or {}
        #: Per-epoch history: epoch, train_mse, test_mse, wall_s (and for ``fast`` and ``schema`` val_mse,
        #: the learning rate ``lr`` and the stop criterion's column, val_ap or val_loss).
        self.history: pd.DataFrame = history if history is not None else pd.DataFrame()
        if decoder not in DECODERS:
            raise ModelError(f"unknown decoder {decoder!r}; expected one of {DECODERS}")
        #: The joint decoder :meth:`predict` uses unless told otherwise (one of ``coding.DECODERS``).
        self.decoder = decoder
        #: Per-region touch thresholds (42,) in [0, 1]; 0.5 for a model stored without them.
        self.thresholds = np.full(body.N_REGIONS, 0.5) if thresholds is None else np.asarray(thresholds)

    @property
    def dtype(self) -> np.dtype:
        """Floating-point type the network computes in (float64 for the thesis recipes, float32 for fast)."""
        return self.network.dtype

    def astype(self, dtype: Any) -> ForwardModel:
        """A copy computing in ``dtype`` (e.g. float32 for faster prediction of a thesis model)."""
        return ForwardModel(
            self.network.astype(dtype),
            self.codec,
            self.config,
            self.history,
            decoder=self.decoder,
            thresholds=self.thresholds,
        )

    def encode(self, q: Any, action: Any) -> np.ndarray:
        """Network inputs (N, 490) of joint angles ``q`` (N, 14) and actions (N, 14), deg."""
        return self.codec.encode_inputs(q, action, self.dtype)

    def forward(self, X: Any) -> np.ndarray:
        """Raw output codes (N, 322) of encoded inputs ``X`` (N, 490)."""
        with blas_threads():
            return self.network.forward(np.asarray(X, dtype=self.dtype))

    @staticmethod
    def _pair(left: Any, right: Any, what: str) -> np.ndarray:
        la, ra = np.asarray(left, dtype=np.float64), np.asarray(right, dtype=np.float64)
        if la.ndim == 1:
            la = la[None]
        if ra.ndim == 1:
            ra = ra[None]
        n = len(body.ARM_JOINT_KINDS)
        if la.ndim != 2 or la.shape[1] != n or ra.shape != la.shape:
            raise ModelError(
                f"{what}: expected left and right arrays of shape (N, {n}) in deg; got {la.shape}, {ra.shape}"
            )
        return np.concatenate([la, ra], axis=1)

    def predict(
        self,
        left_q: Any,
        right_q: Any,
        left_action: Any,
        right_action: Any,
        *,
        decoder: str | None = None,
        workers: int | None = None,
    ) -> Prediction:
        """Predict the next joint angles and touch for batches of (N, 7) arrays in deg, one per arm.

        ``left_q``/``right_q``: current angles in :data:`bodyschema.body.JOINT_NAMES` order within each arm;
        ``left_action``/``right_action``: joint-angle changes (next - current, eq. 4.1). ``decoder`` is
        ``"thesis"`` (§4.2.3), ``"lsq"`` or ``"weighted"`` (``coding.DECODERS``); None: the model's own
        (:attr:`decoder`). Records go through encode, network and decode in blocks of :data:`CHUNK`,
        spread over ``workers`` threads (default: :data:`PREDICT_WORKERS`, at most one per block); the
        result does not depend on ``workers``.
        """
        decoder = self.decoder if decoder is None else decoder
        if decoder not in DECODERS:
            raise ModelError(f"unknown decoder {decoder!r}; expected one of {DECODERS}")
        q = self._pair(left_q, right_q, "q")
        action = self._pair(left_action, right_action, "action")
        if len(q) != len(action):
            raise ModelError(f"q has {len(q)} records but action has {len(action)}")
        for name, arr in (("q", q), ("action", action)):
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                raise ModelError(
                    f"{name}: {int(bad.sum())} record(s) hold NaN or infinite angles (first: record "
                    f"{int(np.argmax(bad))}); expected finite deg"
                )
        codec, dtype = self.codec, self.dtype
        # clip (and count) once here, so that the threads below share the codec without side effects
        qc = np.clip(q, codec.joint_in.lo, codec.joint_in.hi)
        ac = np.clip(action, codec.action_in.lo, codec.action_in.hi)
        clipped = {"q": int(np.count_nonzero(qc != q)), "action": int(np.count_nonzero(ac != action))}
        n = len(q)
        raw = np.empty((n, codec.n_outputs), dtype=dtype)
        q_next = np.empty((n, codec.n_joints))
        blocks = [(s, min(s + CHUNK, n)) for s in range(0, n, CHUNK)]
        n_workers = max(1, min(PREDICT_WORKERS if workers is None else int(workers), len(blocks)))
        free: queue.SimpleQueue[np.ndarray] = queue.SimpleQueue()
        for _ in range(n_workers):
            free.put(np.empty((min(n, CHUNK), codec.n_inputs), dtype=dtype))

        def block(se: tuple[int, int]) -> None:
            s, e = se
            xbuf = free.get()
            try:
                x = codec.encode_inputs(qc[s:e], ac[s:e], dtype, out=xbuf[: e - s], count=False)
                self.network.forward(x, out=raw[s:e])
                q_next[s:e] = codec.decode_joints(raw[s:e], decoder, threads=1)  # this block's thread
            finally:
                free.put(xbuf)

        with blas_threads():
            try:
                in_threads(block, blocks, n_workers)
            except CodingError as exc:
                raise ModelError(str(exc)) from exc
        touch = codec.touch(raw)
        return Prediction(
            q_next=q_next,
            touch=touch,
            raw=raw,
            touched=touch > self.thresholds,
            clipped=clipped,
            taxels=codec.taxel_touch(raw),
        )

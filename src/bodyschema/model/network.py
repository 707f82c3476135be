"""The multilayer perceptron of thesis §3.2.2 and Fig. 4.4: logistic units, optional bias units.

Layer ``l`` maps activations ``a_l`` (N, n_l) to ``a_{l+1} = f(a_l W_l[1:] + W_l[0])`` when it has a bias
unit, else ``f(a_l W_l)``; ``f(net) = 1 / (1 + exp(-net))`` (eq. 3.3). ``W_l`` has shape
``(bias_l + n_l, n_{l+1})`` with the bias row first: the layout of a network whose input carries a leading
constant 1 (eqs. 3.1-3.2 with ``x_{n+1} = 1``).

Bias modes: ``"input"`` (thesis default, §4.2.2): a bias unit on the input layer only; ``"both"``: on the
input and on every hidden layer; ``"none"``: no bias unit.

The backward pass implements the delta rule in batch form (eqs. 3.4-3.7):
``delta_out = (d - y) f'(net)``, ``delta_hidden = (delta_out W[1:]^T) f'(net_hidden)`` with
``f' = y (1 - y)``, and the weight gradients ``a_l^T delta_{l+1}`` (summed over the rows).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from bodyschema.errors import BodyschemaError

BIAS_MODES = ("input", "both", "none")
#: Rows per block when a large batch is evaluated (fresh memory is slow to touch; blocks reuse it).
CHUNK = 4096


class ModelError(BodyschemaError):
    """The forward model got a bad setting, dataset or model file."""


#: BLAS threads used while training and predicting (env ``BODYSCHEMA_BLAS_THREADS``; default 1). The
#: network's matrices are small (490 x 50, 50 x 322): on a few shared cores, thread hand-offs cost more
#: than they gain (a 125 x 491 x 50 product took 0.15 ms on one thread and 1 ms on two).
BLAS_THREADS = int(os.environ.get("BODYSCHEMA_BLAS_THREADS", "1"))


@contextlib.contextmanager
def blas_threads(n: int | None = None) -> Iterator[None]:
    """Limit BLAS to ``n`` threads (default :data:`BLAS_THREADS`; 0 leaves BLAS as it is) inside the block."""
    n = BLAS_THREADS if n is None else n
    if n <= 0:
        yield
        return
    with threadpool_limits(limits=n, user_api="blas"):
        yield


def layer_biases(bias: str, n_layers: int) -> tuple[bool, ...]:
    """Which of ``n_layers`` weight layers has a bias unit under bias mode ``bias``."""
    if bias not in BIAS_MODES:
        raise ModelError(f"unknown bias mode {bias!r}; expected one of {BIAS_MODES}")
    if bias == "none":
        return (False,) * n_layers
    if bias == "input":
        return (True,) + (False,) * (n_layers - 1)
    return (True,) * n_layers


def sigmoid_(z: np.ndarray) -> np.ndarray:
    """The logistic function (eq. 3.3) computed in place: ``z <- 1 / (1 + exp(-z))``."""
    np.negative(z, out=z)
    with np.errstate(over="ignore"):
        np.exp(z, out=z)
    z += 1.0
    return np.reciprocal(z, out=z)


class Network:
    """A feedforward network of logistic layers; ``weights[l]`` has the bias row (if any) first."""

    def __init__(self, weights: Sequence[np.ndarray], biases: Sequence[bool]) -> None:
        if len(weights) != len(biases) or not weights:
            raise ModelError(f"expected one bias flag per weight layer; got {len(weights)} and {len(biases)}")
        self.weights = [np.ascontiguousarray(w) for w in weights]
        self.biases = tuple(bool(b) for b in biases)
        for li, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2:
                raise ModelError(f"weight layer {li} is not a matrix (shape {w.shape})")
            if li and w.shape[0] - b != self.weights[li - 1].shape[1]:
                raise ModelError(
                    f"weight layer {li} has {w.shape[0] - b} inputs but layer {li - 1} has "
                    f"{self.weights[li - 1].shape[1]} outputs"
                )
        self.dtype = self.weights[0].dtype

    @property
    def sizes(self) -> list[int]:
        """Units per layer, input to output (bias units not counted), e.g. ``[490, 50, 322]``."""
        return [self.weights[0].shape[0] - self.biases[0]] + [w.shape[1] for w in self.weights]

    @classmethod
    def uniform(
        cls, sizes: Sequence[int], bias: str, rng: np.random.RandomState, low: float = -1.0, high: float = 1.0
    ) -> Network:
        """Weights drawn layer by layer from U(low, high) with ``rng.uniform`` (float64).

        With ``np.random.RandomState(1)`` and U(-1, 1) this draws the same numbers as the thesis code's
        ``2 * np.random.random(shape) - 1`` after ``np.random.seed(1)``.
        """
        biases = layer_biases(bias, len(sizes) - 1)
        weights = [
            rng.uniform(low, high, size=(n_in + b, n_out))
            for n_in, n_out, b in zip(sizes[:-1], sizes[1:], biases, strict=True)
        ]
        return cls(weights, biases)

    @classmethod
    def glorot(
        cls, sizes: Sequence[int], bias: str, rng: np.random.Generator, dtype: Any = np.float32
    ) -> Network:
        """Weights from U(-r, r), r = sqrt(6 / (n_in + n_out)) (Glorot and Bengio, 2010); bias rows 0."""
        biases = layer_biases(bias, len(sizes) - 1)
        weights = []
        for n_in, n_out, b in zip(sizes[:-1], sizes[1:], biases, strict=True):
            r = np.sqrt(6.0 / (n_in + n_out))
            w = np.zeros((n_in + b, n_out), dtype=dtype)
            w[b:] = rng.uniform(-r, r, size=(n_in, n_out))
            weights.append(w)
        return cls(weights, biases)

    def astype(self, dtype: Any) -> Network:
        return Network([w.astype(dtype) for w in self.weights], self.biases)

    def copy(self) -> Network:
        return Network([w.copy() for w in self.weights], self.biases)

    def _layer(self, li: int, a: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        w = self.weights[li]
        if self.biases[li]:
            z = np.matmul(a, w[1:], out=out)
            z += w[0]
        else:
            z = np.matmul(a, w, out=out)
        return sigmoid_(z)

    def forward_all(self, x: np.ndarray, buffers: list[np.ndarray] | None = None) -> list[np.ndarray]:
        """Activations of every layer ``[x, h_1, ..., y]``; ``buffers[l]`` (optional) receives layer l+1."""
        acts = [x]
        for li in range(len(self.weights)):
            acts.append(self._layer(li, acts[-1], None if buffers is None else buffers[li][: len(x)]))
        return acts

    def forward(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Output activations (N, n_out) of inputs ``x`` (N, n_in), evaluated in blocks of :data:`CHUNK`.

        Call it inside :func:`blas_threads` for speed on small batches.
        """
        x = np.asarray(x, dtype=self.dtype)
        if x.ndim != 2 or x.shape[1] != self.sizes[0]:
            raise ModelError(f"expected network inputs of shape (N, {self.sizes[0]}); got {x.shape}")
        if out is None:
            out = np.empty((len(x), self.sizes[-1]), dtype=self.dtype)
        hidden = [np.empty((min(CHUNK, len(x)), n), dtype=self.dtype) for n in self.sizes[1:-1]]
        for s in range(0, len(x), CHUNK):
            e = min(s + CHUNK, len(x))
            a = x[s:e]
            for li in range(len(self.weights)):
                a = self._layer(li, a, hidden[li][: e - s] if li < len(hidden) else out[s:e])
        return out

    def backward(
        self, acts: list[np.ndarray], delta: np.ndarray, grads: list[np.ndarray], scratch: list[np.ndarray]
    ) -> None:
        """Gradients of the delta rule (eqs. 3.4-3.7, batch form) into ``grads`` (shapes of ``weights``).

        ``delta`` (N, n_out) is the output error term, e.g. ``(d - y) y (1 - y)`` (eq. 3.4);
        ``grads[l] = [sum_n delta_{l+1}; a_l^T delta_{l+1}]`` (bias row first, when the layer has one);
        hidden deltas ``delta_l = (delta_{l+1} W_l[b:]^T) a_l (1 - a_l)`` (eq. 3.6) go through
        ``scratch[l-1]`` (shape at least (N, n_l)). ``delta`` is overwritten.
        """
        n = len(delta)
        for li in range(len(self.weights) - 1, -1, -1):
            w, b, a = self.weights[li], self.biases[li], acts[li]
            if b:
                np.sum(delta, axis=0, out=grads[li][0])
                np.matmul(a.T, delta, out=grads[li][1:])
            else:
                np.matmul(a.T, delta, out=grads[li])
            if li == 0:
                break
            nxt = np.matmul(delta, w[b:].T, out=scratch[li - 1][:n])
            nxt *= a
            nxt *= 1.0 - a
            delta = nxt

"""The multilayer perceptron of thesis §3.2.2 and Fig. 4.4: logistic units, optional bias units.

Layer ``l`` maps activations ``a_l`` (N, n_l) to ``a_{l+1} = f(a_l W_l[1:] + W_l[0])`` when it has a bias
unit, else ``f(a_l W_l)``; ``f(net) = 1 / (1 + exp(-net))`` (eq. 3.3). ``W_l`` has shape
``(bias_l + n_l, n_{l+1})`` with the bias row first: the layout of a network whose input carries a leading
constant 1 (eqs. 3.1-3.2 with ``x_{n+1} = 1``).

Bias modes: ``"input"`` (thesis default, §4.2.2): a bias unit on the input layer only; ``"both"``: on the
input and on every hidden layer; ``"none"``: no bias unit.

Skip (``skip=True``, not in the thesis): the output layer reads the network's input beside the last hidden
layer, ``y = f([x, h_L] W_L[b:] + W_L[0])`` (a direct path as in "wide and deep" networks), so that the
near-linear part of the map (the next joint state is the current one plus the action, eq. 4.1) needs no
hidden unit. ``W_L`` then has shape ``(bias_L + n_0 + n_L, n_out)``, rows: bias, input, hidden.
A skip path may be restricted to ``skip_blocks``, rectangles ``(r0, r1, c0, c1)`` of input columns
``r0:r1`` to output columns ``c0:c1``: ``y = f(h_L W_L[hidden] + sum_k x[:, r0:r1] W_L[r0:r1, c0:c1] + b)``
(for example each joint's own input code to its own output code); its rows outside the blocks hold 0.

The backward pass implements the delta rule in batch form (eqs. 3.4-3.7):
``delta_out = (d - y) f'(net)``, ``delta_hidden = (delta_out W[1:]^T) f'(net_hidden)`` with
``f' = y (1 - y)``, and the weight gradients ``a_l^T delta_{l+1}`` (summed over the rows).
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from bodyschema.errors import BodyschemaError

BIAS_MODES = ("input", "both", "none")
#: Activations of the hidden units: the thesis's logistic (eq. 3.3), or rectified linear, ``max(0, z)``.
HIDDEN_ACTIVATIONS = ("logistic", "relu")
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
    """Limit BLAS to ``n`` threads (default :data:`BLAS_THREADS`; 0 leaves BLAS as it is) inside the block.

    The BLAS libraries are looked up once per process (:func:`_controller`): finding them reads the
    process's memory map, about 1.5 ms, which a one-record ``predict`` would otherwise pay every call."""
    n = BLAS_THREADS if n is None else n
    if n <= 0:
        yield
        return
    with _controller().limit(limits=n, user_api="blas"):
        yield


@functools.cache
def _controller() -> ThreadpoolController:
    """The thread pools of the BLAS libraries loaded when first asked (numpy's, loaded with numpy)."""
    return ThreadpoolController()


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

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[bool],
        skip: bool = False,
        hidden_activation: str = "logistic",
        skip_blocks: Sequence[Sequence[int]] | None = None,
    ) -> None:
        if hidden_activation not in HIDDEN_ACTIVATIONS:
            raise ModelError(
                f"unknown hidden activation {hidden_activation!r}; expected one of {HIDDEN_ACTIVATIONS}"
            )
        self.hidden_activation = hidden_activation
        if len(weights) != len(biases) or not weights:
            raise ModelError(f"expected one bias flag per weight layer; got {len(weights)} and {len(biases)}")
        self.weights = [np.ascontiguousarray(w) for w in weights]
        self.biases = tuple(bool(b) for b in biases)
        if skip and len(self.weights) == 1:
            raise ModelError("a skip path needs at least one hidden layer")
        self.skip = bool(skip)
        n_in = self.weights[0].shape[0] - self.biases[0]
        #: Rows of the output layer's weights fed by the skip path (0 without one).
        self.n_skip = n_in if self.skip else 0
        for li, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2:
                raise ModelError(f"weight layer {li} is not a matrix (shape {w.shape})")
            fed = self.weights[li - 1].shape[1] + (self.n_skip if li == len(self.weights) - 1 else 0)
            if li and w.shape[0] - b != fed:
                raise ModelError(
                    f"weight layer {li} has {w.shape[0] - b} inputs but layer {li - 1} (and the skip path) "
                    f"give {fed}"
                )
        self.dtype = self.weights[0].dtype
        #: The skip path's blocks ``(r0, r1, c0, c1)``, and which of its (input, output) weights they
        #: cover, shape ``(n_in, n_out)``; both None where the whole input feeds every output.
        self.skip_blocks: tuple[tuple[int, int, int, int], ...] | None = None
        self.skip_mask: np.ndarray | None = None
        if skip_blocks is not None:
            self.skip_blocks, self.skip_mask = self._blocks(skip_blocks)

    def _blocks(
        self, blocks: Sequence[Sequence[int]]
    ) -> tuple[tuple[tuple[int, int, int, int], ...], np.ndarray]:
        """``blocks`` checked: a skip path, each ``(r0, r1, c0, c1)`` within the input and output sizes, no
        two overlapping, and the skip rows' weights 0 outside them; with the mask of what they cover."""
        if not self.skip:
            raise ModelError("skip blocks need a skip path (skip=True)")
        n_in, n_out = self.sizes[0], self.sizes[-1]
        out: list[tuple[int, int, int, int]] = []
        used = np.zeros((n_in, n_out), dtype=bool)
        for blk in blocks:
            try:
                r0, r1, c0, c1 = (int(v) for v in blk)
            except (TypeError, ValueError) as exc:
                raise ModelError(f"skip block {blk!r}: expected four integers (r0, r1, c0, c1)") from exc
            if not (0 <= r0 < r1 <= n_in and 0 <= c0 < c1 <= n_out):
                raise ModelError(
                    f"skip block {blk!r}: expected 0 <= r0 < r1 <= {n_in} and 0 <= c0 < c1 <= {n_out}"
                )
            if used[r0:r1, c0:c1].any():
                raise ModelError(f"skip block {blk!r} overlaps another; expected disjoint blocks")
            used[r0:r1, c0:c1] = True
            out.append((r0, r1, c0, c1))
        b = int(self.biases[-1])
        if np.any(self.weights[-1][b : b + n_in][~used]):
            raise ModelError("the skip path has nonzero weights outside its blocks")
        return tuple(out), used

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
        cls,
        sizes: Sequence[int],
        bias: str,
        rng: np.random.Generator,
        dtype: Any = np.float32,
        skip: bool = False,
        hidden_activation: str = "logistic",
        skip_blocks: Sequence[Sequence[int]] | None = None,
    ) -> Network:
        """Weights from U(-r, r), r = sqrt(6 / (n_in + n_out)) (Glorot and Bengio, 2010), or, for the
        layers feeding ReLU units, r = sqrt(6 / n_in) (He et al., 2015); bias rows 0. With ``skip``, the
        output layer's skip rows start at 0 (the hidden path alone, at first), restricted to
        ``skip_blocks`` if given."""
        biases = layer_biases(bias, len(sizes) - 1)
        weights = []
        last = len(sizes) - 2
        for li, (n_in, n_out, b) in enumerate(zip(sizes[:-1], sizes[1:], biases, strict=True)):
            n_skip = sizes[0] if skip and li == last else 0
            relu = hidden_activation == "relu" and li < last
            r = np.sqrt(6.0 / n_in) if relu else np.sqrt(6.0 / (n_in + n_out))
            w = np.zeros((b + n_skip + n_in, n_out), dtype=dtype)
            w[b + n_skip :] = rng.uniform(-r, r, size=(n_in, n_out))
            weights.append(w)
        return cls(weights, biases, skip, hidden_activation, skip_blocks)

    def astype(self, dtype: Any) -> Network:
        return Network(
            [w.astype(dtype) for w in self.weights],
            self.biases,
            self.skip,
            self.hidden_activation,
            self.skip_blocks,
        )

    def copy(self) -> Network:
        return Network(
            [w.copy() for w in self.weights], self.biases, self.skip, self.hidden_activation, self.skip_blocks
        )

    def path_weights(self, li: int) -> np.ndarray:
        """The rows of weight layer ``li`` that multiply the previous layer's activations: a view of
        ``weights[li]`` without its bias row and, on the output layer of a skip network, its skip rows."""
        skip = self.n_skip if li == len(self.weights) - 1 else 0
        return self.weights[li][int(self.biases[li]) + skip :]

    def _layer(
        self, li: int, a: np.ndarray, out: np.ndarray | None = None, x: np.ndarray | None = None
    ) -> np.ndarray:
        """Layer ``li`` on activations ``a``; ``x``: the network input, read by a skip path (last layer)."""
        w = self.weights[li]
        b = int(self.biases[li])
        if x is not None and self.skip and li == len(self.weights) - 1:
            k = self.n_skip
            z = np.matmul(a, self.path_weights(li), out=out)
            if self.skip_blocks is None:
                z += x @ w[b : b + k]
            else:
                for r0, r1, c0, c1 in self.skip_blocks:
                    z[:, c0:c1] += x[:, r0:r1] @ w[b + r0 : b + r1, c0:c1]
        else:
            z = np.matmul(a, w[b:], out=out)
        if b:
            z += w[0]
        if li < len(self.weights) - 1 and self.hidden_activation == "relu":
            return np.maximum(z, 0.0, out=z)
        return sigmoid_(z)

    def forward_all(self, x: np.ndarray, buffers: list[np.ndarray] | None = None) -> list[np.ndarray]:
        """Activations of every layer ``[x, h_1, ..., y]``; ``buffers[l]`` (optional) receives layer l+1."""
        acts = [x]
        for li in range(len(self.weights)):
            acts.append(self._layer(li, acts[-1], None if buffers is None else buffers[li][: len(x)], x))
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
                a = self._layer(li, a, hidden[li][: e - s] if li < len(hidden) else out[s:e], x[s:e])
        return out

    def backward(
        self, acts: list[np.ndarray], delta: np.ndarray, grads: list[np.ndarray], scratch: list[np.ndarray]
    ) -> None:
        """Gradients of the delta rule (eqs. 3.4-3.7, batch form) into ``grads`` (shapes of ``weights``).

        ``delta`` (N, n_out) is the output error term, e.g. ``(d - y) y (1 - y)`` (eq. 3.4);
        ``grads[l] = [sum_n delta_{l+1}; a_l^T delta_{l+1}]`` (bias row first, when the layer has one;
        a skip path's rows, ``x^T delta_out``, before the hidden ones);
        hidden deltas ``delta_l = (delta_{l+1} W_l[b:]^T) a_l (1 - a_l)`` (eq. 3.6) go through
        ``scratch[l-1]`` (shape at least (N, n_l)). ``delta`` is overwritten.
        """
        n = len(delta)
        last = len(self.weights) - 1
        for li in range(last, -1, -1):
            w, b, a = self.weights[li], int(self.biases[li]), acts[li]
            if b:
                np.sum(delta, axis=0, out=grads[li][0])
            if li == last and self.skip:
                k = self.n_skip
                if self.skip_blocks is None:
                    np.matmul(acts[0].T, delta, out=grads[li][b : b + k])
                else:  # the rows outside the blocks keep their gradient, 0
                    for r0, r1, c0, c1 in self.skip_blocks:
                        g = grads[li][b + r0 : b + r1, c0:c1]
                        g[...] = acts[0][:, r0:r1].T @ delta[:, c0:c1]
                b += k
            np.matmul(a.T, delta, out=grads[li][b:])
            if li == 0:
                break
            nxt = np.matmul(delta, w[b:].T, out=scratch[li - 1][:n])
            if self.hidden_activation == "relu":
                nxt *= a > 0.0
            else:
                nxt *= a
                nxt *= 1.0 - a
            delta = nxt

"""Population codes of joint angles and actions (thesis §3.3.1, §4.1.2, §4.2.3).

A value ``x`` (deg) in a range ``[lo, hi]`` is represented by ``n`` neurons with centres (offsets)

    mu_i = lo + i * (hi - lo) / (n - 1),   i = 0 .. n-1                       (eq. 4.4)

* :class:`GaussianCode`, eq. 3.8: ``y_i = exp(-(x - mu_i)^2 / (2 sigma^2))`` with ``sigma`` half the
  centre spacing (§4.1.2). Neighbouring neurons then sit 2 sigma apart.
* :class:`SigmoidCode`, eqs. 3.9 and 4.4: ``y_i = 1 / (1 + exp(-slope * (x - mu_i)))``, ``slope`` in
  1/deg; the thesis uses ``slope = 1`` (eq. 3.9 has no slope).

Both accept a scalar range (``encode``: ``(...,) -> (..., n)``) or one range per component, ``lo`` and
``hi`` of shape ``(d,)`` (``encode``: ``(..., d) -> (..., d, n)``); ``decode`` inverts that shape.

Decoders (``decode(y, method=...)``):

* ``"thesis"`` (eqs. 4.3, 4.5-4.6): for a sigmoidal code, the neuron ``i`` whose activation is closest to
  0.5, and ``x = ln(y_i / (1 - y_i)) / slope + mu_i``. For a Gaussian code the analogue: the most active
  neuron ``i`` and the inverse of eq. 3.8, ``x = mu_i +- sigma * sqrt(-2 ln y_i)``, on the side of the more
  active neighbour.
* ``"weighted"`` (sigmoidal codes): the neuron at the population-count estimate of x and its two
  neighbours, each inverted
  (``logit(y_i) / slope + mu_i``) and averaged with the weights ``(y_i (1 - y_i))^2`` (the information each
  neuron carries about x), in one pass (about 1.6 times the time of ``"thesis"``, against some 30 times
  for ``"lsq"``) and less sensitive to one neuron's error.
  Gaussian codes have no such closed form: there it is ``"lsq"``.
* ``"lsq"``: the least-squares fit ``argmin_x sum_i (y_i - c_i(x))^2`` over ``[lo, hi]``, using all
  neurons: damped Gauss-Newton from the better (smaller residual) of two starts, the ``"thesis"`` estimate
  and a whole-population estimate (the population count for sigmoids, the centroid for Gaussians). It is
  less sensitive to noise on individual neurons than the ``"thesis"`` decoder: with N(0, 0.05) noise on
  every neuron of a 20-neuron code over [-95, 10] deg, the mean error is 0.29 deg against 6.1 deg
  (sigmoidal) and 0.19 deg against 0.30 deg (Gaussian).

Activations are clipped to ``[EPS, 1 - EPS]`` before any logarithm, so outputs of exactly 0 or 1 never give
inf or NaN. Decoded values are projected onto ``[lo, hi]`` (the range every target was clipped to).

Round trip (measured on a grid of 200,001 values over each of the 14 joint ranges, 20 neurons): the largest
``|decode(encode(x)) - x|`` is, in float64, 2e-14 deg for sigmoidal codes with either decoder and 2e-15 deg
(``"lsq"``) or 8e-12 deg (``"thesis"``) for Gaussian ones; within 1e-7 deg of a Gaussian centre the
``"thesis"`` inverse ``sqrt(-2 ln y)`` of y close to 1 amplifies rounding to about 1e-7 deg. In float32
codes: sigmoid 2e-5 deg (both decoders), Gaussian 1.2e-5 deg (``"lsq"``) and 1.3e-3 deg (``"thesis"``,
again near the centres).

Encoded activations are at least ``exp(-70)`` (about 4e-31; :data:`ARG_MIN`), so that no subnormal float
(which slows arithmetic down about tenfold) reaches the network; the codes differ from eqs. 3.8-3.9 by
less than that.

Values outside the range are clipped to it before encoding and counted: ``code.clipped`` holds the count
of the last ``encode`` call, ``code.clipped_total`` the count since construction. NaN or inf inputs are a
:class:`CodingError`.

:class:`NetworkCodec` lays the 14 arm joints out for the network (thesis Fig. 4.4, joint-major: all
neurons of one joint together, joints in :data:`bodyschema.body.JOINT_NAMES` order):

* input (490): 14 x 20 Gaussian joint codes, then 14 x 15 Gaussian action codes over [-25, 25] deg;
* output (322): 14 x 20 sigmoidal (default) or Gaussian joint codes of the next state, then 42 touch;
  with ``taxels=True``, then the 736 taxels of :data:`bodyschema.body.TAXELS` (1058 outputs).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from bodyschema import body
from bodyschema._parallel import in_threads
from bodyschema.errors import BodyschemaError

#: Activations are clipped to [EPS, 1 - EPS] before a logarithm (decode never gives inf/NaN).
EPS = 1e-9
DECODERS = ("thesis", "lsq", "weighted")
#: Encoded activations are floored at exp(-ARG_MIN) (about 4e-31, a Gaussian neuron 6 spacings from x):
#: subnormal floats (below 1.2e-38 in float32) slow exp and matrix products down about tenfold.
ARG_MIN = 70.0
#: Neurons on each side of the one closest to 0.5 that the ``"weighted"`` decoder averages over.
WEIGHTED_REACH = 1
#: Gauss-Newton iterations of the ``"lsq"`` decoder.
LSQ_ITERATIONS = 12
#: Rows per block in :class:`NetworkCodec` (keeps temporaries small: fresh memory is slow to touch).
CHUNK = 4096
#: Threads of :meth:`NetworkCodec.decode_joints` over its blocks of ``CHUNK`` rows (numpy releases the GIL
#: in its array arithmetic; the least-squares decoder, 12 iterations of 20 exponentials per joint, costs
#: more than the network that made the outputs).
DECODE_THREADS = min(2, os.cpu_count() or 1)


class CodingError(BodyschemaError):
    """A population code got values or a configuration it cannot encode or decode."""


class _Gather:
    """Activations ``y[..., i]`` of (..., n) codes for one neuron index per value, by flat index:
    ``np.take_along_axis`` on these small trailing axes is several times slower."""

    def __init__(self, y: np.ndarray) -> None:
        self.flat = np.ascontiguousarray(y).reshape(-1)
        self.rows = np.arange(0, self.flat.size, y.shape[-1]).reshape(y.shape[:-1])

    def at(self, i: np.ndarray) -> np.ndarray:
        """``y[..., i]`` for ``i`` of shape ``y.shape[:-1]`` (integers in [0, n))."""
        return self.flat[self.rows + i]


class _PopulationCode:
    """Shared parts of the Gaussian and sigmoidal codes: centres, clipping, shape checks."""

    kind = ""

    def __init__(self, lo: float | np.ndarray, hi: float | np.ndarray, n: int) -> None:
        lo_a = np.asarray(lo, dtype=np.float64)
        hi_a = np.asarray(hi, dtype=np.float64)
        if lo_a.ndim > 1 or lo_a.shape != hi_a.shape:
            raise CodingError(
                f"{self.kind} code: lo and hi must be scalars or 1-D arrays of one shape; "
                f"got shapes {lo_a.shape} and {hi_a.shape}"
            )
        if not (np.all(np.isfinite(lo_a)) and np.all(np.isfinite(hi_a)) and np.all(hi_a > lo_a)):
            raise CodingError(f"{self.kind} code: expected finite ranges with hi > lo; got lo={lo}, hi={hi}")
        if int(n) != n or n < 2:
            raise CodingError(f"{self.kind} code: expected an integer number of neurons >= 2; got {n!r}")
        self.n = int(n)
        self.lo = lo_a
        self.hi = hi_a
        #: Centre spacing (hi - lo) / (n - 1), deg.
        self.spacing = (hi_a - lo_a) / (self.n - 1)
        #: Centres mu_i (eq. 4.4), deg, shape ``lo.shape + (n,)``.
        self.centres = lo_a[..., None] + np.arange(self.n) * self.spacing[..., None]
        self._centres32 = self.centres.astype(np.float32)
        #: Number of values clipped into the range by the last :meth:`encode`.
        self.clipped = 0
        #: Number of values clipped since construction.
        self.clipped_total = 0

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of one value: ``()`` for a scalar range, ``(d,)`` for ``d`` ranges."""
        return self.lo.shape

    def config(self) -> dict[str, Any]:
        """JSON-ready description (kind, lo, hi in deg, n)."""
        return {"kind": self.kind, "lo": self.lo.tolist(), "hi": self.hi.tolist(), "n": self.n}

    def _values(self, x: Any, count: bool = True) -> np.ndarray:
        """``x`` as float64, shape-checked, finite, clipped into ``[lo, hi]`` (counted unless ``count``
        is False: then the counters are left alone, so that threads may share the code)."""
        xa = np.asarray(x, dtype=np.float64)
        if self.shape and xa.shape[-1:] != self.shape:
            raise CodingError(
                f"{self.kind} code: expected values of shape (..., {self.shape[0]}); got shape {xa.shape}"
            )
        bad = ~np.isfinite(xa)
        if bad.any():
            raise CodingError(f"{self.kind} code: {int(bad.sum())} value(s) are NaN or infinite")
        out = np.clip(xa, self.lo, self.hi)
        if count:
            self.clipped = int(np.count_nonzero(out != xa))
            self.clipped_total += self.clipped
        return out

    def _activations(self, y: Any) -> np.ndarray:
        ya = np.asarray(y)
        if ya.shape[-1:] != (self.n,) or ya.shape[-1 - len(self.shape) : -1] != self.shape:
            want = (*self.shape, self.n)
            raise CodingError(
                f"{self.kind} code: expected activations of shape (..., {want}); got {ya.shape}"
            )
        if not np.issubdtype(ya.dtype, np.floating):
            ya = ya.astype(np.float64)
        return ya

    def encode(
        self, x: Any, dtype: Any = np.float64, out: np.ndarray | None = None, count: bool = True
    ) -> np.ndarray:
        """Encode ``x`` (deg) into activations in [0, 1], shape ``x.shape + (n,)``, of ``dtype``.

        ``out`` (float32 or float64, that shape; may be a strided view) receives the codes when given.
        ``count=False`` leaves ``clipped``/``clipped_total`` alone (for concurrent use).
        """
        xs = self._values(x, count)
        if out is not None:
            if out.shape != (*xs.shape, self.n) or out.dtype not in (np.float32, np.float64):
                raise CodingError(f"{self.kind} code: output buffer {out.shape} {out.dtype} does not fit")
            dtype = out.dtype
        f32 = np.dtype(dtype) == np.float32
        mu = self._centres32 if f32 else self.centres
        xv = xs.astype(np.float32)[..., None] if f32 else xs[..., None]
        # computed in a contiguous array (in-place arithmetic on a strided view is about twice as slow)
        y = self._encode(np.subtract(xv, mu), np.float32 if f32 else np.float64)
        if out is None:
            return y.astype(dtype, copy=False)
        np.copyto(out, y)
        return out

    def _encode(self, d: np.ndarray, dtype: Any) -> np.ndarray:
        """Turn ``d = x - mu`` (deg) into activations, in place."""
        raise NotImplementedError

    def _curve(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Activations c_i(x) and their derivatives dc_i/dx (1/deg), x (deg) of shape (..., 1) (float64)."""
        raise NotImplementedError

    def _activation(self, x: np.ndarray) -> np.ndarray:
        """Activations c_i(x) alone (eq. 3.8 or 3.9 of x in deg), as :meth:`_curve` computes them (a new
        array)."""
        raise NotImplementedError

    def _thesis(self, y: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _population_estimate(self, y: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def decode(self, y: Any, method: str = "thesis") -> np.ndarray:
        """Decode activations ``(..., [d,] n)`` into values ``(..., [d])`` in deg, float64.

        ``method="thesis"`` is the single-neuron inverse of §4.2.3; ``"lsq"`` the least-squares fit
        over all neurons (see the module docstring).
        """
        ya = self._activations(y)
        if method == "thesis":
            return np.clip(self._thesis(ya), self.lo, self.hi)
        if method == "lsq":
            return self._lsq(ya.astype(np.float64, copy=False))
        if method == "weighted":
            return np.clip(self._weighted(ya), self.lo, self.hi)
        raise CodingError(f"{self.kind} code: unknown decoder {method!r}; expected one of {DECODERS}")

    def _weighted(self, y: np.ndarray) -> np.ndarray:
        return self._lsq(y.astype(np.float64, copy=False))  # no closed form for this code: the fit

    def _residual(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        r = self._activation(x[..., None])
        np.subtract(y, r, out=r)
        return np.sum(np.square(r, out=r), axis=-1)

    def _lsq(self, y: np.ndarray) -> np.ndarray:
        """Damped Gauss-Newton on ``sum_i (y_i - c_i(x))^2`` with x kept in ``[lo, hi]``."""
        starts = [
            np.clip(self._thesis(y), self.lo, self.hi),
            np.clip(self._population_estimate(y), self.lo, self.hi),
        ]
        costs = [self._residual(y, s) for s in starts]
        x = np.where(costs[0] <= costs[1], starts[0], starts[1])
        cost = np.minimum(costs[0], costs[1])
        lam = np.full_like(x, 1e-3)
        for _ in range(LSQ_ITERATIONS):
            c, dc = self._curve(x[..., None])
            r = y - c
            g = np.sum(dc * r, axis=-1)
            h = np.sum(dc * dc, axis=-1)
            step = g / (h * (1.0 + lam) + 1e-12)
            step = np.clip(step, -self.spacing, self.spacing)
            x_new = np.clip(x + step, self.lo, self.hi)
            cost_new = self._residual(y, x_new)
            better = cost_new <= cost
            x = np.where(better, x_new, x)
            cost = np.where(better, cost_new, cost)
            lam = np.where(better, lam * 0.3, lam * 10.0)
        return x


class GaussianCode(_PopulationCode):
    """Gaussian tuning curves (eq. 3.8), ``sigma`` = half the centre spacing (§4.1.2).

    ``GaussianCode(lo, hi, n).encode(x)`` gives ``y_i = exp(-(x - mu_i)^2 / (2 sigma^2))`` with x, mu, sigma
    in deg. Example: ``GaussianCode(-1, 1, 5)`` has centres -1, -0.5, 0, 0.5, 1 and sigma 0.25.
    """

    kind = "gaussian"

    def __init__(self, lo: float | np.ndarray, hi: float | np.ndarray, n: int) -> None:
        super().__init__(lo, hi, n)
        #: Standard deviation, deg: half the spacing of neighbouring centres.
        self.sigma = self.spacing / 2.0
        self._k32 = (-0.5 / self.sigma**2).astype(np.float32)[..., None]

    def _encode(self, d: np.ndarray, dtype: Any) -> np.ndarray:
        k = self._k32 if dtype == np.float32 else (-0.5 / self.sigma**2)[..., None]
        np.multiply(d, d, out=d)
        np.multiply(d, k, out=d)
        np.maximum(d, -ARG_MIN, out=d)
        return np.exp(d, out=d)

    def _curve(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self._activation(x)
        return c, -c * (x - self.centres) / (self.sigma**2)[..., None]

    def _activation(self, x: np.ndarray) -> np.ndarray:
        d = x - self.centres
        np.multiply(d, d, out=d)
        np.negative(d, out=d)
        np.divide(d, 2.0 * (self.sigma**2)[..., None], out=d)
        return np.exp(d, out=d)

    def _thesis(self, y: np.ndarray) -> np.ndarray:
        i = np.argmax(y, axis=-1)
        gather = _Gather(y)
        yi = gather.at(i).astype(np.float64)
        # x lies on the side of the more active neighbour; at the range's ends, inwards
        left, right = gather.at(np.maximum(i - 1, 0)), gather.at(np.minimum(i + 1, self.n - 1))
        side = np.where(right >= left, 1.0, -1.0)
        side = np.where(i == 0, 1.0, np.where(i == self.n - 1, -1.0, side))
        dist = self.sigma * np.sqrt(-2.0 * np.log(np.clip(yi, EPS, 1.0)))
        dist = np.minimum(dist, self.spacing)
        mu = self.lo + i * self.spacing  # the centre mu_i, as ``centres`` computes it
        return mu + side * dist

    def _population_estimate(self, y: np.ndarray) -> np.ndarray:
        w = np.clip(y, 0.0, None)
        total = w.sum(axis=-1)
        centroid = (w * self.centres).sum(axis=-1) / np.where(total > 0, total, 1.0)
        return np.where(total > 0, centroid, (self.lo + self.hi) / 2.0)


class SigmoidCode(_PopulationCode):
    """Sigmoidal tuning curves (eqs. 3.9, 4.4): ``y_i = 1 / (1 + exp(-slope (x - mu_i)))``.

    ``x`` and ``mu_i`` in deg, ``slope`` in 1/deg (thesis: 1). Neuron 0 is the most active: y decreases
    with i for a given x.
    """

    kind = "sigmoid"

    def __init__(self, lo: float | np.ndarray, hi: float | np.ndarray, n: int, slope: float = 1.0) -> None:
        super().__init__(lo, hi, n)
        if not (np.isfinite(slope) and slope > 0):
            raise CodingError(f"sigmoid code: expected a finite slope > 0 (1/deg); got {slope!r}")
        self.slope = float(slope)

    def config(self) -> dict[str, Any]:
        return {**super().config(), "slope": self.slope}

    def _encode(self, d: np.ndarray, dtype: Any) -> np.ndarray:
        np.multiply(d, dtype(-self.slope), out=d)
        np.minimum(d, ARG_MIN, out=d)
        np.exp(d, out=d)
        d += 1.0
        return np.reciprocal(d, out=d)

    def _curve(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self._activation(x)
        return c, self.slope * c * (1.0 - c)

    def _activation(self, x: np.ndarray) -> np.ndarray:
        c = x - self.centres
        np.multiply(-self.slope, c, out=c)
        with np.errstate(over="ignore"):
            np.exp(c, out=c)
        c += 1.0
        return np.divide(1.0, c, out=c)

    def _thesis(self, y: np.ndarray) -> np.ndarray:
        t = y - y.dtype.type(0.5)
        i = np.argmin(np.abs(t, out=t), axis=-1)
        yi = np.clip(_Gather(y).at(i).astype(np.float64), EPS, 1.0 - EPS)
        mu = self.lo + i * self.spacing
        return np.log(yi / (1.0 - yi)) / self.slope + mu

    def _weighted(self, y: np.ndarray) -> np.ndarray:
        """The neurons around the population's crossing (the neuron nearest the population-count estimate
        of x, and :data:`WEIGHTED_REACH` on each side), each
        inverted (``x_i = logit(y_i) / slope + mu_i``, eq. 4.5 for every neuron) and averaged with weights
        ``w_i = (y_i (1 - y_i))^2``, the information neuron i carries about x (``(dy_i/dx)^2`` up to
        slope^2). One closed-form pass, where ``"lsq"`` iterates; saturated neurons far from x, whose
        noise would dominate their inverse, are left out."""
        # the crossing found from the whole population (its count), not from one neuron near 0.5
        k = (self._population_estimate(y) - self.lo) / self.spacing
        i0 = np.clip(np.rint(k), 0, self.n - 1).astype(np.intp)
        num = np.zeros(i0.shape)
        den = np.zeros(i0.shape)
        # one neighbour offset at a time; the sums accumulate left to right, as a numpy sum over the
        # 2 * WEIGHTED_REACH + 1 neurons does
        gather = _Gather(y)
        last = None
        for off in range(-WEIGHTED_REACH, WEIGHTED_REACH + 1):
            idx = np.clip(i0 + off, 0, self.n - 1)
            yc = np.clip(gather.at(idx).astype(np.float64), EPS, 1.0 - EPS)
            w = yc * (1.0 - yc)
            w *= w
            if last is not None:  # a neuron taken twice at the range's ends (clipped index) counts once
                w[idx == last] = 0.0
            last = idx
            mu = self.lo + idx * self.spacing  # the centre mu_idx, as ``centres`` computes it
            num += w * (np.log(yc / (1.0 - yc)) / self.slope + mu)
            den += w
        return num / np.maximum(den, 1e-300)

    def _population_estimate(self, y: np.ndarray) -> np.ndarray:
        # sum_i c_i(x) ~ (x - mu_0) / spacing + 1/2 for x inside the range (a smoothed staircase);
        # summed in float64 whatever the activations' type
        return self.lo + (np.clip(y, 0.0, 1.0).sum(axis=-1, dtype=np.float64) - 0.5) * self.spacing


def make_code(config: dict[str, Any]) -> GaussianCode | SigmoidCode:
    """Rebuild a code from :meth:`config` output; a bad description is a :class:`CodingError`."""
    try:
        kind = config["kind"]
        lo, hi, n = np.asarray(config["lo"], float), np.asarray(config["hi"], float), config["n"]
        if kind == "gaussian":
            return GaussianCode(lo, hi, n)
        if kind == "sigmoid":
            return SigmoidCode(lo, hi, n, slope=float(config.get("slope", 1.0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise CodingError(f"bad population code description {config!r}: {exc}") from exc
    raise CodingError(f"unknown population code kind {kind!r}; expected 'gaussian' or 'sigmoid'")


JOINT_TARGETS = ("sigmoid", "gaussian")


def _blocks(a: np.ndarray, d: int) -> np.ndarray:
    """View of columns ``a`` (N, d * n) as (N, d, n); never a copy (writes must reach ``a``)."""
    v = a.reshape(len(a), d, -1)
    if v.size and not np.may_share_memory(v, a):
        raise CodingError("internal: a column block cannot be viewed as (N, d, n)")
    return v


def _encode_blocks(code: _PopulationCode, x: np.ndarray, cols: np.ndarray, count: bool) -> None:
    """Encode ``x`` (N, d) deg into the columns ``cols`` (N, d * n), joint-major, :data:`CHUNK` rows at a
    time; with ``count``, ``code.clipped`` then counts the whole of ``x`` (else the counters stay)."""
    d = x.shape[1]
    n_clipped = 0
    for s in range(0, len(x), CHUNK):
        e = min(s + CHUNK, len(x))
        code.encode(x[s:e], out=_blocks(cols[s:e], d), count=count)
        n_clipped += code.clipped
    if count:
        code.clipped = n_clipped


class NetworkCodec:
    """The thesis network's input and output layout for the 14 arm joints (Fig. 4.4), joint-major.

    * ``encode_inputs(q, action)``: ``q`` (N, 14) deg, ``action`` (N, 14) deg -> (N, 490): 14 x
      ``joint_neurons`` Gaussian codes over each joint's range (body.JOINT_LO/HI), then 14 x
      ``action_neurons`` Gaussian codes over ``action_range``.
    * ``encode_targets(q_next, touch)``: -> (N, 322): 14 x ``joint_neurons`` codes of ``q_next``
      (sigmoidal, slope 1/deg, or Gaussian), then the 42 touch values in [0, 1].
    * ``decode_joints(Y)``, ``touch(Y)``: the inverse of the output layout.

    ``taxels``: the output also has one touch unit per taxel of the hands and forearms, after the
    regions (:data:`bodyschema.body.TAXELS` order; ``encode_targets(q_next, touch, taxels)``,
    ``taxel_touch(Y)``). ``n_touch`` stays the 42 regions; ``n_taxels`` is 736 (0 without).
    """

    def __init__(
        self,
        joint_neurons: int = 20,
        action_neurons: int = 15,
        action_range: tuple[float, float] = (-25.0, 25.0),
        joint_target: str = "sigmoid",
        slope: float = 1.0,
        taxels: bool = False,
    ) -> None:
        if joint_target not in JOINT_TARGETS:
            raise CodingError(f"unknown joint target {joint_target!r}; expected one of {JOINT_TARGETS}")
        a_lo, a_hi = (float(v) for v in action_range)
        self.n_joints = len(body.JOINTS)
        self.n_touch = len(body.REGIONS)
        self.n_taxels = body.N_TAXELS if taxels else 0
        self.joint_target = joint_target
        self.joint_in = GaussianCode(body.JOINT_LO, body.JOINT_HI, joint_neurons)
        self.action_in = GaussianCode(
            np.full(self.n_joints, a_lo), np.full(self.n_joints, a_hi), action_neurons
        )
        self.joint_out: GaussianCode | SigmoidCode = (
            SigmoidCode(body.JOINT_LO, body.JOINT_HI, joint_neurons, slope=slope)
            if joint_target == "sigmoid"
            else GaussianCode(body.JOINT_LO, body.JOINT_HI, joint_neurons)
        )
        self._settings = {
            "joint_neurons": int(joint_neurons),
            "action_neurons": int(action_neurons),
            "action_range": [a_lo, a_hi],
            "joint_target": joint_target,
            "slope": float(slope),
            "taxels": bool(taxels),
        }
        self.n_joint_in = self.n_joints * self.joint_in.n
        self.n_inputs = self.n_joint_in + self.n_joints * self.action_in.n
        self.n_joint_out = self.n_joints * self.joint_out.n
        self.n_outputs = self.n_joint_out + self.n_touch + self.n_taxels

    def config(self) -> dict[str, Any]:
        """Settings that rebuild this codec with :meth:`from_config`, plus the layout sizes."""
        return {**self._settings, "n_inputs": self.n_inputs, "n_outputs": self.n_outputs}

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> NetworkCodec:
        """Rebuild a codec from :meth:`config`; a bad description is a :class:`CodingError`."""
        try:
            codec = cls(
                joint_neurons=config["joint_neurons"],
                action_neurons=config["action_neurons"],
                action_range=tuple(config["action_range"]),
                joint_target=config["joint_target"],
                slope=config["slope"],
                taxels=bool(config.get("taxels", False)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CodingError(f"bad network codec description {config!r}: {exc}") from exc
        for key in ("n_inputs", "n_outputs"):
            if key in config and config[key] != getattr(codec, key):
                raise CodingError(
                    f"network codec description has {key}={config[key]}, expected {getattr(codec, key)}"
                )
        return codec

    def regions_only(self) -> NetworkCodec:
        """This codec without taxel outputs (itself where it has none): the layout of a region-level
        network with the same joint and action codes."""
        if not self.n_taxels:
            return self
        return NetworkCodec.from_config({**self._settings, "taxels": False})

    @property
    def clipped(self) -> dict[str, int]:
        """Values clipped into range by the last encode of each part (joints, actions, targets)."""
        return {
            "q": self.joint_in.clipped,
            "action": self.action_in.clipped,
            "q_next": self.joint_out.clipped,
        }

    def joint_blocks(self) -> list[tuple[int, int, int, int]]:
        """A per-joint direct path (:class:`bodyschema.model.network.Network`'s ``skip_blocks``): joint
        j's output code (``n_joint_out / 14`` columns) reads joint j's angle code and action code, and no
        other input; the touch outputs read none. Blocks ``(r0, r1, c0, c1)``: input columns ``r0:r1`` to
        output columns ``c0:c1``, two per joint."""
        nq, na, no = self.joint_in.n, self.action_in.n, self.joint_out.n
        out = []
        for j in range(self.n_joints):
            out.append((j * nq, (j + 1) * nq, j * no, (j + 1) * no))
            out.append((self.n_joint_in + j * na, self.n_joint_in + (j + 1) * na, j * no, (j + 1) * no))
        return out

    def mirror_layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The code of the mirror image of a learning pair, as columns of its own code.

        Returns ``(inputs, outputs, known)``: the mirror image (:data:`bodyschema.body.MIRROR_JOINTS`,
        :data:`~bodyschema.body.MIRROR_REGIONS`) of a pair with input code ``x`` (N, 490) and target
        ``y`` (N, 322) has input code ``x[:, inputs]`` and target ``y[:, outputs]``, exact where ``known``
        (322,) is True; it is False on the touch outputs of regions that have no mirror image, and on
        every taxel output (a taxel's image is not one taxel: the palm patches and the forearm modules are
        laid out differently on the two arms). Exact because both arms' joints share their ranges, so a
        joint's code is its image's code.
        """

        def blocks(n: int) -> np.ndarray:  # joint-major blocks of n neurons, in mirrored joint order
            return (body.MIRROR_JOINTS[:, None] * n + np.arange(n)).ravel()

        inputs = np.concatenate([blocks(self.joint_in.n), self.n_joint_in + blocks(self.action_in.n)])
        image = body.MIRROR_REGIONS
        touch = np.where(image > 0, image - 1, np.arange(self.n_touch))
        taxels = self.n_joint_out + self.n_touch + np.arange(self.n_taxels)
        outputs = np.concatenate([blocks(self.joint_out.n), self.n_joint_out + touch, taxels])
        known = np.concatenate(
            [np.ones(self.n_joint_out, dtype=bool), image > 0, np.zeros(self.n_taxels, dtype=bool)]
        )
        return inputs, outputs, known

    def _joints(self, a: Any, what: str) -> np.ndarray:
        arr = np.asarray(a, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.n_joints:
            raise CodingError(f"{what}: expected shape (N, {self.n_joints}) in deg; got {arr.shape}")
        return arr

    def encode_inputs(
        self, q: Any, action: Any, dtype: Any = np.float64, out: np.ndarray | None = None, count: bool = True
    ) -> np.ndarray:
        """Network input (N, 490): Gaussian codes of ``q`` (deg), then of ``action`` (deg).

        Rows are encoded in blocks of :data:`CHUNK` so that temporaries stay small; ``out`` (N, 490) may be
        given to write into. ``clipped`` counts the whole call (``count=False``: counters left alone, so that
        threads may share the codec).
        """
        qa, aa = self._joints(q, "q"), self._joints(action, "action")
        if len(qa) != len(aa):
            raise CodingError(f"q has {len(qa)} rows but action has {len(aa)}")
        out = self._out(out, (len(qa), self.n_inputs), dtype)
        _encode_blocks(self.joint_in, qa, out[:, : self.n_joint_in], count)
        _encode_blocks(self.action_in, aa, out[:, self.n_joint_in :], count)
        return out

    @staticmethod
    def _out(out: np.ndarray | None, shape: tuple[int, int], dtype: Any) -> np.ndarray:
        if out is None:
            return np.empty(shape, dtype=dtype)
        if out.shape != shape:
            raise CodingError(f"output buffer has shape {out.shape}; expected {shape}")
        return out

    def encode_targets(
        self, q_next: Any, touch: Any, dtype: Any = np.float64, taxels: Any = None
    ) -> np.ndarray:
        """Network target (N, 322): codes of ``q_next`` (deg), then ``touch`` (N, 42) in [0, 1]; with
        ``taxels`` (N, 736) in [0, 1] (a codec with taxel outputs), then those (N, 1058). Without
        ``taxels``, a taxel codec's target is its first 322 columns: the joints and regions."""
        qa = self._joints(q_next, "q_next")
        ta = self._unit(touch, (len(qa), self.n_touch), "touch")
        xa = None
        if taxels is not None:
            if not self.n_taxels:
                raise CodingError("taxels given, but this codec has no taxel outputs (taxels=False)")
            xa = self._unit(taxels, (len(qa), self.n_taxels), "taxels")
        n_out = self.n_outputs if xa is not None else self.n_joint_out + self.n_touch
        out = np.empty((len(qa), n_out), dtype=dtype)
        _encode_blocks(self.joint_out, qa, out[:, : self.n_joint_out], count=True)
        out[:, self.n_joint_out : self.n_joint_out + self.n_touch] = ta
        if xa is not None:
            out[:, self.n_joint_out + self.n_touch :] = xa
        return out

    @staticmethod
    def _unit(a: Any, shape: tuple[int, int], what: str) -> np.ndarray:
        """``a`` as an array of ``shape`` with values in [0, 1]; else a :class:`CodingError`."""
        arr = np.asarray(a)
        if arr.shape != shape:
            raise CodingError(f"{what}: expected shape {shape}; got {arr.shape}")
        if not np.all((arr >= 0) & (arr <= 1)):  # NaN fails too
            raise CodingError(f"{what}: expected values in [0, 1]")
        return arr

    def _outputs(self, y: Any) -> np.ndarray:
        ya = np.asarray(y)
        if ya.ndim != 2 or ya.shape[1] not in (self.n_outputs, self.n_joint_out):
            raise CodingError(
                f"expected network outputs of shape (N, {self.n_outputs}) or (N, {self.n_joint_out}); "
                f"got {ya.shape}"
            )
        return ya

    def decode_joints(self, y: Any, method: str = "thesis", threads: int | None = None) -> np.ndarray:
        """Joint angles (N, 14) in deg from network outputs (N, 322) or their joint part (N, 280), in
        blocks of :data:`CHUNK` rows on ``threads`` threads (default :data:`DECODE_THREADS`; the result
        does not depend on them)."""
        ya = self._outputs(y)
        out = np.empty((len(ya), self.n_joints))

        def block(s: int) -> None:
            e = min(s + CHUNK, len(ya))
            out[s:e] = self.joint_out.decode(
                ya[s:e, : self.n_joint_out].reshape(e - s, self.n_joints, -1), method
            )

        in_threads(block, range(0, len(ya), CHUNK), DECODE_THREADS if threads is None else threads)
        return out

    def touch(self, y: Any) -> np.ndarray:
        """The 42 touch outputs (N, 42) of network outputs (N, 322; or N, 1058 with taxels)."""
        ya = self._outputs(y)
        if ya.shape[1] != self.n_outputs:
            raise CodingError(f"expected network outputs of shape (N, {self.n_outputs}); got {ya.shape}")
        return ya[:, self.n_joint_out : self.n_joint_out + self.n_touch]

    def taxel_touch(self, y: Any) -> np.ndarray | None:
        """The 736 taxel outputs (N, 736) of network outputs (N, 1058); None for a codec without them."""
        if not self.n_taxels:
            return None
        ya = self._outputs(y)
        if ya.shape[1] != self.n_outputs:
            raise CodingError(f"expected network outputs of shape (N, {self.n_outputs}); got {ya.shape}")
        return ya[:, self.n_joint_out + self.n_touch :]

"""Everything that is scored: trained models, baselines and the simulator's oracle, as one kind of object.

A :class:`Predictor` has a ``name``, a ``kind`` (``"model"``, ``"baseline"`` or ``"oracle"``) and one
method, ``predict(q, action) -> Outputs``: from (N, 14) joint angles and actions (deg, thesis order) to the
next joint angles (deg), touch scores in [0, 1] and touch decisions at the predictor's own per-region
thresholds. :func:`bodyschema.evaluate.scoring.score` scores every predictor the same way. Baselines that
learn are fitted on the training pairs when they are made; so are their thresholds
(:func:`bodyschema.model.thresholds.choose_thresholds`, on training pairs only, as a model's are).

* :class:`ModelPredictor`: a trained :class:`bodyschema.model.ForwardModel` (its own decoder and stored
  thresholds; every decoding of :data:`bodyschema.coding.DECODERS` beside).
* :class:`NoChange`: ``q_next = q`` ("no change"; ``q + action`` would be exact, the action being
  ``q_next - q``, eq. 4.1) and no touch.
* :class:`KNearest`: k-nearest neighbours on standardised (q, action), deg.
* :class:`SklearnMLP`: scikit-learn's ``MLPRegressor`` of the thesis shape on the encoded arrays.
* :class:`Oracle`: the simulator's geometry on the true next posture (touch only; an upper bound).

:func:`make_predictors` makes one evaluation's line-up of them (the main model first); :func:`safely`
records, instead of raising, what an optional one (or its scores) cannot be made for.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from bodyschema import body
from bodyschema.coding import DECODERS
from bodyschema.evaluate.loading import Data, load_model
from bodyschema.evaluate.metrics import EvaluateError

T = TypeVar("T")

#: Neighbours of the k-NN baseline, and the pairs whose neighbours' taxels it averages at a time.
KNN_K = 10
KNN_BLOCK = 4096
#: Epoch cap of the scikit-learn MLP baseline (Adam, minibatch 200), and the most training pairs it
#: fits (a seeded draw): bounded for time.
MLP_MAX_ITER = 40
MLP_MAX_PAIRS = 60_000


@dataclass
class Outputs:
    """What a predictor says about N pairs.

    ``q_next`` (N, 14) deg or None (no joint prediction); ``touch`` (N, 42) scores in [0, 1];
    ``touched`` (N, 42) bool decisions; ``raw`` (N, n_out) the output code where the predictor works in
    code space, else None; ``decodings``: other decodings of the joints (decoder name -> (N, 14) deg);
    ``taxels`` (N, 736) per-taxel touch scores in [0, 1] (:data:`bodyschema.body.TAXELS` order) of a
    predictor that has them, else None.
    """

    q_next: np.ndarray | None
    touch: np.ndarray
    touched: np.ndarray
    raw: np.ndarray | None = None
    decodings: dict[str, np.ndarray] = field(default_factory=dict)
    taxels: np.ndarray | None = None


class Predictor:
    """Base class: ``name``, ``kind``, ``notes``, ``thresholds`` (42,), ``fit_s`` (s spent fitting), and
    :meth:`predict`. ``codec``: the output codec when the predictor's ``raw`` is a network code."""

    kind = "baseline"

    def __init__(self, name: str, notes: str = "") -> None:
        self.name = name
        self.notes = notes
        self.thresholds = np.full(body.N_REGIONS, 0.5)
        self.fit_s = 0.0
        self.codec: Any = None

    def predict(self, q: np.ndarray, action: np.ndarray) -> Outputs:  # pragma: no cover - interface
        """:class:`Outputs` for N pairs: ``q`` (N, 14) joint angles and ``action`` (N, 14) joint-angle
        changes (next - current, eq. 4.1), deg, in :data:`bodyschema.body.JOINT_NAMES` order."""
        raise NotImplementedError

    def _decide(self, touch: np.ndarray) -> np.ndarray:
        return np.asarray(touch) > self.thresholds

    def describe(self) -> dict[str, Any]:
        """What the table shows beside the scores."""
        return {"kind": self.kind, "notes": self.notes, "fit_s": round(self.fit_s, 3)}


def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(body.ARM_JOINT_KINDS)
    return x[:, :n], x[:, n:]


class ModelPredictor(Predictor):
    """A trained forward model: :meth:`bodyschema.model.ForwardModel.predict` on both arms.

    ``decodings``: whether :meth:`predict` also decodes the joints by every other decoder, by default
    (False where only the model's own decoding is scored: the experience curve's points)."""

    kind = "model"

    def __init__(self, name: str, fm: Any, path: Any = None, *, decodings: bool = True) -> None:
        from bodyschema.model import recipe_config

        rc = recipe_config(fm)
        super().__init__(name, f"recipe {rc['name']}, decoder {fm.decoder}")
        self.fm = fm
        self.path = path
        self.recipe = rc["name"]
        self.codec = fm.codec
        self.thresholds = np.asarray(fm.thresholds, dtype=np.float64)
        self.decodings = decodings

    def predict(self, q: np.ndarray, action: np.ndarray, decodings: bool | None = None) -> Outputs:
        """The model's outputs; ``decodings`` (None: the predictor's own setting): also the joints by
        every decoder (``coding.DECODERS``; the model's own is ``q_next``, not decoded again)."""
        decodings = self.decodings if decodings is None else decodings
        (lq, rq), (la, ra) = _split(q), _split(action)
        p = self.fm.predict(lq, rq, la, ra)
        raw = np.asarray(p.raw, dtype=np.float64)
        q_next = np.asarray(p.q_next, dtype=np.float64)
        by_decoder = (
            {d: q_next if d == self.fm.decoder else self.fm.codec.decode_joints(raw, d) for d in DECODERS}
            if decodings
            else {}
        )
        return Outputs(
            q_next=q_next,
            touch=np.asarray(p.touch, dtype=np.float64),
            touched=np.asarray(p.touched, dtype=bool),
            raw=raw,
            decodings=by_decoder,
            taxels=None if p.taxels is None else np.asarray(p.taxels, dtype=np.float64),
        )

    def describe(self) -> dict[str, Any]:
        th = (self.fm.config or {}).get("touch_thresholds") or {}
        return {
            **super().describe(),
            "recipe": self.recipe,
            "path": None if self.path is None else str(self.path),
            "decoder": self.fm.decoder,
            "thresholds_chosen_on": th.get("chosen_on", "none stored (0.5)"),
        }


class NoChange(Predictor):
    """``q_next = q``, no touch."""

    def __init__(self) -> None:
        super().__init__("no_change", "joints: no change (q_next = q); touch: none")

    def predict(self, q: np.ndarray, action: np.ndarray) -> Outputs:
        n = len(q)
        touch = np.zeros((n, body.N_REGIONS))
        return Outputs(q_next=np.asarray(q, dtype=np.float64).copy(), touch=touch, touched=touch > 0.5)


class KNearest(Predictor):
    """k-NN regression of (q_next, touch) on standardised (q, action); thresholds on the training pairs'
    leave-one-out touch (with their onsets where ``trajectory`` gives the pairs' trajectories, in record
    order). With ``taxels`` (the training pairs' per-taxel bits), the taxels' scores too: the share of
    the k neighbours whose taxel fires."""

    def __init__(
        self,
        q: np.ndarray,
        action: np.ndarray,
        q_next: np.ndarray,
        touch: np.ndarray,
        k: int = KNN_K,
        trajectory: np.ndarray | None = None,
        taxels: np.ndarray | None = None,
    ) -> None:
        from sklearn.neighbors import KNeighborsRegressor
        from sklearn.preprocessing import StandardScaler

        from bodyschema.model.thresholds import choose_thresholds

        super().__init__(
            "knn", f"k = {k} on standardised q and action (deg); thresholds on train, leave-one-out"
        )
        t0 = time.perf_counter()
        feats = np.hstack([q, action])
        self._scaler = StandardScaler().fit(feats)
        ftr = self._scaler.transform(feats)
        touch = np.asarray(touch, dtype=np.float64)
        self._nq = np.shape(q_next)[1]
        k = max(1, min(k, len(ftr) - 1))
        self._targets = np.hstack([q_next, touch])
        self._reg = KNeighborsRegressor(n_neighbors=k).fit(ftr, self._targets)
        # leave-one-out touch on train: the k + 1 nearest include the pair itself (distance 0)
        idx = self._reg.kneighbors(ftr, n_neighbors=min(k + 1, len(ftr)), return_distance=False)
        weights = (idx != np.arange(len(ftr))[:, None]).astype(np.float64)
        weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1.0)
        self.train_touch = np.einsum("nk,nkr->nr", weights, touch[idx])
        self.thresholds, _ = choose_thresholds(self.train_touch, touch, trajectory)
        self._taxels = None if taxels is None else np.asarray(taxels, dtype=np.uint8)
        self.fit_s = time.perf_counter() - t0

    def predict(self, q: np.ndarray, action: np.ndarray) -> Outputs:
        feats = self._scaler.transform(np.hstack([q, action]))
        if self._taxels is None:
            out, taxels = self._reg.predict(feats), None
        else:  # one neighbour search for both: the targets' and the bits' means, block by block
            out = np.empty((len(q), self._targets.shape[1]))
            taxels = np.empty((len(q), self._taxels.shape[1]))
            for s in range(0, len(q), KNN_BLOCK):
                idx = self._reg.kneighbors(feats[s : s + KNN_BLOCK], return_distance=False)
                out[s : s + KNN_BLOCK] = self._targets[idx].mean(axis=1)
                taxels[s : s + KNN_BLOCK] = self._taxels[idx].sum(axis=1, dtype=np.int64) / idx.shape[1]
        touch = np.clip(out[:, self._nq :], 0.0, 1.0)
        return Outputs(q_next=out[:, : self._nq], touch=touch, touched=self._decide(touch), taxels=taxels)


class SklearnMLP(Predictor):
    """scikit-learn ``MLPRegressor`` on the encoded training pairs (at most ``max_pairs`` of them, drawn
    with ``default_rng(seed)``); thresholds on its training outputs (with their onsets where
    ``trajectory`` gives the pairs' trajectories and no pair was left out: a subsample's records are not
    consecutive)."""

    def __init__(self, codec: Any, q: np.ndarray, action: np.ndarray, q_next: np.ndarray, touch: np.ndarray,
                 *, hidden: int = 50, max_iter: int = MLP_MAX_ITER, max_pairs: int = MLP_MAX_PAIRS,
                 seed: int = 1, trajectory: np.ndarray | None = None) -> None:  # fmt: skip
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPRegressor

        from bodyschema.model.thresholds import choose_thresholds

        t0 = time.perf_counter()
        n = len(q)
        rows = np.arange(n)
        if n > max_pairs:
            rows = np.sort(np.random.default_rng(seed).choice(n, size=max_pairs, replace=False))
        x = codec.encode_inputs(q[rows], action[rows], np.float32)
        y = codec.encode_targets(q_next[rows], touch[rows], np.float32)
        self._reg = MLPRegressor(
            hidden_layer_sizes=(hidden,),
            activation="logistic",
            solver="adam",
            max_iter=max_iter,
            random_state=seed,
            shuffle=True,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            self._reg.fit(x, y)
        super().__init__(
            "sklearn_mlp",
            f"MLPRegressor({hidden}, logistic, adam), {self._reg.n_iter_} epochs (cap {max_iter}) on "
            f"{len(rows)} training pairs; outputs clipped to [0, 1]",
        )
        self.codec = codec
        whole = trajectory is not None and len(rows) == n
        self.thresholds, _ = choose_thresholds(
            codec.touch(self._raw(x)), touch[rows], trajectory if whole else None
        )
        self.fit_s = time.perf_counter() - t0

    def _raw(self, x: np.ndarray) -> np.ndarray:
        return np.clip(self._reg.predict(x), 0.0, 1.0).astype(np.float64)

    def predict(self, q: np.ndarray, action: np.ndarray) -> Outputs:
        raw = self._raw(self.codec.encode_inputs(q, action, np.float32))
        touch = self.codec.touch(raw)
        decodings = {d: self.codec.decode_joints(raw, d) for d in DECODERS}
        return Outputs(
            q_next=decodings["thesis"], touch=touch, touched=self._decide(touch), raw=raw, decodings=decodings
        )


class Oracle(Predictor):
    """The simulator's touch on the true next posture: ``sim.touch_matrix(q + action, hands=hands)``.

    ``hands``: the hand geometry of the simulator that made the dataset (``Data.hands``); None (a real
    recording): the default, the URDF's hands. ``skin``: the skin that labelled it (``Data.skin``: the
    taxels' regions, or whole regions); None: the region skin. ``taxels``: also the taxels that fire
    (:func:`bodyschema.sim.touch_taxels`; the taxel skin only)."""

    kind = "oracle"

    def __init__(
        self, hands: str | None = None, name: str = "oracle", model: str | None = None, true_body: Any = None,
        skin: str | None = None, taxels: bool = False,
    ) -> None:  # fmt: skip
        self.hands = hands
        self.skin = skin
        self.taxels = taxels and skin == "taxel"
        self.model = model
        self.true_body = true_body
        body_text = (f", on {model}" if model else "") + (
            " with its recording's true body" if true_body else ""
        )
        super().__init__(
            name,
            f"sim.touch_matrix on the true next posture (q + action), {hands or 'default'} hands, "
            f"{skin or 'region'} skin{body_text}: touch only",
        )

    def predict(self, q: np.ndarray, action: np.ndarray) -> Outputs:
        from bodyschema import sim

        q_next = np.asarray(q, dtype=np.float64) + np.asarray(action, dtype=np.float64)
        kw: dict[str, Any] = {"hands": self.hands} if self.hands else {}
        if self.model:
            kw["model"] = self.model
        if self.true_body is not None:
            kw["true_body"] = self.true_body
        bits = None
        if self.taxels:
            regions, bits = sim.touch_taxels(q_next, **kw)
            touch = regions.astype(np.float64)
        else:
            touch = np.asarray(sim.touch_matrix(q_next, **kw, **({"skin": self.skin} if self.skin else {})))
            touch = touch.astype(np.float64)
        if touch.shape != (len(q), body.N_REGIONS):
            raise EvaluateError(
                f"the oracle returned shape {touch.shape}; expected {(len(q), body.N_REGIONS)}"
            )
        taxels = None if bits is None else bits.astype(np.float64)
        return Outputs(q_next=None, touch=touch, touched=touch > 0.5, taxels=taxels)


# ---------------------------------------------------------------------------------------------------
# one evaluation's line-up


def safely(name: str, make: Callable[[], T], unavailable: dict[str, str]) -> T | None:
    """``make()``, or None with the reason recorded under ``name`` when another stage cannot provide it
    (an optional predictor, or its scores)."""
    try:
        return make()
    except Exception as exc:  # an optional predictor (simulator, further model) is reported, not fatal
        unavailable[name] = f"{type(exc).__name__}: {exc}"
        return None


def make_predictors(
    main: tuple[str, Any, Any],
    others: Mapping[str, str | os.PathLike[str]],
    data: Data,
    *,
    baselines: bool,
    mlp_max_iter: int,
    unavailable: dict[str, str],
    oracles: Mapping[str, str | os.PathLike[str]] | None = None,
) -> list[Predictor]:
    """The main model (``(name, ForwardModel, path)``), the further models, and with ``baselines`` the
    no-change, k-NN, scikit-learn MLP and oracle predictors (fitted on ``data``'s training pairs; the MLP
    with the main model's first hidden layer size). One that cannot be made is left out, its reason in
    ``unavailable``. ``oracles``: name -> body (:func:`oracle_of`) of further oracles."""
    from bodyschema.model import recipe_config

    name, fm, path = main
    out: list[Predictor | None] = [ModelPredictor(name, fm, path)]
    for other, opath in others.items():
        out.append(
            safely(
                other,
                lambda opath=opath, other=other: ModelPredictor(other, load_model(opath), opath),
                unavailable,
            )
        )
    if baselines:
        tr = data.train
        hidden = recipe_config(fm)["hidden"]
        hidden = int(hidden if np.isscalar(hidden) else hidden[0])
        q, a, qn, t, traj = data.q[tr], data.action[tr], data.q_next[tr], data.touch[tr], data.trajectory[tr]
        out.append(NoChange())
        bits = None if data.taxels is None else data.taxels[tr]
        out.append(safely("knn", lambda: KNearest(q, a, qn, t, trajectory=traj, taxels=bits), unavailable))
        out.append(
            safely(
                "sklearn_mlp",
                lambda: SklearnMLP(
                    fm.codec.regions_only(),
                    q,
                    a,
                    qn,
                    t,
                    hidden=hidden,
                    max_iter=mlp_max_iter,
                    trajectory=traj,
                ),
                unavailable,
            )
        )
        out.append(Oracle(data.hands, skin=data.skin, taxels=data.taxels is not None))
    for oname, spec in (oracles or {}).items():
        out.append(
            safely(
                oname,
                lambda oname=oname, spec=spec: oracle_of(oname, spec, data.hands, data.skin),
                unavailable,
            )
        )
    return [p for p in out if p is not None]


def oracle_of(name: str, spec: str | os.PathLike[str], hands: str | None, skin: str | None = None) -> Oracle:
    """An oracle named ``name`` on the body ``spec``: an iCub URDF file (e.g. a calibrated one), an
    icub-models robot name, or a simulated recording's folder (the body that made it: its model and, where
    its manifest has one, its true body, :mod:`bodyschema.sim.body_error`)."""
    import json

    from bodyschema.sim.body_error import BodyError

    path = Path(spec)
    if path.is_dir():
        mf = path / "manifest.json"
        if not mf.is_file():
            raise EvaluateError(f"--oracle {name}={spec}: a folder without a simulator's manifest.json")
        doc = json.loads(mf.read_text(encoding="utf-8"))
        truth = doc.get("true_body")
        true_body = BodyError(**truth["sizes"], seed=int(truth["seed"])) if truth else None
        return Oracle(hands, name, str(doc.get("model") or "iCubGazeboV2_5"), true_body, skin)
    return Oracle(hands, name, str(spec), skin=skin)

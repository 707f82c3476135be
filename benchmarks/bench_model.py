"""Benchmark of the forward model: the ``fast`` recipe against ``thesis`` and scikit-learn, and inference.

``run(dataset_path=None) -> list[dict]``; as a script it prints the list as JSON
(``python benchmarks/bench_model.py [DATASET.parquet] [--synthetic]``).

Datasets. With a path, that Parquet dataset. Without one, a default simulated dataset (``sim.simulate``
at thesis scale, 200 trajectories, seed 0, prepared with ``every=5``) and the shared iCub_SIM recording
(prepared the same way) when present; ``--synthetic`` (or ``synthetic=True``) adds the synthetic dataset
(below) to the run.

Synthetic dataset (thesis scale: 200 trajectories, ~60 min, about 17,000 records at ~0.18 s). Each
trajectory starts at the home posture (``body.HOME_DEG``), moves the left arm and then the right arm along
minimum-jerk profiles ``q(s) = q0 + (q1 - q0)(10 s^3 - 15 s^4 + 6 s^5)``, s = t / T, T in [4, 7] s each,
to a goal posture, and holds it for 3-6 s; 0.05 deg Gaussian noise is added. Goals are drawn around 21
contact postures ``c_k`` (fixed, uniform in the middle half of each joint's range), with jitter
``c_k + 2 deg * N(0, 1)``. Touch is a smooth function of the posture alone: contact ``k`` is on when
``|| (q - c_k) / 6 deg ||_2 < 1``, and each contact touches one fingertip of one arm and one palm or forearm
region of the other (regions fixed per contact). Split: a quarter of the trajectories are "test".

Measurements (all on one dataset, in one run, BLAS limited to 1 thread for every contender):

* ``thesis``: wall time of the thesis recipe (301 epochs) and its final test MSE per output neuron.
* ``fast_vs_thesis``: wall time until the ``fast`` recipe's test MSE first reaches the thesis recipe's final
  test MSE (history ``wall_s``, which includes the per-epoch evaluations; epoch 0 is the ridge warm start,
  before any Adam step) / the thesis wall time. Target <= 0.1.
* ``fast_vs_sklearn``: the same time / the time scikit-learn's ``MLPRegressor`` (50 logistic hidden units,
  Adam, ``batch_size=128``, ``learning_rate_init=3e-3``, the same ``learning_arrays``) needs to reach that
  MSE, timing only its ``partial_fit`` epochs (at most ``SKLEARN_EPOCHS``); if it never reaches it, its
  whole fit time (marked ``sklearn_reached: false``). Target <= 1.0.
* ``predict``: records/s of ``ForwardModel.predict`` (encode + network + decode, thesis decoder) on 100,000
  records, best of 3: the fast model (float32) with the default worker threads and with one thread, and the
  thesis model (float64), and the ``schema`` model (its own ``weighted`` decoder with the default threads and
  with one, and with the ``thesis`` decoder). Target >= 200,000.
* ``schema_arithmetic_bound``: the peer that says how much of that a host allows. Records/s of the
  ``schema`` network's arithmetic alone, in numpy, in the blocks and threads ``predict`` uses: its dense
  matrix products and one ``np.exp`` over every value predict exponentiates (the 490 input codes and every
  logistic unit), and nothing else (no direct path, bias, decoding or input checks). ``predict`` can be no
  faster than this on the host that runs it; ``schema_predict_vs_bound`` is the share it reaches.
* ``schema_taxels``: the same two for the ``schema`` model with a touch output per taxel
  (``train --taxels``: 1058 outputs), on a dataset with per-taxel bits (the simulated one);
  ``schema_taxels_vs_schema`` is its throughput over the region model's.
"""

from __future__ import annotations

import json
import queue
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import body, dataset, model, sim
from bodyschema._parallel import in_threads
from bodyschema.model.forward import PREDICT_WORKERS
from bodyschema.model.network import CHUNK, blas_threads

ROOT = Path(__file__).resolve().parents[1]
REAL_RECORDING = ROOT.parent / "shared" / "icub-logs" / "icubsim-double-touch-2015"
SKLEARN_EPOCHS = 200
PREDICT_RECORDS = 100_000


def synthetic_dataset(trajectories: int = 200, seed: int = 0, dt: float = 0.18) -> pd.DataFrame:
    """A synthetic double-touch dataset by the rule in the module docstring (time in s, angles in deg)."""
    rng = np.random.default_rng(seed)
    lo, hi = body.JOINT_LO, body.JOINT_HI
    mid, half = (lo + hi) / 2, (hi - lo) / 4
    contacts = rng.uniform(mid - half, mid + half, size=(21, 14))
    # contact k: fingertip (0..4) of arm k % 2 touches a palm/forearm region (5..20) of the other arm
    tips = np.array([(k % 2) * 21 + k % 5 for k in range(21)])
    others = np.array([((k + 1) % 2) * 21 + 5 + (3 * k) % 16 for k in range(21)])
    rows: list[np.ndarray] = []
    times: list[np.ndarray] = []
    trajs: list[np.ndarray] = []
    t0 = 0.0
    for j in range(trajectories):
        k = rng.integers(21)
        goal = np.clip(contacts[k] + 2.0 * rng.standard_normal(14), lo, hi)
        t_left, t_right, t_hold = rng.uniform(4, 7), rng.uniform(4, 7), rng.uniform(3, 6)
        t = np.arange(0.0, t_left + t_right + t_hold, dt)
        q = np.tile(body.HOME_DEG, (len(t), 1)).astype(float)
        for arm, (start, dur) in enumerate(((0.0, t_left), (t_left, t_right))):
            s = np.clip((t - start) / dur, 0.0, 1.0)[:, None]
            cols = slice(7 * arm, 7 * arm + 7)
            q[:, cols] += (goal[cols] - body.HOME_DEG[cols]) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        q += 0.05 * rng.standard_normal(q.shape)
        rows.append(np.clip(q, lo, hi))
        times.append(t0 + t)
        trajs.append(np.full(len(t), j))
        t0 += t[-1] + 1.0
    q = np.concatenate(rows)
    dist = np.linalg.norm((q[:, None, :] - contacts[None]) / 6.0, axis=2)
    touch = np.zeros((len(q), 42), dtype=np.uint8)
    on = dist < 1.0
    for k in range(21):
        touch[on[:, k], tips[k]] = 1
        touch[on[:, k], others[k]] = 1
    traj = np.concatenate(trajs)
    test = set(rng.permutation(trajectories)[: max(1, round(trajectories / 4))].tolist())
    df = pd.DataFrame(q, columns=list(body.JOINT_NAMES))
    df.insert(0, "split", np.where(np.isin(traj, list(test)), "test", "train"))
    df.insert(0, "trajectory", traj)
    df.insert(0, "time", np.concatenate(times))
    for i, col in enumerate(body.REGION_COLUMNS):
        df[col] = touch[:, i]
    df.attrs["bodyschema"] = {"source": "synthetic", "trajectories": trajectories, "seed": seed, "dt": dt}
    return df


def _first_reaching(history: pd.DataFrame, target: float) -> pd.Series | None:
    """The first history row (epoch, wall_s in s, ...) whose test MSE is <= ``target``; None if none."""
    hit = history[history["test_mse"] <= target]
    return hit.iloc[0] if len(hit) else None


def _sklearn(
    X_tr: np.ndarray, Y_tr: np.ndarray, X_te: np.ndarray, Y_te: np.ndarray, target: float
) -> dict[str, Any]:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPRegressor

    reg = MLPRegressor(
        hidden_layer_sizes=(50,),
        activation="logistic",
        solver="adam",
        batch_size=128,
        learning_rate_init=3e-3,
        random_state=1,
    )
    X_tr, Y_tr = X_tr.astype(np.float32), Y_tr.astype(np.float32)
    X_te = X_te.astype(np.float32)
    spent, reached, best = 0.0, None, np.inf
    with warnings.catch_warnings(), blas_threads():
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.simplefilter("ignore", UserWarning)  # batch_size clipped to a small training set
        for epoch in range(1, SKLEARN_EPOCHS + 1):
            t = time.perf_counter()
            reg.partial_fit(X_tr, Y_tr)
            spent += time.perf_counter() - t
            test_mse = float(np.mean((reg.predict(X_te) - Y_te) ** 2))
            best = min(best, test_mse)
            if test_mse <= target:
                reached = (epoch, spent)
                break
    return {
        "sklearn_reached": reached is not None,
        "sklearn_epochs": reached[0] if reached else SKLEARN_EPOCHS,
        "sklearn_s": reached[1] if reached else spent,
        "sklearn_best_test_mse": best,
    }


def _throughput(
    fm: model.ForwardModel,
    n: int = PREDICT_RECORDS,
    repeats: int = 3,
    workers: int | None = None,
    decoder: str | None = None,
) -> float:
    """Records per second of ``fm.predict`` on ``n`` random postures and actions, best of ``repeats``
    (``decoder`` None: the model's own)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(n, len(body.JOINTS)))  # deg
    a = rng.uniform(-5, 5, size=(n, len(body.JOINTS)))  # deg
    k = len(body.ARM_JOINT_KINDS)  # joints per arm
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fm.predict(q[:, :k], q[:, k:], a[:, :k], a[:, k:], workers=workers, decoder=decoder)
        best = min(best, time.perf_counter() - t)
    return n / best


def _arithmetic_bound(fm: model.ForwardModel, n: int = PREDICT_RECORDS, repeats: int = 3) -> float:
    """Records/s of ``fm``'s matrix products and exponentials alone (``schema_arithmetic_bound`` in the
    module docstring), on :data:`PREDICT_WORKERS` threads over blocks of :data:`CHUNK` rows, best of
    ``repeats``.

    The operands are the model's own: one block of random postures and actions (as in
    :func:`_throughput`) is encoded and run through the network once, and every block then multiplies
    those activations by the negated dense weights of each layer (no bias row, no direct path) and
    exponentiates the products in place, ``exp(-z)`` as the logistic units do; the input codes'
    exponentials are those of their own arguments (``log`` of the codes).
    """
    net, codec = fm.network, fm.codec
    m = min(CHUNK, n)
    rng = np.random.default_rng(0)
    q = rng.uniform(body.JOINT_LO, body.JOINT_HI, size=(m, len(body.JOINTS)))  # deg
    a = rng.uniform(-5, 5, size=(m, len(body.JOINTS)))  # deg
    with blas_threads():
        acts = net.forward_all(codec.encode_inputs(q, a, net.dtype))
    args = np.log(acts[0])  # the exponents of the input codes
    # (input activations, negated dense weights) per layer
    layers = [(acts[li], -net.path_weights(li)) for li in range(len(net.weights))]
    blocks = [(s, min(s + CHUNK, n)) for s in range(0, n, CHUNK)]
    free: queue.SimpleQueue[list[np.ndarray]] = queue.SimpleQueue()
    for _ in range(PREDICT_WORKERS):
        free.put([np.empty((m, k), dtype=net.dtype) for k in net.sizes])

    def block(se: tuple[int, int]) -> None:
        k = se[1] - se[0]
        bufs = free.get()
        np.exp(args[:k], out=bufs[0][:k])
        for (act, w), buf in zip(layers, bufs[1:], strict=True):
            np.exp(np.matmul(act[:k], w, out=buf[:k]), out=buf[:k])
        free.put(bufs)

    best = np.inf
    with blas_threads(), np.errstate(over="ignore"):
        for _ in range(repeats):
            t = time.perf_counter()
            in_threads(block, blocks, PREDICT_WORKERS)
            best = min(best, time.perf_counter() - t)
    return n / best


def bench_dataset(df: pd.DataFrame, name: str, work: Path) -> dict[str, Any]:
    """All measurements on one dataset (see the module docstring)."""
    thesis = model.train(df, work / f"{name}-thesis", recipe="thesis", progress=False)
    fast = model.train(df, work / f"{name}-fast", recipe="fast", progress=False)
    target = thesis["test_mse"]
    fm_fast, fm_thesis = model.load(work / f"{name}-fast"), model.load(work / f"{name}-thesis")
    # the schema recipe's network (its speed does not depend on how long it trained: 2 epochs)
    model.train(df, work / f"{name}-schema", recipe="schema", epochs=2, progress=False)
    fm_schema = model.load(work / f"{name}-schema")
    thesis_s = float(fm_thesis.history["wall_s"].iloc[-1])
    first = _first_reaching(fm_fast.history, target)
    reach = None if first is None else float(first["wall_s"])
    (X_tr, Y_tr), (X_te, Y_te) = model.learning_arrays(df)
    sk = _sklearn(X_tr, Y_tr, X_te, Y_te, target)
    schema_rate, bound = _throughput(fm_schema), _arithmetic_bound(fm_schema)
    taxel_rows: dict[str, Any] = {}
    if dataset.TAXEL_COLUMN in df.columns:
        tx_dir = work / f"{name}-schema-taxels"
        model.train(df, tx_dir, recipe="schema", epochs=2, taxels=True, progress=False)
        fm_taxels = model.load(tx_dir)
        rate, taxel_bound = _throughput(fm_taxels), _arithmetic_bound(fm_taxels)
        taxel_rows = {
            "predict_records_per_s_schema_taxels": rate,
            "schema_taxels_arithmetic_bound": taxel_bound,
            "schema_taxels_predict_vs_bound": rate / taxel_bound,
            "schema_taxels_vs_schema": rate / schema_rate,
            "schema_taxels_layers": fm_taxels.network.sizes,
        }
    return {
        "dataset": name,
        "n_train": thesis["n_train"],
        "n_test": thesis["n_test"],
        "thesis_s": thesis_s,
        "thesis_test_mse": target,
        "thesis_joint_mae_deg": thesis["test_joint_mae_deg"],
        "fast_best_test_mse": float(fm_fast.history["test_mse"].min()),
        "fast_final_test_mse": fast["test_mse"],
        "fast_joint_mae_deg": fast["test_joint_mae_deg"],
        "fast_epochs": fast["epochs"],
        "fast_epoch_reaching_thesis_mse": None if first is None else int(first["epoch"]),
        "fast_s": float(fm_fast.history["wall_s"].iloc[-1]),
        "fast_s_to_thesis_mse": reach,
        "fast_vs_thesis": None if reach is None else reach / thesis_s,
        **sk,
        "fast_vs_sklearn": None if reach is None else reach / sk["sklearn_s"],
        "predict_workers": PREDICT_WORKERS,
        "predict_records_per_s_fast": _throughput(fm_fast),
        "predict_records_per_s_fast_1_thread": _throughput(fm_fast, workers=1),
        "predict_records_per_s_thesis": _throughput(fm_thesis),
        "predict_records_per_s_schema": schema_rate,
        "predict_records_per_s_schema_1_thread": _throughput(fm_schema, workers=1),
        "predict_records_per_s_schema_thesis_decoder": _throughput(fm_schema, decoder="thesis"),
        "schema_arithmetic_bound": bound,
        "schema_predict_vs_bound": schema_rate / bound,
        "schema_decoder": fm_schema.decoder,
        "schema_layers": fm_schema.network.sizes,
        **taxel_rows,
    }


def run(dataset_path: str | Path | None = None, synthetic: bool = False) -> list[dict[str, Any]]:
    """Benchmark rows, one per dataset (see the module docstring)."""
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-model-") as tmp:
        work = Path(tmp)
        sets: list[tuple[str, pd.DataFrame]] = []
        if dataset_path is not None:
            sets.append((Path(dataset_path).stem, dataset.load(dataset_path)))
        else:
            sim.simulate(work / "sim", trajectories=200, seed=0, workers=2, progress=False)
            dataset.prepare(work / "sim", work / "sim.parquet", every=5, progress=False, taxels=True)
            sets.append(("simulated-default", dataset.load(work / "sim.parquet")))
            if (REAL_RECORDING / "skin_events" / "data.log").is_file():
                dataset.prepare(REAL_RECORDING, work / "real.parquet", every=5, progress=False)
                sets.append(("icubsim-2015", dataset.load(work / "real.parquet")))
        if synthetic:
            sets.append(("synthetic", synthetic_dataset()))
        for name, df in sets:
            results.append(bench_dataset(df, name, work))
    return results


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    json.dump(run(args[0] if args else None, synthetic="--synthetic" in sys.argv), sys.stdout, indent=2)
    sys.stdout.write("\n")

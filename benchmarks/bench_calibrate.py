"""Self-calibration from self-touch against the simulated truth, over many bodies.

Method, in one run:

1. **Bodies.** :data:`BODIES` bodies at the default perturbation (``--body-error default``, body seeds
   0..B-1, offsets ±2°, lengths ±5 mm, angles ±1°) each make one recording of :data:`FIT_TRAJECTORIES`
   trajectories (trajectory seed 100 + body seed) to calibrate on, and as many at ``--body-error offsets``
   (:data:`OFFSET_TRAJECTORIES`). The held-out touch postures are one recording of the nominal body
   (:data:`CHECK_TRAJECTORIES` trajectories, seed 999) shared by every body: postures drawn like the
   touches, never used by any fit. The recordings are kept in :data:`WORK` and reused when whole.
2. **Noise**, per axis: 1 mm on each coordinate of both contact points, 0.05° on every joint.
3. **Figures** per body (:mod:`bodyschema.calibrate.score`), each the median and the worst over the
   bodies, beside its target:

   * the touch-region error on the held-out postures with 50, 100 and 1,000 random touches (``dh`` on
     both arms, with and without the prior);
   * the workspace errors with 1,000 (with and without the prior), each with its bound
     (:func:`bodyschema.calibrate.score.workspace_bound`), and on body 0 the error directions that make
     most of it (:func:`bodyschema.calibrate.score.workspace_directions`): the floor, explained;
   * informative against random selection at 50 (and informative with the prior);
   * the same fit on synthetic touches at random postures within the joint limits
     (:func:`.fit.closing_touches`, the design of the README's "probe" figures), scored on the same
     held-out postures;
   * the ``skin`` setting at 1,000 (the taxel skin's CoPs: the recordings are made with ``--skin
     taxel``) as ``calibrate --measure skin`` does it: the touches that each skin located with at least
     three taxels (:data:`bodyschema.calibrate.observe.MIN_TAXELS`), each point moved onto its link's
     collision surface (:mod:`bodyschema.calibrate.surface`) and the skin's depths fitted; beside it,
     every touch (any number of taxels), the depths held at 0, and the points left where the skin
     reports them; and the skin's points as it reports them, with no noise added to them (their own
     error is the skin's measurement noise), the encoders' noise alone, with and without the prior
     (``skin_own``);
   * the default body fitted with ``offsets`` alone;
   * the offsets body's RMS offset error (deg) with 50 and 200 touches, random and informative;
   * beside each fit, its *bound*: the error that the noise alone leaves to any fit of the same touches,
     to first order (:func:`bodyschema.calibrate.fit.error_covariance`, the touch-region's by
     :func:`bodyschema.calibrate.score.touch_region_bound`; ``_bound`` in the figures' names). A fit at
     its bound cannot do better on those touches: only other touches, or less noise, can;
   * once, the bound of the touches that an informative choice takes from :data:`DESIGN_POOL` synthetic
     touches at random postures (``design``): what other touches could reach.
4. **Time**, on one core (BLAS threads set to 1 before numpy loads), start-up excluded: a fit of
   ``dh`` on both arms (one start) of 50 and of 1,000 touches, after a first fit (which computes the
   parameter set's structural analysis once per process), best of three.

Run as a script: ``python benchmarks/bench_calibrate.py [--quick]`` (``--quick``: 3 bodies, 400
trajectories).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

QUICK = "--quick" in sys.argv
BODIES = 3 if QUICK else 10
FIT_TRAJECTORIES = 400 if QUICK else 1600
OFFSET_TRAJECTORIES = 400 if QUICK else 1600
CHECK_TRAJECTORIES = 400 if QUICK else 1100
#: Synthetic touches that :func:`_design` chooses from.
DESIGN_POOL = 1000 if QUICK else 4000
WORK = Path("runs") / "bench-calibrate"
#: The simulator's skin: ``skin`` reads the taxels' CoPs, ``ideal`` the exact points beside them.
SKIN = "taxel"
TARGETS = {
    "touch_region_50": 1.0,
    "touch_region_100": 0.7,
    "touch_region_1000": 0.2,
    "workspace_forearm_1000": 1.2,
    "skin_touch_region_1000": 1.0,
    "skin_own_touch_region_1000": 1.0,
    "skin_own_touch_region_1000_prior": 1.0,
    "offsets_50_deg": 0.15,
    "offsets_200_deg": 0.1,
    "offsets_50_informative_deg": 0.15,
    "offsets_200_informative_deg": 0.1,
    "informative_ratio_50": 0.75,
    "seconds_1000": 1.0,
    "seconds_50": 0.2,
}


def _recording(name: str, trajectories: int, seed: int, spec: str | None, body_seed: int) -> Path:
    from bodyschema import _io, sim
    from bodyschema.sim.body_error import parse_spec

    out = WORK / f"{name}-{trajectories}-{SKIN}"
    if not _io.is_complete(out, "recording"):
        true_body = parse_spec(spec, body_seed) if spec else None
        sim.simulate(
            out, trajectories=trajectories, seed=seed, workers=2, progress=False, true_body=true_body,
            skin_mode=SKIN,
        )  # fmt: skip
    return out


def _body(k: int, held: Any, tip: np.ndarray) -> dict[str, float]:
    from bodyschema.calibrate import chain, observe, score
    from bodyschema.calibrate import fit as F

    c = chain.nominal("iCubGazeboV2_5")
    rec = _recording(f"default-{k}", FIT_TRAJECTORIES, 100 + k, "default", k)
    x_true = chain.truth_vector(c, json.loads((rec / "manifest.json").read_text())["true_body"])
    rng = np.random.default_rng(k)
    ideal = observe.with_noise(observe.from_recording(rec)[0], rng, 1.0, 0.05)
    skin_raw, skin_plain, skin_all = (
        observe.from_recording(rec, "skin", surface=s, min_taxels=m)[0]
        for s, m in ((True, observe.MIN_TAXELS), (False, observe.MIN_TAXELS), (True, 0))
    )
    # the skin's points with the noise added on top, and as the skin reports them (their own
    # error alone), both with the encoders' noise
    skin, skin_plain, skin_all, skin_own = (
        observe.with_noise(t, np.random.default_rng(k), point_mm, 0.05)
        for t, point_mm in ((skin_raw, 1.0), (skin_plain, 1.0), (skin_all, 1.0), (skin_raw, 0.0))
    )
    dh, off = c.select("dh", "both"), c.select("offsets", "both")
    n_max = min(1000, len(ideal))
    order = F.select(c, ideal, n_max, "random", dh, seed=k)
    out: dict[str, float] = {"touches": float(len(ideal))}

    def tr(x: np.ndarray) -> float:
        return score.touch_region(c, x, x_true, held, tip)["rms_mm"]

    def cov_of(t: Any, f: Any, point_mm: float = 1.0) -> np.ndarray:
        return F.error_covariance(
            c, t, f.mask, prior=f.prior, point_mm=point_mm, joint_deg=0.05, basis=f.observability.V
        )

    def bound(t: Any, f: Any, point_mm: float = 1.0) -> float:
        """What the noise alone leaves to fit ``f`` of touches ``t`` (the first-order bound)."""
        return score.touch_region_bound(c, cov_of(t, f, point_mm), f.mask, held, tip)

    def workspace(t: Any, f: Any, key: str) -> None:
        """The workspace errors of fit ``f`` of touches ``t``, and their bounds, as ``key``'s figures."""
        ws, wb = score.workspace(c, f.x, x_true, tip), score.workspace_bound(c, cov_of(t, f), f.mask, tip)
        for frame in ("forearm", "hand"):
            out[key.format(frame=frame)] = ws[frame]["rms_mm"]
            out[key.format(frame=frame) + "_bound"] = wb[frame]

    out["before_touch_region"] = tr(np.zeros(c.size))
    for n in (50, 100, n_max):
        label = 1000 if n == n_max else n
        for prior in (False, True):
            used = ideal.subset(order[:n])
            f = F.fit(c, used, dh, prior=prior, restarts=1)
            out[f"touch_region_{label}{'_prior' if prior else ''}"] = tr(f.x)
            out[f"touch_region_{label}{'_prior' if prior else ''}_bound"] = bound(used, f)
            if n == n_max:
                workspace(used, f, "workspace_{frame}_1000" + ("_prior" if prior else ""))
                out["observable"] = float(f.observability.rank)
    ws0 = score.workspace(c, np.zeros(c.size), x_true, tip)
    out["before_workspace_forearm"] = ws0["forearm"]["rms_mm"]
    out["before_workspace_hand"] = ws0["hand"]["rms_mm"]
    inf = ideal.subset(F.select(c, ideal, 50, "informative", dh, seed=k))
    for prior in (False, True):
        f = F.fit(c, inf, dh, prior=prior, restarts=1)
        out[f"touch_region_50_informative{'_prior' if prior else ''}"] = tr(f.x)
        out[f"touch_region_50_informative{'_prior' if prior else ''}_bound"] = bound(inf, f)
    out["informative_ratio_50"] = out["touch_region_50_informative"] / out["touch_region_50"]
    # the same fit on touches of another design: random postures within the joint limits, each closing
    # the chains exactly (fit.closing_touches), with the same noise, scored on the same held-out postures
    synthetic = observe.with_noise(F.closing_touches(c, x_true, 1000, seed=10 + k), rng, 1.0, 0.05)
    for n in (50, 100, 1000):
        used = synthetic.subset(np.arange(n))
        f = F.fit(c, used, dh, restarts=1)
        out[f"synthetic_touch_region_{n}"] = tr(f.x)
        out[f"synthetic_touch_region_{n}_bound"] = bound(used, f)
    workspace(used, f, "synthetic_workspace_{frame}_1000")
    dh_depth = c.select("dh", "both", depth=True)

    def first(t: Any) -> Any:
        return t.subset(np.arange(min(1000, len(t))))

    out["skin_touches"] = float(len(first(skin)))
    f = F.fit(c, first(skin), dh_depth, restarts=1)
    out["skin_touch_region_1000"] = tr(f.x)
    out["skin_touch_region_1000_bound"] = bound(first(skin), f)  # the noise's part; the rest is the skin's
    for prior in (False, True):
        key = f"skin_own_touch_region_1000{'_prior' if prior else ''}"
        f = F.fit(c, first(skin_own), dh_depth, prior=prior, restarts=1)
        out[key] = tr(f.x)
        # as calibrate reports it where no point noise is declared: 1 mm per axis assumed
        out[f"{key}_bound"] = bound(first(skin_own), f, point_mm=0.0)
    out["skin_touch_region_1000_no_depth"] = tr(F.fit(c, first(skin), dh, restarts=1).x)
    out["skin_touch_region_1000_no_surface"] = tr(F.fit(c, first(skin_plain), dh_depth, restarts=1).x)
    out["skin_touch_region_1000_any_taxels"] = tr(F.fit(c, first(skin_all), dh_depth, restarts=1).x)
    f_off = F.fit(c, ideal.subset(order[:n_max]), off, restarts=1)
    out["offsets_only_on_full_body_touch_region"] = tr(f_off.x)

    rec_o = _recording(f"offsets-{k}", OFFSET_TRAJECTORIES, 200 + k, "offsets", k)
    x_o = chain.truth_vector(c, json.loads((rec_o / "manifest.json").read_text())["true_body"])
    t_o = observe.with_noise(observe.from_recording(rec_o)[0], np.random.default_rng(k), 1.0, 0.05)
    out["before_offsets_deg"] = float(np.rad2deg(np.sqrt((x_o[off] ** 2).mean()) * 1e-3))
    for n in (50, 200):
        for how in ("random", "informative"):
            used = t_o.subset(np.arange(n) if how == "random" else F.select(c, t_o, n, how, off, seed=k))
            f = F.fit(c, used, off, restarts=1)
            key = f"offsets_{n}{'' if how == 'random' else '_informative'}"
            out[f"{key}_deg"] = F.group_error(c, f.x, f.mask, x_o)["offsets"]
            out[f"{key}_bound_deg"] = F.group_bound(c, cov_of(used, f), off)["offsets"]
    return out


def _design(held: Any, tip: np.ndarray) -> dict[str, float]:
    """The bound of touches chosen from :data:`DESIGN_POOL` synthetic touches at random postures within
    the joint limits (:func:`.fit.closing_touches`, nominal body), informatively: what a better
    behaviour than the double-touch one could reach under the same noise, before any fit."""
    from bodyschema.calibrate import chain, score
    from bodyschema.calibrate import fit as F

    c = chain.nominal("iCubGazeboV2_5")
    pool = F.closing_touches(c, np.zeros(c.size), DESIGN_POOL, seed=77)
    out = {}
    for params, counts in (("dh", (50, 100, 1000)), ("offsets", (50, 200))):
        mask = c.select(params, "both")
        order = F.select(c, pool, max(counts), "informative", mask)
        for n in counts:
            cov = F.error_covariance(c, pool.subset(order[:n]), mask, point_mm=1.0, joint_deg=0.05)
            if params == "dh":
                out[f"design_touch_region_{n}_bound"] = score.touch_region_bound(c, cov, mask, held, tip)
                for frame, v in score.workspace_bound(c, cov, mask, tip).items():
                    out[f"design_workspace_{frame}_{n}_bound"] = v
            else:
                out[f"design_offsets_{n}_bound_deg"] = F.group_bound(c, cov, mask)["offsets"]
    return out


def _directions(held: Any, tip: np.ndarray) -> dict[str, list[dict]]:
    """Body 0's 1,000 random touches (as :func:`_body` draws them): the error directions that make most
    of their workspace bound in each frame (:func:`bodyschema.calibrate.score.workspace_directions`)."""
    from bodyschema.calibrate import chain, observe, score
    from bodyschema.calibrate import fit as F

    c = chain.nominal("iCubGazeboV2_5")
    t = observe.from_recording(_recording("default-0", FIT_TRAJECTORIES, 100, "default", 0))[0]
    dh = c.select("dh", "both")
    used = t.subset(F.select(c, t, min(1000, len(t)), "random", dh, seed=0))
    cov = F.error_covariance(c, used, dh, point_mm=1.0, joint_deg=0.05)
    return {frame: score.workspace_directions(c, cov, dh, held, tip, frame) for frame in ("forearm", "hand")}


def _timing(held: Any) -> dict[str, float]:
    from bodyschema.calibrate import chain, observe
    from bodyschema.calibrate import fit as F

    c = chain.nominal("iCubGazeboV2_5")
    rec = _recording("default-0", FIT_TRAJECTORIES, 100, "default", 0)
    t = observe.with_noise(observe.from_recording(rec)[0], np.random.default_rng(0), 1.0, 0.05)
    dh = c.select("dh", "both")
    F.fit(c, t.subset(np.arange(50)), dh, restarts=1)  # the structural analysis, once per process
    out = {}
    for n in (50, min(1000, len(t))):
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            F.fit(c, t.subset(np.arange(n)), dh, restarts=1)
            best = min(best, time.perf_counter() - t0)
        out[f"seconds_{1000 if n > 50 else 50}"] = best
    return out


def run() -> list[dict]:
    from bodyschema.calibrate import observe, score

    WORK.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    held = observe.from_recording(_recording("check-nominal", CHECK_TRAJECTORIES, 999, None, 0))[0]
    tip = score.fingertip(held)
    per_body = [_body(k, held, tip) for k in range(BODIES)]
    design = _design(held, tip)
    directions = _directions(held, tip)
    timing = _timing(held)
    results = []
    keys = sorted({k for b in per_body for k in b})
    summary = {}
    for key in keys:
        vals = np.array([b[key] for b in per_body if key in b])
        summary[key] = {"median": float(np.median(vals)), "worst": float(vals.max())}
    for key, target in TARGETS.items():
        got = timing.get(key) if key.startswith("seconds") else summary.get(key, {}).get("median")
        results.append({
            "name": f"calibrate {key}", "value": got, "target": target,
            "worst": None if key.startswith("seconds") else summary.get(key, {}).get("worst"),
            "met": bool(got is not None and got <= target),
        })  # fmt: skip
    results.append({
        "name": "calibrate figures (median and worst over bodies)", "bodies": BODIES,
        "held_out_postures": len(held), "figures": summary, "design": design,
        "workspace_directions": directions, "timing": timing,
        "wall_s": time.perf_counter() - t0,
    })  # fmt: skip
    return results


if __name__ == "__main__":
    print(json.dumps(run(), default=str))

"""One evaluation's figures and renders: which results each figure of :data:`FIGURES` shows, and which
test postures the simulator renders.

The drawing itself is :mod:`bodyschema.evaluate.figures` (matplotlib, imported only when figures are
drawn); this module picks what goes into each figure from the main model's test outputs, its details
(:func:`bodyschema.evaluate.scoring.main_details`), the variants' histories and the experience curve.
A figure or render that cannot be made is recorded as unavailable with its reason, never raised.

Choices where the thesis is silent: Fig. 4.6 shows the test pair whose next left shoulder pitch is
closest to the thesis's example (:data:`FIG46_EXAMPLE_DEG`); Figs. 5.1 and 5.2 a touching test pair in the
middle of its touch (and the untrained network of the model's recipe and seed on it); Fig. 5.5 a touching
test posture (preferring left fingers on the right forearm, the thesis's example) with action = 0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import body
from bodyschema.errors import BodyschemaError
from bodyschema.evaluate import metrics as mt
from bodyschema.evaluate import predictors as pr
from bodyschema.evaluate.loading import Data, model_history
from bodyschema.evaluate.metrics import EvaluateError
from bodyschema.model import recipe_config

#: Touching test postures rendered by the simulator.
N_RENDERS = 3
#: Trajectories shown in Fig. 5.4 (the thesis shows 7).
FIG54_TRAJECTORIES = 7
#: Models drawn at their regions' centres in the localization figure: the best, by median error.
FIG_REGION_LINES = 2
#: Thesis Fig. 4.6's example target of the first DoF, deg.
FIG46_EXAMPLE_DEG = -60.9
#: Touch columns (0-based) of the left fingertips and of the right forearm: Fig. 5.5's preferred posture.
_LEFT_FINGERTIPS = [r.number - 1 for r in body.REGIONS if r.arm == "left" and r.kind == "fingertip"]
_RIGHT_FOREARM = [r.number - 1 for r in body.REGIONS if r.arm == "right" and r.kind == "forearm"]

#: Every figure of the report: key -> (file name, caption).
FIGURES: dict[str, tuple[str, str]] = {
    "experience": (
        "experience_curve.png",
        "Experience curve: test metrics against hours of training experience (same test trajectories)",
    ),
    "fig4_3": (
        "fig4_3_mse_joint_targets.png",
        "Fig. 4.3: training and testing MSE, Gaussian vs sigmoidal joint targets",
    ),
    "fig4_5": (
        "fig4_5_mse_bias_variants.png",
        "Fig. 4.5: MSE of the bias variants (both layers, none) vs input-only",
    ),
    "fig4_6": (
        "fig4_6_first_dof_population.png",
        "Fig. 4.6: first DoF's 20 output neurons vs encoded target",
    ),
    "fig5_1": (
        "fig5_1_last_dof_before_after.png",
        "Fig. 5.1: last DoF's outputs vs target before and after training",
    ),
    "fig5_2": (
        "fig5_2_touch_before_after.png",
        "Fig. 5.2: 42 touch outputs vs targets before and after training",
    ),
    "fig5_3": (
        "fig5_3_mean_touch_per_region.png",
        "Fig. 5.3: mean touch activation per region, dataset vs predicted",
    ),
    "fig5_4": (
        "fig5_4_touch_over_time.png",
        "Fig. 5.4: mean touch activation over time, actual vs predicted",
    ),
    "fig5_5": (
        "fig5_5_zero_action_touch.png",
        "Fig. 5.5: touch predicted with zero action in a touching posture",
    ),
    "skin_map": ("skin_map.png", "Skin map: touch rate per region, actual vs predicted (test records)"),
    "taxels": (
        "skin_taxels.png",
        "The skin's taxels: measured (icub-main's published positions), derived (the v2 forearm's missing "
        "ones, from the module template) and modelled (the fingertips, and Table B.1's forearm modules 21 "
        "and 26); red: Table B.1's region numbers",
    ),
    "localization": (
        "localization.png",
        "Where a touch is predicted: the distance (mm) from each test touch's actual centre (its firing "
        "taxels' mean, in the link's frame) to the predicted one, from the taxel outputs (solid) and from "
        "the region outputs at the regions' centres (dashed)",
    ),
}


class _Drawn:
    """The figures drawn into ``out``: :meth:`draw` runs one drawing; ``files`` maps each key of
    :data:`FIGURES` tried to its file name, or None (the reason in ``unavailable``)."""

    def __init__(self, out: Path, unavailable: dict[str, str]) -> None:
        self.out = out
        self.unavailable = unavailable
        self.files: dict[str, str | None] = {}

    def draw(self, key: str, fn: Callable[[Path], Any]) -> None:
        """``fn(path)`` draws figure ``key`` into ``path`` (``out`` / its file name)."""
        try:
            fn(self.out / FIGURES[key][0])
            self.files[key] = FIGURES[key][0]
        except Exception as exc:  # a figure that cannot be drawn is reported, not fatal
            self.files[key] = None
            self.unavailable[key] = f"{type(exc).__name__}: {exc}"


def draw_figures(
    out: Path,
    fm: Any,
    data: Data,
    outputs: pr.Outputs,
    details: Mapping[str, Any],
    histories: Mapping[str, pd.DataFrame | None],
    unavailable: dict[str, str],
    curve_rows: Sequence[Mapping[str, Any]],
    entries: Mapping[str, Mapping[str, Any]],
    scored: Sequence[Any] = (),
) -> dict[str, str | None]:
    """Draw every figure of :data:`FIGURES` into ``out`` from the main model's test ``outputs`` and
    ``details`` (:func:`bodyschema.evaluate.scoring.main_details`), the variants' ``histories``, the
    experience curve's ``curve_rows`` and the table's ``entries``; the example test pair of Figs. 5.1/5.2
    is a touching one in the middle of its touch. A figure that fails is None, its reason kept in
    ``unavailable``."""
    from bodyschema.evaluate import figures as fg  # matplotlib: imported only when figures are drawn

    te = data.test
    codec = fm.codec
    drawn = _Drawn(out, unavailable)
    raw = np.asarray(outputs.raw, dtype=np.float64)
    y_test = codec.encode_targets(data.q_next[te], data.touch[te])
    candidates = touch_run_middles(data.touch[te].max(axis=1) > 0.5, data.trajectory[te])
    ex = candidates[len(candidates) // 2] if candidates else 0  # index into te
    before, why = _untrained_outputs(
        fm, codec.encode_inputs(data.q[te][ex : ex + 1], data.action[te][ex : ex + 1])
    )
    if before is None:
        unavailable["untrained_network"] = why or "unavailable"
    if curve_rows:
        refs = {n: entries[n] for n in ("no_change", "knn", "oracle") if entries.get(n, {}).get("available")}
        drawn.draw("experience", lambda p: fg.fig_experience_curve(curve_rows, refs, p))
    _learning_curves(fg, drawn, fm, histories)
    _fig4_6(fg, drawn, fm, data, outputs, raw, y_test)
    _before_after(fg, drawn, codec, raw[ex], y_test[ex], ex, None if before is None else before[0])
    _touch_figures(fg, drawn, data, outputs, details)
    drawn.draw("taxels", lambda p: fg.fig_taxels(taxel_panels(), p, title="The skin taxel by taxel"))
    if data.taxels is not None:
        drawn.draw("localization", lambda p: _fig_localization(fg, p, data, scored))
    return drawn.files


def _fig_localization(fg: Any, path: Path, data: Data, scored: Sequence[Any]) -> None:
    """The localization figure: the test touches' errors (:func:`bodyschema.evaluate.taxels.touch_errors`)
    of every scored predictor with taxel outputs, and of the :data:`FIG_REGION_LINES` models that
    localize best from their region outputs."""
    from bodyschema.evaluate import taxels as tx

    te = data.test
    geometry = data.taxel_geometry
    if data.taxels is None or data.taxels_now is None:
        raise EvaluateError("the dataset has no per-taxel bits (prepare --taxels)")
    truth, now = data.taxels[te], data.taxels_now[te]
    lines, by_regions = [], []
    for s in scored:
        out, name = s.outputs, s.predictor.name
        if out.taxels is not None:
            t = tx.touch_errors(geometry, truth, now, taxel_scores=out.taxels)
            lines.append((f"{name}, taxels", t["error_mm"], t["part"], "-"))
        if s.predictor.kind == "model":
            t = tx.touch_errors(geometry, truth, now, region_scores=out.touch)
            by_regions.append((f"{name}, region centres", t["error_mm"], t["part"], "--"))
    # of the models at their regions' centres, the FIG_REGION_LINES best (median error) only
    by_regions.sort(key=lambda line: np.percentile(line[1], 50) if len(line[1]) else np.inf)
    lines += by_regions[:FIG_REGION_LINES]
    if not lines:
        raise EvaluateError("no predictor to localize touches with")
    hands = [k for k, (n, _p) in enumerate(tx.PARTS) if n.endswith("hand")]
    forearms = [k for k, (n, _p) in enumerate(tx.PARTS) if n.endswith("forearm")]
    fg.fig_localization(
        lines,
        [("touches on the hands (fingertips, palm)", hands), ("touches on the forearms", forearms)],
        path,
        title=f"Localization of the {len(lines[0][1])} test touches",
    )


def taxel_panels() -> list[tuple[str, np.ndarray, tuple[str, ...], np.ndarray, str, str]]:
    """:func:`.figures.fig_taxels`' panels: each forearm unrolled (mm along the forearm's x axis, deg
    round it about the taxels' mean y, z) and each hand in its DH frame (mm; the fingertips of the open
    hand, :data:`bodyschema.sim.hand.DEFAULT_HAND_DEG`)."""
    from bodyschema.sim import hand, model, taxels

    sm = model.get_model()
    panels = []
    for arm in model.ARMS:
        fa = taxels.forearm_taxels(arm)
        yz = fa.pos[:, 1:] - fa.pos[:, 1:].mean(axis=0)
        unrolled = np.column_stack([fa.pos[:, 0] * 1e3, np.degrees(np.arctan2(yz[:, 1], yz[:, 0]))])
        panels.append(
            (f"{arm} forearm", unrolled, fa.source, fa.regions, "along the forearm (mm)", "round it (deg)")
        )
    for arm in model.ARMS:
        hs = taxels.hand_taxels(arm, tuple(hand.DEFAULT_HAND_DEG))
        pos0, rot = sm.dh_frame[arm]
        local = (hs.pos - pos0) @ rot * 1e3
        panels.append((f"{arm} hand (DH frame)", local[:, :2], hs.source, hs.regions, "x (mm)", "y (mm)"))
    return panels


def _learning_curves(fg: Any, drawn: _Drawn, fm: Any, histories: Mapping[str, pd.DataFrame | None]) -> None:
    """Figs. 4.3 (Gaussian vs sigmoidal joint targets) and 4.5 (the bias variants): MSE per output neuron
    (eq. 4.2) over epochs, of the main model and the variants' ``histories``, each in its panel."""
    main_hist = model_history(fm)
    rc = recipe_config(fm)
    main_target, main_bias = rc["joint_target"], rc["bias"]
    missing = "variants not trained"
    sig = main_hist if main_target == "sigmoid" else None
    gau = histories.get("gaussian") if main_target == "sigmoid" else main_hist
    drawn.draw(
        "fig4_3",
        lambda p: fg.fig_learning_curves(
            [
                ("(a) Gaussian joint targets", gau, missing),
                ("(b) sigmoidal joint targets", sig, "no history"),
            ],
            p,
            title=f"MSE per output neuron over epochs ({rc['name']} recipe)",
        ),
    )
    drawn.draw(
        "fig4_5",
        lambda p: fg.fig_learning_curves(
            [
                ("(a) bias in input and hidden layer", histories.get("bias_both"), missing),
                ("(b) no bias", histories.get("bias_none"), missing),
                (f"(c) bias: {main_bias} (this model)", main_hist, "no history"),
            ],
            p,
            title="Bias variants: MSE per output neuron over epochs",
        ),
    )


def _fig4_6(
    fg: Any,
    drawn: _Drawn,
    fm: Any,
    data: Data,
    outputs: pr.Outputs,
    raw: np.ndarray,
    y_test: np.ndarray,
) -> None:
    """Fig. 4.6: the first DoF's output neurons against its encoded target (``raw``, ``y_test``: (N, n_out)
    test codes), at the test pair whose next angle is nearest :data:`FIG46_EXAMPLE_DEG`."""
    te = data.test
    codec = fm.codec
    nj = codec.joint_out.n
    j0 = 0
    r46 = int(np.argmin(np.abs(data.q_next[te][:, j0] - FIG46_EXAMPLE_DEG)))
    main_target = recipe_config(fm)["joint_target"]
    drawn.draw(
        "fig4_6",
        lambda p: fg.fig_joint_population(
            raw[r46, j0 * nj : (j0 + 1) * nj],
            y_test[r46, j0 * nj : (j0 + 1) * nj],
            codec.joint_out.centres[j0],
            p,
            joint=body.JOINT_NAMES[j0],
            true_deg=float(data.q_next[te][r46, j0]),
            decoded_deg={d: float(q[r46, j0]) for d, q in outputs.decodings.items()},
            title=f"first DoF ({body.JOINT_NAMES[j0]}), test pair {r46}: "
            f"outputs vs {main_target}-encoded target",
        ),
    )


def _before_after(
    fg: Any,
    drawn: _Drawn,
    codec: Any,
    after: np.ndarray,
    target: np.ndarray,
    ex: int,
    before: np.ndarray | None,
) -> None:
    """Figs. 5.1 (the last DoF's neurons) and 5.2 (the 42 touch outputs) at test pair ``ex``: the
    untrained network's outputs ``before`` (None: not available), the trained model's ``after`` and the
    encoded ``target`` (each (n_out,))."""
    missing = drawn.unavailable.get("untrained_network", "untrained network not available")
    nj = codec.joint_out.n
    jl = len(body.JOINTS) - 1
    sl = slice(jl * nj, (jl + 1) * nj)
    drawn.draw(
        "fig5_1",
        lambda p: fg.fig_before_after_population(
            None if before is None else before[sl],
            after[sl],
            target[sl],
            list(range(jl * nj + 1, (jl + 1) * nj + 1)),
            p,
            joint=f"last DoF ({body.JOINT_NAMES[jl]}), test pair {ex}",
            missing_before=missing,
        ),
    )
    regions = slice(codec.n_joint_out, codec.n_joint_out + body.N_REGIONS)  # not a model's taxels
    drawn.draw(
        "fig5_2",
        lambda p: fg.fig_touch_outputs(
            [
                ("(a) before training (untrained network)", None if before is None else before[regions]),
                ("(b) after training", after[regions]),
            ],
            target[regions],
            p,
            title=f"Touch outputs vs targets, test pair {ex}",
            missing=missing,
        ),
    )


def _touch_figures(
    fg: Any, drawn: _Drawn, data: Data, outputs: pr.Outputs, details: Mapping[str, Any]
) -> None:
    """Figs. 5.3 (mean touch per region over all pairs, train + test, as the thesis did), 5.4 (touch over
    time in several test trajectories), 5.5 (touch with zero action) and the skin map."""
    tr, te = data.train, data.test
    allidx = np.r_[tr, te]
    pred_all = np.vstack([details["train_touch"], outputs.touch])
    drawn.draw(
        "fig5_3",
        lambda p: fg.fig_mean_touch(
            data.touch[allidx].mean(axis=0),
            pred_all.mean(axis=0),
            p,
            title=f"Mean touch activation per region over all {allidx.size} pairs (train + test)",
        ),
    )
    chosen = _fig5_4_trajectories(data)
    drawn.draw("fig5_4", lambda p: _fig5_4(fg, p, data, outputs, chosen))
    drawn.draw("fig5_5", lambda p: _fig5_5(fg, p, data, details["zero_idx"], details["zero_touch"]))
    drawn.draw(
        "skin_map",
        lambda p: fg.fig_skin_map(
            data.touch[te].mean(axis=0),
            outputs.touch.mean(axis=0),
            p,
            title="Touch rate per region on the test pairs: "
            "actual (fraction touching) vs predicted (mean probability)",
        ),
    )


def _fig5_4_trajectories(data: Data) -> list[Any]:
    """The first :data:`FIG54_TRAJECTORIES` test trajectories that touch (any, without one), in recorded
    order."""
    traj_te = data.trajectory[data.test]
    order = list(dict.fromkeys(traj_te.tolist()))
    touching_trajs = [t for t in order if data.touch[data.test][traj_te == t].max() > 0.5]
    chosen = (touching_trajs or order)[:FIG54_TRAJECTORIES]
    return [t for t in order if t in set(chosen)]


def _fig5_4(fg: Any, path: Path, data: Data, outputs: pr.Outputs, chosen: Sequence[Any]) -> None:
    """Fig. 5.4: mean touch over the 42 regions, actual and predicted, against time (s) in the ``chosen``
    test trajectories, concatenated (each from 0 s after the last, one record step apart)."""
    te = data.test
    traj_te = data.trajectory[te]
    xs, a, p, bounds = [], [], [], []
    offset = 0.0
    for t in chosen:
        m = traj_te == t
        tt = data.time[te][m]
        xs.append(tt - tt[0] + offset)
        a.append(data.touch[te][m].mean(axis=1))
        p.append(outputs.touch[m].mean(axis=1))
        offset = xs[-1][-1] + (tt[1] - tt[0] if len(tt) > 1 else 0.1)
        bounds.append(offset)
    fg.fig_touch_over_time(
        np.concatenate(xs),
        np.concatenate(a),
        np.concatenate(p),
        bounds[:-1],
        path,
        title=f"{len(chosen)} test trajectories ({', '.join(map(str, chosen))}), concatenated "
        "(dotted: trajectory boundaries)",
    )


def _fig5_5(fg: Any, path: Path, data: Data, zi: np.ndarray, zt: np.ndarray) -> None:
    """Fig. 5.5: touch predicted with action = 0 (``zt``, (M, 42)) at one of the touching test postures
    ``zi`` (pair indices), preferring left fingertips on the right forearm, against its own touch."""
    if len(zi) == 0:
        raise EvaluateError("no touching test posture")
    actual = data.touch_now[zi]
    both = actual[:, _LEFT_FINGERTIPS].max(axis=1) * actual[:, _RIGHT_FOREARM].max(axis=1)
    pref = np.flatnonzero(both > 0.5)
    cand = pref if pref.size else np.arange(len(zi))
    k = int(cand[len(cand) // 2])
    fg.fig_touch_outputs(
        [("touch predicted from the posture with action = 0", zt[k])],
        actual[k],
        path,
        title=f"Zero action in a touching posture (pair {int(zi[k])})",
    )


def render_postures(out: Path, data: Data, unavailable: dict[str, str]) -> list[dict[str, Any]]:
    """Render up to :data:`N_RENDERS` touching test postures (different trajectories) with ``sim.render``,
    each with every hand geometry (``sim.HANDS``; the dataset's own first): ``render_{i}_{hands}.png``,
    480 x 360 px. Returns what each shows (its pair, trajectory, touching regions, posture in deg)."""
    te = data.test
    picks = _render_picks(data)
    if not picks:
        unavailable["renders"] = "no touching test posture to render"
        return []
    try:
        from bodyschema import sim
    except Exception as exc:
        unavailable["renders"] = f"simulator unavailable: {type(exc).__name__}: {exc}"
        return []
    own = data.hands if data.hands in sim.HANDS else sim.DEFAULT_HANDS
    hand_models = [own, *(h for h in sim.HANDS if h != own)]
    done = []
    for i, m in enumerate(picks):
        q = data.q[te][m]
        regions = [body.REGION_NAMES[j] for j in np.flatnonzero(data.touch_now[te][m] > 0.5)]
        for hands in hand_models:
            path = out / f"render_{i + 1}_{hands}.png"
            try:
                sim.render(q[:7], q[7:], path, width=480, height=360, hands=hands)
            except Exception as exc:  # no renderer: recorded, not raised
                unavailable["renders"] = f"sim.render failed: {type(exc).__name__}: {exc}"
                return done
            done.append(
                {
                    "file": path.name,
                    "pair": int(te[m]),
                    "trajectory": str(data.trajectory[te][m]),
                    "hands": hands,
                    "dataset_hands": hands == own,
                    "touching_regions": regions,
                    "q_deg": [round(float(v), 2) for v in q],
                }
            )
    return done


def _render_picks(data: Data) -> list[int]:
    """Up to :data:`N_RENDERS` test pairs (indices into the test pairs) to render: the middle of a run of
    touching records, one a trajectory, in recorded order."""
    te = data.test
    touching = data.touch_now[te].max(axis=1) > 0.5
    seen: set[Any] = set()
    picks = []
    for m in touch_run_middles(touching, data.trajectory[te]):
        t = data.trajectory[te][m]
        if t not in seen:
            seen.add(t)
            picks.append(m)
    return picks[:N_RENDERS]


def touch_run_middles(touching: np.ndarray, trajectory: np.ndarray) -> list[int]:
    """Index of the middle record of each run of touching records (runs do not cross trajectories)."""
    return [
        lo + (start + stop - 1) // 2
        for lo, hi in mt.trajectory_blocks(trajectory)
        for start, stop in mt.runs(touching[lo:hi])
    ]


def untrained_network(fm: Any) -> Any:
    """The network of ``fm``'s recipe and seed before any training update (thesis Fig. 5.1a):
    :func:`bodyschema.model.untrained`."""
    from bodyschema import model

    return model.untrained(fm)


def _untrained_outputs(fm: Any, x: np.ndarray) -> tuple[np.ndarray | None, str | None]:
    """Raw outputs of :func:`untrained_network` on encoded inputs ``x``, or (None, the reason)."""
    try:
        net = untrained_network(fm)
        return np.asarray(net.forward(np.asarray(x, dtype=net.dtype)), dtype=np.float64), None
    except BodyschemaError as exc:  # e.g. a network that does not fit its recorded recipe
        return None, f"untrained network failed: {type(exc).__name__}: {exc}"

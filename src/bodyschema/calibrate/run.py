"""``bodyschema calibrate REC -o CAL``: touches in, a calibrated body out, and how well it knows itself.

Steps. The recording's self-touches (:mod:`.observe`) are split in time: the first ``fit_episodes`` of
them (default: ``round((1 - holdout) E)`` of the ``E``, at least one and one short of all) are the fit's
pool, the rest are held out (or a second recording, ``check``, holds them out). ``every_line``: every
closing line of a self-touch is an observation, not only its stillest. ``frames``: the frames of the
dumps' CoPs (:data:`.observe.FRAMES`); by default the link frames for a recording with a simulator's
manifest, the iKin DH frames (the robot's and iCub_SIM's) for any other. The
pool gets the measurement noise (per axis, ``point_mm`` and ``joint_deg``), and ``touches`` of it are
chosen (:func:`.fit.select`). The fit (:func:`.fit.fit`) frees the whitelist's parameters on the chosen
arms; the rest stay nominal.

Figures that need no truth: the contact distance ``|X_left - X_right|`` (mm) on the held-out touches,
before and after. Figures against the truth, when the recording's manifest holds the simulated body
(``true_body``, read here only to score, never to fit): the touch-region, workspace and one-arm errors
(:mod:`.score`) and the parameter error from the truth as the fit expresses it (:func:`.fit.in_gauge`), before
and after; the calibration curve (touch-region RMS against the number of touches, random and
informative, each count fitted afresh).

Outputs (atomic, a ``calibration`` folder): ``calibration.json``, ``calibrated.urdf`` (:mod:`.urdf`),
``report.html`` with ``curve.png``, ``parameters.png`` and ``residuals.png``.
"""

from __future__ import annotations

import html
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from bodyschema import _io
from bodyschema.calibrate import chain, observe, score
from bodyschema.calibrate import fit as fitting
from bodyschema.calibrate import urdf as urdf_file
from bodyschema.calibrate.errors import CalibrateError
from bodyschema.sim.hand import DEFAULT_HANDS
from bodyschema.sim.model import ARMS, DEFAULT_MODEL

#: Touch counts of the calibration curve (those up to the pool's size are fitted).
CURVE_TOUCHES = (10, 20, 50, 100, 200, 500, 1000)
#: Defaults: the held-out share, the noise per axis (mm, deg).
HOLDOUT = 0.3
POINT_MM = 1.0
JOINT_DEG = 0.05


def _manifest(rec: Path) -> dict:
    path = rec / _io.MANIFEST
    if not path.is_file():
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CalibrateError(f"{path}: not readable JSON ({e}); expected a recording's manifest") from e
    return doc if isinstance(doc, dict) else {}


def contact_distance(chains: chain.Chains, x: np.ndarray, t: observe.Touches) -> dict[str, float]:
    """RMS and maximum of ``|X_left - X_right|`` (mm) over touches ``t`` on body ``x``."""
    r, _ = fitting.residuals(chains, x, t)
    d = np.linalg.norm(r, axis=1)
    return {"rms_mm": float(np.sqrt((d**2).mean())), "max_mm": float(d.max()), "n": len(d)}


def calibrate(
    recording: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    params: str = "dh",
    arm: str = "both",
    prior: bool = False,
    touches: int | None = None,
    select: str = "random",
    measure: str = "ideal",
    point_mm: float = POINT_MM,
    joint_deg: float = JOINT_DEG,
    seed: int = 0,
    restarts: int = 3,
    check: str | os.PathLike[str] | None = None,
    holdout: float = HOLDOUT,
    curve: bool = True,
    overwrite: bool = False,
    every_line: bool = False,
    fit_episodes: int | None = None,
    frames: str | None = None,
    bounds: float | None = None,
    urdf: str | os.PathLike[str] | None = None,
    skin_depth: bool | None = None,
    skin_surface: bool | None = None,
    min_taxels: int | None = None,
) -> dict[str, Any]:
    """Calibrate from ``recording`` into the folder ``out`` (module docstring); returns calibration.json's
    content. ``urdf``: the nominal body to start from, an iCub URDF file (e.g. an earlier calibration's;
    default: the recording's model). ``skin_depth``: also fit the skin's depth beneath the surface that
    touches, one for the forearms' skin and one for the hands' (:mod:`.chain`; default: with the
    ``skin`` measure). ``skin_surface``: move each skin point along its normal onto its link's
    collision surface in the nominal model (:mod:`.surface`; default: with the ``skin`` measure on the
    model's link frames, the simulator's; the surface is the recording's ``hands`` geometry).
    ``min_taxels``: with the ``skin`` measure, drop the touches where either skin lists fewer taxels,
    which cannot surround the contact (:mod:`.observe`; default :data:`.observe.MIN_TAXELS`; 0: no
    check)."""
    rec = Path(recording)
    _io.check_output(out, "calibration", overwrite=overwrite)
    if not 0.0 < holdout < 1.0:
        raise CalibrateError(f"--holdout {holdout}: expected a share strictly between 0 and 1")
    manifest = _manifest(rec)
    model = str(urdf) if urdf is not None else str(manifest.get("model", DEFAULT_MODEL))
    chains = chain.nominal(model)
    skin_depth = measure == "skin" if skin_depth is None else skin_depth
    mask = chains.select(params, arm, depth=skin_depth)
    frames = frames or ("link" if manifest else "dh")
    skin_surface = measure == "skin" and frames == "link" if skin_surface is None else skin_surface
    hands = str(manifest.get("hands", DEFAULT_HANDS))
    min_taxels = observe.MIN_TAXELS if min_taxels is None else min_taxels

    def read(path: Path | str | os.PathLike[str], how: str) -> tuple[observe.Touches, dict]:
        return observe.from_recording(
            path, how, every_line, frames, model, surface=skin_surface, hands=hands, min_taxels=min_taxels
        )

    found, counts = read(rec, measure)
    dropped = _dropped_text(counts, min_taxels)
    if len(found) == 0 and dropped:
        raise CalibrateError(f"{rec}: no self-touch left of {counts['touches']}: {dropped}")
    if len(found) == 0:
        raise CalibrateError(
            f"{rec}: no self-touch (of {counts['lines']} skin lines, none closes the two arms)"
        )
    if check is not None:
        pool, held = found, read(check, "ideal")[0]
        if len(held) == 0:
            raise CalibrateError(f"{check}: no self-touch to check on")
    else:
        episodes = counts["touches"]
        if episodes < 2:
            raise CalibrateError(f"{rec}: {episodes} self-touch; a fit and a check need two (or --check REC)")
        cut = round(episodes * (1.0 - holdout)) if fit_episodes is None else fit_episodes
        cut = min(max(cut, 1), episodes - 1) if fit_episodes is None else cut
        if not 1 <= cut < episodes:
            raise CalibrateError(
                f"--fit-episodes {cut}: expected 1 to {episodes - 1} of the {episodes} self-touches"
            )
        ideal = found if measure == "ideal" else read(rec, "ideal")[0]
        t_cut = found.time[np.searchsorted(found.episode, cut)]
        pool = found.subset(np.flatnonzero(found.episode < cut))
        held = ideal.subset(np.flatnonzero(ideal.time >= t_cut))
    rng = np.random.default_rng(seed)
    pool = observe.with_noise(pool, rng, point_mm, joint_deg)
    n = len(pool) if touches is None else int(touches)
    need = -(-int(mask.sum()) // 3)
    if n > len(pool) or (n < need and not prior):
        raise CalibrateError(
            f"{rec}: {n} touches asked for, the fit's pool has {len(pool)} (of {len(found)} self-touches"
            f"{'; ' + dropped if dropped else ''}); "
            f"--params {params} on --arm {arm} frees {int(mask.sum())} parameters, which need at least "
            f"{need} touches (3 residuals each) without --prior"
        )
    chosen = fitting.select(chains, pool, n, select, mask, seed)
    if bounds is not None and not bounds > 0:
        raise CalibrateError(f"--bounds {bounds}: expected a multiple > 0 of the perturbation's sizes")
    f = fitting.fit(
        chains,
        pool.subset(chosen),
        mask,
        prior=prior,
        point_mm=point_mm,
        restarts=restarts,
        seed=seed,
        bounds=bounds,
    )
    zero = np.zeros(chains.size)
    tip = score.fingertip(held)
    cov = fitting.error_covariance(
        chains, pool.subset(chosen), mask, prior=prior, point_mm=point_mm, joint_deg=joint_deg,
        basis=f.observability.V,
    )  # fmt: skip
    cov_all = cov + fitting.unseen_covariance(chains, mask, f.observability.V)
    doc: dict[str, Any] = {
        "format": _io.CALIBRATION_FORMAT,
        "files": ["calibrated.urdf", "report.html", "curve.png", "parameters.png", "residuals.png"],
        "recording": str(rec),
        "check": None if check is None else str(check),
        "model": model,
        "settings": {
            "params": params,
            "arm": arm,
            "prior": prior,
            "touches": n,
            "select": select,
            "measure": measure,
            "point_noise_mm": point_mm,
            "joint_noise_deg": joint_deg,
            "seed": seed,
            "restarts": restarts,
            "holdout": holdout,
            "every_line": every_line,
            "fit_episodes": fit_episodes,
            "frames": frames,
            "bounds": bounds,
            "skin_depth": skin_depth,
            "skin_surface": skin_surface,
            "min_taxels": min_taxels if measure == "skin" else None,
        },
        "touches": {**counts, "pool": len(pool), "held_out": len(held), "used": n},
        "fit": {
            "rms_residual_before_mm": f.rms_before,
            "rms_residual_after_mm": f.rms_after,
            "restart_costs": f.restarts,
            "restart_spread": f.spread,
            "seconds": f.seconds,
            "nfev": f.nfev,
        },
        "observability": f.observability.summary(),
        "held_out_contact_distance": {
            "before": contact_distance(chains, zero, held),
            "after": contact_distance(chains, f.x, held),
        },
        # what the touches' declared noise alone leaves, without the truth (fit.error_covariance)
        "bound": {
            "touch_region_rms_mm": score.touch_region_bound(chains, cov, mask, held, tip),
            # in the workspace, with the unobservable directions' own error (the build tolerance's), and
            # where it comes from: the directions these touches see barely or not at all
            "workspace_rms_mm": score.workspace_bound(chains, cov_all, mask, tip),
            "workspace_directions": {
                frame: score.workspace_directions(chains, cov_all, mask, held, tip, frame)
                for frame in ("forearm", "hand")
            },
            "parameter_rms": fitting.group_bound(chains, cov, mask),
            "point_noise_mm": fitting.point_sigma(point_mm),
            "joint_noise_deg": joint_deg,
        },
    }
    truth = manifest.get("true_body")
    x_true = chain.truth_vector(chains, truth) if truth else None
    free = set(np.flatnonzero(mask).tolist())
    se = dict(zip(np.flatnonzero(mask).tolist(), f.se.tolist(), strict=True))
    doc["parameters"] = [
        {
            "name": p.name,
            "unit": p.unit,
            "free": i in free,
            "value": float(f.x[i]),
            "se": se.get(i),
            **({"true": float(x_true[i])} if x_true is not None and not chains.is_depth[i] else {}),
        }
        for i, p in enumerate(chains.params)
    ]
    rows = zip(doc["parameters"], chains.is_depth, strict=True)
    doc["skin_depths"] = [row for row, depth in rows if depth and row["free"]]
    curve_rows: list[dict] = []
    if x_true is not None:
        doc["against_truth"] = _truth_scores(chains, f, x_true, held, tip, arm)
        if curve:
            curve_rows = _curve(chains, pool, held, mask, x_true, tip, prior, point_mm, joint_deg, seed)
            doc["calibration_curve"] = curve_rows
    with _io.output_dir(out, "calibration", overwrite=overwrite) as tmp:
        urdf_file.write(chains, f.x, tmp / "calibrated.urdf")
        _figures(tmp, chains, f, pool.subset(chosen), held, x_true, curve_rows)
        _io.write_json(tmp / _io.CALIBRATION_JSON, doc)
        _html(tmp / "report.html", doc)
    return doc


def _truth_scores(
    chains: chain.Chains, f: fitting.Fit, x_true: np.ndarray, held: observe.Touches, tip: np.ndarray, arm: str
) -> dict:
    zero = np.zeros(chains.size)
    out: dict[str, Any] = {}
    for label, x in (("before", zero), ("after", f.x)):
        out[label] = {
            "touch_region": score.touch_region(chains, x, x_true, held, tip),
            "workspace": score.workspace(chains, x, x_true, tip),
            "one_arm": {a: score.one_arm(chains, x, x_true, a, tip) for a in ARMS if arm in (a, "both")},
        }
    ref = fitting.in_gauge(chains, f, x_true)
    out["before"]["parameter_error"] = fitting.group_error(chains, zero, f.mask, ref)
    out["after"]["parameter_error"] = fitting.group_error(chains, f.x, f.mask, ref)
    return out


def _curve(
    chains: chain.Chains,
    pool: observe.Touches,
    held: observe.Touches,
    mask: np.ndarray,
    x_true: np.ndarray,
    tip: np.ndarray,
    prior: bool,
    point_mm: float,
    joint_deg: float,
    seed: int,
) -> list[dict]:
    need = -(-int(mask.sum()) // 3)
    counts = [c for c in CURVE_TOUCHES if c <= len(pool) and (c >= need or prior)]
    if not counts:
        return []
    rows = []
    informative = fitting.select(chains, pool, max(counts), "informative", mask, seed) if counts else []
    for how in fitting.SELECTIONS:
        order = (
            informative
            if how == "informative"
            else fitting.select(chains, pool, max(counts), "random", mask, seed)
        )
        for c in counts:
            used = pool.subset(order[:c])
            f = fitting.fit(chains, used, mask, prior=prior, point_mm=point_mm, restarts=1)
            tr = score.touch_region(chains, f.x, x_true, held, tip)
            cov = fitting.error_covariance(
                chains, used, mask, prior=prior, point_mm=point_mm, joint_deg=joint_deg,
                basis=f.observability.V,
            )  # fmt: skip
            rows.append(
                {
                    "select": how,
                    "touches": c,
                    "touch_region_rms_mm": tr["rms_mm"],
                    "touch_region_max_mm": tr["max_mm"],
                    "touch_region_bound_mm": score.touch_region_bound(chains, cov, mask, held, tip),
                    "seconds": f.seconds,
                }
            )
    return rows


def _new(width: float, height: float) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(1, 1, squeeze=False)


def _save(fig: Any, path: Path) -> None:
    with _io.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _no_data(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _figures(
    folder: Path,
    chains: chain.Chains,
    f: fitting.Fit,
    used: observe.Touches,
    held: observe.Touches,
    x_true: np.ndarray | None,
    curve_rows: list[dict],
) -> None:
    fig, ax = _new(6.0, 4.0)
    a = ax[0, 0]
    if curve_rows:
        for how, style, colour in (("random", "o-", "C0"), ("informative", "s--", "C1")):
            rows = [r for r in curve_rows if r["select"] == how]
            n = [r["touches"] for r in rows]
            a.plot(n, [r["touch_region_rms_mm"] for r in rows], style, color=colour, label=how)
            bound = [r["touch_region_bound_mm"] for r in rows]
            a.plot(n, bound, ":", color=colour, label=f"{how}: expected from the noise")
        from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter, ScalarFormatter

        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xticks(sorted({r["touches"] for r in curve_rows}))  # the counts fitted, labelled alone
        a.xaxis.set_major_formatter(ScalarFormatter())
        a.xaxis.set_minor_formatter(NullFormatter())
        # plain numbers on the error's log axis, close enough that any span of it has two
        a.yaxis.set_major_locator(LogLocator(subs=(1.0, 1.5, 2.0, 3.0, 5.0, 7.0)))
        a.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        a.yaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel("touches used by the fit")
        a.set_ylabel("touch-region error, RMS (mm, held out)")
        a.legend()
        a.grid(True, which="both", alpha=0.3)
    else:
        _no_data(a, "no simulated truth in the recording's manifest: no calibration curve")
    _save(fig, folder / "curve.png")

    fig, ax = _new(10.0, 4.0)
    a = ax[0, 0]
    idx, se = np.flatnonzero(f.mask), f.se
    if x_true is not None:  # the body's parameters: the skin's depths have no truth
        body_only = ~chains.is_depth[idx]
        idx, se = idx[body_only], se[body_only]
        a.errorbar(np.arange(len(idx)), f.x[idx] - x_true[idx], yerr=se, fmt="o", ms=3, label="after (± SE)")
        a.plot(np.arange(len(idx)), -x_true[idx], "x", ms=4, label="before (nominal)")
        a.set_ylabel("error (mm or mrad)")
        a.legend()
    else:
        a.errorbar(np.arange(len(idx)), f.x[idx], yerr=se, fmt="o", ms=3)
        a.set_ylabel("correction (mm or mrad)")
    a.axhline(0.0, color="k", lw=0.5)
    a.set_xticks(np.arange(len(idx)), [chains.params[i].name for i in idx], rotation=90, fontsize=5)
    _save(fig, folder / "parameters.png")

    fig, ax = _new(6.0, 4.0)
    a = ax[0, 0]
    zero = np.zeros(chains.size)
    for label, x in (("before", zero), ("after", f.x)):
        for name, t in (("fit", used), ("held out", held)):
            d = np.linalg.norm(fitting.residuals(chains, x, t)[0], axis=1)
            a.hist(
                d, bins=30, histtype="step", label=f"{label}, {name} (RMS {np.sqrt((d**2).mean()):.2f} mm)"
            )
    a.set_xlabel("contact distance |X_left - X_right| (mm)")
    a.set_ylabel("touches")
    a.legend(fontsize=7)
    _save(fig, folder / "residuals.png")


def _dropped_text(counts: dict, min_taxels: int | None) -> str:
    """How many touches the taxel rule dropped (:data:`.observe.MIN_TAXELS`), or "" where none."""
    few = counts.get("skipped_few_taxels", 0)
    return f"{few} dropped, with fewer than {min_taxels} taxels on a side by --min-taxels" if few else ""


def _html(path: Path, doc: dict) -> None:
    rows = []
    ho = doc["held_out_contact_distance"]
    rows.append(("held-out contact distance, RMS (mm)", ho["before"]["rms_mm"], ho["after"]["rms_mm"]))
    truth = doc.get("against_truth")
    if truth:
        b, a = truth["before"], truth["after"]
        rows.append(
            ("touch-region error, RMS (mm)", b["touch_region"]["rms_mm"], a["touch_region"]["rms_mm"])
        )
        rows.append(
            ("touch-region error, max (mm)", b["touch_region"]["max_mm"], a["touch_region"]["max_mm"])
        )
        for k in ("forearm", "hand"):
            rows.append(
                (
                    f"workspace error in the {k} frame, RMS (mm)",
                    b["workspace"][k]["rms_mm"],
                    a["workspace"][k]["rms_mm"],
                )
            )
        for arm, v in a["one_arm"].items():
            rows.append((f"one-arm error, {arm}, RMS (mm)", b["one_arm"][arm]["rms_mm"], v["rms_mm"]))
        for g, v in a["parameter_error"].items():
            rows.append((f"parameter error, {g} (observable, RMS)", b["parameter_error"][g], v))
    table = "".join(f"<tr><td>{html.escape(n)}</td><td>{x:.3f}</td><td>{y:.3f}</td></tr>" for n, x, y in rows)
    obs = doc["observability"]
    named = "".join(
        f"<li>{html.escape(d['kind'])}: "
        f"{html.escape(', '.join(f'{w:+.2f} {n}' for n, w in d['components']))}</li>"
        for d in obs["unobservable_directions"]
    )
    s = doc["settings"]
    depth_text = (
        " The skin's depths beneath the touching surface, fitted: "
        + ", ".join(
            f"{html.escape(p['name'])} {p['value']:.2f} ± {p['se']:.2f} mm" for p in doc["skin_depths"]
        )
        + "."
        if doc["skin_depths"]
        else ""
    )
    bound = doc["bound"]
    ws_bound = bound["workspace_rms_mm"]
    ws_named = "".join(
        f"<li>{frame} frame: {d['workspace_rms_mm']:.2f} mm in the workspace, "
        f"{d['touch_region_rms_mm']:.2f} mm on the touches ({100 * d['share']:.0f} % of the bound squared): "
        f"{html.escape(', '.join(f'{w:+.2f} {n}' for n, w in d['components']))}</li>"
        for frame, dirs in bound["workspace_directions"].items()
        for d in dirs
    )
    dropped = _dropped_text(doc["touches"], s["min_taxels"])
    few_text = f" ({dropped})" if dropped else ""
    text = f"""<!doctype html><html><head><meta charset="utf-8"><title>bodyschema calibration</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}td{{padding:2px 8px}}
tr:nth-child(even){{background:#f3f3f3}}</style></head><body>
<h1>Self-calibration from self-touch</h1>
<p>{html.escape(doc["recording"])}: {doc["touches"]["touches"]} self-touches{few_text}, {s["touches"]} used
({s["select"]}), {doc["touches"]["held_out"]} held out. Parameters <code>{s["params"]}</code> on
<code>{s["arm"]}</code>{" with the prior" if s["prior"] else ""}; measurement <code>{s["measure"]}</code>,
noise {s["point_noise_mm"]} mm per axis and {s["joint_noise_deg"]} deg per joint.{depth_text}</p>
<table><tr><th>figure</th><th>before</th><th>after</th></tr>{table}</table>
<p>The touches' noise alone ({bound["point_noise_mm"]:g} mm per axis, {bound["joint_noise_deg"]:g} deg per
joint) is expected to leave a touch-region error of {bound["touch_region_rms_mm"]:.3f} mm RMS on the held-out
postures, to first order: a bound, found without the truth, that no fit of these touches beats on average
(one draw of the noise can fall below it). The calibration curve shows it beside each fit. Over random
postures within the joint limits, the noise and the directions that the touches do not observe (their
error the build tolerance's) leave {ws_bound["forearm"]:.3f} mm RMS in the other arm's forearm frame and
{ws_bound["hand"]:.3f} mm in its hand frame. Most of that lies in error directions that these touches see
barely or not at all (the bound's largest parts, with their RMS in the workspace and on the held-out
touches):</p>
<ul>{ws_named}</ul>
<h2>Observability</h2><p>{obs["observable"]} of {obs["parameters"]} free directions observable; condition
number {obs["condition_number"]:.3g}, O1 {obs["O1_borm_menq"]:.3g}, O4 {obs["O4_noise_amplification"]:.3g}.
Unobservable, held at their nominal values:</p><ul>{named}</ul>
<h2>Calibration curve</h2><img src="curve.png" alt="calibration curve">
<h2>Parameters</h2><p>Each free parameter's error against the simulated truth (or its correction,
without one), with its standard error. An error that the fit leaves as it was lies on an
unobservable combination (listed above), such as a rigid motion of both arms: the touches
cannot correct it, and no point the touches close moves with it.</p>
<img src="parameters.png" alt="parameter errors" style="max-width:100%">
<h2>Residuals</h2><img src="residuals.png" alt="residual histograms">
</body></html>
"""
    with _io.atomic_open(path) as fh:
        fh.write(text)

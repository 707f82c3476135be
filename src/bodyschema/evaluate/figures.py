"""The thesis's figures (4.3, 4.5, 4.6, 5.1-5.5) and a skin map, drawn with matplotlib on this data.

Each ``fig_*`` function takes plain arrays, writes one PNG atomically (``bodyschema._io.atomic_path``)
and returns its path. Figures are made with matplotlib's object API and the Agg canvas, so importing
this module never changes the global pyplot backend.

Activations are unitless in [0, 1]; angles are in degrees; times in seconds.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import PowerNorm
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyBboxPatch, Rectangle
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

from bodyschema import body
from bodyschema._io import atomic_path

DPI = 110
#: x positions of the touch neurons: region numbers 1..42 (Table B.1).
REGION_X = np.arange(1, body.N_REGIONS + 1)
#: Schematic fingertip centres (index, middle, ring, little) of the skin map, in its 10 x 15 box.
_FINGER_X = (3.1, 4.4, 5.6, 6.9)
_FINGER_Y = (13.8, 14.2, 13.8, 13.0)
TARGET_COLOUR = "tab:red"
OUTPUT_COLOUR = "tab:blue"
PREDICTED_COLOUR = "tab:green"
UNTRAINED_COLOUR = "tab:gray"

#: The six groups of the 42 touch neurons (first region number, last region number, label), from
#: Table B.1 (:data:`bodyschema.body.REGIONS`): (1, 5, "left fingertips"), (6, 10, "left palm"),
#: (11, 21, "left forearm"), then the same for the right arm (22..42).
REGION_GROUPS: tuple[tuple[int, int, str], ...] = tuple(
    (group[0].number, group[-1].number, f"{arm} {kind}{'s' if kind == 'fingertip' else ''}")
    for (arm, kind), members in itertools.groupby(body.REGIONS, key=lambda r: (r.arm, r.kind))
    for group in [list(members)]
)


def _new(width: float, height: float, ncols: int = 1, nrows: int = 1, **kw):  # -> (Figure, axes)
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=12, wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _region_axis(ax, *, label: str = "touch neuron (region number, Table B.1)") -> None:
    """x axis of the 42 touch neurons 1..42, with the six skin groups shaded and named."""
    for i, (a, b, name) in enumerate(REGION_GROUPS):
        if i % 2 == 0:
            ax.axvspan(a - 0.5, b + 0.5, color="0.93", zorder=0)
        ax.text(
            (a + b) / 2, 1.01, name, ha="center", va="bottom", fontsize=8, transform=ax.get_xaxis_transform()
        )
    ax.set_xlim(0.4, body.N_REGIONS + 0.6)
    ax.set_xticks(REGION_X)
    ax.tick_params(axis="x", labelsize=7)
    ax.set_xlabel(label)


# ---------------------------------------------------------------------------------------------------
# Figs. 4.3 and 4.5: learning curves


def fig_learning_curves(
    panels: Sequence[tuple[str, pd.DataFrame | None, str | None]],
    path: str | os.PathLike[str],
    *,
    title: str,
) -> Path:
    """Training and testing MSE per output neuron (eq. 4.2) over epochs, one panel per model.

    ``panels``: (panel title, history with ``epoch``, ``train_mse``, ``test_mse`` columns or ``None``,
    text to show instead when the history is missing). Panels share the (logarithmic) y axis, so the levels
    compare.
    """
    fig, axes = _new(5.2 * len(panels), 4.0, ncols=len(panels), sharey=True)
    for ax, (name, hist, missing) in zip(axes[0], panels, strict=True):
        ax.set_title(name, fontsize=11)
        if hist is None or len(hist) == 0:
            _no_data(ax, missing or "not available")
            continue
        ax.plot(hist["epoch"], hist["train_mse"], color=OUTPUT_COLOUR, label="training")
        if "test_mse" in hist:
            ax.plot(hist["epoch"], hist["test_mse"], color=TARGET_COLOUR, label="testing")
        ax.set_xlabel("epoch")
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0), numticks=30))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
        last = hist.iloc[-1]
        ax.annotate(
            f"final: train {last['train_mse']:.4f}, test {last.get('test_mse', float('nan')):.4f}",
            xy=(0.98, 0.95),
            xycoords="axes fraction",
            ha="right",
            va="top",
            fontsize=9,
        )
        ax.legend(loc="upper right", bbox_to_anchor=(1.0, 0.9))
    axes[0][0].set_ylabel("MSE per output neuron (eq. 4.2, log scale)")
    fig.suptitle(title, fontsize=12)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------------
# Figs. 4.6 and 5.1: one joint's population


def fig_joint_population(
    output: np.ndarray,
    target: np.ndarray,
    centres_deg: np.ndarray,
    path: str | os.PathLike[str],
    *,
    joint: str,
    true_deg: float,
    decoded_deg: Mapping[str, float],
    title: str,
) -> Path:
    """Thesis Fig. 4.6: a joint's 20 output activations (blue) vs its encoded target (red; sigmoidal in
    the thesis), on the neurons' centres (deg); the true and decoded angles marked as vertical lines."""
    fig, axes = _new(8.0, 4.4)
    ax = axes[0][0]
    ax.plot(centres_deg, target, "o", color=TARGET_COLOUR, label="target (encoded)", ms=7)
    ax.plot(centres_deg, output, "o", color=OUTPUT_COLOUR, label="network output", ms=5)
    ax.axhline(0.5, color="0.6", lw=0.8, ls=":")
    ax.axvline(true_deg, color=TARGET_COLOUR, lw=1.2, ls="--", label=f"true angle {true_deg:.1f}°")
    styles = ("-", "-.", ":")
    for (name, v), ls in zip(decoded_deg.items(), styles, strict=False):
        if v is not None and np.isfinite(v):
            ax.axvline(v, color=OUTPUT_COLOUR, lw=1.2, ls=ls, label=f"decoded ({name}) {v:.1f}°")
    ax.set_xlabel(f"{joint}: neuron centre (deg)")
    ax.set_ylabel("activation")
    ax.set_ylim(-0.05, 1.05)
    top = ax.secondary_xaxis("top", functions=_centre_index_maps(centres_deg))
    top.set_xlabel("output neuron index (0-based)")
    top.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=11)
    return _save(fig, path)


def _centre_index_maps(centres: np.ndarray):
    """(centre deg -> neuron index, neuron index -> centre deg) of evenly spaced centres (eq. 4.4)."""
    lo, step = float(centres[0]), float(centres[1] - centres[0]) if len(centres) > 1 else 1.0
    return (lambda x: (np.asarray(x) - lo) / step), (lambda i: lo + np.asarray(i) * step)


def fig_before_after_population(
    before: np.ndarray | None,
    after: np.ndarray,
    target: np.ndarray,
    neuron_ids: Sequence[int],
    path: str | os.PathLike[str],
    *,
    joint: str,
    missing_before: str = "untrained network not available",
) -> Path:
    """Thesis Fig. 5.1: the output neurons of one DoF vs its target, (a) untrained, (b) trained."""
    fig, axes = _new(11.0, 4.0, ncols=2, sharey=True)
    for ax, (name, out) in zip(
        axes[0], (("(a) before training", before), ("(b) after training", after)), strict=True
    ):
        ax.set_title(f"{name}: {joint}", fontsize=11)
        if out is None:
            _no_data(ax, missing_before)
            continue
        ax.plot(neuron_ids, target, "o", color=TARGET_COLOUR, ms=7, label="target")
        ax.plot(neuron_ids, out, "o", color=OUTPUT_COLOUR, ms=5, label="network output")
        ax.set_xlabel("output neuron ID")
        ax.set_xticks(list(neuron_ids)[::2])
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    axes[0][0].set_ylabel("activation")
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------------
# Figs. 5.2, 5.5: the 42 touch neurons of one record


def fig_touch_outputs(
    panels: Sequence[tuple[str, np.ndarray | None]],
    target: np.ndarray,
    path: str | os.PathLike[str],
    *,
    title: str,
    missing: str = "not available",
) -> Path:
    """Thesis Figs. 5.2 / 5.5: the 42 touch outputs (blue) vs their binary targets (red), one panel per
    network state."""
    fig, axes = _new(12.0, 3.4 * len(panels) + 0.4, nrows=len(panels), sharex=True)
    x = REGION_X
    for ax, (name, out) in zip(axes[:, 0], panels, strict=True):
        _region_axis(ax)
        ax.set_ylabel("activation")
        ax.set_title(name, fontsize=11, pad=14)
        if out is None:
            _no_data(ax, missing)
            continue
        ax.plot(x, target, "o", color=TARGET_COLOUR, ms=7, label="target")
        ax.plot(x, out, "o", color=OUTPUT_COLOUR, ms=5, label="network output")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(title, fontsize=12)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------------
# Fig. 5.3: mean touch per region


def fig_mean_touch(
    actual_mean: np.ndarray, predicted_mean: np.ndarray, path: str | os.PathLike[str], *, title: str
) -> Path:
    """Thesis Fig. 5.3: average activation of each touch region, dataset (red) vs predicted (green)."""
    fig, axes = _new(12.0, 4.0)
    ax = axes[0][0]
    x = REGION_X
    ax.bar(x - 0.2, actual_mean, width=0.4, color=TARGET_COLOUR, label="dataset (actual)")
    ax.bar(x + 0.2, predicted_mean, width=0.4, color=PREDICTED_COLOUR, label="predicted")
    _region_axis(ax)
    ax.set_ylabel("mean activation (fraction of records)")
    ax.legend(fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title, fontsize=11, pad=14)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------------
# Fig. 5.4: touch over time


def fig_touch_over_time(
    time_s: np.ndarray,
    actual_mean: np.ndarray,
    predicted_mean: np.ndarray,
    boundaries_s: Sequence[float],
    path: str | os.PathLike[str],
    *,
    title: str,
) -> Path:
    """Thesis Fig. 5.4: mean activation of the 42 touch neurons per record over time (s), actual (red)
    vs predicted (green); dotted lines separate trajectories."""
    fig, axes = _new(12.0, 4.0)
    ax = axes[0][0]
    ax.plot(time_s, actual_mean, color=TARGET_COLOUR, lw=1.3, label="actual")
    ax.plot(time_s, predicted_mean, color=PREDICTED_COLOUR, lw=1.3, label="predicted")
    for b in boundaries_s:
        ax.axvline(b, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean activation of the 42 touch neurons")
    ax.legend(fontsize=9)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=11)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------------
# skin map


def _arm_layout(arm: str) -> list[tuple[int, str, tuple[float, ...]]]:
    """Schematic cells of one arm's 21 regions: (region number, shape, geometry) in a 10 x 15 box.

    Shapes: ``"circle"`` (x, y, r) for fingertips, ``"rect"`` (x, y, w, h) for palm and forearm cells.
    The forearm's 11 regions are drawn as a 2-column strip (region 11/32, of three modules, spans two
    cells); the palm's 5 regions as 3 + 2 patches; the thumb sits on the inner side. Not to scale.
    """
    first = 1 if arm == "left" else 22
    mirror = arm == "right"
    cells: list[tuple[int, str, tuple[float, ...]]] = []

    def mx(x: float, w: float = 0.0) -> float:
        return 10.0 - x - w if mirror else x

    # forearm: y 0..7.2, x 2.5..7.5: its first region (three modules) is the bottom row, the other 10 fill
    # five rows of two cells of 2.5 x 1.2
    cells.append((first + 10, "rect", (2.5, 0.0, 5.0, 1.2)))
    for i in range(10):
        row, col = divmod(i, 2)
        cells.append((first + 11 + i, "rect", (mx(2.5 + 2.5 * col, 2.5), 1.2 * (row + 1), 2.5, 1.2)))
    # palm: y 7.6..11, x 2.5..7.5
    for i in range(3):
        cells.append((first + 5 + i, "rect", (mx(2.5 + i * 5 / 3, 5 / 3), 9.3, 5 / 3, 1.7)))
    for i in range(2):
        cells.append((first + 8 + i, "rect", (mx(2.5 + i * 2.5, 2.5), 7.6, 2.5, 1.7)))
    # fingertips: index, middle, ring, little above the palm; thumb at the side
    for i, (x, y) in enumerate(zip(_FINGER_X, _FINGER_Y, strict=True)):
        cells.append((first + i, "circle", (mx(x), y, 0.55)))
    cells.append((first + 4, "circle", (mx(1.2), 10.2, 0.55)))
    return cells


def _draw_arm(ax, arm: str, rates: np.ndarray, cmap, norm) -> None:
    mirror = arm == "right"
    # outline: forearm, palm, fingers
    ax.add_patch(FancyBboxPatch((2.4, -0.1), 5.2, 7.4, boxstyle="round,pad=0.1", fc="0.96", ec="0.5"))
    ax.add_patch(FancyBboxPatch((2.4, 7.5), 5.2, 3.6, boxstyle="round,pad=0.15", fc="0.96", ec="0.5"))
    for x, y in zip(_FINGER_X, _FINGER_Y, strict=True):
        xx = 10.0 - x if mirror else x
        ax.add_patch(
            FancyBboxPatch((xx - 0.45, 11.3), 0.9, y - 11.3, boxstyle="round,pad=0.05", fc="0.96", ec="0.5")
        )
    ax.add_patch(
        FancyBboxPatch(
            (7.6 if mirror else 1.2, 9.8), 1.2, 0.8, boxstyle="round,pad=0.05", fc="0.96", ec="0.5"
        )
    )
    for number, shape, g in _arm_layout(arm):
        colour = cmap(norm(rates[number - 1]))
        if shape == "circle":
            patch = Circle((g[0], g[1]), g[2], fc=colour, ec="k", lw=0.8)
            cx, cy = g[0], g[1]
        else:
            patch = Rectangle((g[0], g[1]), g[2], g[3], fc=colour, ec="k", lw=0.8)
            cx, cy = g[0] + g[2] / 2, g[1] + g[3] / 2
        ax.add_patch(patch)
        dark = norm(rates[number - 1]) < 0.55  # viridis is dark at the low end
        ax.text(cx, cy, str(number), ha="center", va="center", fontsize=8, color="w" if dark else "k")
    ax.set_xlim(-0.2, 10.2)
    ax.set_ylim(-0.6, 15.0)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.text(5.0, -0.5, "elbow", ha="center", va="top", fontsize=8, color="0.4")


def fig_skin_map(
    actual_rate: np.ndarray, predicted_rate: np.ndarray, path: str | os.PathLike[str], *, title: str
) -> Path:
    """The 42 regions on a schematic of each hand and forearm, coloured by touch rate (fraction of
    records touching): actual vs predicted (mean predicted probability), both arms, one colour scale."""
    from matplotlib import colormaps

    fig, axes = _new(11.0, 5.6, ncols=4)
    cmap = colormaps["viridis"]
    vmax = max(float(np.max(actual_rate, initial=0.0)), float(np.max(predicted_rate, initial=0.0)), 1e-3)
    norm = PowerNorm(gamma=0.5, vmin=0.0, vmax=vmax)
    for ax, (arm, rates, what) in zip(
        axes[0],
        (
            ("left", actual_rate, "actual"),
            ("left", predicted_rate, "predicted"),
            ("right", actual_rate, "actual"),
            ("right", predicted_rate, "predicted"),
        ),
        strict=True,
    ):
        _draw_arm(ax, arm, np.asarray(rates, dtype=np.float64), cmap, norm)
        ax.set_title(f"{arm} arm, {what}", fontsize=11)
    sm = ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=axes[0].tolist(), shrink=0.8, location="right")
    cb.set_label("touch rate (fraction of records; sqrt scale)")
    fig.suptitle(title, fontsize=12)
    return _save(fig, path)


#: Colour of each taxel source (:data:`bodyschema.sim.taxels.SOURCES`).
SOURCE_COLOURS = {"measured": "black", "derived": "tab:orange", "modelled": "tab:blue"}


def fig_taxels(
    panels: Sequence[tuple[str, np.ndarray, Sequence[str], np.ndarray, str, str]],
    path: str | os.PathLike[str],
    *,
    title: str,
) -> Path:
    """The skin's taxels, one panel per skin part: ``(title, xy (n, 2), source per taxel, region number
    per taxel (0: none), x label, y label)``, each taxel a dot coloured by its source, each region's
    number at the mean of its taxels."""
    ncols = 2
    fig, axes = _new(11.0, 4.2 * ((len(panels) + 1) // ncols), ncols=ncols, nrows=(len(panels) + 1) // ncols)
    for ax, (name, xy, source, regions, xlabel, ylabel) in zip(axes.ravel(), panels, strict=False):
        src = np.asarray(source)
        for what, colour in SOURCE_COLOURS.items():
            k = src == what
            if k.any():
                ax.scatter(xy[k, 0], xy[k, 1], s=14, c=colour, label=f"{what} ({int(k.sum())})", zorder=2)
        for r in np.unique(regions[regions > 0]):
            c = xy[regions == r].mean(axis=0)
            ax.annotate(str(int(r)), c, fontsize=8, color="tab:red", ha="center", va="center", zorder=3)
        ax.set_title(name, fontsize=11)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=12)
    return _save(fig, path)


def fig_localization(
    lines: Sequence[tuple[str, np.ndarray, np.ndarray, str]],
    panels: Sequence[tuple[str, Sequence[int]]],
    path: str | os.PathLike[str],
    *,
    title: str,
) -> Path:
    """The localization error of touches as cumulative distributions, one panel per group of skin parts:
    ``lines`` of ``(label, error per touch (mm; inf: undefined), part index per touch, line style)``,
    ``panels`` of ``(title, part indices)``. A line ends below 1 by its share of undefined touches."""
    fig, axes = _new(5.2 * len(panels), 4.2, ncols=len(panels))
    for ax, (name, parts) in zip(axes.ravel(), panels, strict=True):
        for k, (label, err, part, style) in enumerate(lines):
            e = np.sort(np.asarray(err, dtype=np.float64)[np.isin(part, parts)])
            if not e.size:
                continue
            share = np.arange(1, e.size + 1) / e.size
            ok = np.isfinite(e)
            med = np.percentile(e, 50, method="inverted_cdf")
            ax.step(
                np.maximum(e[ok], 0.1), share[ok], where="post", ls=style, color=f"C{k % 10}",
                label=f"{label}: median {med:.1f} mm" if np.isfinite(med) else f"{label}: median undefined",
            )  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlim(0.1, 300.0)
        ax.set_ylim(0.0, 1.0)
        ax.set_xlabel("localization error (mm, log scale; 0 drawn at 0.1)")
        ax.set_ylabel("share of touches with error at most x")
        ax.set_title(name, fontsize=11)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=12)
    return _save(fig, path)


__all__ = [
    "REGION_GROUPS",
    "fig_before_after_population",
    "fig_joint_population",
    "fig_learning_curves",
    "fig_localization",
    "fig_mean_touch",
    "fig_skin_map",
    "fig_taxels",
    "fig_touch_outputs",
    "fig_touch_over_time",
]


# ---------------------------------------------------------------------------------------------------
# the experience curve (beyond the thesis)

#: Panels of the experience curve: metric key, y label, and whether the panel's y axis is logarithmic.
CURVE_PANELS: tuple[tuple[str, str, bool], ...] = (
    ("joint_rmse_deg_mean", "next-joint RMSE, mean of 14 joints (deg)", True),
    ("touch_auroc_macro", "touch AUROC, macro", False),
    ("touch_ap_macro", "touch AP, macro", False),
    ("touch_f1_macro", "touch F1, macro, at stored thresholds", False),
)
#: The panel added where the points localize touches by taxels (a taxel model on a ``--taxels`` dataset).
LOCALIZATION_PANEL = ("localization_mm_median", "touch localization error, median (mm)", True)
_REF_STYLE = {"no_change": ("0.35", "--"), "knn": ("tab:purple", ":"), "oracle": ("tab:red", "-.")}


def fig_experience_curve(
    rows: Sequence[Mapping[str, object]],
    refs: Mapping[str, Mapping[str, object]],
    path: str | os.PathLike[str],
) -> Path:
    """Test metrics against hours of training experience (h, log scale), one line per model, with the
    reference predictors ``refs`` (name -> scored summary: no change, k-NN, oracle) as horizontal lines;
    on a logarithmic panel, a reference at 0 or below (the oracle's localization error, 0 mm) is written
    in the panel's corner instead.

    ``rows``: curve points with ``model``, ``hours`` and the :data:`CURVE_PANELS` metrics (and
    :data:`LOCALIZATION_PANEL`'s, drawn where some point has it).
    """
    df = pd.DataFrame(list(rows))
    panels = CURVE_PANELS
    if LOCALIZATION_PANEL[0] in df and df[LOCALIZATION_PANEL[0]].notna().any():
        panels = (*CURVE_PANELS, LOCALIZATION_PANEL)
    fig, axes = _new(4.2 * len(panels), 3.9, ncols=len(panels))
    colours = itertools.cycle(["tab:blue", "tab:orange", "tab:green", "tab:brown", "tab:pink"])
    lines = {name: next(colours) for name in dict.fromkeys(df["model"].tolist())} if len(df) else {}
    for ax, (key, label, log) in zip(axes[0], panels, strict=True):
        for name, colour in lines.items():
            d = df[(df["model"] == name) & df[key].notna()].sort_values("hours")
            ax.plot(d["hours"], d[key], "o-", color=colour, label=name, lw=1.8, ms=4)
        off_axis = []  # references at 0 or below, which a log axis cannot show
        for ref, e in refs.items():
            v = e.get(key)
            if v is None:
                continue
            if log and float(v) <= 0.0:
                off_axis.append(f"{ref.replace('_', ' ')}: {float(v):g}")
                continue
            colour, style = _REF_STYLE.get(ref, ("0.5", "--"))
            ax.axhline(float(v), color=colour, ls=style, lw=1.2, label=ref.replace("_", " "))
        if off_axis:
            note = "; ".join(off_axis) + " (off the log axis)"
            ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize=8, color="0.3", va="bottom")
        ax.set_xscale("log")
        ticks = sorted({round(float(h), 2) for h in df["hours"].dropna()}) if len(df) else []
        if ticks:
            ax.set_xticks(ticks)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        if log:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            # label the minor ticks at 2 and 5 times a power of ten (0.2, 0.5, 2, 5, ...)
            ax.yaxis.set_minor_formatter(
                FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else "")
            )
        else:  # scores in [0, 1]: room above 1, so that a reference line there (the oracle) shows
            ax.set_ylim(top=1.02)
        ax.set_xlabel("training experience (h of robot time, log scale)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    handles: dict[str, object] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    # the legend in a corner the last panel's lines leave free: scores rise to the upper right; the
    # localization error falls from its first point (a taxel model's curve starts at 1 h, mid-axis)
    corner = "upper left" if panels[-1] is LOCALIZATION_PANEL else "lower right"
    axes[0][-1].legend(list(handles.values()), list(handles), fontsize=8, loc=corner)
    fig.suptitle("Experience curve: the same held-out test trajectories at every point", fontsize=12)
    return _save(fig, path)

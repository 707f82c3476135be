"""A self-contained HTML report of one evaluation: every image embedded as a base64 ``data:`` URI.

:func:`write_report` reads nothing but ``metrics`` (the dict that ``evaluate()`` writes to metrics.json)
and the PNG files it names in ``out_dir``; it writes ``report.html`` atomically.
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bodyschema._io import atomic_open

_CSS = """
body { font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1320px; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 3px; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 8px 0 16px; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f0f0; } td.l, th.l { text-align: left; }
tr.main td { background: #eef5ff; font-weight: 600; }
figure { margin: 14px 0 26px; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.92em; color: #444; margin-top: 4px; }
.na { color: #999; } .note { font-size: 0.88em; color: #444; }
.renders { display: flex; flex-wrap: wrap; gap: 12px; } .renders figure { margin: 0; max-width: 480px; }
"""


class _Raw(str):
    """Text that is already HTML (not escaped again)."""


def _fmt(v: Any, digits: int = 4) -> str:
    if isinstance(v, _Raw):
        return v
    if v is None:
        return '<span class="na">n/a</span>'
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _table(
    header: Sequence[str],
    rows: Sequence[Sequence[Any]],
    *,
    left: int = 1,
    classes: Sequence[str] | None = None,
) -> str:
    th = "".join(f'<th class="{"l" if i < left else ""}">{html.escape(h)}</th>' for i, h in enumerate(header))
    body = []
    for r, row in enumerate(rows):
        cls = f' class="{classes[r]}"' if classes and classes[r] else ""
        tds = "".join(
            f'<td class="l">{html.escape(str(v))}</td>' if i < left else f"<td>{_fmt(v)}</td>"
            for i, v in enumerate(row)
        )
        body.append(f"<tr{cls}>{tds}</tr>")
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


def _comparison(metrics: Mapping[str, Any]) -> str:
    header = [
        "predictor",
        "MSE all",
        "MSE joints",
        "MSE touch",
        "joint RMSE (deg) thesis",
        "joint RMSE (deg) lsq",
        "AUROC macro",
        "AP macro",
        "F1 micro @0.5",
        "F1 macro @0.5",
        "threshold (train)",
        "F1 micro @best",
        "F1 macro @best",
        "anticipation median (ms)",
    ]
    rows, classes = [], []

    def add(name: str, e: Mapping[str, Any], cls: str = "") -> None:
        if not e.get("available", True):
            rows.append([name, *([None] * (len(header) - 1))])
            classes.append(cls)
            return
        m = e.get("test_mse") or {}
        rows.append(
            [
                name,
                m.get("all"),
                m.get("joints"),
                m.get("touch"),
                e.get("joint_rmse_deg_mean"),
                e.get("joint_rmse_deg_mean_lsq"),
                e.get("touch_auroc_macro"),
                e.get("touch_ap_macro"),
                e.get("touch_f1_micro_at_0.5"),
                e.get("touch_f1_macro_at_0.5"),
                e.get("touch_best_threshold_from_train"),
                e.get("touch_f1_micro_at_best"),
                e.get("touch_f1_macro_at_best"),
                e.get("anticipation_ms_median"),
            ]
        )
        classes.append(cls)

    recipe = (metrics.get("model") or {}).get("recipe")
    add(
        f"model ({recipe})",
        {
            "test_mse": metrics.get("test_mse"),
            "joint_rmse_deg_mean": (metrics.get("joint_rmse_deg") or {}).get("mean"),
            "joint_rmse_deg_mean_lsq": (metrics.get("joint_rmse_deg_lsq") or {}).get("mean"),
            "touch_auroc_macro": metrics.get("touch_auroc_macro"),
            "touch_ap_macro": metrics.get("touch_ap_macro"),
            "touch_f1_micro_at_0.5": metrics.get("touch_f1_micro"),
            "touch_f1_macro_at_0.5": metrics.get("touch_f1_macro"),
            "touch_best_threshold_from_train": metrics.get("touch_best_threshold_from_train"),
            "touch_f1_micro_at_best": metrics.get("touch_f1_micro_best"),
            "touch_f1_macro_at_best": metrics.get("touch_f1_macro_best"),
            "anticipation_ms_median": metrics.get("anticipation_ms_median"),
        },
        "main",
    )
    for name, e in (metrics.get("others") or {}).items():
        add(f"model {name} ({e.get('recipe')})", e)
    for name, e in (metrics.get("baselines") or {}).items():
        add(f"baseline: {name}", e)
    notes = []
    for name, e in {**(metrics.get("others") or {}), **(metrics.get("baselines") or {})}.items():
        if not e.get("available", True):
            notes.append(f"<li>{html.escape(name)}: unavailable ({html.escape(str(e.get('reason')))})</li>")
        elif e.get("notes"):
            notes.append(f"<li>{html.escape(name)}: {html.escape(str(e['notes']))}</li>")
    return _table(header, rows, classes=classes) + (
        f'<ul class="note">{"".join(notes)}</ul>' if notes else ""
    )


def write_report(
    path: str | os.PathLike[str],
    metrics: Mapping[str, Any],
    out_dir: str | os.PathLike[str],
    figures: Mapping[str, tuple[str, str]],
) -> Path:
    """Write the HTML report of ``metrics`` to ``path``; images are read from ``out_dir``.

    ``figures``: figure key -> (file name, caption), in display order; a figure that metrics records as
    missing is shown as a line with the reason.
    """
    out = Path(out_dir)
    m = metrics
    ds = m.get("dataset") or {}
    model = m.get("model") or {}
    parts: list[str] = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>bodyschema evaluation</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>bodyschema: evaluation of the forward model</h1>",
        f"<p>Model <code>{html.escape(str(model.get('path')))}</code> (recipe "
        f"<b>{html.escape(str(model.get('recipe')))}</b>) on dataset "
        f"<code>{html.escape(str(ds.get('path')))}</code>: {_fmt(ds.get('pairs'))} learning pairs, "
        f"{_fmt(ds.get('train_pairs'))} train / {_fmt(ds.get('test_pairs'))} test in "
        f"{_fmt(ds.get('test_trajectories'))} test trajectories ({_fmt(ds.get('test_touching_pairs'))} "
        "test pairs touch). bodyschema " + html.escape(str(m.get("bodyschema_version"))) + ".</p>",
        "<h2>Summary: model, other models and baselines (test pairs)</h2>",
        _comparison(m),
        '<p class="note">MSE: eq. 4.2 per output neuron (joint codes of the model\'s codec + 42 touch). '
        "Joint RMSE: decoded next-state angles, mean over the 14 joints. Macro means are over the regions "
        f"with positives in test ({_fmt(m.get('touch_auroc_defined_regions'))} of 42). The best threshold is "
        "chosen on the training pairs (max micro F1) and applied to test.</p>",
    ]
    # anticipation and zero action
    a = m.get("anticipation") or {}
    z = m.get("zero_action") or {}
    ab = m.get("anticipation_at_best_threshold") or {}
    t_best = m.get("touch_best_threshold_from_train")
    thr = "n/a" if t_best is None else f"{t_best:.2f}"
    parts += [
        "<h2>Anticipation of touch and touch from posture</h2>",
        _table(
            ["measure", "value"],
            [
                ["touch onsets in test trajectories", a.get("n_onsets")],
                ["predicted (at or after onset, within the touch)", a.get("n_predicted")],
                ["never predicted", a.get("n_never_predicted")],
                ["predicted early / late", f"{a.get('n_early')} / {a.get('n_late')}"],
                ["lead median (ms; negative = late)", a.get("median_ms")],
                [
                    "lead 25th / 75th percentile (ms)",
                    _Raw(f"{_fmt(a.get('q25_ms'))} / {_fmt(a.get('q75_ms'))}"),
                ],
                [
                    f"lead median at the train-chosen threshold {thr} (ms)",
                    ab.get("median_ms"),
                ],
                ["never predicted at that threshold", ab.get("n_never_predicted")],
                ["zero action: touching test postures", z.get("n_postures")],
                ["zero action: region accuracy (p > 0.5 vs actual)", z.get("region_accuracy")],
                ["zero action: exact match of all 42", z.get("exact_match")],
                ["zero action: any-touch hit rate", z.get("any_touch_hit_rate")],
                ["zero action: recall of touched regions", z.get("touched_region_recall")],
            ],
        ),
    ]
    # joints
    rm, ma = m.get("joint_rmse_deg") or {}, m.get("joint_mae_deg") or {}
    rl, ml = m.get("joint_rmse_deg_lsq") or {}, m.get("joint_mae_deg_lsq") or {}
    names = [k for k in rm if k != "mean"]
    parts += [
        "<h2>Decoded next joint state: error per joint (deg, test pairs)</h2>",
        _table(
            ["joint", "MAE thesis", "RMSE thesis", "MAE lsq", "RMSE lsq"],
            [[n, ma.get(n), rm.get(n), ml.get(n), rl.get(n)] for n in [*names, "mean"]],
        ),
    ]
    # figures
    parts.append("<h2>Figures</h2>")
    figs = m.get("figures") or {}
    unavailable = m.get("unavailable") or {}
    for key, (_fname, caption) in figures.items():
        f = figs.get(key)
        if f and (out / f).is_file():
            parts.append(
                f"<figure>{_img(out / f, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
        else:
            why = unavailable.get(key, "not drawn")
            parts.append(f'<p class="na">{html.escape(caption)}: not available ({html.escape(str(why))})</p>')
        if key == "skin_map":
            parts.append(_region_table(m.get("touch_per_region") or []))
    # renders
    parts.append("<h2>Touch postures rendered by the simulator</h2>")
    renders = m.get("renders") or []
    if renders:
        parts.append('<div class="renders">')
        for r in renders:
            f = out / r["file"]
            if f.is_file():
                cap = (
                    f"test pair {r['pair']} (trajectory {r['trajectory']}): "
                    f"{', '.join(r.get('touching_regions') or []) or 'no region'}"
                )
                parts.append(f"<figure>{_img(f, cap)}<figcaption>{html.escape(cap)}</figcaption></figure>")
        parts.append("</div>")
    else:
        parts.append(
            f'<p class="na">not available ({html.escape(str(unavailable.get("renders", "none")))})</p>'
        )
    # variants, unavailable, notes, timing
    var = m.get("variants") or {}
    if var:
        parts.append("<h2>Variant models (Figs. 4.3, 4.5)</h2>")
        parts.append(
            _table(
                ["variant", "source", "epochs", "final train MSE", "final test MSE", "training (s)", "note"],
                [
                    [
                        k,
                        str(v.get("source")),
                        v.get("epochs"),
                        v.get("final_train_mse"),
                        v.get("final_test_mse"),
                        v.get("seconds"),
                        str(v.get("error") or ""),
                    ]
                    for k, v in var.items()
                ],
                left=2,
            )
        )
    if unavailable:
        parts.append("<h2>Not available in this run</h2><ul>")
        parts += [f"<li><b>{html.escape(k)}</b>: {html.escape(str(v))}</li>" for k, v in unavailable.items()]
        parts.append("</ul>")
    parts.append("<h2>Notes</h2><ul class='note'>")
    parts += [f"<li>{html.escape(n)}</li>" for n in m.get("notes") or []]
    parts.append("</ul>")
    timing = m.get("timing_s") or {}
    if timing:
        parts.append(
            "<p class='note'>Evaluation time (s): "
            + ", ".join(f"{html.escape(k)} {v}" for k, v in timing.items())
            + "</p>"
        )
    parts.append("</body></html>\n")
    path = Path(path)
    with atomic_open(path) as fh:
        fh.write("\n".join(parts))
    return path


def _region_table(rows: Sequence[Mapping[str, Any]]) -> str:
    return "<h3>Per-region touch on the test pairs</h3>" + _table(
        ["#", "region", "positives", "actual rate", "predicted rate", "AUROC", "AP", "F1 @0.5"],
        [
            [
                str(r.get("region")),
                r.get("name"),
                r.get("positives"),
                r.get("rate"),
                r.get("predicted_rate"),
                r.get("auroc"),
                r.get("ap"),
                r.get("f1"),
            ]
            for r in rows
        ],
        left=2,
    )

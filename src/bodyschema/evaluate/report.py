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
from bodyschema.coding import DECODERS
from bodyschema.evaluate.metrics import REGION_KINDS
from bodyschema.evaluate.taxels import PARTS
from bodyschema.model.thresholds import ONSET_RECALL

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


#: Columns of the summary table: (label, key in a predictor's summary, digits, higher is better or None).
_COLUMNS: tuple[tuple[str, str, int, bool | None], ...] = (
    ("MSE all", "test_mse.all", 3, False),
    ("next-joint RMSE (deg)", "joint_rmse_deg_mean", 3, False),
    *((f"RMSE {d} dec.", f"joint_rmse_deg_mean_{d}", 3, False) for d in DECODERS),
    ("AUROC macro", "touch_auroc_macro", 4, True),
    ("AP macro", "touch_ap_macro", 3, True),
    ("F1 macro @0.5", "touch_f1_macro_at_0.5", 3, True),
    ("F1 macro @own thr.", "touch_f1_macro", 3, True),
    ("F1 micro @own thr.", "touch_f1_micro", 3, True),
    ("onsets predicted", "onset_rate", 3, True),
    ("anticipation median (ms)", "anticipation_ms_median", 4, None),
    ("fit (s)", "fit_s", 3, None),
)


def _get(e: Mapping[str, Any], key: str) -> Any:
    """``e[key]``, or for a dotted key with no such entry (``test_mse.all``) the nested value."""
    if key in e:
        return e[key]
    for part in key.split("."):
        e = e.get(part) if isinstance(e, Mapping) else None
        if e is None:
            return None
    return e


def summary_table(predictors: Mapping[str, Mapping[str, Any]], best: str | None) -> str:
    """The table of every scored predictor (the rows of ``metrics["predictors"]``): the best one's row
    marked, and in each column the best value among the non-oracle predictors in bold."""
    names = list(predictors)
    best_cell: dict[str, float] = {}
    for _label, key, _d, higher in _COLUMNS:
        vals = [
            _get(predictors[n], key)
            for n in names
            if predictors[n].get("available") and predictors[n].get("kind") != "oracle"
        ]
        vals = [v for v in vals if isinstance(v, int | float)]
        if vals and higher is not None:
            best_cell[key] = max(vals) if higher else min(vals)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in ("predictor", "kind", *(c[0] for c in _COLUMNS)))
    rows = []
    for n in names:
        e = predictors[n]
        cls = ' class="main"' if n == best else ""
        label = html.escape(n) + (" &#9733; best" if n == best else "")
        cells = [f'<td class="l">{label}</td>', f'<td class="l">{html.escape(str(e.get("kind", "")))}</td>']
        for _label, key, digits, _h in _COLUMNS:
            v = _get(e, key) if e.get("available") else None
            text = _fmt(v, digits)
            if key in best_cell and v is not None and e.get("kind") != "oracle" and v == best_cell[key]:
                text = f"<b>{text}</b>"
            cells.append(f"<td>{text}</td>")
        rows.append(f"<tr{cls}>{''.join(cells)}</tr>")
    notes = []
    for n in names:
        e = predictors[n]
        if not e.get("available", True):
            notes.append(f"<li>{html.escape(n)}: unavailable ({html.escape(str(e.get('reason')))})</li>")
        elif e.get("notes"):
            notes.append(f"<li>{html.escape(n)}: {html.escape(str(e['notes']))}</li>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>" + (
        f'<ul class="note">{"".join(notes)}</ul>' if notes else ""
    )


def _curve_table(rows: Sequence[Mapping[str, Any]]) -> str:
    cols = [
        ("model", "model"),
        ("experience (h)", "hours"),
        ("training pairs", "train_pairs"),
        ("RMSE (deg)", "joint_rmse_deg_mean"),
        ("AUROC", "touch_auroc_macro"),
        ("AP", "touch_ap_macro"),
        ("AP fingertips", "touch_ap_fingertip"),
        ("AP palms", "touch_ap_palm"),
        ("AP forearms", "touch_ap_forearm"),
        ("F1 @thr.", "touch_f1_macro"),
        ("onsets", "onset_rate"),
        ("taxel AUROC", "taxel_auroc_macro"),
        ("localization median (mm)", "localization_mm_median"),
        ("localization p90 (mm)", "localization_mm_p90"),
        ("train (s)", "train_s"),
    ]
    # the taxel columns only where some point has them
    taxel_keys = ("taxel", "localization")
    cols = [c for c in cols if not c[1].startswith(taxel_keys) or any(r.get(c[1]) for r in rows)]
    return _table(
        [label for label, _k in cols],
        [[str(r.get(k)) if k == "model" else r.get(k) for _label, k in cols] for r in rows],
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
    parts: list[str] = [
        *_header(m),
        *_tables(m),
        *_figures(m, out, figures),
        *_renders(m, out),
        *_variants(m),
        *_closing(m),
    ]
    path = Path(path)
    with atomic_open(path) as fh:
        fh.write("\n".join(parts))
    return path


def _header(m: Mapping[str, Any]) -> list[str]:
    """The page's head, what was evaluated on what, and the summary table of every predictor."""
    ds = m.get("dataset") or {}
    model = m.get("model") or {}
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>bodyschema evaluation</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>bodyschema: evaluation of the forward model</h1>",
        f"<p>Main model <b>{html.escape(str(model.get('name')))}</b>, "
        f"<code>{html.escape(str(model.get('path')))}</code> (recipe "
        f"<b>{html.escape(str(model.get('recipe')))}</b>) on dataset "
        f"<code>{html.escape(str(ds.get('path')))}</code>: {_fmt(ds.get('pairs'))} learning pairs, "
        f"{_fmt(ds.get('train_pairs'))} train / {_fmt(ds.get('test_pairs'))} test in "
        f"{_fmt(ds.get('test_trajectories'))} test trajectories ({_fmt(ds.get('test_touching_pairs'))} "
        "test pairs touch). bodyschema " + html.escape(str(m.get("bodyschema_version"))) + ".</p>",
        "<h2>Summary: every predictor, scored one way (test pairs)</h2>",
        summary_table(m.get("predictors") or {}, m.get("best")),
        '<p class="note">MSE: eq. 4.2 per output neuron (joint codes of the model\'s codec + 42 touch). '
        "Joint RMSE: decoded next-state angles (each predictor's own decoder), mean over the 14 joints. "
        "Macro means are over the regions with positives in test "
        f"({_fmt(m.get('touch_auroc_defined_regions'))} of 42). Touch decisions use each predictor's own "
        "per-region thresholds, chosen on training data only (F1-best of those that catch "
        f"{ONSET_RECALL:.0%} of the region's touch onsets there). Onsets: share of per-region touch "
        "onsets with a predicted touch within one record. Best: "
        f"{html.escape(str(m.get('best_rule', '')))}.</p>",
        *_kind_table(m.get("predictors") or {}),
    ]


def _kind_table(predictors: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Each predictor's touch AP and AUROC macro over each kind of region (``touch_by_kind``), with the
    regions touched in test and their positive pairs (the same test labels for every predictor: the
    first one's counts)."""
    rows, counts = [], {}
    for name, e in predictors.items():
        by = e.get("touch_by_kind") if e.get("available") else None
        if not by:
            continue
        counts = counts or by
        rows.append([name, *((by.get(k) or {}).get(w) for k in REGION_KINDS for w in ("ap", "auroc"))])
    if not rows:
        return []
    said = "; ".join(
        f"{k}s: {_fmt((counts.get(k) or {}).get('regions'))} regions, "
        f"{_fmt((counts.get(k) or {}).get('positives'))} positive pairs"
        for k in REGION_KINDS
    )
    head = ["predictor", *(f"{k}s {w}" for k in REGION_KINDS for w in ("AP", "AUROC"))]
    return [
        "<h3>Touch by kind of region</h3>",
        f"<p>AP and AUROC macro over the regions of each kind touched in the test pairs ({said}).</p>",
        _table(head, rows),
    ]


def _tables(m: Mapping[str, Any]) -> list[str]:
    """The experience curve, the further datasets' tables, the main model's touch onsets, anticipation
    (ms) and zero-action touch, and its next-joint errors per joint (deg)."""
    parts: list[str] = []
    if m.get("curve"):
        parts += ["<h2>Experience curve</h2>", _curve_table(m["curve"])]
    for label, g in (m.get("further") or {}).items():
        parts += [
            f"<h2>The models on a further dataset: {html.escape(label)}</h2>",
            f"<p>{html.escape(str(g.get('path')))}: {_fmt(g.get('test_pairs'))} test pairs in "
            f"{_fmt(g.get('test_trajectories'))} trajectories, none seen in training.</p>",
            summary_table(g.get("predictors") or {}, None),
        ]
    return [*parts, *_taxel_tables(m), *_touch_table(m), *_joint_table(m)]


def _taxel_tables(m: Mapping[str, Any]) -> list[str]:
    """Touch at taxel resolution (a dataset prepared with ``--taxels``): per predictor, the per-taxel
    AUROC/AP and the localization error (mm) of the test touches from its taxels and from its regions'
    centres, overall, at the onsets and per skin part."""
    level = m.get("taxel_level") or {}
    if not level:
        return []

    def loc(e: Mapping[str, Any], key: str, what: str, p: str) -> Any:
        return ((e.get(key) or {}).get(what) or {}).get(p)

    rows, part_rows = [], []
    for name, e in level.items():
        t = e.get("taxels") or {}
        rows.append(
            [
                name,
                t.get("auroc_macro"),
                t.get("ap_macro"),
                t.get("n_touched"),
                *(loc(e, k, w, p) for k in _LOCS for w in ("all", "onset") for p in ("p50_mm", "p90_mm")),
                loc(e, "region_localization", "all", "n"),
            ]
        )
        for key, how in (("localization", "taxels"), ("region_localization", "region centres")):
            parts = (e.get(key) or {}).get("parts") or {}
            if parts:
                part_rows.append(
                    [f"{name}, {how}", *(_Raw(_part_cell(parts.get(n) or {})) for n in _PART_NAMES)]
                )
    return [
        "<h2>Touch at taxel resolution</h2>",
        "<p>Per-taxel AUROC and AP: macro over the taxels touched in the test pairs. Localization: the "
        "distance (mm) from each test touch's actual centre (the mean of the part's firing taxels, in its "
        "link's frame) to the predicted one (the score-weighted mean of the part's taxels, or of its "
        "regions' centres); a touch whose part gets no score counts as an infinite error.</p>",
        _table(_TAXEL_HEADER, rows),
        "<p>Per skin part: median / 90th percentile (mm), and the touches.</p>",
        _table(["predictor", *_PART_NAMES], part_rows),
    ]


_LOCS = ("localization", "region_localization")
_TAXEL_HEADER = (
    "predictor", "taxel AUROC", "taxel AP", "taxels touched", "median (mm)", "p90 (mm)", "onset median",
    "onset p90", "region centres: median", "p90", "onset median", "onset p90", "touches",
)  # fmt: skip
_PART_NAMES = tuple(name for name, _part in PARTS)


def _part_cell(s: Mapping[str, Any]) -> str:
    return f"{_fmt(s.get('p50_mm'), 3)} / {_fmt(s.get('p90_mm'), 3)} ({_fmt(s.get('n'))})"


def _touch_table(m: Mapping[str, Any]) -> list[str]:
    """The main model's touch onsets, anticipation (lead, ms) and touch with zero action."""
    model = m.get("model") or {}
    a = m.get("anticipation") or {}
    z = m.get("zero_action") or {}
    o = m.get("onsets") or {}
    return [
        f"<h2>Touch onsets, anticipation and touch from posture ({html.escape(str(model.get('name')))})</h2>",
        _table(
            ["measure", "value"],
            [
                ["per-region touch onsets in test trajectories", o.get("n_onsets")],
                ["of them predicted within one record (at the stored thresholds)", o.get("n_hit")],
                [
                    "share predicted: pooled / mean over regions",
                    _Raw(f"{_fmt(o.get('rate'))} / {_fmt(o.get('macro'))}"),
                ],
                ["any-region touch onsets", a.get("n_onsets")],
                ["predicted (at or after onset, within the touch)", a.get("n_predicted")],
                ["never predicted", a.get("n_never_predicted")],
                ["predicted early / late", f"{a.get('n_early')} / {a.get('n_late')}"],
                ["lead median (ms; negative = late)", a.get("median_ms")],
                [
                    "lead 25th / 75th percentile (ms)",
                    _Raw(f"{_fmt(a.get('q25_ms'))} / {_fmt(a.get('q75_ms'))}"),
                ],
                ["zero action: touching test postures", z.get("n_postures")],
                ["zero action: region accuracy (at the stored thresholds)", z.get("region_accuracy")],
                ["zero action: exact match of all 42", z.get("exact_match")],
                ["zero action: any-touch hit rate", z.get("any_touch_hit_rate")],
                ["zero action: recall of touched regions", z.get("touched_region_recall")],
            ],
        ),
    ]


def _joint_table(m: Mapping[str, Any]) -> list[str]:
    """The main model's decoded next-joint MAE and RMSE (deg) per joint and mean, by each decoder."""
    dec = m.get("joint_errors_by_decoder") or {}
    names = list(((dec.get("thesis") or {}).get("rmse_deg") or {}).keys())

    def _je(e: Mapping[str, Any], kind: str, n: str) -> Any:
        return e.get(f"{kind}_mean") if n == "mean" else (e.get(f"{kind}_deg") or {}).get(n)

    return [
        "<h2>Decoded next joint state: error per joint (deg, test pairs)</h2>",
        _table(
            ["joint", *(f"{k} {d}" for d in dec for k in ("MAE", "RMSE"))],
            [[n, *(_je(dec[d], k, n) for d in dec for k in ("mae", "rmse"))] for n in [*names, "mean"]],
        ),
    ]


def _figures(m: Mapping[str, Any], out: Path, figures: Mapping[str, tuple[str, str]]) -> list[str]:
    """Each figure drawn (embedded, with its caption) or the reason it is not; the per-region table
    after the skin map."""
    parts = ["<h2>Figures</h2>"]
    figs = m.get("figures") or {}
    unavailable = m.get("unavailable") or {}
    for key, (_fname, caption) in figures.items():
        if key not in figs:
            continue  # not asked for (the experience curve without a curve)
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
    return parts


def _renders(m: Mapping[str, Any], out: Path) -> list[str]:
    """The simulator's renders, one touching test posture a row (each hand geometry in it), or why
    there are none."""
    parts = ["<h2>Touch postures rendered by the simulator</h2>"]
    renders = m.get("renders") or []
    if not renders:
        why = (m.get("unavailable") or {}).get("renders", "none")
        return [*parts, f'<p class="na">not available ({html.escape(str(why))})</p>']
    parts.append(
        "<p>One touching test posture per row, drawn with each hand geometry of the simulator: "
        "<code>urdf</code> (the icub-models hands) and <code>icub_sim</code> (iCub_SIM's boxes and "
        "cylinders). The touching regions are the dataset's labels.</p>"
    )
    by_pair: dict[int, list[Mapping[str, Any]]] = {}
    for r in renders:
        by_pair.setdefault(int(r["pair"]), []).append(r)
    for row in by_pair.values():
        parts.append('<div class="renders">')
        for r in row:
            f = out / r["file"]
            if f.is_file():
                hands = r.get("hands", "urdf")
                own = " (the dataset's)" if r.get("dataset_hands") else ""
                cap = (
                    f"test pair {r['pair']} (trajectory {r['trajectory']}), {hands} hands{own}: "
                    f"{', '.join(r.get('touching_regions') or []) or 'no region'}"
                )
                parts.append(f"<figure>{_img(f, cap)}<figcaption>{html.escape(cap)}</figcaption></figure>")
        parts.append("</div>")
    return parts


def _variants(m: Mapping[str, Any]) -> list[str]:
    """The variant models of Figs. 4.3/4.5: source, epochs, final MSE (eq. 4.2), training time (s)."""
    var = m.get("variants") or {}
    if not var:
        return []
    return [
        "<h2>Variant models (Figs. 4.3, 4.5)</h2>",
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
        ),
    ]


def _closing(m: Mapping[str, Any]) -> list[str]:
    """What was not available in this run, the notes, the evaluation's wall time per step (s), and the
    page's end."""
    parts: list[str] = []
    unavailable = m.get("unavailable") or {}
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
    return parts


def _region_table(rows: Sequence[Mapping[str, Any]]) -> str:
    return "<h3>Per-region touch on the test pairs</h3>" + _table(
        [
            "#",
            "region",
            "positives",
            "actual rate",
            "predicted rate",
            "AUROC",
            "AP",
            "F1 @0.5",
            "threshold",
            "F1 @thr.",
        ],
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
                r.get("threshold"),
                r.get("f1_at_threshold"),
            ]
            for r in rows
        ],
        left=2,
    )


def text_table(metrics: Mapping[str, Any]) -> str:
    """The summary table of ``metrics["predictors"]`` as plain text, for a terminal: one row per
    predictor, the best marked with ``*``; on a dataset with per-taxel bits, also each predictor's
    median localization error (mm), from its taxels and from its regions' centres."""
    cols: tuple[tuple[str, str, int], ...] = (
        ("next-joint RMSE deg", "joint_rmse_deg_mean", 3),
        ("AUROC", "touch_auroc_macro", 4),
        ("AP", "touch_ap_macro", 3),
        ("F1 @thr", "touch_f1_macro", 3),
        ("F1 @0.5", "touch_f1_macro_at_0.5", 3),
        ("onsets", "onset_rate", 3),
    )
    preds = metrics.get("predictors") or {}
    if metrics.get("taxel_level"):
        cols = (
            *cols,
            ("taxel AUROC", "taxel_auroc_macro", 4),
            ("where mm, taxels", "localization_mm_median", 3),
            ("where mm, regions", "region_localization_mm_median", 3),
        )
    best = metrics.get("best")
    width = max([len("predictor"), *(len(n) + 2 for n in preds)])
    lines = ["predictor".ljust(width) + "".join(f"{c[0]:>21}" for c in cols)]
    for n, e in preds.items():
        label = f"{n} *" if n == best else n
        if not e.get("available", True):
            lines.append(label.ljust(width) + f"  unavailable: {e.get('reason')}")
            continue
        cells = []
        for _h, key, digits in cols:
            v = _get(e, key)
            cells.append(f"{'n/a' if v is None else f'{v:.{digits}g}':>21}")
        lines.append(label.ljust(width) + "".join(cells))
    lines.append(f"* best: {metrics.get('best_rule', '')}")
    return "\n".join(lines)

"""Summaries of a sweep's output folder: heatmaps, histograms and a Markdown table.

:func:`write_report` reads ``DIR/sweep.json`` and the Parquet parts and writes, into
``DIR/figures`` and ``DIR/report.md``:

- a **heatmap** over two grid axes (``[report].heatmap``: ``x``, ``y``, ``metric`` and
  optionally ``over``, which divides: e.g. IAE variant / IAE traditional; default: the last
  two grid axes and the first law's IAE, over the second law's in a comparison). Any further
  grid axis gives one panel per value. Cells whose point diverged are crossed out (×),
  cells where a law did not settle (‖q̃‖ ≥ 0.01 rad at the end) are hatched: the
  non-converging region;
- **histograms** of Monte-Carlo metrics (``[report].histograms``; default: the IAE and the
  tail RMS error of every law when the sweep has random draws), one panel per metric with
  every law overlaid;
- a short **Markdown table**: counts by status, then one row per point (grid sweeps up to
  ``MAX_TABLE_ROWS`` points) or mean/std/min/median/p95/max per metric (Monte-Carlo).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vatc.outputs import atomic_write_text, safe_file_name
from vatc.sweep.options import STATUSES
from vatc.sweep.results import read_manifest, read_results

MAX_TABLE_ROWS = 64


def _fmt(value: object) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        if value != 0 and (abs(value) >= 1e4 or abs(value) < 1e-3):
            return f"{value:.3g}"
        return f"{value:.4g}"
    if isinstance(value, str) and value.startswith("["):
        return value.replace(" ", "")
    return str(value)


def _label(manifest: Mapping, key: str) -> str:
    for item in [*manifest["axes"], *manifest["draws"]]:
        if item["key"] == key and item.get("label"):
            return item["label"]
    return key


def default_heatmap(manifest: Mapping) -> dict | None:
    """The heatmap drawn without a ``[report].heatmap``: last two grid axes, first law's IAE
    (over the second law's in a comparison); ``None`` with fewer than two grid axes."""
    axes = [a for a in manifest["axes"] if len(a["values"]) > 1]
    laws = manifest["laws"]
    if len(axes) < 2 or not laws or f"{laws[0]}.iae" not in manifest["metrics"]:
        return None
    heat = {"x": axes[-1]["key"], "y": axes[-2]["key"], "metric": f"{laws[0]}.iae"}
    if len(laws) > 1 and f"{laws[1]}.iae" in manifest["metrics"]:
        heat["over"] = f"{laws[1]}.iae"
    return heat


def default_histograms(manifest: Mapping) -> list[str]:
    """The Monte-Carlo histograms drawn without ``[report].histograms``."""
    if not manifest["draws"]:
        return []
    wanted = ("iae", "tail_rms_error")
    return [c for m in wanted for c in manifest["metrics"] if c.split(".", 1)[-1] == m]


def _not_settled(row: Mapping, laws: Sequence[str]) -> bool:
    return any(
        f"{law}.settling_time" in row and row[f"{law}.settling_time"] is None for law in laws
    )


def heatmap(rows: list[dict], manifest: Mapping, spec: Mapping, path: Path) -> Path:
    """The heatmap of ``spec`` (x, y, metric, over) into ``path``; see the module docstring."""
    from vatc.simulation.plots import pyplot, save_figure

    plt = pyplot()
    axes = {a["key"]: a["values"] for a in manifest["axes"]}
    xs, ys = axes[spec["x"]], axes[spec["y"]]
    others = [k for k in axes if k not in (spec["x"], spec["y"]) and len(axes[k]) > 1]
    facets = [()] if not others else sorted({tuple(r[k] for k in others) for r in rows})
    fig, grid = plt.subplots(
        1, len(facets), figsize=(2.0 + 3.4 * len(facets), 4.0), squeeze=False, layout="constrained"
    )
    metric, over = spec["metric"], spec.get("over")
    values = []
    for row in rows:
        v = row.get(metric)
        if over and v is not None and row.get(over):
            v = v / row[over]
        values.append(np.nan if v is None else v)
    finite = [v for v in values if np.isfinite(v)]
    vmin, vmax = (min(finite), max(finite)) if finite else (0.0, 1.0)
    if over and finite:  # a ratio: centre the colour scale on 1
        span = max(abs(math.log(vmin)), abs(math.log(vmax)), 1e-3) if vmin > 0 else None
        if span is not None:
            vmin, vmax = math.exp(-span), math.exp(span)
    cmap = plt.get_cmap("RdBu_r" if over else "viridis")
    from matplotlib.colors import LogNorm, Normalize

    norm = LogNorm(vmin, vmax) if (over and vmin > 0) else Normalize(vmin, vmax)
    image = None
    for panel, facet in zip(grid[0], facets, strict=True):
        cells = np.full((len(ys), len(xs)), np.nan)
        for row, value in zip(rows, values, strict=True):
            if tuple(row[k] for k in others) != facet:
                continue
            i, j = ys.index(row[spec["y"]]), xs.index(row[spec["x"]])
            cells[i, j] = value
            label = _fmt(value) if np.isfinite(value) else "–"
            if row["status"] == "diverged":
                panel.plot(j, i, marker="x", color="black", markersize=26, mew=1.5)
                label += "\ndiverged"
            elif row["status"] == "error":
                label = "error"
            elif _not_settled(row, manifest["laws"]):
                panel.add_patch(
                    plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", lw=0)
                )
                label += "\nnot settled"
            shade = norm(value) if np.isfinite(value) else 0.5
            ink = "white" if over and abs(float(shade) - 0.5) > 0.3 else "black"
            panel.text(j, i, label, ha="center", va="center", fontsize=7, color=ink)
        image = panel.imshow(cells, origin="lower", cmap=cmap, norm=norm, aspect="auto")
        panel.set_xticks(range(len(xs)), [_fmt(v) for v in xs])
        panel.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
        panel.set_xlabel(_label(manifest, spec["x"]))
        panel.set_ylabel(_label(manifest, spec["y"]))
        if facet:
            panel.set_title(
                ", ".join(
                    f"{_label(manifest, k)} = {v}" for k, v in zip(others, facet, strict=True)
                ),
                fontsize=9,
            )
    what = f"{metric} / {over}" if over else metric
    fig.colorbar(image, ax=list(grid[0]), label=what, shrink=0.9)
    fig.suptitle(
        f"{manifest['name']}: {what}\n× diverged, hatched: a law did not settle", fontsize=9
    )
    return save_figure(fig, path)


def histograms(rows: list[dict], manifest: Mapping, columns: Sequence[str], path: Path) -> Path:
    """One panel per metric (laws overlaid) of the ``columns`` over the points that ran."""
    from vatc.simulation.plots import STYLES, pyplot, save_figure

    plt = pyplot()
    groups: dict[str, list[str]] = {}
    for column in columns:
        groups.setdefault(column.split(".", 1)[-1], []).append(column)
    fig, grid = plt.subplots(
        1, len(groups), figsize=(3.4 * len(groups), 3.2), squeeze=False, layout="constrained"
    )
    for panel, (metric, names) in zip(grid[0], groups.items(), strict=True):
        data = {n: [r[n] for r in rows if r.get(n) is not None] for n in names}
        every = [v for d in data.values() for v in d]
        if not every:
            panel.set_title(f"{metric}: no values")
            continue
        lo, hi = min(every), max(every)
        bins = np.linspace(lo, hi if hi > lo else lo + 1e-12, 21)
        for name, d in data.items():
            law = name.split(".", 1)[0]
            style = STYLES.get(law, {})
            panel.hist(
                d,
                bins=bins,
                histtype="step",
                lw=1.5,
                color=style.get("color"),
                linestyle=style.get("linestyle", "-"),
                label=f"{law} (n = {len(d)})",
            )
        panel.set_xlabel(metric)
        panel.set_ylabel("points")
        panel.legend(fontsize=7)
    fig.suptitle(f"{manifest['name']}: {len(rows)} points", fontsize=9)
    return save_figure(fig, path)


def markdown(rows: list[dict], manifest: Mapping, figures: Sequence[Path], folder: Path) -> str:
    """The report's Markdown text (see the module docstring)."""
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    wall = sum(r["wall_time"] or 0.0 for r in rows)
    lines = [
        f"# Sweep {manifest['name']}",
        "",
        manifest.get("description", ""),
        "",
        f"{len(rows)} of {manifest['points']} points: {counts['ok']} ok, "
        f"{counts['diverged']} diverged, {counts['error']} errors; "
        f"{wall:.1f} s of worker time.",
        "",
    ]
    report = manifest.get("report", {})
    columns = report.get("table") or manifest["metrics"][:6]
    keys = [a["key"] for a in manifest["axes"]] + [d["key"] for d in manifest["draws"]]
    if not manifest["draws"] and len(rows) <= MAX_TABLE_ROWS:
        header = [_label(manifest, k) for k in keys] + list(columns) + ["status"]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for r in rows:
            cells = [_fmt(r.get(k)) for k in keys] + [_fmt(r.get(c)) for c in columns]
            lines.append("| " + " | ".join([*cells, r["status"]]) + " |")
    else:
        lines += [
            "| metric | n | mean | std | min | median | p95 | max |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for c in columns:
            v = np.array([r[c] for r in rows if r.get(c) is not None], dtype=float)
            if v.size == 0:
                lines.append(f"| {c} | 0 | – | – | – | – | – | – |")
                continue
            stats = [v.mean(), v.std(), v.min(), np.median(v), np.percentile(v, 95), v.max()]
            lines.append(f"| {c} | {v.size} | " + " | ".join(_fmt(float(x)) for x in stats) + " |")
    reasons = sorted({r["reason"] for r in rows if r["status"] == "error"})
    if reasons:
        lines += ["", "Errors:", "", *[f"- {reason}" for reason in reasons[:10]]]
    if figures:
        lines += [""] + [f"![{p.stem}]({p.relative_to(folder).as_posix()})" for p in figures]
    return "\n".join(lines) + "\n"


def write_report(folder: str | os.PathLike) -> list[Path]:
    """Figures into ``DIR/figures`` and ``DIR/report.md``; the paths written."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    table = read_results(folder)
    rows = table.to_pylist()
    for r in rows:  # array-valued keys are JSON text in the table
        for key in [*(a["key"] for a in manifest["axes"]), *(d["key"] for d in manifest["draws"])]:
            if isinstance(r.get(key), str) and r[key].startswith("["):
                r[key] = json.dumps(json.loads(r[key]))
    figures_dir = folder / "figures"
    figures_dir.mkdir(exist_ok=True)
    figures = []
    stem = safe_file_name(manifest["name"], "sweep")  # a spec's name is the user's text
    report = manifest.get("report", {})
    heat = report.get("heatmap") or default_heatmap(manifest)
    if heat:
        figures.append(heatmap(rows, manifest, heat, figures_dir / f"{stem}-heatmap.png"))
    hist = report.get("histograms") or default_histograms(manifest)
    if hist:
        path = figures_dir / f"{stem}-histograms.png"
        figures.append(histograms(rows, manifest, hist, path))
    text = markdown(rows, manifest, figures, folder)
    atomic_write_text(folder / "report.md", lambda f: f.write(text))
    return [*figures, folder / "report.md"]

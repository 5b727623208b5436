"""A study's summary: ``DIR/summary.md`` and the figures in ``DIR/plots/``, from the results table alone.

The summary is written for a reader who has not seen the code: what was run (the base, every
axis and distribution), each metric shown with its definition (those of ``./scanner analyze``),
the report's statements of the study file beside the study's figures for the same points, and:

- grid studies: a table of every point, a metric against one axis with one line per value of a
  second axis (one panel per combination of the other axes), and a heatmap over the first two
  axes (same panels);
- Monte Carlo studies: the histogram of each metric and its 5 / 50 / 95 % quantiles (per grid
  point when there is a grid);
- both: the worst points (largest magnitude) of each metric, by id, and the failed points.

With several Monte Carlo samples per grid point, grid plots and tables show the median.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.sim.graph import format_value
from scan_nodes.study.check import Plan
from scan_nodes.study.errors import StudyError
from scan_nodes.study.spec import Axis, Study, describe

DEFAULT_METRICS = (
    "scan.steady.rms_m",
    "mirrors.large.lag_removed_error.max_deg",
    "mirrors.small.lag_removed_error.max_deg",
    "mirrors.large.phase_lag_deg",
    "mirrors.small.phase_lag_deg",
)
WORST_LISTED = 5
# Large grids (a soak's 40 x 50): a heatmap writes its cells' values only up to this many values
# an axis, a plot marks its points and names its lines only up to these counts, and ticks are
# thinned to about this many; otherwise a 2,000-point grid drew 2,000 labels on a 70-inch figure
# and writing the summary took longer than running the points.
ANNOTATED_VALUES = 16
MARKED_POINTS = 25
NAMED_LINES = 12
TICKS = 25
QUANTILES = (5, 50, 95)


def metric_definition(column: str) -> str:
    """What a metric column means, in words (from ``analyze``'s definitions)."""
    from scan_nodes.analysis.report import DEFINITIONS

    parts = column.split(".")
    if parts[0] == "mirrors" and len(parts) >= 3:
        key, rest = parts[2], parts[3:]
        unit, text, _ = DEFINITIONS.get(key, ("", "", ""))
        detail = f" ({' '.join(rest)})" if rest else ""
        return f"{parts[1]} mirror, {key}{detail}: {text}" if text else f"{parts[1]} mirror, {'.'.join(parts[2:])}"
    if parts[0] == "scan":
        unit, text, _ = DEFINITIONS["scan_distance"]
        return f"scan distance to the ideal pattern ({' '.join(parts[1:])}): {text}"
    return column


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def _fmt(value: Any) -> str:
    x = _number(value)
    if x is None:
        return "n/a" if value is None or isinstance(value, float) else str(value)
    if x == 0.0:
        return "0"
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.3e}"


def _axis_value(row: Mapping[str, Any], axis: Axis) -> str:
    if axis.named:
        return str(row.get(axis.name))
    value = row.get(axis.name)
    return axis.label_of(value) or format_value(value)


def _matches(row: Mapping[str, Any], study: Study, where: Mapping[str, Any]) -> bool:
    for name, wanted in where.items():
        axis = study.axis(name)
        if axis is None or _axis_value(row, axis) != axis.label_of(wanted):
            return False
    return True


def _median(values: Sequence[Any]) -> float | None:
    xs = [v for v in (_number(x) for x in values) if v is not None]
    return float(np.median(xs)) if xs else None


def _ok(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def _grid_cells(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, ...], list[Mapping[str, Any]]]:
    """Rows by grid combination (axis value names in axis order)."""
    cells: dict[tuple[str, ...], list[Mapping[str, Any]]] = {
        combo: [] for combo in itertools.product(*(a.labels for a in study.grid))
    }
    for row in rows:
        key = tuple(_axis_value(row, a) for a in study.grid)
        cells.setdefault(key, []).append(row)
    return cells


def _short(label: str) -> str:
    return label.replace("_controller.", " ").replace("_plant.", " ")


# ---------------------------------------------------------------------------------------- plots


def _save(fig: Any, title: str, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _ticks(labels: Sequence[str]) -> tuple[list[int], list[str]]:
    """Tick positions and labels of an axis: every value, or about :data:`TICKS` of them, first and last kept."""
    every = max(1, math.ceil(len(labels) / TICKS))
    kept = list(range(0, len(labels), every))
    last = len(labels) - 1
    if kept[-1] != last:  # the last value named too, in place of a neighbour too close to it
        if len(kept) > 1 and last - kept[-1] <= every / 2:
            kept.pop()
        kept.append(last)
    return kept, [_short(labels[i]) for i in kept]


def _plot_axes(study: Study) -> list[Axis]:
    """Grid axes by number of values, largest first (file order on ties): x axis, lines, panels."""
    return sorted(study.grid, key=lambda a: (-len(a.labels), study.grid.index(a)))


def _panels(study: Study, fixed_axes: Sequence[Axis]) -> list[dict[str, str]]:
    rest = [a for a in study.grid if a not in fixed_axes]
    return [dict(zip((a.name for a in rest), combo, strict=True)) for combo in itertools.product(*(a.labels for a in rest))] or [{}]


def _panel_title(panel: Mapping[str, str]) -> str:
    return ", ".join(f"{_short(k)} = {v}" for k, v in panel.items()) or "all points"


def _cell_value(cells: Mapping[tuple[str, ...], list[Mapping[str, Any]]], study: Study, choice: Mapping[str, str],
                metric: str) -> float:
    key = tuple(choice[a.name] for a in study.grid)
    value = _median([r.get(metric) for r in _ok(cells.get(key, []))])
    return math.nan if value is None else value


def plot_metric_vs_axis(study: Study, rows: Sequence[Mapping[str, Any]], metric: str, path: Path) -> Path | None:
    """``metric`` against the first axis, one line per value of the second, a panel per other combination."""
    import matplotlib.pyplot as plt

    if not study.grid:
        return None
    ordered = _plot_axes(study)
    x_axis = ordered[0]
    line_axis = ordered[1] if len(ordered) > 1 else None
    panels = _panels(study, [x_axis] + ([line_axis] if line_axis else []))
    cells = _grid_cells(study, rows)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels) + 1, 3.6), squeeze=False, sharey=True)
    for ax, panel in zip(axes[0], panels, strict=True):
        for line in (line_axis.labels if line_axis else [None]):
            ys = []
            for x in x_axis.labels:
                choice = {**panel, x_axis.name: x}
                if line_axis is not None and line is not None:  # both or neither
                    choice[line_axis.name] = line
                ys.append(_cell_value(cells, study, choice, metric))
            label = None if line is None or line_axis is None else f"{_short(line_axis.name)} = {line}"
            ax.plot(range(len(x_axis.labels)), ys, marker="o" if len(x_axis.labels) <= MARKED_POINTS else None, label=label)
        ax.set_xticks(*_ticks(x_axis.labels), rotation=20)
        ax.set_xlabel(_short(x_axis.name))
        title = _panel_title(panel)
        if line_axis is not None and len(line_axis.labels) > NAMED_LINES:  # a legend longer than the plot
            title += f"; a line per {_short(line_axis.name)} ({line_axis.labels[0]} .. {line_axis.labels[-1]})"
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        if line_axis is not None and len(line_axis.labels) <= NAMED_LINES:
            ax.legend(fontsize=8)
    axes[0][0].set_ylabel(metric, fontsize=8)
    return _save(fig, f"{study.name}: {metric}", path)


def plot_heatmap(study: Study, rows: Sequence[Mapping[str, Any]], metric: str, path: Path) -> Path | None:
    """``metric`` over the first two axes (one panel per combination of the others)."""
    import matplotlib.pyplot as plt

    if len(study.grid) < 2:
        return None
    xa, ya = _plot_axes(study)[:2]
    panels = _panels(study, [ya, xa])
    cells = _grid_cells(study, rows)
    grids = [np.array([[_cell_value(cells, study, {**panel, ya.name: y, xa.name: x}, metric) for x in xa.labels]
                       for y in ya.labels]) for panel in panels]
    finite = np.concatenate([g[np.isfinite(g)] for g in grids])
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    annotated = len(xa.labels) <= ANNOTATED_VALUES and len(ya.labels) <= ANNOTATED_VALUES
    # A cell wide enough for its value when values are written, else the panel about 12 x 9 inches.
    cell_w, cell_h = (1.3, 0.7) if annotated else (min(1.3, 12.0 / len(xa.labels)), min(0.7, 9.0 / len(ya.labels)))
    fig, axes = plt.subplots(1, len(panels), figsize=(cell_w * len(xa.labels) * len(panels) + 2.5, cell_h * len(ya.labels) + 2.2),
                             squeeze=False)
    for ax, panel, grid in zip(axes[0], panels, grids, strict=True):
        # One colour scale for every panel, so that panels compare by colour too.
        image = ax.imshow(grid, cmap="viridis", aspect="auto", vmin=low, vmax=high)
        for (i, j), v in np.ndenumerate(grid) if annotated else ():
            bright = np.isfinite(v) and high > low and (v - low) / (high - low) > 0.6
            ax.text(j, i, _fmt(v), ha="center", va="center", fontsize=7, color="black" if bright or not np.isfinite(v) else "white")
        ax.set_xticks(*_ticks(xa.labels), rotation=20, fontsize=8)
        ax.set_yticks(*_ticks(ya.labels), fontsize=8)
        ax.set_xlabel(_short(xa.name))
        ax.set_ylabel(_short(ya.name))
        ax.set_title(_panel_title(panel), fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.8)
    return _save(fig, f"{study.name}: {metric}", path)


def plot_histogram(study: Study, rows: Sequence[Mapping[str, Any]], metric: str, path: Path) -> Path | None:
    """Histogram of ``metric`` over the Monte Carlo samples (one outline per grid point), quantiles marked."""
    import matplotlib.pyplot as plt

    groups = _grid_cells(study, _ok(rows)) if study.grid else {(): list(_ok(rows))}
    series = {k: [v for v in (_number(r.get(metric)) for r in g) if v is not None] for k, g in groups.items()}
    series = {k: v for k, v in series.items() if v}
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    everything = np.concatenate([np.asarray(v) for v in series.values()])
    bins = np.histogram_bin_edges(everything, bins=min(30, max(5, int(math.sqrt(everything.size)))))
    for key, values in series.items():
        label = ", ".join(key) if key else None
        ax.hist(values, bins=bins.tolist(), histtype="step" if len(series) > 1 else "bar", alpha=0.8, label=label)
    if len(series) == 1:
        for q, v in zip(QUANTILES, np.percentile(everything, QUANTILES), strict=True):
            ax.axvline(v, color="k", linestyle="--", linewidth=0.8)
            ax.text(v, ax.get_ylim()[1] * 0.95, f" {q} %", fontsize=7, va="top")
    elif len(series) <= 8:
        ax.legend(fontsize=7)
    ax.set_xlabel(metric, fontsize=8)
    ax.set_ylabel("samples")
    return _save(fig, f"{study.name}: {metric}", path)


# --------------------------------------------------------------------------------------- markdown


def _claim_section(plan: Plan, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    study = plan.study
    if not study.claims:
        return []
    lines = ["## The report's statements beside the study", "",
             "Each statement of the report, then the study's points it is about and the metric that measures it "
             "(defined under *Metrics*). 'printed' is the report's figure where it gives one.", "",
             "| section | the report says | printed | points | the study's figure | study - printed |", "|---|---|---|---|---|---|"]
    for claim in study.claims:
        selected = [r for r in rows if _matches(r, study, claim.where)]
        cells = []
        for r in selected:
            free = [a for a in study.grid if a.name not in claim.where]
            label = ", ".join(f"{_short(a.name)} {_axis_value(r, a)}" for a in free) or r["id"]
            value = r.get(claim.metric) if r.get("status") == "ok" else f"failed ({r.get('error')})"
            cells.append(f"{label}: **{_fmt(value)}**")
        where = ", ".join(f"{_short(k)} {v}" for k, v in claim.where.items()) or "every point"
        study_text = f"`{claim.metric}` at {where}: " + ("; ".join(cells) if cells else "no point recorded yet")
        printed = "" if claim.printed is None else _fmt(claim.printed)
        values = [_number(r.get(claim.metric)) for r in selected if r.get("status") == "ok"]
        difference = ""
        if claim.printed is not None and len(values) == 1 and values[0] is not None:
            d = values[0] - claim.printed
            difference = f"{d:+.4g}" + (f" ({d / claim.printed:+.0%})" if claim.printed else "")
        lines.append(f"| {claim.section} | {claim.claim} | {printed} | {len(selected)} | {study_text} | {difference} |")
    return lines + [""]


def _statistic(values: Sequence[Any], which: str) -> float | None:
    xs = [v for v in (_number(x) for x in values) if v is not None]
    if not xs:
        return None
    return float(np.median(xs)) if which == "median" else float(np.percentile(xs, 95))


THRESHOLD_STATISTICS = ("median", "95 % quantile")


def threshold_answers(study: Study, rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For every combination of the other axes, metric and statistic (median, 95 % quantile over the
    samples): the first value of ``threshold.axis`` from which on every later value keeps the
    statistic within ``within`` of the reference's at the same values of the other axes."""
    th = study.threshold
    if th is None:
        return []
    cells = _grid_cells(study, _ok(rows))
    search = study.axis(th.axis)
    ref_axis = study.axis(th.reference_axis)
    if search is None or ref_axis is None:  # the study file's check refuses a threshold on an unknown axis
        raise StudyError(f"threshold: axes {th.axis!r} and {th.reference_axis!r} must be axes of the study's grid")
    others = [a for a in study.grid if a.name not in (th.axis, th.reference_axis)]
    answers = []
    for combo in itertools.product(*(a.labels for a in others)):
        fixed = dict(zip((a.name for a in others), combo, strict=True))

        def stat(value: str, ref_value: str, metric: str, which: str, fixed: dict[str, str] = fixed) -> float | None:
            choice = {**fixed, th.axis: value, th.reference_axis: ref_value}  # fixed: this iteration's, bound as a default
            key = tuple(choice[a.name] for a in study.grid)
            return _statistic([r.get(metric) for r in cells.get(key, [])], "median" if which == "median" else "p95")

        for candidate in (v for v in ref_axis.labels if v != th.reference_value):
            for metric in th.metrics:
                for which in THRESHOLD_STATISTICS:
                    ok_from: str | None = None
                    ratios = []
                    for value in search.labels:
                        ours, reference = stat(value, candidate, metric, which), stat(value, th.reference_value, metric, which)
                        within = ours is not None and reference is not None and ours <= (1.0 + th.within) * reference
                        ratios.append(None if ours is None or not reference else ours / reference)
                        if within and ok_from is None:
                            ok_from = value
                        elif not within:
                            ok_from = None
                    answers.append({"other": fixed, "candidate": candidate, "metric": metric, "statistic": which,
                                    "from": ok_from, "ratios": ratios})
    return answers


def _threshold_section(study: Study, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    th = study.threshold
    if th is None or not _ok(rows):
        return []
    search = study.axis(th.axis)
    if search is None:
        raise StudyError(f"threshold: axis {th.axis!r} must be an axis of the study's grid")
    lines = ["## Threshold", "",
             f"The first `{th.axis}` value (in the order {', '.join(search.labels)}) from which on `{th.reference_axis}` = X keeps "
             f"the statistic of each metric over the samples within {th.within:.0%} of `{th.reference_axis}` = "
             f"{th.reference_value} at the same other values; 'never' when the last value is not within. The ratios "
             f"to the reference are listed in the axis' order.", "",
             f"| {' | '.join(_short(a.name) for a in study.grid if a.name not in (th.axis, th.reference_axis))} | "
             f"{_short(th.reference_axis)} | metric | statistic | within from | ratio to {th.reference_value} |",
             "|---" * (5 + len(study.grid) - 2) + "|"]
    for a in threshold_answers(study, rows):
        ratios = ", ".join("n/a" if r is None else f"{r:.3f}" for r in a["ratios"])
        lines.append(f"| {' | '.join(a['other'].values())} | {a['candidate']} | `{a['metric']}` | {a['statistic']} | "
                     f"**{a['from'] or 'never'}** | {ratios} |")
    return lines + [""]


def _metrics_section(metrics: Sequence[str]) -> list[str]:
    lines = ["## Metrics", ""]
    lines += [f"- `{m}`: {metric_definition(m)}" for m in metrics]
    return lines + [""]


def _grid_table(study: Study, rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> list[str]:
    if not study.grid:
        return []
    cells = _grid_cells(study, rows)
    heads = [_short(a.name) for a in study.grid] + [f"`{m}`" for m in metrics]
    median = " (median over the samples)" if study.monte_carlo else ""
    lines = [f"## Every grid point{median}", "", "| id | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for combo, group in cells.items():
        ids = ", ".join(sorted({r['id'].split('-')[0] for r in group})) or "not run"
        ok = _ok(group)
        values = [_fmt(_median([r.get(m) for r in ok])) if ok else ("failed" if group else "-") for m in metrics]
        lines.append(f"| {ids} | " + " | ".join(list(combo) + values) + " |")
    return lines + [""]


def _quantile_section(study: Study, rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> list[str]:
    if study.monte_carlo is None:
        return []
    groups = _grid_cells(study, _ok(rows)) if study.grid else {(): list(_ok(rows))}
    lines = ["## Monte Carlo: 5 / 50 / 95 % quantiles", "",
             "| " + ("grid point | " if study.grid else "") + "metric | samples | 5 % | 50 % | 95 % | min | max |",
             "|---" * (7 + (1 if study.grid else 0)) + "|"]
    for key, group in groups.items():
        for m in metrics:
            xs = np.array([v for v in (_number(r.get(m)) for r in group) if v is not None])
            if xs.size == 0:
                continue
            q = np.percentile(xs, QUANTILES)
            lead = f"{', '.join(key)} | " if study.grid else ""
            lines.append(f"| {lead}`{m}` | {xs.size} | {_fmt(q[0])} | {_fmt(q[1])} | {_fmt(q[2])} | {_fmt(xs.min())} | {_fmt(xs.max())} |")
    return lines + [""]


def _worst_section(study: Study, rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> list[str]:
    ok = _ok(rows)
    lines = [f"## Worst points (largest magnitude, {WORST_LISTED} per metric)", ""]
    for m in metrics:
        scored = [(abs(v), r) for r in ok if (v := _number(r.get(m))) is not None]
        if not scored:
            continue
        scored.sort(key=lambda t: (-t[0], t[1]["id"]))
        items = []
        for _, r in scored[:WORST_LISTED]:
            values = ", ".join(f"{_short(p)} {_fmt(r.get(p))}" for p in (study.monte_carlo.params if study.monte_carlo else ()))
            labels = ", ".join(_axis_value(r, a) for a in study.grid)
            where = "; ".join(x for x in (labels, values) if x)
            items.append(f"{r['id']} = {_fmt(r.get(m))}" + (f" ({where})" if where else ""))
        lines.append(f"- `{m}`: " + "; ".join(items))
    return lines + [""]


def _failed_section(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    failed = [r for r in rows if r.get("status") != "ok"]
    if not failed:
        return []
    return ["## Failed points", ""] + [f"- {r['id']}: {r.get('error')}" for r in failed] + [""]


def write_summary(plan: Plan, rows: Sequence[Mapping[str, Any]], out_dir: str | Path, *,
                  wall_s: float | None = None) -> Path:
    """Write ``summary.md`` and ``plots/`` into ``out_dir`` for ``rows`` (the table so far); the summary's path."""
    import matplotlib

    matplotlib.use("Agg")
    study = plan.study
    out = Path(out_dir)
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    available = set().union(*(r.keys() for r in rows)) if rows else set()
    metrics = [m for m in (study.metrics or DEFAULT_METRICS)]
    missing = [m for m in metrics if rows and m not in available]
    ok = _ok(rows)
    figures: list[tuple[str, Path]] = []
    for m in metrics:
        if m in missing or not ok:
            continue
        stem = m.replace(".", "_")
        if study.grid and (study.monte_carlo is None or study.grid_size > 1):
            axes = _plot_axes(study)
            if (p := plot_metric_vs_axis(study, rows, m, plots / f"{stem}_vs_{axes[0].name}.png")) is not None:
                figures.append((f"{m} against {axes[0].name}", p))
            if (p := plot_heatmap(study, rows, m, plots / f"{stem}_heatmap.png")) is not None:
                figures.append((f"{m} over {axes[0].name} x {axes[1].name}", p))
        if study.monte_carlo is not None:
            if (p := plot_histogram(study, rows, m, plots / f"{stem}_histogram.png")) is not None:
                figures.append((f"histogram of {m}", p))
    failed = len(rows) - len(ok)
    state = "complete" if len(rows) == len(plan.points) else f"INCOMPLETE: {len(rows)} of {len(plan.points)} points recorded"
    lines = [f"# Study {study.name}", "", study.description or "", "",
             f"{len(plan.points)} points ({state}; {len(ok)} ok, {failed} failed), engine `{plan.engine}` "
             f"({'pure closed loop' if plan.engine == 'core' else 'the node graph, bags in bags/<id>/'}), "
             f"{_fmt(plan.base_duration_s)} s simulated each" + (f", {wall_s:.1f} s wall" if wall_s is not None else "")
             + ". Every row, with every metric, is in `results.parquet`.", "",
             "## What was run", ""]
    lines += [f"- {line}" for line in describe(study)]
    lines.append("")
    lines += _threshold_section(study, rows)
    lines += _claim_section(plan, rows)
    claimed = [c.metric for c in study.claims if c.metric not in metrics]
    lines += _metrics_section(list(dict.fromkeys(m for m in metrics + claimed if m in available or not rows)))
    if missing:
        lines += [f"Metrics named by the study but not in the results: {', '.join(missing)}.", ""]
    lines += _grid_table(study, rows, [m for m in metrics if m not in missing])
    lines += _quantile_section(study, rows, [m for m in metrics if m not in missing])
    lines += _worst_section(study, rows, [m for m in metrics if m not in missing])
    lines += _failed_section(rows)
    if figures:
        lines += ["## Plots", ""] + [f"![{title}](plots/{p.name})" for title, p in figures] + [""]
    path = out / "summary.md"
    path.write_text("\n".join(lines).rstrip() + "\n")
    return path

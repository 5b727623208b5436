"""The summary: written from the table alone, readable without the code, quantiles and worst points right.

Rows are hand-made with known values, so every figure of the summary has a closed form: the
5 / 50 / 95 % quantiles of 0, 1, ..., 100 are 5, 50 and 95; the worst point is the largest.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import yaml

GRID = textwrap.dedent("""\
    description: two axes
    base: sine-1ms-u20
    duration_s: 0.05
    grid:
      large_controller.u0_v: [10, 20]
      control:
        "4 ms": {large_controller.control_period_s: 0.004}
        "1 ms": {large_controller.control_period_s: 0.001}
        "0.1 ms": {large_controller.control_period_s: 0.0001}
    metrics: [scan.steady.rms_m]
    report:
      - section: "7.2"
        claim: "faster control, better scan"
        printed: 3.0
        metric: scan.steady.rms_m
        where: {large_controller.u0_v: 20, control: "1 ms"}
    """)

MONTE_CARLO = textwrap.dedent("""\
    base: sine-1ms-u20
    duration_s: 0.05
    monte_carlo:
      samples: 101
      seed: 1
      params:
        large_plant.friction_tc_nm: {uniform: [0.05, 0.2]}
    metrics: [scan.steady.rms_m]
    """)


def _plan(text: str):
    from scan_nodes.study.check import Plan
    from scan_nodes.study.spec import parse_study

    study = parse_study(yaml.safe_load(text), "s.yaml", "s")
    points = study.points()
    return Plan(study, tuple(points), "core", study.fingerprint(points, "core"), 0.05)


def _rows(plan, value) -> list[dict]:
    return [{"id": p.id, **p.labels, **p.values, "status": "ok", "error": None, "wall_s": 0.1,
             "scan.steady.rms_m": value(i)} for i, p in enumerate(plan.points)]


def test_grid_summary_has_the_claim_beside_the_point_and_both_plots(tmp_path: Path) -> None:
    from scan_nodes.study.summary import write_summary

    plan = _plan(GRID)
    rows = _rows(plan, lambda i: 10.0 - i)  # g004 = (20 V, 1 ms) -> 6.0
    text = write_summary(plan, rows, tmp_path).read_text()
    claim = next(line for line in text.splitlines() if line.startswith("| 7.2 |"))
    assert "faster control, better scan" in claim and "**6**" in claim and "+3 (+100%)" in claim
    assert "scan distance to the ideal pattern" in text  # the metric explained in words
    assert "grid control: 4 ms (large_controller.control_period_s=0.004)" in text
    plots = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert plots == ["scan_steady_rms_m_heatmap.png", "scan_steady_rms_m_vs_control.png"]  # x axis: the longest
    assert "6 points (complete" in text


def test_failed_and_missing_points_are_said(tmp_path: Path) -> None:
    from scan_nodes.study.summary import write_summary

    plan = _plan(GRID)
    rows = _rows(plan, float)[:4]
    rows[1] = {"id": rows[1]["id"], "status": "failed", "error": "ValueError: broken", **plan.points[1].values,
               **plan.points[1].labels}
    text = write_summary(plan, rows, tmp_path).read_text()
    assert "INCOMPLETE: 4 of 6 points recorded" in text
    assert f"- {plan.points[1].id}: ValueError: broken" in text


def test_monte_carlo_quantiles_histogram_and_worst_points(tmp_path: Path) -> None:
    from scan_nodes.study.summary import write_summary

    plan = _plan(MONTE_CARLO)
    rows = _rows(plan, float)  # 0, 1, ..., 100
    text = write_summary(plan, rows, tmp_path).read_text()
    line = next(line for line in text.splitlines() if line.startswith("| `scan.steady.rms_m` |"))
    assert line == "| `scan.steady.rms_m` | 101 | 5 | 50 | 95 | 0 | 100 |"
    worst_section = text.split("## Worst points", 1)[1]
    worst = next(line for line in worst_section.splitlines() if line.startswith("- `scan.steady.rms_m`:"))
    assert worst.split(": ", 1)[1].startswith("m100 = 100 (large friction_tc_nm ")
    assert (tmp_path / "plots" / "scan_steady_rms_m_histogram.png").is_file()


def test_a_large_grid_summary_keeps_its_plots_the_size_of_a_page(tmp_path: Path) -> None:
    """A soak's 40 x 50 grid: a heatmap of 2,000 cells is drawn without a label per cell, on a
    figure of about a page (one was 67 x 30 inches with 2,000 labels, and took a minute)."""
    from matplotlib.image import imread

    from scan_nodes.study.summary import write_summary

    text = textwrap.dedent(f"""\
        base: sine-1ms-u20
        duration_s: 0.05
        grid:
          large_controller.u0_v: {[5 + i for i in range(40)]}
          small_controller.u0_v: {[5 + i / 2 for i in range(50)]}
        metrics: [scan.steady.rms_m]
        """)
    plan = _plan(text)
    write_summary(plan, _rows(plan, float), tmp_path)
    height, width = imread(tmp_path / "plots" / "scan_steady_rms_m_heatmap.png").shape[:2]
    assert width <= 15 * 110 and height <= 12 * 110, (width, height)  # inches at the plots' 110 dpi
    height, width = imread(tmp_path / "plots" / "scan_steady_rms_m_vs_small_controller.u0_v.png").shape[:2]
    assert width <= 15 * 110 and height <= 12 * 110, (width, height)

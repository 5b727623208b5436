"""The two engines of a study point give the same metrics; a failing point is a row, not a crash.

``--engine core`` runs the pure closed loop, ``--engine graph`` the real node graph with its bag;
the graph records exactly the core loop's values (test_graph_reference), so every metric of
``analyze`` must be equal, except the controllers' wall-clock solve times and the point's wall
time. The graph engine runs here on a LocalCluster, as a study runs it, and must leave its bags
in ``DIR/bags/<id>/``.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros

STUDY = """\
base: section6
duration_s: 0.1
grid:
  large_controller.u0_v: [10, 20]
"""


def _plan(tmp_path: Path, engine: str):
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    path = tmp_path / "engines.yaml"
    path.write_text(STUDY)
    return check_study(load_study(str(path)), engine)


def _same(a: object, b: object) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_core_and_graph_engines_give_equal_metrics(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.distribute import run_plan
    from scan_nodes.study.run import PointTask, is_wall_clock, run_point

    plan = _plan(tmp_path, "graph")
    outcome = run_plan(plan, tmp_path / "out", workers=2)
    assert outcome.complete and outcome.failed == 0
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    for row, point in zip(rows, plan.points, strict=True):
        assert (tmp_path / "out" / "bags" / point.id / "metadata.yaml").is_file()
        core = run_point(PointTask(point.id, plan.study.base, point.overrides(plan.study.fixed), plan.study.duration_s, "core"))
        assert core["status"] == "ok"
        compared = [k for k in core if not is_wall_clock(k) and k not in ("id", "status", "error")]
        assert len(compared) > 80  # every metric of analyze, not a few
        different = {k: (row.get(k), core[k]) for k in compared if not _same(row.get(k), core[k])}
        assert not different
    assert sorted(p.name for p in (tmp_path / "out" / "bags").iterdir()) == [p.id for p in plan.points]  # no partial bags


def test_a_failing_point_is_a_row_with_its_error_and_the_others_complete(tmp_path: Path) -> None:
    import dataclasses

    import pyarrow.parquet as pq

    from scan_nodes.study.distribute import run_plan

    plan = _plan(tmp_path, "core")
    # A value the whole-study check would refuse, smuggled into the second point: the run itself
    # must turn the failure into a row.
    bad = dataclasses.replace(plan.points[1], values={"large_controller.u0_v": "twenty"})
    plan = dataclasses.replace(plan, points=(plan.points[0], bad))
    outcome = run_plan(plan, tmp_path / "out", workers=1)
    assert outcome.complete and outcome.failed == 1
    ok, failed = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert ok["status"] == "ok" and ok["error"] is None
    assert failed["status"] == "failed" and failed["id"] == bad.id
    assert "\n" not in failed["error"] and failed["error"].split(":")[0].endswith("Error")


def test_run_point_reports_an_unresolvable_point_as_failed() -> None:
    from scan_nodes.study.run import PointTask, run_point

    row = run_point(PointTask("g000", "no-such-scenario", (), 0.1, "core"))
    assert row["status"] == "failed" and "unknown scenario 'no-such-scenario'" in row["error"]
    assert row["wall_s"] >= 0.0


@pytest.mark.parametrize("name", ["source", "definitions", "plots"])
def test_flattened_metrics_leave_out_what_is_not_a_metric(name: str) -> None:
    from scan_nodes.study.run import flatten_metrics

    flat = flatten_metrics({"source": "x", "definitions": {"a": 1}, "plots": ["p.png"],
                            "mirrors": {"large": {"phase_lag_deg": 1.5, "sticking": {"count": 2, "phases": [{"start_s": 0}]}}},
                            "scan": {"passes": [{"number": 3, "rms_m": 0.5}]}})
    assert flat == {"mirrors.large.phase_lag_deg": 1.5, "mirrors.large.sticking.count": 2, "scan.passes.3.rms_m": 0.5}
    assert not any(k.startswith(name) for k in flat)

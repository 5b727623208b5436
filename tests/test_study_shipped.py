"""The shipped studies: installed in the package's share folder, listed, valid, and true to the report.

``report-design`` must span exactly the report's design space (u0 = 10 and 20 V, sections 4.2.3
and 5.1.2; control every 4 ms, 1 ms, dual rate 4/1 ms, and 0.1 ms with the demand every 4 ms,
sections 5.1.2.2 and 7.2; friction T_C = 0.1 N m as pinned in model-facts, or none), and the
report's figures it sets beside the study must be the ones printed in the report (exact: they are
copied numbers). ``friction-robustness`` draws T_C in [0.05, 0.2] N m (issue 10) and the inertia
within 10 % of the report's section-3 values (the plant's ``inertia_kg_m2``, issue 10 item 5).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def test_shipped_studies_are_installed_and_listed(capsys: pytest.CaptureFixture[str]) -> None:
    from scan_nodes.cli.study import main
    from scan_nodes.study.spec import shipped_dir, shipped_studies

    assert shipped_dir().parts[-3:] == ("share", "scan_nodes", "studies")
    assert set(shipped_studies()) >= {"report-design", "friction-robustness"}
    assert main(["--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert any(line.startswith("report-design ") and " 16 points " in line for line in listed)
    assert any(line.startswith("friction-robustness ") for line in listed)


def test_report_design_spans_the_reports_design_space() -> None:
    from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    plan = check_study(load_study("report-design"), "core")
    assert len(plan.points) == 16
    seen = set()
    for p in plan.points:
        v = p.values
        assert v["large_controller.u0_v"] == v["small_controller.u0_v"]
        assert v["large_plant.friction_tc_nm"] == v["small_plant.friction_tc_nm"]
        control = (v["demand_generator.sample_period_s"], v["large_controller.control_period_s"],
                   v["small_controller.control_period_s"], v["large_plant.period_s"], v["small_plant.period_s"])
        seen.add((v["large_controller.u0_v"], control, v["large_plant.friction_tc_nm"]))
    controls = {(0.004, 0.004, 0.004, 0.004, 0.004), (0.001, 0.001, 0.001, 0.001, 0.001),
                (0.004, 0.001, 0.001, 0.001, 0.001), (0.004, 0.0001, 0.0001, 0.0001, 0.0001)}
    assert seen == {(u0, c, tc) for u0 in (10.0, 20.0) for c in controls for tc in (DEFAULT_FRICTION_TC_NM, 0.0)}
    assert plan.study.base == "section6" and plan.study.duration_s == 2.0  # section 6: 2 s, its demands


def test_report_design_quotes_the_reports_figures() -> None:
    from scan_nodes.analysis.report_numbers import PHASE_LEADS_7_2, SMALL_MIRROR_ACCURACY
    from scan_nodes.study.spec import load_study

    printed = {c.printed for c in load_study("report-design").claims if c.printed is not None}
    # 5.1.2.2: the four accuracy figures; 7.2: the two phase shifts (the report's printed figures,
    # as the reproduction holds them; tests/test_report_numbers.py checks them against the report).
    report = {float(row[-1]) for row in SMALL_MIRROR_ACCURACY} | {float(v) for v in PHASE_LEADS_7_2.values()}
    assert len(report) == 6 and printed == report


def test_every_metric_a_shipped_study_names_is_a_column_of_a_real_point(tmp_path: Path) -> None:
    from scan_nodes.study.check import check_study
    from scan_nodes.study.run import PointTask, run_point
    from scan_nodes.study.spec import load_study
    from scan_nodes.study.summary import DEFAULT_METRICS

    plan = check_study(load_study("report-design"), "core")
    point = plan.points[0]  # 4 ms control: the cheapest; 0.6 s gives a steady window and a steady pass
    row = run_point(PointTask(point.id, plan.study.base, point.overrides(plan.study.fixed), 0.6, "core"))
    assert row["status"] == "ok", row["error"]
    names = set(DEFAULT_METRICS) | {c.metric for c in plan.study.claims}
    for study in ("report-design", "friction-robustness"):
        names |= set(load_study(study).metrics)
    assert sorted(names - set(row)) == []


def _friction_robustness_yaml(tmp_path: Path, keep_inertia: bool) -> Path:
    import yaml

    from scan_nodes.study.spec import shipped_studies

    data = yaml.safe_load(shipped_studies()["friction-robustness"].read_text())
    data["monte_carlo"]["samples"] = 3
    data["duration_s"] = 0.05
    if not keep_inertia:
        data["monte_carlo"]["params"] = {k: v for k, v in data["monte_carlo"]["params"].items() if "inertia" not in k}
    path = tmp_path / "friction-robustness.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_friction_robustness_draws_tc_between_0_05_and_0_2(tmp_path: Path) -> None:
    from scan_nodes.study.check import check_study
    from scan_nodes.study.run import PointTask, run_point
    from scan_nodes.study.spec import load_study

    full = load_study("friction-robustness")
    assert full.base == "section7.2" and full.monte_carlo is not None
    for mirror in ("large", "small"):
        d = full.monte_carlo.params[f"{mirror}_plant.friction_tc_nm"]
        assert (d.kind, d.args, d.relative) == ("uniform", (0.05, 0.2), False)
    plan = check_study(load_study(str(_friction_robustness_yaml(tmp_path, keep_inertia=False))), "core")
    for p in plan.points:
        assert 0.05 <= p.values["large_plant.friction_tc_nm"] <= 0.2 and 0.05 <= p.values["small_plant.friction_tc_nm"] <= 0.2
    p = plan.points[0]
    assert run_point(PointTask(p.id, plan.study.base, p.overrides(plan.study.fixed), plan.study.duration_s, "core"))["status"] == "ok"


def test_friction_robustness_varies_the_inertia_within_10_percent(tmp_path: Path) -> None:
    from scan_nodes.core.actuator import NOMINAL_PARAMS
    from scan_nodes.study.check import check_study
    from scan_nodes.study.run import PointTask, run_point
    from scan_nodes.study.spec import load_study

    study = load_study(str(_friction_robustness_yaml(tmp_path, keep_inertia=True)))
    plan = check_study(study, "core")
    for p in plan.points:
        for mirror in ("large", "small"):
            ratio = p.values[f"{mirror}_plant.inertia_kg_m2"] / NOMINAL_PARAMS[mirror].J
            assert 0.9 <= ratio <= 1.1
    p = plan.points[0]
    assert run_point(PointTask(p.id, plan.study.base, p.overrides(plan.study.fixed), plan.study.duration_s, "core"))["status"] == "ok"

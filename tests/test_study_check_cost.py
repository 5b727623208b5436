"""A study's start is cheap for many points: each distinct node configuration is checked once.

``./scanner study`` checks every point before any runs (issue 17's soak: a 2,000-point study
spent minutes there). The run description of a point is resolved as ``./scanner sim`` resolves
it, so every check stays; what a process has checked already (a node given the same values, a
parameter file with the same text, a ``-p`` text) is not checked again. These tests count the
checks (not the time) and hold the caches to what they must not change: a value's type and sign,
an edited file, a caller changing what it got.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest
from conftest import requires_ros

from scan_nodes.sim import graph as graph_module
from scan_nodes.sim import paramfile, reference
from scan_nodes.sim.graph import GraphError, GraphSpec
from scan_nodes.sim.run import resolve_run

LARGE, SMALL = 40, 50


def _grid_study(tmp_path: Path) -> Path:
    large = [5.0 + 0.25 * i for i in range(LARGE)]
    small = [5.0 + 0.5 * i for i in range(SMALL)]
    path = tmp_path / "grid.yaml"
    path.write_text(textwrap.dedent(f"""\
        base: sine-4ms-u20
        duration_s: 0.02
        grid:
          large_controller.u0_v: {large}
          small_controller.u0_v: {small}
        """))
    return path


def _count(monkeypatch: pytest.MonkeyPatch, module: object) -> list[str]:
    """Every ``build_config`` call ``module`` makes, by node kind (the caches emptied first)."""
    calls: list[str] = []
    real = module.build_config  # type: ignore[attr-defined]

    def counting(kind: str, values: object) -> object:
        calls.append(kind)
        return real(kind, values)

    monkeypatch.setattr(module, "build_config", counting)
    return calls


@requires_ros
def test_checking_a_2000_point_grid_builds_each_distinct_node_configuration_once(tmp_path: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    monkeypatch.setattr(graph_module, "_CHECKED_NODES", {}, raising=False)
    monkeypatch.setattr(reference, "_BUILT", {}, raising=False)
    checked, built = _count(monkeypatch, graph_module), _count(monkeypatch, reference)
    plan = check_study(load_study(str(_grid_study(tmp_path))), "core", allow_large=True)
    assert len(plan.points) == LARGE * SMALL == 2000
    # The two controllers take LARGE and SMALL configurations; every other node, the base's one.
    distinct = LARGE + SMALL + (len(graph_module.NODE_NAMES) - 2)
    assert checked.count("controller") == LARGE + SMALL, checked.count("controller")
    assert len(checked) <= distinct, len(checked)
    assert built.count("controller") == LARGE + SMALL and built.count("plant") == 2, (built.count("controller"), built.count("plant"))


@requires_ros
def test_the_check_still_refuses_a_value_after_an_equal_value_of_another_type_passed() -> None:
    # 1 == 1.0 == True as dict keys; a double parameter takes 1 but not True.
    GraphSpec({"large_controller": {"u0_v": 1}})
    with pytest.raises(GraphError, match="large_controller.u0_v must be a number"):
        GraphSpec({"large_controller": {"u0_v": True}})
    GraphSpec({"large_controller": {"u0_v": 1}})  # and the refusal is not remembered as a pass either


@requires_ros
def test_the_checked_values_keep_the_sign_of_zero() -> None:
    plus = GraphSpec({"demand_generator": {"large.phase_shift_deg": 0.0}})
    minus = GraphSpec({"demand_generator": {"large.phase_shift_deg": -0.0}})
    assert math.copysign(1.0, plus.parameters["demand_generator"]["large.phase_shift_deg"]) == 1.0
    assert math.copysign(1.0, minus.parameters["demand_generator"]["large.phase_shift_deg"]) == -1.0


@requires_ros
def test_a_spec_changed_by_its_caller_leaves_the_next_spec_alone() -> None:
    spec = GraphSpec({"large_controller": {"u0_v": 12.5}})
    spec.parameters["large_controller"]["u0_v"] = 99.0  # type: ignore[index]
    assert GraphSpec({"large_controller": {"u0_v": 12.5}}).parameters["large_controller"]["u0_v"] == 12.5


def test_an_edited_parameter_file_is_read_again(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("large_controller:\n  ros__parameters:\n    u0_v: 10.0\n")
    assert paramfile.load_param_file(path) == {"large_controller": {"u0_v": 10.0}}
    path.write_text("large_controller:\n  ros__parameters:\n    u0_v: 15.0\n")
    assert paramfile.load_param_file(path) == {"large_controller": {"u0_v": 15.0}}


def test_a_parameter_file_changed_by_its_caller_reads_the_same_next_time(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("large_controller:\n  ros__parameters:\n    u0_v: 10.0\n")
    first = paramfile.load_param_file(path)
    first["large_controller"]["u0_v"] = 99.0
    first["small_controller"] = {}
    assert paramfile.load_param_file(path) == {"large_controller": {"u0_v": 10.0}}


def test_a_p_value_list_changed_by_its_caller_parses_the_same_next_time() -> None:
    first = paramfile.parse_value("[a, b]", "-p x")
    first.append("c")
    assert paramfile.parse_value("[a, b]", "-p x") == ["a", "b"]
    with pytest.raises(paramfile.ParamFileError, match="-p y has no value"):
        paramfile.parse_value(" ", "-p y")


@requires_ros
def test_a_run_resolved_without_its_description_is_the_same_run() -> None:
    overrides = ("large_controller.u0_v=12.5",)
    full = resolve_run("sine-4ms-u20", overrides=overrides, duration_s=0.02)
    bare = resolve_run("sine-4ms-u20", overrides=overrides, duration_s=0.02, describe=False)
    assert bare.spec.run_description == "" and full.spec.run_description == full.to_yaml()
    assert bare.spec == full.spec and bare.spec.parameters == full.spec.parameters
    assert reference.closedloop_config(bare.spec) == reference.closedloop_config(full.spec)

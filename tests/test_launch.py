"""The launch file starts the nodes a ``--processes`` run starts: one plan, :func:`launch_plan`.

``launch``/``launch_ros`` are not installed here: the launch file is run against stand-ins of
the four names it uses, which record what it builds, so the test holds what it starts.
"""

from __future__ import annotations

import ast
import runpy
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, requires_ros

pytestmark = requires_ros

LAUNCH_FILE = REPO / "nodes" / "launch" / "scanner.launch.py"


def test_the_plan_names_every_node_with_its_namespace_and_parameters(tmp_path: Path) -> None:
    from scan_nodes.sim.graph import NODE_ORDER
    from scan_nodes.sim.launch_plan import launch_plan
    from scan_nodes.sim.run import resolve_run

    spec = resolve_run("section6", namespace="/sc1").spec
    plan = launch_plan(spec, str(tmp_path / "bag"))
    # section 6 reads the true state: no sensor or estimator nodes (they run with feedback: estimate)
    unsensed = [(name, exe) for name, exe in NODE_ORDER if exe not in ("sensor", "estimator")]
    assert [(n.name, n.executable) for n in plan] == unsensed == list(spec.node_order())
    for node in plan:
        assert node.namespace == "/sc1"
        assert node.arguments == tuple(spec.ros_args(node.name, extra={"bag_path": str(tmp_path / "bag")} if node.name == "recorder" else None))
        assert node.arguments[:5] == ("--ros-args", "-r", f"__node:={node.name}", "-r", "__ns:=/sc1")
    assert plan[3].name == "large_controller" and "u0_v:=20.0" in " ".join(plan[3].arguments)
    assert [n.name for n in launch_plan(spec)] == [name for name, _ in unsensed if name != "recorder"]
    wall = launch_plan(spec, use_sim_time=False)[0].arguments
    assert wall[-2:] == ("-p", "use_sim_time:=false")  # after use_sim_time:=true: rcl takes the last


@pytest.mark.parametrize("node_start", ["exec", "fork"])
def test_the_plan_is_what_a_multi_process_run_starts(node_start: str, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import scan_nodes.sim.multiprocess as multiprocess
    from scan_nodes.sim.launch_plan import launch_plan
    from scan_nodes.sim.launcher import LauncherError, NodeLauncher
    from scan_nodes.sim.run import resolve_run

    started: list[list[str]] = []
    real_popen = subprocess.Popen

    def popen(cmd: list[str], **kwargs: Any) -> subprocess.Popen:
        started.append(cmd)
        return real_popen(["true"], **kwargs)  # exits at once: the run ends "did not start"

    def fork(self: NodeLauncher, name: str, executable: str, argv: list[str]) -> None:
        started.append(list(argv))
        raise LauncherError("refused by the test")

    monkeypatch.setattr(multiprocess.subprocess, "Popen", popen)
    monkeypatch.setattr(NodeLauncher, "__init__", lambda self, *a, **k: None)
    monkeypatch.setattr(NodeLauncher, "close", lambda self: None)
    monkeypatch.setattr(NodeLauncher, "start", fork)
    spec = resolve_run("section6", namespace="/sc1", duration_s=0.01).spec
    bag = str(tmp_path / "bag")
    with pytest.raises(multiprocess.NodeFailure, match="did not start"):
        multiprocess.run_in_processes(spec, bag, node_start=node_start)
    expected = [[str(multiprocess.executable_path(n.executable)), *n.arguments] for n in launch_plan(spec, bag)]
    if node_start == "fork":  # the first refusal ends the run
        expected = expected[:1]
    assert [cmd[: len(want)] for cmd, want in zip(started, expected, strict=True)] == expected


def test_plan_for_launch_resolves_the_run_as_scanner_sim_does(tmp_path: Path) -> None:
    from scan_nodes.sim.errors import GraphError
    from scan_nodes.sim.launch_plan import launch_plan, plan_for_launch
    from scan_nodes.sim.run import resolve_run

    params = tmp_path / "slow.yaml"
    params.write_text("large_controller:\n  ros__parameters:\n    u0_v: 10.0\n", encoding="utf-8")
    plan = plan_for_launch("section6", str(params), "sc1", str(tmp_path / "bag"))
    assert plan == launch_plan(resolve_run("section6", [params], namespace="/sc1").spec, str(tmp_path / "bag"))
    assert "u0_v:=10.0" in " ".join(plan[3].arguments)
    with pytest.raises(GraphError, match="unknown scenario"):
        plan_for_launch("section66")


class _Built:
    """Stands in for a launch class: keeps what it was built with."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _Configuration(_Built):
    def perform(self, context: dict[str, str]) -> str:
        return context[self.args[0]]


def _stand_ins(monkeypatch: pytest.MonkeyPatch) -> None:
    modules = {name: types.ModuleType(name) for name in ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    modules["launch"].LaunchDescription = _Built
    modules["launch.actions"].DeclareLaunchArgument = _Built
    modules["launch.actions"].OpaqueFunction = _Built
    modules["launch.substitutions"].LaunchConfiguration = _Configuration
    modules["launch_ros.actions"].Node = _Built
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)


def test_the_launch_file_is_installed_and_starts_the_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    from ament_index_python.packages import get_package_share_directory

    from scan_nodes.sim.launch_plan import plan_for_launch

    installed = Path(get_package_share_directory("scan_nodes")) / "launch" / "scanner.launch.py"
    assert installed.read_text(encoding="utf-8") == LAUNCH_FILE.read_text(encoding="utf-8")
    tree = ast.parse(LAUNCH_FILE.read_text(encoding="utf-8"))
    imported = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert ("scan_nodes.sim.launch_plan", "plan_for_launch") in imported

    _stand_ins(monkeypatch)
    description = runpy.run_path(str(installed))["generate_launch_description"]()
    *declared, opaque = description.args[0]
    defaults = {d.args[0]: d.kwargs["default_value"] for d in declared}
    assert set(defaults) == {"scenario", "params_file", "namespace", "bag", "use_sim_time"}
    context = {**defaults, "scenario": "section6", "namespace": "/sc1"}
    nodes = opaque.kwargs["function"](context)
    plan = plan_for_launch("section6", namespace="/sc1")
    assert [n.kwargs for n in nodes] == [
        {"package": "scan_nodes", "executable": p.executable, "name": p.name, "namespace": "/sc1",
         "arguments": list(p.arguments), "output": "screen"}
        for p in plan
    ]

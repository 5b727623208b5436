"""Parameters typed as ROS users expect: each declared with the table's type, never dynamically.

A double stays a double: an integer or a string for it is refused with rclpy's reason, at start
(``-p u0_v:=20``) and while running (``ros2 param set /large_controller u0_v 10``; see
test_runtime_parameters). The project's own paths pass every double as a double, so every
shipped scenario still starts.
"""

from __future__ import annotations

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def _controller(*params: str):
    from scan_nodes.nodes.controller import ControllerNode

    args = ["--ros-args", "-r", "__node:=large_controller", "-p", "use_sim_time:=true"]
    for p in params:
        args += ["-p", p]
    return lambda context: ControllerNode(context=context, cli_args=args)


@pytest.mark.parametrize(
    "given, words",
    [
        ("u0_v:=20", ["is a double", "got 20: write 20.0", "rclpy: Trying to set parameter 'u0_v' to '20' of type 'INTEGER', expecting type 'DOUBLE'"]),
        ("u0_v:=fast", ["is a double", "got 'fast'", "of type 'STRING', expecting type 'DOUBLE'"]),
        ("order:=3.0", ["is a integer", "got 3.0", "of type 'DOUBLE', expecting type 'INTEGER'"]),
    ],
)
def test_a_value_of_another_type_is_refused_at_start_with_rclpys_reason(given: str, words: list[str]) -> None:
    from scan_nodes.core.params import ParameterError
    from scan_nodes.sim.inprocess import private_context

    with private_context() as context, pytest.raises(ParameterError) as caught:
        _controller(given)(context)
    message = str(caught.value)
    assert message.startswith(f"large_controller: parameter {given.split(':')[0]} ") and "\n" not in message
    for word in words:
        assert word in message, message


def test_every_parameter_is_declared_with_the_tables_type() -> None:
    from scan_nodes.core.nodeparams import node_params
    from scan_nodes.nodes.common import PARAMETER_TYPES
    from scan_nodes.sim.graph import node_kind
    from scan_nodes.sim.inprocess import build_nodes, close_nodes, private_context
    from scan_nodes.sim.run import resolve_run

    spec = resolve_run("section6").spec
    with private_context() as context:
        nodes = build_nodes(spec, context, bag_path=None)
        try:
            for name, node in nodes.items():
                mirror = spec.node_parameters(name).get("mirror")
                for p in node_params(node_kind(name), mirror):
                    descriptor = node.describe_parameter(p.name)
                    assert descriptor.type == PARAMETER_TYPES[p.type].value, (name, p.name)
                    assert not descriptor.dynamic_typing, (name, p.name)
            assert nodes["large_controller"].get_parameter("u0_v").type_.name == "DOUBLE"
        finally:
            close_nodes(nodes)


def test_every_shipped_scenario_passes_doubles_for_double_parameters() -> None:
    from scan_nodes.core.params import FLOAT, parse_scalar
    from scan_nodes.sim.graph import NODE_NAMES, graph_params
    from scan_nodes.sim.run import resolve_run, scenario_names

    for scenario in scenario_names():
        spec = resolve_run(scenario).spec
        for name in NODE_NAMES:
            args = spec.ros_args(name)
            given = dict(a.split(":=", 1) for a in args[args.index("use_sim_time:=true"):] if ":=" in a)
            for p in graph_params(name):
                if p.type == FLOAT:
                    assert isinstance(parse_scalar(given[p.name]), float), (scenario, name, p.name, given[p.name])

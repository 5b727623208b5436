"""Runtime parameters as ROS users expect: read-only ones refused, two that may change.

``u0_v`` of the controllers and the demand's ``<mirror>.phase_shift_deg`` may change while
running: checked with the same table (refused with the reason), applied at the node's next
control or sample instant, logged once. Everything else is read-only and ``ros2 param set`` is
refused. Through the real parameter service: a ``SetParameters`` client on a node spun
in-process. In the simulated graph a change is a scheduled step of the run description
(``scanner_run.changes``) and applies at the same simulated instant every run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

from scan_nodes.sim.graph import GraphError
from scan_nodes.sim.run import resolve_run

CHANGE_AT_S = 0.05


@pytest.mark.parametrize("change, message", [
    ("0.05 large_controller.order=2", "large_controller.order cannot change while the node runs"),
    ("0.05 large_controller.u0_v=0", "scheduled change large_controller.u0_v must be a number in (0, 100] V"),
    ("0.5 large_controller.u0_v=10", "0.5 s is after the end of the run"),
    ("soon large_controller.u0_v=10", "a scheduled change is 'T_S name=value'"),
])
def test_a_bad_scheduled_change_is_refused_before_the_run(change: str, message: str) -> None:
    with pytest.raises(GraphError) as caught:
        resolve_run("section6", overrides=[f"scanner_run.changes=['{change}']"], duration_s=0.1)
    assert message in str(caught.value), caught.value


def test_the_core_loop_refuses_a_run_with_changes() -> None:
    from scan_nodes.sim.reference import closedloop_config

    run = resolve_run("section6", overrides=["scanner_run.changes=['0.05 large_controller.u0_v=10.0']"], duration_s=0.1)
    assert run.spec.changes == ("0.05 large_controller.u0_v=10.0",)
    assert 'changes: ["0.05 large_controller.u0_v=10.0"]' in run.to_yaml()
    with pytest.raises(GraphError, match="without scheduled changes"):
        closedloop_config(run.spec)


@pytest.fixture()
def controller_and_client():
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from scan_nodes.sim.inprocess import node_class, private_context

    with private_context() as context:
        node = node_class("controller")(context=context, cli_args=["--ros-args", "-r", "__node:=large_controller", "-p", "use_sim_time:=true"])  # the clock stands: no tick
        client_node = Node("param_client", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(client_node)
        try:
            yield node, client_node, executor
        finally:
            executor.shutdown()
            client_node.destroy_node()
            node.destroy_node()


def set_parameter(client_node, executor, name: str, value) -> tuple[bool, str]:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = client_node.create_client(SetParameters, "/large_controller/set_parameters")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    result = future.result().results[0]
    return result.successful, result.reason


@requires_ros
def test_set_parameters_service_refuses_read_only_and_bad_values_and_applies_u0_at_the_next_instant(controller_and_client, capfd) -> None:
    from rclpy.parameter import Parameter

    node, client_node, executor = controller_and_client
    ok, reason = set_parameter(client_node, executor, "order", 2)
    assert not ok and "read-only" in reason and node.controller.config.order == 3
    ok, reason = set_parameter(client_node, executor, "u0_v", -5.0)
    assert not ok and "out of range" in reason  # rclpy's own check of the declared range
    ok, reason = set_parameter(client_node, executor, "u0_v", 0.0)
    assert not ok and reason == "parameter u0_v must be a number in (0, 100] V, got 0.0"  # the open end: the table's check
    ok, reason = set_parameter(client_node, executor, "u0_v", 10)  # an integer, as `ros2 param set ... u0_v 10` sends it
    assert not ok and reason == "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.INTEGER'"  # rclpy's reason
    ok, reason = set_parameter(client_node, executor, "u0_v", "10.0")
    assert not ok and reason == "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'"
    assert node.get_parameter("u0_v").type_ == Parameter.Type.DOUBLE and node.get_parameter("u0_v").value == 20.0
    ok, reason = set_parameter(client_node, executor, "u0_v", 10.0)
    assert ok, reason
    assert node.controller.config.u0_v == 20.0  # not before the next control instant
    node.on_control_tick()
    node.on_control_tick()
    assert node.controller.config.u0_v == 10.0 and isinstance(node.controller.config.u0_v, float)
    decision = node.controller.step([0.0, 0.0, 0.0], 0.1)
    decision = node.controller.step([0.0, 0.0, 0.0], 0.1)
    assert decision.voltage == 10.0 and decision.u_max == 10.0  # the new bound is the one used
    assert capfd.readouterr().err.count("u0_v = 10.0 from t =") == 1  # logged once


def record(tmp_path: Path, name: str) -> Path:
    from scan_nodes.sim import run_in_process

    changes = [f"{CHANGE_AT_S} large_controller.u0_v=10.0", f"{CHANGE_AT_S} demand_generator.small.phase_shift_deg=30.0"]
    run = resolve_run("section6", overrides=[f"scanner_run.changes={changes!r}"], duration_s=0.1)
    run_in_process(run.spec, str(tmp_path / name))
    return tmp_path / name


@requires_ros
def test_a_scheduled_change_applies_at_the_same_simulated_instant_every_run(tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.bag.columns import compare_columns

    a, b = load_bag(record(tmp_path, "a")), load_bag(record(tmp_path, "b"))
    for bag in (a, b):
        for topic in ("/large/controller_status", "/small/controller_status"):
            del bag.topics[topic]["solve_time"]  # wall-clock time
    assert compare_columns(a.topics, b.topics) == []
    status, command = a["/large/controller_status"], a["/large/command"]
    t = status["stamp_ns"] * 1e-9
    before, after = t < CHANGE_AT_S - 1e-9, t >= CHANGE_AT_S - 1e-9
    assert set(status["u_max"][before]) == {20.0} and set(status["u_max"][after]) == {10.0}
    # The voltage applied from t_k was decided at t_k - Ts (4 ms): the new bound shows one period later.
    applied_new = command["stamp_ns"] * 1e-9 >= CHANGE_AT_S + 0.004 - 1e-9
    assert set(np.abs(command["voltage"][applied_new])) <= {0.0, 10.0}
    assert 20.0 in set(np.abs(command["voltage"][~applied_new]))
    demand = a["/small/demand"]
    shift = np.degrees(demand["phase_shift"])
    t_demand = demand["stamp_ns"] * 1e-9
    assert set(shift[t_demand < CHANGE_AT_S - 1e-9]) == {0.0}
    np.testing.assert_allclose(shift[t_demand >= CHANGE_AT_S - 1e-9], 30.0, rtol=0, atol=1e-12)

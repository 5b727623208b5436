"""Each scan_msgs message goes through rclpy publish/subscribe with identical values."""

from __future__ import annotations

import math

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def sample_messages():
    from scan_msgs.msg import ControllerStatus, MirrorCommand, MirrorDemand, MirrorState, ScanPoint

    def header(msg, sec, nanosec, frame):
        msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, frame
        return msg

    demand = header(MirrorDemand(), 1, 4_000_000, "large")
    demand.angle, demand.waveform, demand.amplitude = 0.1457, "cosine", math.radians(8.35)
    demand.frequency, demand.phase_shift, demand.sample_period = 2.5, math.radians(9.58), 0.004
    command = header(MirrorCommand(), 0, 100_000, "small")
    command.voltage, command.saturated = -20.0, True
    state = header(MirrorState(), 2, 999_900_000, "small")
    state.angle, state.velocity, state.current = -0.0623, 15.75, -1.25e-3
    state.voltage, state.friction_torque, state.stuck = 20.0, -0.1, False
    status = header(ControllerStatus(), 0, 1_000_000, "large")
    status.first_sign, status.intervals, status.total_time = -1, [0.0338, 0.0283, 0.000416], 0.0625
    status.solved_from, status.predicted, status.target = [0.01, -2.0, 0.5], True, [0.1457, 0.0, 0.0]
    status.demand_angle, status.u_min, status.u_max = 0.1457, -20.0, 20.0
    status.solve_time, status.terminal_error, status.fallback, status.failed = 1.5e-6, 3e-12, False, False
    status.rejected_inputs = 7
    point = header(ScanPoint(), 0, 8_000_000, "scan_plane")
    point.x, point.y, point.range, point.large_angle, point.small_angle = 59.5, -22.07, 200.0, 0.1445, -0.0525
    return [demand, command, state, status, point]


def fields(msg) -> dict:
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            out[name] = fields(value)
        elif not isinstance(value, (str, bool, int, float)):
            out[name] = tuple(value)
        else:
            out[name] = value
    return out


@pytest.mark.parametrize("index", range(5))
def test_message_roundtrips_through_rclpy(index: int) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from scan_nodes.nodes.common import GRAPH_QOS

    msg = sample_messages()[index]
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("roundtrip", context=context)
        received = []
        topic = f"/roundtrip/{type(msg).__name__}"
        node.create_subscription(type(msg), topic, received.append, GRAPH_QOS)
        pub = node.create_publisher(type(msg), topic, GRAPH_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub.publish(msg)
        for _ in range(50):
            executor.spin_once(timeout_sec=0.05)
            if received:
                break
        assert received, "message not received"
        assert fields(received[0]) == fields(msg)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)

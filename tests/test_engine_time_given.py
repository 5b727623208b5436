"""The engine gives a callback marked ``with_time_given`` the step's time instead of having it
read the clock back, and only where that is the same thing (the node's clock on ROS time)."""

from __future__ import annotations

import pytest
from conftest import requires_ros

pytestmark = requires_ros

STEP_NS = 1_000_000


def test_timer_and_subscription_get_the_time_their_clock_reads() -> None:
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from scan_nodes.nodes.common import GRAPH_QOS, now_ns, with_time_given
    from scan_nodes.sim.engine import LockstepExecutor
    from scan_nodes.sim.inprocess import private_context

    with private_context() as context:
        executor = LockstepExecutor(context=context)
        sim = Node("timed", context=context, cli_args=["--ros-args", "-p", "use_sim_time:=true"])
        wall = Node("wall_clock", context=context)  # system time: the engine cannot give its time
        given: list[tuple[str, int, int]] = []  # (what, time given, the node's clock then)
        read: list[str] = []

        def timer_at(t_ns: int) -> None:
            given.append(("timer", t_ns, now_ns(sim)))
            pub.publish(Float64(data=float(t_ns)))

        def message_at(t_ns: int, msg: Float64) -> None:
            given.append(("message", t_ns, now_ns(sim)))

        pub = sim.create_publisher(Float64, "/timed", GRAPH_QOS)
        sim.create_timer(STEP_NS * 1e-9, with_time_given(lambda: read.append("timer"), timer_at))
        sim.create_subscription(Float64, "/timed", with_time_given(lambda msg: read.append("message"), message_at),
                                GRAPH_QOS)
        wall.create_subscription(Float64, "/timed", with_time_given(lambda msg: read.append("wall"), message_at),
                                 GRAPH_QOS)
        for node in (sim, wall):
            executor.add_node(node)
        try:
            for k in range(3):
                executor.step(k * STEP_NS)
        finally:
            executor.shutdown()
            sim.destroy_node()
            wall.destroy_node()
    # The subscription is visited before the timer: it gets the previous step's message.
    assert given == [("timer", 0, 0), ("message", STEP_NS, STEP_NS), ("timer", STEP_NS, STEP_NS),
                     ("message", 2 * STEP_NS, 2 * STEP_NS), ("timer", 2 * STEP_NS, 2 * STEP_NS)]
    assert read == ["wall"] * 3  # visited after the publisher: every step's message; it read its own clock


@pytest.mark.parametrize("args", [(), ("x",)])
def test_with_time_given_calls_the_callback_itself(args: tuple) -> None:
    from scan_nodes.nodes.common import with_time_given

    seen = []
    marked = with_time_given(lambda *a: seen.append(("read", a)), lambda t, *a: seen.append((t, a)))
    marked(*args)
    marked.at_time(5, *args)  # type: ignore[attr-defined]
    assert seen == [("read", args), (5, args)]

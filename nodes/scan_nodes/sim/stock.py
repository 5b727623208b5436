"""The same graph on rclpy's stock ``SingleThreadedExecutor``, driven by ``/clock`` alone.

Only for comparison in ``./scanner bench graph``: this is how the graph would run with the
stock executor and a clock publisher (what a user gets without the project's engine). The
stock executor's callback order changes from run to run, so its values are not the
reference; its speed is the baseline.
"""

from __future__ import annotations

import time

from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from scan_nodes.nodes.common import GRAPH_QOS
from scan_nodes.sim.graph import GraphSpec
from scan_nodes.sim.inprocess import RunSummary, build_nodes, close_nodes, private_context, recorder_of


def _spin_until_idle(executor: SingleThreadedExecutor) -> None:
    # A wait pass that runs no callback means everything due at this instant has run.
    idle_passes = 0
    while idle_passes < 2:
        try:
            handler = executor.wait_for_ready_callbacks(timeout_sec=0)[0]
        except TimeoutException:  # nothing ready in this pass
            idle_passes += 1
            continue
        handler()
        idle_passes = 0


def run_stock(spec: GraphSpec, bag_path: str | None, *, max_steps: int | None = None) -> RunSummary:
    """Run ``spec`` (or its first ``max_steps`` steps) on the stock executor; return the timing."""
    step_ns = spec.step_ns()
    n_steps = spec.n_steps() if max_steps is None else min(max_steps, spec.n_steps())
    with private_context() as context:
        clock_node = Node("sim_clock", context=context)
        clock_pub = clock_node.create_publisher(Clock, "/clock", GRAPH_QOS)
        nodes = build_nodes(spec, context, bag_path=bag_path)
        executor = SingleThreadedExecutor(context=context)
        try:
            for node in nodes.values():
                executor.add_node(node)
            msg = Clock()
            start = time.perf_counter()
            for k in range(n_steps):
                msg.clock.sec, msg.clock.nanosec = divmod(k * step_ns, 1_000_000_000)
                clock_pub.publish(msg)
                _spin_until_idle(executor)
            wall = time.perf_counter() - start
            recorder = recorder_of(nodes)
            received = dict(recorder.counts) if recorder is not None else {}
        finally:
            close_nodes(nodes)
            executor.shutdown()
            clock_node.destroy_node()
    return RunSummary(steps=n_steps, simulated_s=(n_steps - 1) * step_ns * 1e-9, wall_s=wall, received=received, bag_path=bag_path)

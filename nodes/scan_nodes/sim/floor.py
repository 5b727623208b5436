"""The ROS floor of a graph: what rclpy itself costs for the graph's traffic, with nothing else.

A step of the in-process graph makes rclpy calls (publishes, raw takes) and runs the project's
own Python around them (the engine, timers, clocks, the nodes' callbacks, the recorder's
writing). The floor is the first part alone: :func:`graph_traffic` runs the graph for a few
steps and reads from the engine how many messages each topic got and each subscription took,
and one sample message per topic; :func:`measure_floor` then replays that traffic, spread evenly
over the same number of steps, in a private context with discovery off: the same publishers and
subscriptions (topics, types, QoS, so DDS matches the same readers), ``publish(bytes)`` of the
sample messages and raw takes (``take_message(type, raw=True)``), no timers, no clocks, no
callbacks, no writing. The graph's time per step over the floor's says how much the project adds.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.node import Node
from rclpy.serialization import serialize_message

from scan_nodes.sim.engine import Traffic
from scan_nodes.sim.graph import GraphSpec
from scan_nodes.sim.inprocess import graph_in_process, private_context
from scan_nodes.sim.rclpy_internals import raw_take


@dataclass(frozen=True)
class Floor:
    """The floor's rclpy calls per step and its measured time per step."""

    steps: int
    publishes_per_step: float
    takes_per_step: float
    us_per_step: float


def graph_traffic(spec: GraphSpec, bag_path: str, steps: int) -> tuple[Traffic, dict[str, bytes]]:
    """Run ``spec``'s graph in one process, recording to ``bag_path``, for ``steps`` steps: its
    traffic (:meth:`LockstepExecutor.traffic`) and the last message published on each topic, as CDR."""
    if steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    samples: dict[str, bytes] = {}
    with graph_in_process(spec, bag_path=bag_path) as (executor, _nodes):
        for node in executor.get_nodes():
            for pub in node.publishers:
                _capture(pub, samples)
        step_ns = spec.step_ns()
        for k in range(min(steps, spec.n_steps())):
            executor.step(k * step_ns)
        return executor.traffic(), samples


def _capture(pub, samples: dict[str, bytes]) -> None:
    topic, publish = pub.topic_name, pub.publish

    def capturing(msg) -> None:
        publish(msg)
        samples[topic] = msg if isinstance(msg, bytes) else serialize_message(msg)

    pub.publish = capturing


def _spread(total: int, steps: int) -> list[int]:
    """``total`` calls spread evenly over ``steps`` steps (how many in each)."""
    return [(k + 1) * total // steps - k * total // steps for k in range(steps)]


def measure_floor(traffic: Traffic, samples: dict[str, bytes], *, repeats: int = 3) -> Floor:
    """Replay ``traffic`` with rclpy calls only (see the module docstring); the median of ``repeats``."""
    steps = traffic.steps
    if steps < 1:
        raise ValueError("the traffic holds no step")
    with private_context() as context:
        node = Node("floor", context=context)
        try:
            schedule: list[tuple[list[tuple[Callable[[bytes], None], bytes]], list[Callable[[], Any]]]] = [([], []) for _ in range(steps)]
            publishers = {}
            for topic, msg_type, qos in traffic.publishers:
                if topic not in publishers:
                    publishers[topic] = node.create_publisher(msg_type, topic, qos)
            publishes = 0
            for topic, pub in publishers.items():
                count = traffic.published.get(topic, 0)
                if not count:
                    continue
                publishes += count
                data = samples[topic]
                for k, n in enumerate(_spread(count, steps)):
                    schedule[k][0].extend([(pub.publish, data)] * n)
            takes = 0
            for topic, msg_type, qos, taken in traffic.takes:
                sub = node.create_subscription(msg_type, topic, lambda _data: None, qos, raw=True)
                if not taken:
                    continue  # a reader DDS delivers to that is never taken from (still matched)
                takes += taken
                for k, n in enumerate(_spread(taken, steps)):
                    schedule[k][1].extend([raw_take(sub)] * n)
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                for publish_calls, take_calls in schedule:
                    for publish, data in publish_calls:
                        publish(data)
                    for take in take_calls:
                        take()
                times.append(time.perf_counter() - start)
                _drain(node)
        finally:
            node.destroy_node()
    return Floor(steps, publishes / steps, takes / steps, statistics.median(times) / steps * 1e6)


def _drain(node: Node) -> None:
    """Take what is left between repeats, so each repeat starts with empty queues."""
    for sub in node.subscriptions:
        take = raw_take(sub)
        while take() is not None:
            pass

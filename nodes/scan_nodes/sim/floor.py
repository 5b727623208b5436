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
from scan_nodes.sim.errors import GraphError, SimError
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
        raise GraphError(f"steps must be an integer >= 1, got {steps!r}")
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


FLOOR_PREFIX = "/floor"  # the floor's topics: beside a graph in the same process, never on its topics


class FloorReplay:
    """The floor of ``traffic``, ready to run: a node in a private context with the graph's
    publishers and subscriptions (under :data:`FLOOR_PREFIX`, so that a graph running in the
    same process never hears them) and the calls of each step. A context manager."""

    def __init__(self, traffic: Traffic, samples: dict[str, bytes]) -> None:
        if traffic.steps < 1:
            raise GraphError("the traffic holds no step")
        self.traffic = traffic
        self._samples = samples
        self._context_manager = private_context()
        self._node: Node | None = None
        self._schedule: list[tuple[list[tuple[Callable[[bytes], None], bytes]], list[Callable[[], Any]]]] = []
        self._next = 0  # the step of the schedule that runs next (it wraps around)
        self.publishes_per_step = 0.0
        self.takes_per_step = 0.0

    def __enter__(self) -> FloorReplay:
        context = self._context_manager.__enter__()
        try:
            self._build(Node("floor", context=context))
        except BaseException:
            self._context_manager.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        if self._node is not None:
            self._node.destroy_node()
            self._node = None
        self._context_manager.__exit__(None, None, None)

    def _build(self, node: Node) -> None:
        self._node = node
        traffic, steps = self.traffic, self.traffic.steps
        self._schedule = [([], []) for _ in range(steps)]
        publishers = {}
        for topic, msg_type, qos in traffic.publishers:
            if topic not in publishers:
                publishers[topic] = node.create_publisher(msg_type, FLOOR_PREFIX + topic, qos)
        publishes = 0
        for topic, pub in publishers.items():
            count = traffic.published.get(topic, 0)
            if not count:
                continue
            publishes += count
            data = self._samples[topic]
            for k, n in enumerate(_spread(count, steps)):
                self._schedule[k][0].extend([(pub.publish, data)] * n)
        takes = 0
        for topic, msg_type, qos, taken in traffic.takes:
            sub = node.create_subscription(msg_type, FLOOR_PREFIX + topic, lambda _data: None, qos, raw=True)
            if not taken:
                continue  # a reader DDS delivers to that is never taken from (still matched)
            takes += taken
            for k, n in enumerate(_spread(taken, steps)):
                self._schedule[k][1].extend([raw_take(sub)] * n)
        self.publishes_per_step = publishes / steps
        self.takes_per_step = takes / steps

    def run(self, steps: int) -> float:
        """Run the calls of the next ``steps`` steps (the schedule wraps around); wall seconds."""
        if self._node is None:
            raise SimError("FloorReplay.run outside its with block")
        schedule, k = self._schedule, self._next
        start = time.perf_counter()
        for _ in range(steps):
            publish_calls, take_calls = schedule[k]
            for publish, data in publish_calls:
                publish(data)
            for take in take_calls:
                take()
            k += 1
            if k == len(schedule):
                k = 0
        elapsed = time.perf_counter() - start
        self._next = k
        if k == 0:
            self.drain()
        return elapsed

    def drain(self) -> None:
        """Take what is left (at the end of the schedule, so that each pass starts with empty queues)."""
        if self._node is None:
            raise SimError("FloorReplay.run outside its with block")
        for sub in self._node.subscriptions:
            take = raw_take(sub)
            while take() is not None:
                pass


def measure_floor(traffic: Traffic, samples: dict[str, bytes], *, repeats: int = 3) -> Floor:
    """Replay ``traffic`` with rclpy calls only (see the module docstring); the median of ``repeats``."""
    with FloorReplay(traffic, samples) as floor:
        times = [floor.run(traffic.steps) for _ in range(repeats)]
    steps = traffic.steps
    return Floor(steps, floor.publishes_per_step, floor.takes_per_step, statistics.median(times) / steps * 1e6)


@dataclass(frozen=True)
class SideBySide:
    """A graph run and its floor, measured in alternating slices of steps (the same load for both)."""

    steps: int
    graph_s: float
    floor_s: float
    graph_cpu_s: float  # CPU seconds of this process (all its threads, DDS's too) in the graph's slices
    floor_cpu_s: float
    publishes_per_step: float
    takes_per_step: float


def graph_beside_floor(spec: GraphSpec, bag_path: str, traffic: Traffic, samples: dict[str, bytes],
                       *, slice_steps: int = 250) -> SideBySide:
    """Run ``spec``'s whole graph in one process, recording to ``bag_path``, in slices of
    ``slice_steps`` steps, each followed by as many steps of the floor: on a machine whose load
    changes, both are timed under the same load."""
    if slice_steps < 1:
        raise GraphError(f"slice_steps must be an integer >= 1, got {slice_steps!r}")
    step_ns, n_steps = spec.step_ns(), spec.n_steps()
    graph_s = floor_s = graph_cpu_s = floor_cpu_s = 0.0
    with FloorReplay(traffic, samples) as floor, graph_in_process(spec, bag_path=bag_path) as (executor, _nodes):
        for first in range(0, n_steps, slice_steps):
            last = min(first + slice_steps, n_steps)
            start, cpu_start = time.perf_counter(), time.process_time()
            for k in range(first, last):
                executor.step(k * step_ns)
            graph_s += time.perf_counter() - start
            graph_cpu_s += time.process_time() - cpu_start
            cpu_start = time.process_time()
            floor_s += floor.run(last - first)
            floor_cpu_s += time.process_time() - cpu_start
        executor.drain()
    return SideBySide(n_steps, graph_s, floor_s, graph_cpu_s, floor_cpu_s, floor.publishes_per_step, floor.takes_per_step)

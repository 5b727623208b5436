"""Run the whole graph in one process, in simulated time, deterministically.

Every node is built from the same ``--ros-args`` that ``ros2 run`` would pass it, inside a
private rclpy context (traffic stays in the process: ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``),
and the :class:`~scan_nodes.sim.engine.LockstepExecutor` steps them. SIGINT and SIGTERM stop
the run at the end of the current step; the bag is then closed completely.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from scan_nodes.sim.engine import LockstepExecutor
from scan_nodes.sim.graph import NODE_ORDER, GraphSpec


def node_class(executable: str) -> type[Node]:
    """The node class behind executable ``executable`` of scan_nodes."""
    if executable == "demand_generator":
        from scan_nodes.nodes.demand_generator import DemandGeneratorNode as cls
    elif executable == "plant":
        from scan_nodes.nodes.plant import PlantNode as cls
    elif executable == "controller":
        from scan_nodes.nodes.controller import ControllerNode as cls
    elif executable == "scan_geometry":
        from scan_nodes.nodes.scan_geometry import ScanGeometryNode as cls
    elif executable == "recorder":
        from scan_nodes.nodes.recorder import RecorderNode as cls
    else:
        raise ValueError(f"unknown executable {executable!r}")
    return cls


@dataclass
class RunSummary:
    """What a run did."""

    steps: int
    simulated_s: float
    wall_s: float
    interrupted: bool = False
    received: dict[str, int] = field(default_factory=dict)
    bag_path: str | None = None

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")


class _StopRequest:
    """Turns SIGINT/SIGTERM into a flag the step loop checks."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, frame: object) -> None:
        self.signal = signum


@contextmanager
def _stop_on_signals() -> Iterator[_StopRequest]:
    stop = _StopRequest()
    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, stop)
    except ValueError:  # not the main thread: leave signals alone
        pass
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def build_nodes(
    spec: GraphSpec, context: Context, *, bag_path: str | None = None, nodes: tuple[str, ...] | None = None
) -> dict[str, Node]:
    """The graph's nodes in graph order, built from their ``--ros-args`` in ``context``.

    ``nodes`` selects a subset; without ``bag_path`` there is no recorder.
    """
    built: dict[str, Node] = {}
    try:
        for name, executable in NODE_ORDER:
            if nodes is not None and name not in nodes:
                continue
            extra = {}
            if executable == "scan_geometry":
                # In one lockstep process no plant runs ahead of geometry: the latest state is all
                # it needs (the values are the same; the older states are not even taken).
                extra["latest_only"] = True
            if executable == "recorder":
                if bag_path is None:
                    continue
                extra["bag_path"] = str(bag_path)
            built[name] = node_class(executable)(context=context, cli_args=spec.ros_args(name, extra=extra))
    except BaseException:
        close_nodes(built)
        raise
    return built


def close_nodes(nodes: dict[str, Node]) -> None:
    """Close (the recorder closes its bag) and destroy nodes, last first."""
    for node in reversed(list(nodes.values())):
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()


@contextmanager
def private_context() -> Iterator[Context]:
    """An initialised rclpy context of our own, traffic kept inside the process."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


@contextmanager
def graph_in_process(
    spec: GraphSpec, *, bag_path: str | None = None, nodes: tuple[str, ...] | None = None
) -> Iterator[tuple[LockstepExecutor, dict[str, Node]]]:
    """Build the graph's nodes in a private context; yield ``(executor, nodes by name)``."""
    with private_context() as context:
        executor = LockstepExecutor(context=context)
        clock_node = Node("sim_clock", context=context, cli_args=["--ros-args", "-p", "use_sim_time:=true"])
        executor.enable_clock(clock_node)
        executor.add_node(clock_node)
        built = build_nodes(spec, context, bag_path=bag_path, nodes=nodes)
        try:
            for node in built.values():
                executor.add_node(node)
            yield executor, built
        finally:
            close_nodes(built)
            executor.shutdown()
            clock_node.destroy_node()


def run_in_process(
    spec: GraphSpec,
    bag_path: str | None,
    *,
    progress: Callable[[float, float, float], None] | None = None,
    progress_every_s: float = 0.5,
) -> RunSummary:
    """Run ``spec`` to its duration; ``progress(sim_s, duration_s, rtf)`` is called now and then."""
    step_ns = spec.step_ns()
    n_steps = spec.n_steps()
    with _stop_on_signals() as stop, graph_in_process(spec, bag_path=bag_path) as (executor, nodes):
        start = time.perf_counter()
        next_report = start + progress_every_s
        k = 0
        for k in range(n_steps):
            if stop.signal is not None:
                break
            executor.step(k * step_ns)
            if progress is not None and (k & 63) == 0:
                now = time.perf_counter()
                if now >= next_report:
                    next_report = now + progress_every_s
                    sim_s = k * step_ns * 1e-9
                    progress(sim_s, spec.duration_s, sim_s / (now - start))
        else:
            k = n_steps
        if progress is not None:
            sim_s = max(k - 1, 0) * step_ns * 1e-9
            progress(sim_s, spec.duration_s, sim_s / max(time.perf_counter() - start, 1e-9))
            print(file=sys.stderr)
        executor.drain()
        wall = time.perf_counter() - start
        recorder = nodes.get("recorder")
        received = dict(recorder.counts) if recorder is not None else {}
        steps_done = k
        return RunSummary(
            steps=steps_done,
            simulated_s=max(steps_done - 1, 0) * step_ns * 1e-9,
            wall_s=wall,
            interrupted=stop.signal is not None,
            received=received,
            bag_path=bag_path,
        )

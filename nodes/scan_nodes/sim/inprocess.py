"""Run the whole graph in one process, in simulated time, deterministically.

Every node is built from the same ``--ros-args`` that ``ros2 run`` would pass it, inside a
private rclpy context, and the :class:`~scan_nodes.sim.engine.LockstepExecutor` steps them.
The context is hermetic whatever the user's ROS environment holds: discovery ``OFF``, no
domain, peers or Fast DDS profiles of the user's (:mod:`scan_nodes.sim.isolation`), so that
traffic stays in the process; a run meant to be seen from outside names its domain
(``domain_id``). SIGINT, SIGTERM and SIGHUP stop the run at the end of the current step; the
bag is then closed completely. A run that fails raises :class:`RunFailure`, which says how many
steps completed and what the bag holds.
"""

from __future__ import annotations

import dataclasses
import gc
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from scan_nodes.sim.engine import GRAPH_CHECK_EVERY, LockstepExecutor
from scan_nodes.sim.errors import GraphError, SimError
from scan_nodes.sim.graph import GraphSpec
from scan_nodes.sim.isolation import DomainReservation, process_environment, run_environment
from scan_nodes.sim.signals import stop_on_signals

if TYPE_CHECKING:
    from scan_nodes.nodes.recorder import MessageSink, RecorderNode

# The step loop stops at the end of a step on a signal (the shared mechanism of every command).


def node_class(executable: str) -> type[Node]:
    """The node class behind executable ``executable`` of scan_nodes."""
    cls: type[Node]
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
    elif executable == "sensor":
        from scan_nodes.nodes.sensor import SensorNode as cls
    elif executable == "estimator":
        from scan_nodes.nodes.estimator import EstimatorNode as cls
    else:
        raise GraphError(f"unknown executable {executable!r}")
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
    bag_intact: bool | None = None  # as 'bag info' found the bag (None: not read, or no bag)

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")

    def describe_completed(self, of_steps: int | None = None) -> str:
        """``N [of M] steps completed (up to t = T s simulated)``."""
        of = "" if of_steps is None else f" of {of_steps}"
        until = f" (up to t = {self.simulated_s:.9g} s simulated)" if self.steps else ""
        return f"{self.steps}{of} steps completed{until}"

    def describe_bag(self) -> str:
        """What the bag holds, per topic, as the recorder counted it."""
        if self.bag_path is None:
            return "no bag"
        if not self.received:
            return f"bag {self.bag_path}: the recorder did not report what it holds"
        counts = ", ".join(f"{topic} {n}" for topic, n in self.received.items())
        incomplete = " (incomplete: counted as 'bag repair' would recover it)" if self.bag_intact is False else ""
        return f"bag {self.bag_path} holds {counts}{incomplete}"

    def counted_from_bag(self) -> RunSummary:
        """This summary with ``received`` read from the bag as ``./scanner bag info`` reads it
        (what a failed run's recorder counted may not all have reached the file: a full disk, a
        killed recorder); unchanged when there is no readable bag."""
        if self.bag_path is None:
            return self
        from scan_nodes.bag.errors import BagError
        from scan_nodes.bag.info import bag_info

        try:
            info = bag_info(self.bag_path)
        except (BagError, OSError):
            return self
        counts = {str(t["name"]): int(t["count"]) for t in info["topics"]}
        steps, simulated_s = self.steps, self.simulated_s
        recorded = counts.get("/clock")
        if recorded is not None and recorded < steps:
            # One /clock a step: the bag holds that many steps. With --processes the recorder may
            # lag the other nodes by a window, and fail there: the steps completed are the bag's.
            step_s = simulated_s / (steps - 1) if steps > 1 else 0.0
            steps, simulated_s = recorded, max(recorded - 1, 0) * step_s
        return dataclasses.replace(self, steps=steps, simulated_s=simulated_s, received=counts,
                                   bag_intact=bool(info["intact"]))


def completed_summary(steps: int, step_ns: int, **fields: Any) -> RunSummary:
    """A summary of ``steps`` completed steps (the last one at ``(steps - 1) * step_ns``)."""
    return RunSummary(steps=steps, simulated_s=max(steps - 1, 0) * step_ns * 1e-9, **fields)


class RunFailure(SimError, RuntimeError):
    """A run ended early because something failed; ``summary`` is what it completed.

    ``str()`` is the reason and the completed steps, one line; ``summary.describe_bag()`` says
    what the bag holds.
    """

    def __init__(self, reason: str, summary: RunSummary | None = None) -> None:
        self.reason = reason
        # What the bag holds, as bag info reads it: the one count a user can check afterwards.
        self.summary = summary.counted_from_bag() if summary is not None else None
        super().__init__(reason if summary is None else f"{reason}; {summary.describe_completed()}")

    def with_summary(self, summary: RunSummary) -> RunFailure:
        """The same failure (same type) with what the run completed."""
        failure = type(self)(self.reason, summary)
        failure.__cause__ = self.__cause__
        return failure


def failure_reason(exc: BaseException) -> str:
    """One line naming what went wrong (the type too when it is not one of the run's own)."""
    if isinstance(exc, RunFailure):
        return exc.reason
    text = str(exc).replace("\n", " ")
    if isinstance(exc, RuntimeError):
        return text
    return f"{type(exc).__name__} in a node (SCANNER_DEBUG=1 shows where): {text}"


def build_nodes(
    spec: GraphSpec, context: Context, *, bag_path: str | None = None, nodes: tuple[str, ...] | None = None,
    sink: MessageSink | None = None,
) -> dict[str, Node]:
    """The graph's nodes in graph order, built from their ``--ros-args`` in ``context``.

    ``nodes`` selects a subset; without ``bag_path`` there is no recorder; ``sink`` sees what it records.
    """
    built: dict[str, Node] = {}
    try:
        for name, executable in spec.node_order():
            if nodes is not None and name not in nodes:
                continue
            extra: dict[str, Any] = {}
            if executable == "scan_geometry":
                # In one lockstep process no plant runs ahead of geometry: the latest state is all
                # it needs (the values are the same; the older states are not even taken).
                extra["latest_only"] = True
            if executable == "recorder":
                if bag_path is None:
                    continue
                extra["bag_path"] = str(bag_path)
            kwargs: dict[str, Any] = {"sink": sink} if executable == "recorder" and sink is not None else {}
            built[name] = node_class(executable)(context=context, cli_args=spec.ros_args(name, extra=extra), **kwargs)
    except BaseException:
        close_nodes(built)
        raise
    return built


def recorder_of(nodes: dict[str, Node]) -> RecorderNode | None:
    """The recorder among ``nodes`` built by :func:`build_nodes` (None: the graph records nothing)."""
    return cast("RecorderNode | None", nodes.get("recorder"))


def close_nodes(nodes: dict[str, Node]) -> None:
    """Close (the recorder closes its bag) and destroy nodes, last first."""
    for node in reversed(list(nodes.values())):
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()


@contextmanager
def private_context(*, domain_id: int | None = None) -> Iterator[Context]:
    """An initialised rclpy context of our own.

    Without ``domain_id``, traffic stays inside the process whatever the environment holds
    (discovery ``OFF``, the user's discovery settings removed). With it, the context is on that
    domain with the user's discovery settings (a run meant to be seen by other ROS tools), and
    the domain is reserved against the other runs of this project on the machine.
    """
    explicit = domain_id is not None
    env = run_environment(os.environ, domain_id=domain_id, explicit=explicit, discovery_range="OFF")
    reservation = DomainReservation(domain_id) if explicit else None
    if reservation is not None:
        reservation.acquire()
    try:
        # rcl reads the discovery settings at init, Fast DDS its profiles and discovery server
        # when the first participant is made: the environment holds until the context ends.
        with process_environment(env):
            context = Context()
            rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
            try:
                yield context
            finally:
                rclpy.shutdown(context=context)
    finally:
        if reservation is not None:
            reservation.release()


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Every object made so far (the modules, numba's compiled kernels, the built graph) out of
    the garbage collector's sight while the block runs (``gc.freeze``), back in it afterwards.

    The step allocates little that the collector tracks, but the first full collection of a run
    walks the whole heap of rclpy, numpy, scipy and numba: about 180 ms of CPU (printed by a
    ``gc.callbacks`` count over 10,000 steps of section 7.2 on the loaded machine), a pause at
    one step that a 1 s run pays as 18 us per step. Frozen, that heap is skipped; nothing of
    it is garbage while the graph runs. Nested blocks (the engine inside a study's worker) each
    unfreeze at their end, which only gives the collector back its full heap early.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@contextmanager
def graph_in_process(
    spec: GraphSpec,
    *,
    bag_path: str | None = None,
    nodes: tuple[str, ...] | None = None,
    domain_id: int | None = None,
    graph_check_every: int | None = None,
    sink: MessageSink | None = None,
) -> Iterator[tuple[LockstepExecutor, dict[str, Node]]]:
    """Build the graph's nodes in a private context; yield ``(executor, nodes by name)``."""
    with private_context(domain_id=domain_id) as context:
        executor = LockstepExecutor(
            context=context, graph_check_every=GRAPH_CHECK_EVERY if graph_check_every is None else graph_check_every
        )
        clock_node = Node("sim_clock", context=context, cli_args=["--ros-args", "-p", "use_sim_time:=true"])
        executor.enable_clock(clock_node)
        executor.add_node(clock_node)
        built = build_nodes(spec, context, bag_path=bag_path, nodes=nodes, sink=sink)
        try:
            for node in built.values():
                executor.add_node(node)
            with frozen_heap():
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
    domain_id: int | None = None,
    sink: MessageSink | None = None,
    rate: float | None = None,
) -> RunSummary:
    """Run ``spec`` to its duration; ``progress(sim_s, duration_s, rtf)`` is called now and then.

    ``domain_id``: run visibly on that ROS domain (default: hermetic, see :func:`private_context`).
    ``sink``: sees every message the recorder records (a live view); ``rate``: simulated time goes at
    ``rate`` x real time at most (default: as fast as it can).
    Raises :class:`RunFailure` (what completed, what the bag holds) if a node or the engine fails.
    """
    step_ns = spec.step_ns()
    n_steps = spec.n_steps()
    k = 0
    start = time.perf_counter()
    recorder: RecorderNode | None = None
    stepping = False  # a failure before (a bad parameter, no domain) is raised as it is
    try:
        with stop_on_signals() as stop, graph_in_process(spec, bag_path=bag_path, domain_id=domain_id, sink=sink) as (executor, nodes):
            recorder = recorder_of(nodes)
            stepping = True
            start = time.perf_counter()
            next_report = start  # the first report at the first step: the run has started
            for k in range(n_steps):
                if stop.signal is not None:
                    break
                if rate is not None:  # paced for a person watching: step k is due at k steps / rate of wall time
                    delay = start + k * step_ns * 1e-9 / rate - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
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
            interrupted = stop.signal is not None
    except Exception as exc:
        if not stepping:
            raise
        # The nodes are closed by now (the recorder closed its bag): say what was completed.
        # Step k was under way: steps 0 .. k - 1 completed.
        summary = completed_summary(
            k, step_ns, wall_s=time.perf_counter() - start, bag_path=bag_path,
            received=dict(recorder.counts) if recorder is not None else {},
        )
        if isinstance(exc, RunFailure):
            raise exc.with_summary(summary) from exc.__cause__
        raise RunFailure(failure_reason(exc), summary) from exc
    return completed_summary(
        k, step_ns, wall_s=time.perf_counter() - start, interrupted=interrupted,
        received=dict(recorder.counts) if recorder is not None else {}, bag_path=bag_path,
    )

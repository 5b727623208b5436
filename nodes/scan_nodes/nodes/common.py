"""What every scanner node shares: validated parameters, QoS, stamps, input checks, ``main``.

Parameters come from the core's table (:mod:`scan_nodes.core.nodeparams`): declared with a
description and their allowed range or choices (visible to ``ros2 param describe``), and
checked with the table so that a bad value stops the node at start with one message naming
the parameter and what is allowed, never a traceback. Each is typed as the table says (no
dynamic typing): a double stays a double, so an integer for it (``-p u0_v:=20`` at start,
``ros2 param set /large_controller u0_v 10`` while running) is refused with rclpy's reason
(write ``20.0``); the run description passes every double as a double.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from scan_nodes.core.actuator import MIRRORS  # noqa: F401 - the nodes' mirrors are the core's
from scan_nodes.core.nodeparams import (
    SCHEDULED_CHANGES,
    build_config,
    node_params,
    parse_change,
    runtime_params,
)
from scan_nodes.core.params import BOOL, FLOAT, INT, STRING, STRING_LIST, Param, ParameterError, format_value

MAX_ANGLE_RAD = math.radians(45.0)  # beyond the mechanical range of either mirror
# The ROS type of each type of the table: every parameter is declared with its type, never dynamically.
PARAMETER_TYPES = {FLOAT: Parameter.Type.DOUBLE, INT: Parameter.Type.INTEGER, BOOL: Parameter.Type.BOOL,
                   STRING: Parameter.Type.STRING, STRING_LIST: Parameter.Type.STRING_ARRAY}

# Reliable and deep enough that a lockstep step (or a window of steps over processes) never
# overflows a queue.
GRAPH_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATEST_ONLY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class Parameters:
    """Declares one node's parameters from the core's table and checks them with it.

    Each is declared with its description, what it allows (``additional_constraints``), its
    range (``floating_point_range`` / ``integer_range``) and ``read_only`` as the table says, so
    ``ros2 param describe`` shows them; a bad value stops the node with one message naming the
    parameter and what is allowed (the same words as ``./scanner sim`` uses before a run).
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self.scheduled_changes: tuple[str, ...] = ()  # set by config(): the node applies them itself

    def _fail(self, p: Param, value: Any) -> ParameterError:
        return ParameterError(f"{self._node.get_name()}: parameter {p.name} must be {p.allowed()}, got {value!r}")

    def _unresolved(self, p: Param, value: Any) -> ParameterError:
        return ParameterError(
            f"{self._node.get_name()}: parameter {p.name} is {value!r}, which a run description resolves before the run "
            f"('./scanner sim --dump-params' prints the value); a node takes {dataclasses.replace(p, words=()).allowed()}"
        )

    def declare(self, p: Param) -> Any:
        """Declare ``p`` with its type and return its checked value (a value of another type is refused)."""
        descriptor = ParameterDescriptor(description=p.description, additional_constraints=p.allowed(), read_only=p.read_only)
        if p.type == INT and p.choices:
            descriptor.integer_range = [IntegerRange(from_value=min(p.choices), to_value=max(p.choices), step=1)]
        if p.type == FLOAT and p.low is not None and p.high is not None:
            descriptor.floating_point_range = [FloatingPointRange(from_value=p.low, to_value=p.high, step=0.0)]
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        if p.type == FLOAT and isinstance(default, int) and not isinstance(default, bool):
            default = float(default)
        # rclpy types a parameter by its default; without one (or an empty list, which it would
        # take for a byte array) it is declared by its type and holds a value only when given one.
        typed = default if default is not None and default != [] else PARAMETER_TYPES[p.type]
        try:
            value = self._node.declare_parameter(p.name, typed, descriptor).value
        except InvalidParameterTypeException as exc:
            override = getattr(self._node, "_parameter_overrides", {}).get(p.name)
            given = override.value if override is not None else default
            if p.words and given in p.words:
                raise self._unresolved(p, given) from None
            hint = f": write {format_value(float(given))}" if p.type == FLOAT and isinstance(given, int) else ""
            reason = str(exc).rsplit(": ", 1)[0]  # rclpy's words without the parameter's name repeated
            raise ParameterError(
                f"{self._node.get_name()}: parameter {p.name} is a {p.type}, {p.allowed()}, got {given!r}{hint} (rclpy: {reason})"
            ) from None
        except Exception:  # rclpy refused the value (range): say it in the table's words
            # rclpy has no public accessor for the value it refused; its overrides table holds it.
            override = getattr(self._node, "_parameter_overrides", {}).get(p.name)
            raise self._fail(p, override.value if override is not None else default) from None
        if value is None:  # declared by its type and not given: the table's default
            value = p.default
        if p.words and value in p.words:
            raise self._unresolved(p, value)
        try:
            return p.check(value)
        except ParameterError:
            raise self._fail(p, value) from None

    def declare_kind(self, kind: str) -> dict[str, Any]:
        """Declare every parameter of node kind ``kind`` (``mirror`` first: the plant's defaults depend on it)."""
        params = node_params(kind)
        values: dict[str, Any] = {}
        if any(p.name == "mirror" for p in params):
            values["mirror"] = self.declare(next(p for p in params if p.name == "mirror"))
            params = node_params(kind, values["mirror"])
        for p in params:
            if p.name not in values:
                values[p.name] = self.declare(p)
        return values

    def config(self, kind: str) -> Any:
        """The core configuration of this ``kind`` node from its declared parameters."""
        values = self.declare_kind(kind)
        self.scheduled_changes = tuple(values.get(SCHEDULED_CHANGES.name, ()))
        try:
            return build_config(kind, values)
        except ParameterError as exc:
            raise ParameterError(f"{self._node.get_name()}: {exc}") from None

    def runtime(self, kind: str) -> RuntimeParameters:
        """The node's runtime parameters (call after :meth:`config`, once every parameter is declared)."""
        return RuntimeParameters(self._node, kind, self.scheduled_changes)


_NO_CHANGES: Mapping[str, Any] = MappingProxyType({})


class RuntimeParameters:
    """The node's parameters that may change while it runs (``read_only: false`` in the table).

    A change (``ros2 param set``, a ``SetParameters`` request, or a scheduled change of the
    run description, parameter ``scheduled_changes``) is checked with the table and refused
    with its reason when it is out of range; an accepted one is applied at the node's next
    instant (:meth:`due`, called first in the node's timer) and logged once. Scheduled
    changes apply at the first instant at or after their simulated time, so a run gives the
    same values every time; a change by hand applies whenever it arrives.
    """

    def __init__(self, node: Node, kind: str, scheduled: Sequence[str] = ()) -> None:
        self._node = node
        self._params = runtime_params(kind)
        self._pending: dict[str, Any] = {}
        schedule = []
        for text in scheduled:
            try:
                t_s, name, value = parse_change(text)
                if name not in self._params:
                    allowed = ", ".join(self._params) or "none"
                    raise ParameterError(f"{name} cannot change while the node runs (runtime parameters: {allowed})")
                value = self._params[name].check(value)
            except ParameterError as exc:
                raise ParameterError(f"{node.get_name()}: parameter scheduled_changes: {exc}") from None
            schedule.append((round(t_s * 1e9), name, value))
        self._schedule = sorted(schedule, key=lambda item: item[0])  # stable: same instant, given order
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        accepted = {}
        for parameter in parameters:
            p = self._params.get(parameter.name)
            if p is None:
                continue  # not ours to check (read-only ones rclpy refuses itself)
            try:
                accepted[p.name] = p.check(parameter.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        self._pending.update(accepted)
        return SetParametersResult(successful=True)

    def due(self, t_ns: int) -> Mapping[str, Any]:
        """The changes to apply at ``t_ns`` (scheduled ones due by then, then those set by hand), logged."""
        if not self._pending and not (self._schedule and self._schedule[0][0] <= t_ns):
            return _NO_CHANGES  # every control and sample instant asks: no dict made when nothing changes
        while self._schedule and self._schedule[0][0] <= t_ns:
            _, name, value = self._schedule.pop(0)
            result = self._node.set_parameters([Parameter(name, value=value)])[0]
            if not result.successful:
                raise ParameterError(f"{self._node.get_name()}: scheduled change of {name} refused: {result.reason}")
        changes, self._pending = self._pending, {}
        for name, value in changes.items():
            self._node.get_logger().info(f"{name} = {value!r} from t = {t_ns * 1e-9:.9g} s")
        return changes


def stamp_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(header: Any, t_ns: int) -> None:
    """Fill ``header.stamp`` from integer nanoseconds."""
    header.stamp.sec, header.stamp.nanosec = divmod(t_ns, 1_000_000_000)


def now_ns(node: Node) -> int:
    """The node's ROS time (simulated time under ``use_sim_time``) in nanoseconds."""
    return clock_ns(node.get_clock().handle)


def clock_ns(handle: Any) -> int:
    """:func:`now_ns` from the rcl handle of a node's clock (``node.get_clock().handle``, read
    once: a node keeps its clock for life), for a timer callback that asks it at every step."""
    # Clock.now() builds an rclpy Time object (a few microseconds, paid several times per
    # simulated step); reading the clock handle gives the same integer without it.
    with handle:
        return handle.get_now().nanoseconds


TIME_GIVEN_ATTRIBUTE = "at_time"


def with_time_given(callback: Callable[..., None], at_time: Callable[..., None]) -> Callable[..., None]:
    """``callback`` (a subscription's or timer's callback that reads the node's ROS time first)
    marked with ``at_time(t_ns, *args)``: the same call with that time given.

    rclpy's executors call the result as they would call ``callback`` (a ``functools.partial``
    of it: no extra Python frame). An engine that sets the node's clock to ``t_ns`` itself right
    before the call (the simulation's lockstep engine) may call ``result.at_time(t_ns, *args)``
    instead: the same effect, without reading back the time it has just set (about 2 us a read;
    the recorder stamps every message of the graph, the plants and controllers every tick)."""
    marked = functools.partial(callback)
    setattr(marked, TIME_GIVEN_ATTRIBUTE, at_time)
    return marked


def period_ns(period_s: float) -> int:
    """A period in integer nanoseconds; all timing in the graph is done on this integer grid."""
    return int(round(period_s * 1e9))


class InputGuard:
    """Rejects non-finite or out-of-range input messages, says so once, and counts them."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self.rejected = 0
        self._said: set[str] = set()

    def reject(self, topic: str, why: str) -> None:
        self.rejected += 1
        if topic not in self._said:
            self._said.add(topic)
            full = self._node.resolve_topic_name(topic)  # named as ROS tools name it: under the namespace
            self._node.get_logger().warning(
                f"rejected a message on {full}: {why}; keeping the last valid input "
                "(further rejections on this topic are only counted)"
            )

    def check(self, topic: str, values: dict[str, tuple[float, float]]) -> bool:
        """True when every ``name: (value, limit)`` is finite and within +/- limit; else reject."""
        for name, (value, limit) in values.items():
            if not math.isfinite(value):
                self.reject(topic, f"{name} is {value}")
                return False
            if abs(value) > limit:
                self.reject(topic, f"|{name}| = {abs(value):g} exceeds the allowed {limit:g}")
                return False
        return True


# How often a spinning node looks whether its context was shut down, besides the wake-up the
# shutdown sends: once on a clean clone a recorder that had answered a request sat in an endless
# ``rcl_wait`` (no timeout) after SIGINT, rclpy's signal thread idle, the wake-up lost (gdb's
# stacks are quoted in the project's notes). Twice a second costs an idle node nothing measurable.
SHUTDOWN_CHECK_S = 0.5


def spin_until_shutdown(node: Node, check_s: float = SHUTDOWN_CHECK_S) -> None:
    """``rclpy.spin(node)`` on an executor of the node's own, whose waits end every ``check_s``
    to look at the context: the node stops at most ``check_s`` after its context is shut down
    (SIGINT, SIGTERM) even when the wake-up of the wait is lost."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while executor.context.ok():
            executor.spin_once(timeout_sec=check_s)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def run_node(
    factory: Callable[[], Node], args: list[str] | None = None, *, spin: Callable[[Node], None] | None = None
) -> int:
    """``main`` of every node executable: init, build, spin (or ``spin(node)``), and shut down cleanly.

    ``spin``: how to run the built node instead of :func:`spin_until_shutdown` (the simulation's lockstep
    worker, see :mod:`scan_nodes.sim.executables`); a bad parameter exits with code 2 and one line.
    """
    rclpy.init(args=args)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        (spin or spin_until_shutdown)(node)
    except ParameterError as exc:
        print(str(exc), file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT or SIGTERM while the node was still starting: rclpy's handler shut the context
        # down under the half-built node, whose next rcl call then failed. An interruption, not a fault.
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code

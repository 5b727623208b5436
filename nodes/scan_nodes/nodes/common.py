"""What every scanner node shares: validated parameters, QoS, stamps, input checks, ``main``.

Parameters are declared with a description and their allowed range or choices (visible to
``ros2 param describe``), and validated here so that a bad value stops the node at start
with one message naming the parameter and what is allowed, never a traceback. Numbers given
as integers on the command line (``-p u0_v:=20``) are accepted for float parameters.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

MIRRORS = ("large", "small")
MAX_ANGLE_RAD = math.radians(45.0)  # beyond the mechanical range of either mirror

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


class ParameterError(ValueError):
    """A node parameter outside what the node allows."""


def _describe_range(low: float | None, high: float | None, low_open: bool, high_open: bool, unit: str) -> str:
    left = "(" if low_open else "["
    right = ")" if high_open else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"a number in {left}{lo}, {hi}{right}{' ' + unit if unit else ''}"


class Parameters:
    """Declares and validates the parameters of one node."""

    def __init__(self, node: Node) -> None:
        self._node = node

    def _declare(self, name: str, default: Any, description: str, **descriptor: Any) -> Any:
        desc = ParameterDescriptor(description=description, **descriptor)
        try:
            return self._node.declare_parameter(name, default, desc).value
        except Exception as exc:  # rclpy raises several types; all mean "bad value"
            raise ParameterError(f"{self._node.get_name()}: parameter {name}: {exc}") from None

    def number(
        self,
        name: str,
        default: float,
        description: str,
        *,
        low: float | None = None,
        high: float | None = None,
        low_open: bool = False,
        high_open: bool = False,
        unit: str = "",
    ) -> float:
        """A float parameter in the given interval (integers accepted)."""
        allowed = _describe_range(low, high, low_open, high_open, unit)
        extra: dict[str, Any] = {"dynamic_typing": True}
        value = self._declare(name, float(default), f"{description} ({allowed})", **extra)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if ok:
            value = float(value)
            ok = not (
                (low is not None and (value < low or (low_open and value == low)))
                or (high is not None and (value > high or (high_open and value == high)))
            )
        if not ok:
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be {allowed}, got {value!r}")
        return value

    def number_or(
        self,
        name: str,
        default: float,
        description: str,
        *,
        low: float,
        high: float,
        unit: str = "",
        words: Sequence[str],
    ) -> float | str:
        """A float parameter in ``[low, high]``, or one of the keywords ``words``."""
        value = self._declare(name, float(default), description, dynamic_typing=True)
        if isinstance(value, str) and value in words:
            return value
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and low <= value <= high
        if not ok:
            allowed = _describe_range(low, high, False, False, unit) + " or " + " or ".join(repr(w) for w in words)
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be {allowed}, got {value!r}")
        return float(value)

    def integer(self, name: str, default: int, description: str, *, choices: Sequence[int]) -> int:
        """An integer parameter from ``choices``."""
        rng = IntegerRange(from_value=min(choices), to_value=max(choices), step=1)
        value = self._declare(name, default, description, dynamic_typing=True, integer_range=[rng])
        if isinstance(value, bool) or not isinstance(value, int) or value not in choices:
            allowed = ", ".join(map(str, choices))
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be one of {allowed}, got {value!r}")
        return int(value)

    def choice(self, name: str, default: str, description: str, *, choices: Sequence[str]) -> str:
        """A string parameter from ``choices``."""
        allowed = ", ".join(choices)
        value = self._declare(
            name, default, description, dynamic_typing=True, additional_constraints=f"one of: {allowed}"
        )
        if value not in choices:
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be one of {allowed}, got {value!r}")
        return str(value)

    def flag(self, name: str, default: bool, description: str) -> bool:
        """A boolean parameter."""
        value = self._declare(name, default, description, dynamic_typing=True)
        if not isinstance(value, bool):
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be true or false, got {value!r}")
        return value

    def text(self, name: str, default: str, description: str) -> str:
        """A free string parameter."""
        value = self._declare(name, default, description, dynamic_typing=True)
        if not isinstance(value, str):
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be a string, got {value!r}")
        return value

    def strings(self, name: str, default: Sequence[str], description: str) -> list[str]:
        """A string-array parameter."""
        value = self._declare(name, list(default), description, dynamic_typing=True)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"{self._node.get_name()}: parameter {name} must be a list of strings, got {value!r}")
        return list(value)


def stamp_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(header: Any, t_ns: int) -> None:
    """Fill ``header.stamp`` from integer nanoseconds."""
    header.stamp.sec, header.stamp.nanosec = divmod(t_ns, 1_000_000_000)


def now_ns(node: Node) -> int:
    """The node's ROS time (simulated time under ``use_sim_time``) in nanoseconds."""
    # Clock.now() builds an rclpy Time object (a few microseconds, paid several times per
    # simulated step); reading the clock handle gives the same integer without it.
    handle = node.get_clock().handle
    with handle:
        return handle.get_now().nanoseconds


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
            self._node.get_logger().warning(
                f"rejected a message on {topic}: {why}; keeping the last valid input "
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


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main`` of every node executable: init, build, spin, and shut down cleanly.

    In lockstep mode (started by ``./scanner sim --processes``), the node is stepped by the
    simulation's coordinator instead of spinning freely.
    """
    from scan_nodes.sim.lockstep import LockstepWorker, lockstep_channel_from_env

    rclpy.init(args=args)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        channel = lockstep_channel_from_env()
        if channel is not None:
            LockstepWorker(node, channel).run()
        else:
            rclpy.spin(node)
    except ParameterError as exc:
        print(str(exc), file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code

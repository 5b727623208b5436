"""``scan_geometry``: where the beam meets the vertical plane, from both mirrors' states.

Every ``period_s`` (4 ms by default, the demand's sampling) it publishes ``scan/point`` from the
latest ``large/state`` and ``small/state``; with ``every_state`` it publishes a point for every
``small/state`` message instead, paired with the latest large-mirror state at or before it.
The geometry is :func:`scan_nodes.core.geometry.scan_point`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from rclpy.node import Node
from scan_msgs.msg import MirrorState, ScanPoint

from scan_nodes.core.geometry import GeometryConfig, scan_point
from scan_nodes.nodes.fastcdr import codec
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    LATEST_ONLY_QOS,
    MAX_ANGLE_RAD,
    InputGuard,
    Parameters,
    now_ns,
    run_node,
)


STATE = codec(MirrorState)
POINT = codec(ScanPoint)
# The node reads and writes these messages as flat tuples by position (see fastcdr).
STATE.require_fields(("angle",), start=3, user="scan_geometry")
POINT.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "x", "y", "range", "large_angle",
                      "small_angle"), complete=True, user="scan_geometry")


class ScanGeometryNode(Node):
    """Publishes scan points in the vertical plane at ``range_m``."""

    def __init__(self, **kwargs) -> None:
        super().__init__("scan_geometry", **kwargs)
        config: GeometryConfig = Parameters(self).config("scan_geometry")
        self.range_m = config.range_m
        self.mirror_distance_m = config.mirror_distance_m
        self.period_s = config.period_s
        self.every_state = config.every_state
        latest_only = config.latest_only
        self.guard = InputGuard(self)
        self._small: list[tuple[int, float]] = []  # (stamp ns, angle rad) since the last tick
        self._large_history: list[tuple[int, float]] = []  # the latest first, newer ones after it
        # Every state is queued by default: in a lockstep run over processes the plants may
        # already have published a later step's state when this node runs.
        qos = LATEST_ONLY_QOS if latest_only and not self.every_state else GRAPH_QOS
        self.create_subscription(MirrorState, "large/state", self.on_large, qos, raw=True)
        self.create_subscription(MirrorState, "small/state", self.on_small, qos, raw=True)
        self.point_pub = self.create_publisher(ScanPoint, "scan/point", GRAPH_QOS)
        self.create_timer(self.period_s, self.on_tick)

    def _stamped_angle(self, topic: str, data: bytes) -> tuple[int, float] | None:
        sec, nanosec, _frame, angle = STATE.decode(data)[:4]
        if self.guard.check(topic, {"angle [rad]": (angle, MAX_ANGLE_RAD)}):
            return sec * 1_000_000_000 + nanosec, angle
        return None

    def on_large(self, data: bytes) -> None:
        item = self._stamped_angle("large/state", data)
        if item is not None:
            self._large_history.append(item)

    def on_small(self, data: bytes) -> None:
        item = self._stamped_angle("small/state", data)
        if item is not None:
            self._small.append(item)

    def _publish(self, t_ns: int, large: float, small: float) -> None:
        x, y = scan_point(large, small, self.range_m, self.mirror_distance_m)
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        self.point_pub.publish(POINT.encode((sec, nanosec, "scan_plane", x, y, self.range_m, large, small)))

    def on_tick(self) -> None:
        history, smalls = self._large_history, self._small
        if self.every_state:
            for stamp, small in smalls:
                while len(history) > 1 and history[1][0] <= stamp:
                    history.pop(0)
                if history and history[0][0] <= stamp:
                    self._publish(stamp, history[0][1], small)
            del smalls[:]
            del history[:-1]
            return
        if history and smalls:
            self._publish(now_ns(self), history[-1][1], smalls[-1][1])
        del history[:-1]
        del smalls[:-1]


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(ScanGeometryNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

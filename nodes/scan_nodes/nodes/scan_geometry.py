"""``scan_geometry``: where the beam meets the vertical plane, from both mirrors' states.

Every ``period_s`` (4 ms by default, the demand's sampling) it publishes ``/scan/point`` from the
latest ``/large/state`` and ``/small/state``; with ``every_state`` it publishes a point for every
``/small/state`` message instead, paired with the latest large-mirror state at or before it.
The geometry is :func:`scan_nodes.core.geometry.scan_point`.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from scan_msgs.msg import MirrorState, ScanPoint

from scan_nodes.core.geometry import scan_point
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    LATEST_ONLY_QOS,
    MAX_ANGLE_RAD,
    InputGuard,
    Parameters,
    now_ns,
    run_node,
    set_stamp,
    stamp_ns,
)


class ScanGeometryNode(Node):
    """Publishes scan points in the vertical plane at ``range_m``."""

    def __init__(self, **kwargs) -> None:
        super().__init__("scan_geometry", **kwargs)
        p = Parameters(self)
        self.range_m = p.number("range_m", 200.0, "range of the vertical plane from the large mirror's axis", low=0.0, high=100_000.0, low_open=True, unit="m")
        self.mirror_distance_m = p.number("mirror_distance_m", 0.30, "distance between the mirror axes", low=0.0, high=10.0, unit="m")
        self.period_s = p.number("period_s", 0.004, "publishing period", low=1e-5, high=1.0, unit="s")
        self.every_state = p.flag("every_state", False, "publish a point for every small-mirror state instead of every period")
        self.guard = InputGuard(self)
        self._large: tuple[int, float] | None = None  # (stamp ns, angle rad)
        self._small: list[tuple[int, float]] = []
        qos = GRAPH_QOS if self.every_state else LATEST_ONLY_QOS
        self._large_history: list[tuple[int, float]] = []
        self.create_subscription(MirrorState, "/large/state", self.on_large, qos)
        self.create_subscription(MirrorState, "/small/state", self.on_small, qos)
        self.point_pub = self.create_publisher(ScanPoint, "/scan/point", GRAPH_QOS)
        self._msg = ScanPoint()
        self._msg.header.frame_id = "scan_plane"
        self._msg.range = self.range_m
        self.create_timer(self.period_s, self.on_tick)

    def _valid(self, topic: str, msg: MirrorState) -> bool:
        return self.guard.check(topic, {"angle [rad]": (msg.angle, MAX_ANGLE_RAD)})

    def on_large(self, msg: MirrorState) -> None:
        if self._valid("/large/state", msg):
            self._large_history.append((stamp_ns(msg.header.stamp), msg.angle))

    def on_small(self, msg: MirrorState) -> None:
        if self._valid("/small/state", msg):
            self._small.append((stamp_ns(msg.header.stamp), msg.angle))

    def _publish(self, t_ns: int, large: float, small: float) -> None:
        msg = self._msg
        set_stamp(msg.header, t_ns)
        msg.x, msg.y = scan_point(large, small, self.range_m, self.mirror_distance_m)
        msg.large_angle = large
        msg.small_angle = small
        self.point_pub.publish(msg)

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


def main(args: list[str] | None = None) -> int:
    return run_node(ScanGeometryNode, args)


if __name__ == "__main__":
    sys.exit(main())

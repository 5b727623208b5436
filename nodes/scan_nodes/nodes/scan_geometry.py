"""``scan_geometry``: where the beam meets the vertical plane, from both mirrors' states.

Every ``period_s`` (4 ms by default, the demand's sampling) it publishes ``scan/point`` from the
latest ``large/state`` and ``small/state``; with ``every_state`` it publishes a point for every
``small/state`` message instead, paired with the latest large-mirror state at or before it.
The geometry is :func:`scan_nodes.core.geometry.scan_point`.

Beside it, in standard types for the tools that draw them (Foxglove's 3D panel, RViz), at the
same instants: ``joint_states`` (``sensor_msgs/JointState``: both mirrors' angle, velocity and
motor torque Kt i), ``scan/trail`` (``sensor_msgs/PointCloud2`` in frame ``scan_plane``: the
latest :data:`~scan_nodes.core.geometry.SCAN_TRAIL_POINTS` points, the scan as it forms) and,
at the first instant, whenever the demands' waveforms change and once a simulated second,
``scan/ideal`` (the ideal pattern of the demands, :func:`~scan_nodes.core.geometry.ideal_pattern`).
"""

from __future__ import annotations

import array
import functools
import math
import struct
import sys
from collections.abc import Callable

from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2, PointField

from scan_msgs.msg import MirrorDemand, MirrorState, ScanPoint
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.geometry import GeometryConfig, ScanTrail, ideal_pattern, scan_point
from scan_nodes.core.topics import JOINT_STATES_TOPIC, SCAN_IDEAL_TOPIC, SCAN_TRAIL_TOPIC
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    LATEST_ONLY_QOS,
    MAX_ANGLE_RAD,
    InputGuard,
    Parameters,
    now_ns,
    run_node,
)
from scan_nodes.nodes.fastcdr import codec

STATE = codec(MirrorState)
POINT = codec(ScanPoint)
# The node reads and writes these messages as flat tuples by position (see fastcdr).
STATE.require_fields(("angle", "velocity", "current"), start=3, user="scan_geometry")
POINT.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "x", "y", "range", "large_angle",
                      "small_angle"), complete=True, user="scan_geometry")
FRAME = "scan_plane"  # x horizontal, y vertical (m), in the plane at range_m; z = 0
IDEAL_EVERY_NS = 1_000_000_000  # the ideal pattern again once a simulated second, for a viewer that joins late
_XYZ_FIELDS = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate("xyz")]


_POINT = struct.Struct("<fff")


def point_bytes(x: float, y: float) -> bytes:
    """Point ``(x, y, 0)`` as a ``PointCloud2`` of :func:`point_cloud` stores it (float32, little-endian)."""
    return _POINT.pack(x, y, 0.0)


def point_cloud(msg: PointCloud2 | None, t_ns: int, points: bytes) -> PointCloud2:
    """``msg`` (or a new one) as the unorganised cloud of ``points`` (:func:`point_bytes`) in frame ``scan_plane``."""
    if msg is None:
        msg = PointCloud2(height=1, fields=_XYZ_FIELDS, is_bigendian=False, point_step=_POINT.size, is_dense=True)
        msg.header.frame_id = FRAME
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.width = len(points) // _POINT.size
    msg.row_step = len(points)
    msg.data = array.array("B", points)
    return msg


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
        self.torque_constants = (config.large_torque_constant_nm_per_a, config.small_torque_constant_nm_per_a)
        self._latest: dict[str, tuple[float, float, float]] = {}  # mirror -> (angle, velocity, current)
        self._demands: dict[str, DemandConfig] = {}
        self._ideal_due_ns: int | None = None  # None: when both demands are known
        self.trail: ScanTrail[bytes] = ScanTrail()  # each point as the cloud stores it
        self._trail_msg: PointCloud2 | None = None
        self.guard = InputGuard(self)
        self._small: list[tuple[int, float]] = []  # (stamp ns, angle rad) since the last tick
        self._large_history: list[tuple[int, float]] = []  # the latest first, newer ones after it
        # Every state is queued by default: in a lockstep run over processes the plants may
        # already have published a later step's state when this node runs.
        qos = LATEST_ONLY_QOS if latest_only and not self.every_state else GRAPH_QOS
        self.create_subscription(MirrorState, "large/state", self.on_large, qos, raw=True)
        self.create_subscription(MirrorState, "small/state", self.on_small, qos, raw=True)
        self.point_pub = self.create_publisher(ScanPoint, "scan/point", GRAPH_QOS)
        for mirror in ("large", "small"):
            self.create_subscription(MirrorDemand, f"{mirror}/demand", functools.partial(self.on_demand, mirror), GRAPH_QOS)
        self.joints_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, GRAPH_QOS)
        self.trail_pub = self.create_publisher(PointCloud2, SCAN_TRAIL_TOPIC, GRAPH_QOS)
        self.ideal_pub = self.create_publisher(PointCloud2, SCAN_IDEAL_TOPIC, GRAPH_QOS)
        self._joints = JointState(name=["large_mirror", "small_mirror"])
        self.create_timer(self.period_s, self.on_tick)

    def _stamped_angle(self, mirror: str, data: bytes) -> tuple[int, float] | None:
        sec, nanosec, _frame, angle, velocity, current = STATE.decode(data)[:6]
        if self.guard.check(f"{mirror}/state", {"angle [rad]": (angle, MAX_ANGLE_RAD)}):
            self._latest[mirror] = (angle, velocity, current)
            return sec * 1_000_000_000 + nanosec, angle
        return None

    def on_large(self, data: bytes) -> None:
        item = self._stamped_angle("large", data)
        if item is not None:
            self._large_history.append(item)

    def on_small(self, data: bytes) -> None:
        item = self._stamped_angle("small", data)
        if item is not None:
            self._small.append(item)

    def on_demand(self, mirror: str, msg: MirrorDemand) -> None:
        """Keep what the demand is (not its samples): the ideal pattern is drawn from it."""
        try:
            config = DemandConfig(waveform=msg.waveform, amplitude_deg=math.degrees(msg.amplitude), frequency_hz=msg.frequency,
                                  sample_period_s=msg.sample_period)
        except ValueError as exc:
            self.guard.reject(f"{mirror}/demand", str(exc))
            return
        if self._demands.get(mirror) != config:
            self._demands[mirror] = config
            self._ideal_due_ns = None  # changed: drawn again at the next instant

    def _publish_views(self, t_ns: int) -> None:
        """joint_states, the trail and (when due) the ideal pattern at ``t_ns``."""
        large, small = self._latest["large"], self._latest["small"]
        joints = self._joints
        joints.header.stamp.sec, joints.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        kt_large, kt_small = self.torque_constants
        joints.position = [large[0], small[0]]
        joints.velocity = [large[1], small[1]]
        joints.effort = [kt_large * large[2], kt_small * small[2]]
        self.joints_pub.publish(joints)
        self._trail_msg = point_cloud(self._trail_msg, t_ns, b"".join(self.trail.points()))
        self.trail_pub.publish(self._trail_msg)
        if len(self._demands) == 2 and (self._ideal_due_ns is None or t_ns >= self._ideal_due_ns):
            xs, ys = ideal_pattern(self._demands["large"], self._demands["small"], self.range_m, self.mirror_distance_m)
            points = b"".join(point_bytes(float(x), float(y)) for x, y in zip(xs, ys, strict=True))
            self.ideal_pub.publish(point_cloud(None, t_ns, points))
            self._ideal_due_ns = t_ns + IDEAL_EVERY_NS

    def _publish(self, t_ns: int, large: float, small: float) -> None:
        x, y = scan_point(large, small, self.range_m, self.mirror_distance_m)
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        self.point_pub.publish(POINT.encode((sec, nanosec, FRAME, x, y, self.range_m, large, small)))
        self.trail.add(point_bytes(x, y))

    def on_tick(self) -> None:
        history, smalls = self._large_history, self._small
        if self.every_state:
            published = False
            for stamp, small in smalls:
                while len(history) > 1 and history[1][0] <= stamp:
                    history.pop(0)
                if history and history[0][0] <= stamp:
                    self._publish(stamp, history[0][1], small)
                    published = True
            del smalls[:]
            del history[:-1]
            if published:
                self._publish_views(now_ns(self))
            return
        if history and smalls:
            t_ns = now_ns(self)
            self._publish(t_ns, history[-1][1], smalls[-1][1])
            self._publish_views(t_ns)
        del history[:-1]
        del smalls[:-1]


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(ScanGeometryNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

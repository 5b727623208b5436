"""``sensor``: the angle encoder and current sensor of one mirror.

Every ``period_s`` it reads the latest state its plant published on ``/<mirror>/state`` and
publishes what the sensors give (noise, quantization to the LSB, latency) on
``<mirror>/measurement``. The sensor model is :class:`scan_nodes.core.sensor.Sensor`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from rclpy.node import Node

from scan_msgs.msg import MirrorMeasurement, MirrorState
from scan_nodes.core.sensor import Sensor, SensorConfig, warm_up
from scan_nodes.core.topics import mirror_topic, sensing_topic
from scan_nodes.nodes.common import GRAPH_QOS, MAX_ANGLE_RAD, InputGuard, Parameters, now_ns, run_node
from scan_nodes.nodes.fastcdr import codec

STATE = codec(MirrorState)
MEASUREMENT = codec(MirrorMeasurement)
STATE.require_fields(("angle", "velocity", "current"), start=3, user="sensor")
MEASUREMENT.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "angle", "current",
                            "angle_valid", "current_valid"), complete=True, user="sensor")
MAX_CURRENT_A = 100.0


class SensorNode(Node):
    """Publishes one mirror's measurement every sampling period."""

    def __init__(self, **kwargs) -> None:
        super().__init__("sensor", **kwargs)
        config: SensorConfig = Parameters(self).config("sensor")
        self.config = config
        self.mirror = config.mirror
        warm_up()  # load (or compile) the kernel now: the first sample must not pay it
        self.sensor = Sensor(config)
        self.guard = InputGuard(self)
        self._state: tuple[float, float] | None = None
        self._state_topic = mirror_topic(self.mirror, "state")
        self._waiting_said = False
        self.create_subscription(MirrorState, self._state_topic, self.on_state, GRAPH_QOS, raw=True)
        self.measurement_pub = self.create_publisher(MirrorMeasurement, sensing_topic(self.mirror, "measurement"), GRAPH_QOS)
        self.create_timer(config.period_s, self.on_tick)

    def on_state(self, data: bytes) -> None:
        values = STATE.decode(data)
        angle, current = values[3], values[5]
        if (-MAX_ANGLE_RAD <= angle <= MAX_ANGLE_RAD and -MAX_CURRENT_A <= current <= MAX_CURRENT_A) or self.guard.check(
            self._state_topic, {"angle [rad]": (angle, MAX_ANGLE_RAD), "current [A]": (current, MAX_CURRENT_A)}
        ):
            self._state = (angle, current)

    def on_tick(self) -> None:
        if self._state is None:
            if not self._waiting_said:
                self._waiting_said = True
                self.get_logger().info(f"waiting for {self._state_topic}")
            return
        m = self.sensor.sample(*self._state)
        sec, nanosec = divmod(now_ns(self), 1_000_000_000)
        self.measurement_pub.publish(MEASUREMENT.encode((sec, nanosec, self.mirror, m.angle, m.current, m.angle_valid, m.current_valid)))


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(SensorNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

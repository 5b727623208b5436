"""``estimator``: the steady-state Kalman filter of one mirror.

Every ``period_s`` (the controller's period) it predicts with the voltage of the latest command
on ``/<mirror>/command`` (the one held over the last period), corrects with the latest
measurement on ``<mirror>/measurement`` and publishes the estimate on ``<mirror>/estimate``,
which a controller with ``feedback: estimate`` reads. The filter is
:class:`scan_nodes.core.estimator.KalmanEstimator`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

from rclpy.node import Node

from scan_msgs.msg import MirrorCommand, MirrorEstimate, MirrorMeasurement
from scan_nodes.core.estimator import EstimatorConfig, KalmanEstimator, warm_up
from scan_nodes.core.sensor import NOTHING, Measurement
from scan_nodes.core.topics import mirror_topic, sensing_topic
from scan_nodes.nodes.common import GRAPH_QOS, MAX_ANGLE_RAD, InputGuard, Parameters, now_ns, run_node
from scan_nodes.nodes.fastcdr import codec

COMMAND = codec(MirrorCommand)
MEASUREMENT = codec(MirrorMeasurement)
ESTIMATE = codec(MirrorEstimate)
COMMAND.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "voltage", "saturated"), complete=True, user="estimator")
MEASUREMENT.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "angle", "current",
                            "angle_valid", "current_valid"), complete=True, user="estimator")
ESTIMATE.require_fields((
    "header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "angle", "velocity", "current", "disturbance_torque",
    "angle_variance", "velocity_variance", "current_variance", "disturbance_torque_variance", "measurement_used",
), complete=True, user="estimator")
MAX_VOLTAGE_V = 200.0
MAX_CURRENT_A = 100.0


class EstimatorNode(Node):
    """Publishes one mirror's state estimate at every controller period."""

    def __init__(self, **kwargs) -> None:
        super().__init__("estimator", **kwargs)
        config: EstimatorConfig = Parameters(self).config("estimator")
        self.config = config
        self.mirror = config.mirror
        warm_up()  # load (or compile) the kernel now: the first instant must not pay it
        self.estimator = KalmanEstimator(config)
        self.guard = InputGuard(self)
        self._voltage = 0.0  # at rest with u = 0 until the first command
        self._measurement: Measurement = NOTHING
        self._command_topic = mirror_topic(self.mirror, "command")
        self._measurement_topic = sensing_topic(self.mirror, "measurement")
        self.create_subscription(MirrorCommand, self._command_topic, self.on_command, GRAPH_QOS, raw=True)
        self.create_subscription(MirrorMeasurement, self._measurement_topic, self.on_measurement, GRAPH_QOS, raw=True)
        self.estimate_pub = self.create_publisher(MirrorEstimate, sensing_topic(self.mirror, "estimate"), GRAPH_QOS)
        self.create_timer(config.period_s, self.on_tick)

    def on_command(self, data: bytes) -> None:
        voltage = COMMAND.decode(data)[3]
        if -MAX_VOLTAGE_V <= voltage <= MAX_VOLTAGE_V or self.guard.check(self._command_topic, {"voltage [V]": (voltage, MAX_VOLTAGE_V)}):
            self._voltage = voltage

    def on_measurement(self, data: bytes) -> None:
        _sec, _nanosec, _frame, angle, current, angle_valid, current_valid = MEASUREMENT.decode(data)
        ok = (-MAX_ANGLE_RAD <= angle <= MAX_ANGLE_RAD) and (-MAX_CURRENT_A <= current <= MAX_CURRENT_A)
        if ok or self.guard.check(self._measurement_topic, {"angle [rad]": (angle, MAX_ANGLE_RAD), "current [A]": (current, MAX_CURRENT_A)}):
            self._measurement = Measurement(angle, current, angle_valid, current_valid)

    def on_tick(self) -> None:
        m = self._measurement
        e = self.estimator.step(self._voltage, m.angle, m.current, m.angle_valid, m.current_valid)
        sec, nanosec = divmod(now_ns(self), 1_000_000_000)
        if not all(math.isfinite(v) for v in (e.angle, e.velocity, e.current)):
            self.get_logger().error("the estimate is not finite; not published")
            return
        self.estimate_pub.publish(ESTIMATE.encode((
            sec, nanosec, self.mirror, e.angle, e.velocity, e.current, e.disturbance_torque, *e.variance, e.measurement_used,
        )))


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(EstimatorNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

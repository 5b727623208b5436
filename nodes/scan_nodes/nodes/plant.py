"""``plant``: the stick-slip simulator of one mirror actuator.

Holds each commanded voltage from the command's stamp on (zero-order hold), integrates the
actuator exactly with Coulomb friction over its period, and publishes the state at every
period on ``/<mirror>/state``. The physics is :class:`scan_nodes.core.stickslip.StickSlipPlant`.
"""

from __future__ import annotations

import math
import sys

from rclpy.node import Node
from scan_msgs.msg import MirrorCommand, MirrorState

from scan_nodes.core.actuator import DESIGNS, linear_model
from scan_nodes.core.stickslip import StickSlipPlant, warm_up
from scan_nodes.nodes.fastcdr import codec
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    MIRRORS,
    InputGuard,
    Parameters,
    now_ns,
    run_node,
)

MAX_VOLTAGE_V = 200.0  # a command beyond this is a fault upstream, not a drive
COMMAND = codec(MirrorCommand)
STATE = codec(MirrorState)
assert COMMAND.names == ("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "voltage", "saturated")
assert STATE.names == ("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "angle", "velocity",
                       "current", "voltage", "friction_torque", "stuck")


class PlantNode(Node):
    """Integrates one actuator with the held command; publishes its state every period."""

    def __init__(self, **kwargs) -> None:
        super().__init__("plant", **kwargs)
        p = Parameters(self)
        self.mirror = p.choice("mirror", "large", "which mirror this plant simulates", choices=MIRRORS)
        design = p.choice("design", "c0", "actuator design: nominal (report data), c0 (zero pivot stiffness), damped (damping x10)", choices=DESIGNS)
        order = p.integer("order", 3, "model order: 3 [phi, omega, i] or 2 (simplified, no inductance)", choices=(2, 3))
        friction = p.number("friction_tc_nm", 0.1, "Coulomb friction level T_C", low=0.0, high=10.0, unit="N m")
        self.period_s = p.number("period_s", 1e-3, "integration and publishing period", low=1e-5, high=0.1, unit="s")
        angle0 = p.number("initial_angle_deg", 0.0, "initial mirror angle (at rest)", low=-30.0, high=30.0, unit="deg")
        model = linear_model(self.mirror, design, order)
        x0 = [math.radians(angle0)] + [0.0] * (order - 1)
        warm_up()  # load (or compile) the plant's kernel now: the first period must not pay it
        self.plant = StickSlipPlant(model, friction_tc_nm=friction, x0=x0, record_events=False)
        self.guard = InputGuard(self)
        self._held_v = 0.0  # at rest with u = 0 until the first command takes effect
        self._pending: list[tuple[int, float]] = []  # (stamp ns, voltage) not yet in effect
        self._last_ns: int | None = None
        self._command_topic = f"/{self.mirror}/command"
        # Raw bytes in and out through the fast codec (see fastcdr): same wire format.
        self.create_subscription(MirrorCommand, self._command_topic, self.on_command, GRAPH_QOS, raw=True)
        self.state_pub = self.create_publisher(MirrorState, f"/{self.mirror}/state", GRAPH_QOS)
        self.create_timer(self.period_s, self.on_tick)

    def on_command(self, data: bytes) -> None:
        sec, nanosec, _frame, voltage, _saturated = COMMAND.decode(data)
        if -MAX_VOLTAGE_V <= voltage <= MAX_VOLTAGE_V or self.guard.check(
            self._command_topic, {"voltage [V]": (voltage, MAX_VOLTAGE_V)}
        ):
            self._pending.append((sec * 1_000_000_000 + nanosec, voltage))

    def _integrate_to(self, t_ns: int) -> None:
        """Integrate from the last instant to ``t_ns``, switching voltage at command stamps."""
        t = self._last_ns
        pending = self._pending
        if pending:
            pending.sort(key=lambda item: item[0])
            while pending and pending[0][0] < t_ns:
                stamp, volts = pending.pop(0)
                if stamp > t:
                    self.plant.step(self._held_v, (stamp - t) * 1e-9)
                    t = stamp
                self._held_v = volts
        if t_ns > t:
            self.plant.step(self._held_v, (t_ns - t) * 1e-9)

    def on_tick(self) -> None:
        t_ns = now_ns(self)
        if self._last_ns is not None:
            self._integrate_to(t_ns)
        self._last_ns = t_ns
        plant = self.plant
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        self.state_pub.publish(STATE.encode((
            sec, nanosec, self.mirror, plant.angle, plant.velocity, plant.current,
            self._held_v, plant.friction_torque, plant.stuck,
        )))


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())

"""``plant``: the stick-slip simulator of one mirror actuator.

Holds each commanded voltage from the command's stamp on (zero-order hold), integrates the
actuator exactly with Coulomb friction over its period, and publishes the state at every
period on ``<mirror>/state`` (relative to the namespace). The physics is :class:`scan_nodes.core.stickslip.StickSlipPlant`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from rclpy.node import Node

from scan_msgs.msg import MirrorCommand, MirrorState
from scan_nodes.core.plant import PlantConfig
from scan_nodes.core.stickslip import warm_up
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    InputGuard,
    Parameters,
    clock_ns,
    run_node,
    with_time_given,
)
from scan_nodes.nodes.fastcdr import codec, stamped_buffer

MAX_VOLTAGE_V = 200.0  # a command beyond this is a fault upstream, not a drive
COMMAND = codec(MirrorCommand)
STATE = codec(MirrorState)
READ_COMMAND = COMMAND.reader(("header.stamp.sec", "header.stamp.nanosec", "voltage"))  # what on_command uses, by name
# The node writes its state as a flat tuple by position (see fastcdr).
STATE.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "angle", "velocity",
                      "current", "voltage", "friction_torque", "stuck"), complete=True, user="plant")


def _stamp(item: tuple[int, float]) -> int:
    return item[0]


class PlantNode(Node):
    """Integrates one actuator with the held command; publishes its state every period."""

    def __init__(self, **kwargs) -> None:
        super().__init__("plant", **kwargs)
        config: PlantConfig = Parameters(self).config("plant")
        self.config = config
        self.mirror = config.mirror
        self.period_s = config.period_s
        warm_up()  # load (or compile) the plant's kernel now: the first period must not pay it
        self.plant = config.make_plant()
        self.disturbance = config.make_disturbance()
        self._disturbed = self.disturbance.active
        self.guard = InputGuard(self)
        self._clock_handle = self.get_clock().handle  # read at every tick (clock_ns)
        self._held_v = 0.0  # at rest with u = 0 until the first command takes effect
        self._pending: list[tuple[int, float]] = []  # (stamp ns, voltage) not yet in effect
        self._last_ns: int | None = None
        self._command_topic = f"{self.mirror}/command"
        # The state's bytes, written by the compiled plant step (StickSlipPlant.step_cdr).
        self._state_cdr, self._state_start = stamped_buffer(STATE, self.mirror)
        # Raw bytes in and out through the fast codec (see fastcdr): same wire format.
        self.create_subscription(MirrorCommand, self._command_topic, self.on_command, GRAPH_QOS, raw=True)
        self.state_pub = self.create_publisher(MirrorState, f"{self.mirror}/state", GRAPH_QOS)
        self.create_timer(self.period_s, with_time_given(self.on_tick, self.tick_at))

    def on_command(self, data: bytes) -> None:
        sec, nanosec, voltage = READ_COMMAND(data)
        if -MAX_VOLTAGE_V <= voltage <= MAX_VOLTAGE_V or self.guard.check(
            self._command_topic, {"voltage [V]": (voltage, MAX_VOLTAGE_V)}
        ):
            self._pending.append((sec * 1_000_000_000 + nanosec, voltage))

    def _integrate(self, t_from_ns: int, t_ns: int) -> None:
        """Integrate from ``t_from_ns`` to ``t_ns``, switching voltage at command stamps."""
        t = t_from_ns
        pending = self._pending
        if pending:
            if len(pending) > 1:  # one command per period is the rule: nothing to order
                pending.sort(key=_stamp)
            while pending and pending[0][0] < t_ns:
                stamp, volts = pending.pop(0)
                if stamp > t:
                    self.plant.step(self._held_v, (stamp - t) * 1e-9)
                    t = stamp
                self._held_v = volts
        if t_ns > t:
            self.plant.step(self._held_v, (t_ns - t) * 1e-9)

    def on_tick(self) -> None:
        self.tick_at(clock_ns(self._clock_handle))

    def tick_at(self, t_ns: int) -> None:
        """The tick at ROS time ``t_ns`` (what :meth:`on_tick` reads from the node's clock)."""
        last_ns = self._last_ns
        pending = self._pending
        if (last_ns is not None and t_ns > last_ns and not self._disturbed
                and (not pending or (len(pending) == 1 and pending[0][0] <= last_ns))):
            # The tick of every period in lockstep (the one command in effect from the period's
            # start, or none): _integrate's one step, and the state written by the same compiled
            # call (tests hold it to the path below).
            if pending:
                self._held_v = pending.pop()[1]
            self._last_ns = t_ns
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            state = self._state_cdr
            size = self.plant.step_cdr(self._held_v, (t_ns - last_ns) * 1e-9, state, self._state_start, sec, nanosec)
            self.state_pub.publish(state[:size].tobytes())
            return
        self.tick_general(t_ns)

    def tick_general(self, t_ns: int) -> None:
        """:meth:`tick_at` for any tick: the commands that took effect since the last one
        (``_integrate``), the disturbance, the state encoded by the codec."""
        last_ns = self._last_ns
        if last_ns is not None:
            if self._disturbed:  # held over the whole plant step, taken at its start
                self.plant.disturbance_nm = self.disturbance.torque(last_ns)
            self._integrate(last_ns, t_ns)
        self._last_ns = t_ns
        angle, velocity, current, friction_torque, stuck = self.plant.outputs()
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        self.state_pub.publish(STATE.encode((
            sec, nanosec, self.mirror, angle, velocity, current, self._held_v, friction_torque, stuck,
        )))


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(PlantNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

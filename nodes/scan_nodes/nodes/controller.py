"""``controller``: the time-optimal tracking controller of one mirror.

At every control instant (a timer of ``control_period_s`` on the simulated clock) it takes the
latest measured state and demand sample, re-solves the near-time-optimal transfer to the
target and publishes the voltage to hold from this instant on ``<mirror>/command``, with
what it decided on ``<mirror>/controller_status``. Subscriptions only store the latest
message. The control law is :class:`scan_nodes.core.controller.TrackingController`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

from rclpy.node import Node

from scan_msgs.msg import ControllerStatus, MirrorCommand, MirrorDemand, MirrorEstimate, MirrorState
from scan_nodes.core.controller import ControllerConfig, TrackingController, warm_up
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.topics import sensing_topic
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    MAX_ANGLE_RAD,
    InputGuard,
    Parameters,
    clock_ns,
    run_node,
    stamp_ns,
    with_time_given,
)
from scan_nodes.nodes.fastcdr import codec, stamped_buffer

STATE = codec(MirrorState)
ESTIMATE = codec(MirrorEstimate)  # feedback: estimate (the same feedback fields)
COMMAND = codec(MirrorCommand)
STATUS = codec(ControllerStatus)
# What on_state reads of a state (or an estimate): the three feedback values alone, by name.
FEEDBACK = ("angle", "velocity", "current")
READ_STATE = STATE.reader(FEEDBACK)
READ_ESTIMATE = ESTIMATE.reader(FEEDBACK)
# The node writes these messages as flat tuples by position (see fastcdr).
COMMAND.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "voltage", "saturated"), complete=True, user="controller")
STATUS.require_fields((
    "header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "first_sign", "intervals", "total_time",
    "solved_from", "predicted", "target", "demand_angle", "u_min", "u_max", "solve_time", "terminal_error",
    "fallback", "failed", "rejected_inputs",
), complete=True, user="controller")
MAX_VELOCITY_RAD_S = math.radians(50_000.0)
MAX_CURRENT_A = 100.0


def next_demand_sample(msg: MirrorDemand) -> float:
    """The demand sample after ``msg``, from what the generator put in it (for ``aim: next``)."""
    config = DemandConfig(
        waveform=msg.waveform,
        amplitude_deg=math.degrees(msg.amplitude),
        frequency_hz=msg.frequency,
        phase_shift_deg=math.degrees(msg.phase_shift),
        sample_period_s=msg.sample_period,
    )
    return config.sample(config.sample_index(stamp_ns(msg.header.stamp) * 1e-9) + 1)


class ControllerNode(Node):
    """Publishes the time-optimal command of one mirror at every control instant."""

    def __init__(self, **kwargs) -> None:
        super().__init__("controller", **kwargs)
        params = Parameters(self)
        config: ControllerConfig = params.config("controller")
        self.mirror = config.mirror
        self.config = config
        self._aim_next = config.aim == "next"
        # Load (or compile) the solver's and the control law's kernels now: the first control
        # instant must not pay it.
        warm_up()
        self.controller = TrackingController(config)
        self.runtime = params.runtime("controller")
        self.guard = InputGuard(self)
        self._clock_handle = self.get_clock().handle  # read at every tick (clock_ns)
        self._state: tuple[float, ...] | None = None
        self._demand: MirrorDemand | None = None
        self._order = config.order
        # feedback: estimate reads the estimator's estimate instead of the plant's true state.
        estimate = config.feedback == "estimate"
        self._read_state = READ_ESTIMATE if estimate else READ_STATE
        self._state_topic = sensing_topic(self.mirror, "estimate") if estimate else f"{self.mirror}/state"
        self._demand_topic = f"{self.mirror}/demand"
        self._waiting_said = False
        # The two messages' bytes, written by the compiled control step (TrackingController.step_cdr).
        self._command_cdr, self._command_start = stamped_buffer(COMMAND, self.mirror)
        self._status_cdr, self._status_start = stamped_buffer(STATUS, self.mirror)
        self.create_subscription(MirrorEstimate if estimate else MirrorState, self._state_topic, self.on_state, GRAPH_QOS, raw=True)
        self.create_subscription(MirrorDemand, self._demand_topic, self.on_demand, GRAPH_QOS)
        self.command_pub = self.create_publisher(MirrorCommand, f"{self.mirror}/command", GRAPH_QOS)
        self.status_pub = self.create_publisher(ControllerStatus, f"{self.mirror}/controller_status", GRAPH_QOS)
        self.create_timer(config.control_period_s, with_time_given(self.on_control_tick, self.control_at))

    def on_state(self, data: bytes) -> None:
        angle, velocity, current = self._read_state(data)
        # Chained comparisons are False for NaN and out-of-range values alike: only then is the
        # guard asked to say which value is wrong.
        ok = (-MAX_ANGLE_RAD <= angle <= MAX_ANGLE_RAD and -MAX_VELOCITY_RAD_S <= velocity <= MAX_VELOCITY_RAD_S
              and -MAX_CURRENT_A <= current <= MAX_CURRENT_A)
        if ok or self.guard.check(self._state_topic, {
            "angle [rad]": (angle, MAX_ANGLE_RAD),
            "velocity [rad/s]": (velocity, MAX_VELOCITY_RAD_S),
            "current [A]": (current, MAX_CURRENT_A),
        }):
            self._state = (angle, velocity, current) if self._order == 3 else (angle, velocity)

    def on_demand(self, msg: MirrorDemand) -> None:
        if self.guard.check(self._demand_topic, {"angle [rad]": (msg.angle, MAX_ANGLE_RAD)}):
            self._demand = msg

    def on_control_tick(self) -> None:
        self.control_at(clock_ns(self._clock_handle))

    def control_at(self, t_ns: int) -> None:
        """The control instant at ROS time ``t_ns`` (what :meth:`on_control_tick` reads from the node's clock)."""
        changes = self.runtime.due(t_ns)
        if "u0_v" in changes:
            self.controller.retune(changes["u0_v"])
            self.config = self.controller.config
        if self._state is None or self._demand is None:
            if not self._waiting_said:
                self._waiting_said = True
                self.get_logger().info(f"waiting for {self._state_topic} and {self._demand_topic}")
            return
        demand = self._demand
        next_angle = next_demand_sample(demand) if self._aim_next else None
        # The decision written straight into the two messages' bytes, in the order of their
        # fields (the tests hold them to COMMAND.encode and STATUS.encode of step_fields' values).
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        command, status = self._command_cdr, self._status_cdr
        command_bytes, status_bytes = self.controller.step_cdr(
            self._state, demand.angle, next_angle, sec, nanosec, self.guard.rejected,
            command, self._command_start, status, self._status_start)
        self.command_pub.publish(command[:command_bytes].tobytes())
        self.status_pub.publish(status[:status_bytes].tobytes())


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(ControllerNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

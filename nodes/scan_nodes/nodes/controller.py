"""``controller``: the time-optimal tracking controller of one mirror.

At every control instant (a timer of ``control_period_s`` on the simulated clock) it takes the
latest measured state and demand sample, re-solves the near-time-optimal transfer to the
target and publishes the voltage to hold from this instant on ``/<mirror>/command``, with
what it decided on ``/<mirror>/controller_status``. Subscriptions only store the latest
message. The control law is :class:`scan_nodes.core.controller.TrackingController`.
"""

from __future__ import annotations

import math
import sys

from rclpy.node import Node
from scan_msgs.msg import ControllerStatus, MirrorCommand, MirrorDemand, MirrorState

from scan_nodes.core.controller import (
    AIMS,
    OUTPUT_RULES,
    TARGET_MODES,
    ControllerConfig,
    TrackingController,
)
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.timeoptimal import warm_up
from scan_nodes.nodes.common import (
    GRAPH_QOS,
    MAX_ANGLE_RAD,
    MIRRORS,
    InputGuard,
    Parameters,
    now_ns,
    run_node,
    set_stamp,
    stamp_ns,
)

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
        p = Parameters(self)
        self.mirror = p.choice("mirror", "large", "which mirror this controller drives", choices=MIRRORS)
        config = ControllerConfig(
            mirror=self.mirror,
            design=p.choice("design", "c0", "controller model design: c0 (zero pivot stiffness) or damped (damping x10)", choices=("c0", "damped")),
            order=p.integer("order", 3, "order of the controller's model", choices=(2, 3)),
            u0_v=p.number("u0_v", 20.0, "control bound |u| <= u0", low=0.0, high=100.0, low_open=True, unit="V"),
            control_period_s=p.number("control_period_s", 1e-3, "control period (e.g. 0.004, 0.001 or 0.0001)", low=1e-5, high=0.1, unit="s"),
            prediction=p.flag("prediction", True, "one-step prediction: solve from the state predicted for the next instant"),
            computation_delay=p.flag("computation_delay", True, "apply the voltage computed at t_k from t_k + Ts (one period of computation)"),
            aim=p.choice("aim", "latest", "which demand sample is aimed at", choices=AIMS),
            output_rule=p.choice("output_rule", "bang", "output when the plan is shorter than a period", choices=OUTPUT_RULES),
            target_mode=p.choice("target_mode", "auto", "target: static [phi_d,0,0], equilibrium (shifted bounds), auto by design", choices=TARGET_MODES),
        )
        self.config = config
        self._aim_next = config.aim == "next"
        # Load (or compile) the solver's kernels now: the first control instant must not pay it.
        warm_up()
        self.controller = TrackingController(config)
        self.guard = InputGuard(self)
        self._state: tuple[float, ...] | None = None
        self._demand: MirrorDemand | None = None
        self._order = config.order
        self._state_topic = f"/{self.mirror}/state"
        self._demand_topic = f"/{self.mirror}/demand"
        self._command = MirrorCommand()
        self._command.header.frame_id = self.mirror
        self._status = ControllerStatus()
        self._status.header.frame_id = self.mirror
        self._waiting_said = False
        self.create_subscription(MirrorState, self._state_topic, self.on_state, GRAPH_QOS)
        self.create_subscription(MirrorDemand, self._demand_topic, self.on_demand, GRAPH_QOS)
        self.command_pub = self.create_publisher(MirrorCommand, f"/{self.mirror}/command", GRAPH_QOS)
        self.status_pub = self.create_publisher(ControllerStatus, f"/{self.mirror}/controller_status", GRAPH_QOS)
        self.create_timer(config.control_period_s, self.on_control_tick)

    def on_state(self, msg: MirrorState) -> None:
        limits = {
            "angle [rad]": (msg.angle, MAX_ANGLE_RAD),
            "velocity [rad/s]": (msg.velocity, MAX_VELOCITY_RAD_S),
            "current [A]": (msg.current, MAX_CURRENT_A),
        }
        if self.guard.check(self._state_topic, limits):
            self._state = (msg.angle, msg.velocity, msg.current) if self._order == 3 else (msg.angle, msg.velocity)

    def on_demand(self, msg: MirrorDemand) -> None:
        if self.guard.check(self._demand_topic, {"angle [rad]": (msg.angle, MAX_ANGLE_RAD)}):
            self._demand = msg

    def on_control_tick(self) -> None:
        if self._state is None or self._demand is None:
            if not self._waiting_said:
                self._waiting_said = True
                self.get_logger().info(f"waiting for {self._state_topic} and {self._demand_topic}")
            return
        t_ns = now_ns(self)
        demand = self._demand
        next_angle = next_demand_sample(demand) if self._aim_next else None
        decision = self.controller.step(self._state, demand.angle, next_angle)
        command, status = self._command, self._status
        set_stamp(command.header, t_ns)
        command.voltage = decision.voltage
        command.saturated = decision.saturated
        self.command_pub.publish(command)
        set_stamp(status.header, t_ns)
        status.first_sign = decision.first_sign
        status.intervals = decision.intervals_s
        status.total_time = decision.total_time_s
        status.solved_from = decision.solved_from
        status.predicted = decision.predicted
        status.target = decision.target
        status.demand_angle = decision.demand_angle
        status.u_min = decision.u_min
        status.u_max = decision.u_max
        status.solve_time = decision.solve_time_s
        status.terminal_error = decision.terminal_error
        status.fallback = decision.fallback
        status.failed = decision.failed
        status.rejected_inputs = self.guard.rejected
        self.status_pub.publish(status)


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())

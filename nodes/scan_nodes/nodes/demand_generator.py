"""``demand_generator``: samples both mirrors' demands every ``sample_period_s`` (4 ms).

Per mirror (parameters prefixed ``large.`` and ``small.``): ``waveform``, ``amplitude_deg``
(signed), ``frequency_hz`` and ``phase_shift_deg`` (a phase lead added to the waveform's
argument). Publishes ``/large/demand`` and ``/small/demand`` with the sample and what the
generator knows about it, so that a controller can aim at a later sample if configured to.
"""

from __future__ import annotations

import math
import sys

from rclpy.node import Node
from scan_msgs.msg import MirrorDemand

from scan_nodes.core.demand import WAVEFORMS, DemandConfig, default_demand
from scan_nodes.nodes.common import GRAPH_QOS, MIRRORS, ParameterError, Parameters, now_ns, period_ns, run_node, set_stamp


class DemandGeneratorNode(Node):
    """Publishes each mirror's held demand sample at every sample instant."""

    def __init__(self, **kwargs) -> None:
        super().__init__("demand_generator", **kwargs)
        p = Parameters(self)
        self.sample_period_s = p.number(
            "sample_period_s", 0.004, "demand sampling period", low=1e-5, high=1.0, unit="s"
        )
        self._period_ns = period_ns(self.sample_period_s)
        self.demands: dict[str, DemandConfig] = {}
        self._pubs = {}
        self._msgs = {}
        for mirror in MIRRORS:
            d = default_demand(mirror)
            settings = dict(
                waveform=p.choice(f"{mirror}.waveform", d.waveform, f"{mirror} mirror demand waveform", choices=WAVEFORMS),
                amplitude_deg=p.number(f"{mirror}.amplitude_deg", d.amplitude_deg, f"{mirror} mirror signed demand amplitude", low=-30.0, high=30.0, unit="deg"),
                frequency_hz=p.number(f"{mirror}.frequency_hz", d.frequency_hz, f"{mirror} mirror demand frequency", low=0.0, high=500.0, unit="Hz"),
                phase_shift_deg=self._phase_shift(p, mirror, d),
                sample_period_s=self.sample_period_s,
            )
            try:
                config = DemandConfig(**settings)
            except ValueError as exc:
                raise ParameterError(f"demand_generator: {mirror}.{exc}") from None
            self.demands[mirror] = config
            msg = MirrorDemand()
            msg.header.frame_id = mirror
            msg.waveform = config.waveform
            msg.amplitude = math.radians(config.amplitude_deg)
            msg.frequency = config.frequency_hz
            msg.phase_shift = math.radians(config.phase_shift_deg)
            msg.sample_period = self.sample_period_s
            self._msgs[mirror] = msg
            self._pubs[mirror] = self.create_publisher(MirrorDemand, f"/{mirror}/demand", GRAPH_QOS)
        self.create_timer(self.sample_period_s, self.on_sample)

    def _phase_shift(self, p: Parameters, mirror: str, demand: DemandConfig) -> float:
        """``<mirror>.phase_shift_deg``: a number, or ``auto`` for the lead the loop needs."""
        name = f"{mirror}.phase_shift_deg"
        description = f"{mirror} mirror phase lead added to the demand, or 'auto'"
        value = p.number_or(name, demand.phase_shift_deg, description, low=-360.0, high=360.0, unit="deg", words=("auto",))
        if value != "auto":
            return value
        from scan_nodes.analysis.phase import auto_phase_shift_deg
        from scan_nodes.core.closedloop import MirrorScenario
        from scan_nodes.core.controller import ControllerConfig

        period = p.number(f"{mirror}.auto_control_period_s", 1e-4, "control period of the loop the automatic lead is computed for", low=1e-5, high=0.1, unit="s")
        u0 = p.number(f"{mirror}.auto_u0_v", 20.0, "control bound of that loop", low=0.0, high=100.0, low_open=True, unit="V")
        design = p.choice(f"{mirror}.auto_design", "c0", "controller design of that loop", choices=("c0", "damped"))
        friction = p.number(f"{mirror}.auto_friction_tc_nm", 0.1, "plant friction of that loop", low=0.0, high=10.0, unit="N m")
        scenario = MirrorScenario(
            demand=DemandConfig(demand.waveform, demand.amplitude_deg, demand.frequency_hz, 0.0, self.sample_period_s),
            controller=ControllerConfig(mirror=mirror, design=design, u0_v=u0, control_period_s=period),
            plant_design=design,
            friction_tc_nm=friction,
        )
        try:
            lead = auto_phase_shift_deg(scenario)
        except ValueError as exc:
            raise ParameterError(f"demand_generator: parameter {name} is 'auto' but {exc}") from None
        self.get_logger().info(f"{name}: automatic phase lead {lead:.3f} deg for {period * 1e3:g} ms control at {u0:g} V")
        return lead

    def on_sample(self) -> None:
        t_ns = now_ns(self)
        # The sample's index on the integer-ns grid, and its value as the core defines it
        # (angle at k * Ts), so that every run computes bit-identical demands.
        k = (t_ns + self._period_ns // 2) // self._period_ns
        for mirror in MIRRORS:
            msg = self._msgs[mirror]
            set_stamp(msg.header, t_ns)
            msg.angle = self.demands[mirror].sample(k)
            self._pubs[mirror].publish(msg)


def main(args: list[str] | None = None) -> int:
    return run_node(DemandGeneratorNode, args)


if __name__ == "__main__":
    sys.exit(main())

"""``demand_generator``: samples both mirrors' demands every ``sample_period_s`` (4 ms).

Per mirror (parameters prefixed ``large.`` and ``small.``): ``waveform``, ``amplitude_deg``
(signed), ``frequency_hz`` and ``phase_shift_deg`` (a phase lead added to the waveform's
argument: a number, ``auto`` is resolved by the run description before the run; it may change
while running, from the next sample on). Publishes ``large/demand`` and ``small/demand`` with
the sample and what the generator knows about it, so that a controller can aim at a later
sample if configured to.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable

from rclpy.node import Node

from scan_msgs.msg import MirrorDemand
from scan_nodes.core.demand import DemandConfig
from scan_nodes.nodes.common import GRAPH_QOS, MIRRORS, Parameters, now_ns, period_ns, run_node, set_stamp


class DemandGeneratorNode(Node):
    """Publishes each mirror's held demand sample at every sample instant."""

    def __init__(self, **kwargs) -> None:
        super().__init__("demand_generator", **kwargs)
        params = Parameters(self)
        self.demands: dict[str, DemandConfig] = params.config("demand_generator")
        self.sample_period_s = self.demands[MIRRORS[0]].sample_period_s
        self._period_ns = period_ns(self.sample_period_s)
        self._pubs = {}
        self._msgs = {}
        for mirror, config in self.demands.items():
            msg = MirrorDemand()
            msg.header.frame_id = mirror
            msg.waveform = config.waveform
            msg.amplitude = math.radians(config.amplitude_deg)
            msg.frequency = config.frequency_hz
            msg.phase_shift = math.radians(config.phase_shift_deg)
            msg.sample_period = self.sample_period_s
            self._msgs[mirror] = msg
            self._pubs[mirror] = self.create_publisher(MirrorDemand, f"{mirror}/demand", GRAPH_QOS)
        self.runtime = params.runtime("demand_generator")
        self.create_timer(self.sample_period_s, self.on_sample)

    def on_sample(self) -> None:
        t_ns = now_ns(self)
        for name, value in self.runtime.due(t_ns).items():  # '<mirror>.phase_shift_deg'
            mirror = name.split(".", 1)[0]
            self.demands[mirror] = dataclasses.replace(self.demands[mirror], phase_shift_deg=value)
            self._msgs[mirror].phase_shift = math.radians(value)
        # The sample's index on the integer-ns grid, and its value as the core defines it
        # (angle at k * Ts), so that every run computes bit-identical demands.
        k = (t_ns + self._period_ns // 2) // self._period_ns
        for mirror in MIRRORS:
            msg = self._msgs[mirror]
            set_stamp(msg.header, t_ns)
            msg.angle = self.demands[mirror].sample(k)
            self._pubs[mirror].publish(msg)


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(DemandGeneratorNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

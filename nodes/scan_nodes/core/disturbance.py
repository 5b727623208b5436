"""The disturbance torque on a mirror (the aircraft's vibration; issue 18).

``T_D(t) = A sin(2 pi f t) + sigma n_j`` with ``n_j ~ N(0, 1)`` drawn once per plant step from
the loop's ``disturbance`` stream (:func:`scan_nodes.core.sensor.noise_stream`). The value is
held constant over each plant step, taken at the step's start: with the voltage, it is then one
more constant input of the affine system between events, and the stick-slip integration stays
exact (:mod:`scan_nodes.core.stickslip`, ``disturbance_nm``).
"""

from __future__ import annotations

import math

import numpy as np

from .sensor import noise_stream

__all__ = ["TorqueDisturbance"]

NS_PER_S = 1_000_000_000
TWO_PI = 2.0 * math.pi


class TorqueDisturbance:
    """The disturbance of one mirror's plant: call :meth:`torque` at the start of every plant step."""

    def __init__(self, mirror: str, sine_nm: float, sine_hz: float, noise_nm: float, seed: int) -> None:
        self.sine_nm = float(sine_nm)
        self.sine_hz = float(sine_hz)
        self.noise_nm = float(noise_nm)
        self._stream = noise_stream(seed, mirror, "disturbance") if self.noise_nm > 0.0 else None

    @property
    def active(self) -> bool:
        return self.sine_nm != 0.0 or self.noise_nm > 0.0

    def torque(self, start_ns: int) -> float:
        """``T_D`` (N m) held over the plant step that starts at ``start_ns`` (simulated ns)."""
        value = 0.0
        if self.sine_nm != 0.0:
            value = self.sine_nm * math.sin(TWO_PI * self.sine_hz * (start_ns / NS_PER_S))
        if self._stream is not None:
            value += self.noise_nm * self._stream.standard_normal()
        return value

    def torques(self, n_steps: int, period_ns: int) -> np.ndarray:
        """The torques of plant steps ``1 .. n_steps`` (step ``j`` starts at ``(j - 1) period_ns``), as
        :meth:`torque` gives them one by one."""
        return np.array([self.torque(j * period_ns) for j in range(n_steps)], dtype=float)

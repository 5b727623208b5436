"""Sensors of one mirror: an angle encoder and an optional current sensor (issue 18).

At every sample the sensor reads its plant's published state and outputs, per channel::

    y = x + sigma n,   n ~ N(0, 1)                  (Gaussian noise)
    y saturated at the channel's full scale          (then not valid)
    y rounded to the nearest multiple of the LSB     (after the noise, as an encoder does)

The angle encoder has ``angle_resolution_bits`` over ``+/- angle_range_deg`` (``LSB = 2 range /
2^bits``, 0 bits: not quantized); the current sensor rounds to ``current_resolution_a`` (0: not
quantized) and has no full scale. The noise of each source comes from its own stream
``numpy.random.default_rng([seed, mirror index, source])`` (:data:`NOISE_SOURCES`: angle 0,
current 1, the plant's disturbance 2), one standard normal drawn per sample and only when that
source's noise is on, so a run is the same run after run and no two sources share a stream.
``latency_s`` (whole samples) delays the output: the measurement published at sample ``j`` is
the one taken at ``j - latency``; before any, nothing is valid. The channel arithmetic is the
compiled :func:`scan_nodes.core._sensing_kernel.channel`, shared with the closed loop.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ._deferred import deferred_module
from .actuator import MIRRORS, check_choice
from .params import declared, param

if TYPE_CHECKING:
    from . import _sensing_kernel as _sk
else:  # numba at the first sample: checking a configuration (and the plant's noise stream) needs none
    _sk = deferred_module("scan_nodes.core._sensing_kernel")

__all__ = ["NOISE_SOURCES", "Measurement", "Sensor", "SensorConfig", "noise_stream", "warm_up"]

NOISE_SOURCES = ("angle", "current", "disturbance")
MAX_SEED = 2**31 - 1


def noise_stream(seed: int, mirror: str, source: str) -> np.random.Generator:
    """The standard-normal stream of one noise source of one mirror's loop."""
    check_choice("source", source, NOISE_SOURCES)
    return np.random.default_rng([int(seed), MIRRORS.index(mirror), NOISE_SOURCES.index(source)])


def whole_steps(duration_s: float, period_s: float, name: str) -> int:
    """``duration_s`` as a whole number of ``period_s`` steps (a ValueError naming ``name`` otherwise)."""
    steps = round(duration_s / period_s)
    if abs(steps * period_s - duration_s) > 1e-9 * period_s:
        raise ValueError(f"{name} must be a whole number of periods ({period_s:g} s), got {duration_s!r} s")
    return int(steps)


@dataclass(frozen=True)
class SensorConfig:
    """One mirror's sensors; each field is also the sensor node's parameter of that name."""

    mirror: str = param("large", "which mirror's state this sensor measures", choices=MIRRORS)
    period_s: float = param(1e-3, "sampling period (the run requires the controller's period)", unit="s", low=1e-5, high=0.1)
    angle_resolution_bits: int = param(0, "angle encoder resolution over the full scale (0: not quantized)", low=0, high=32)
    angle_range_deg: float = param(15.0, "angle encoder full scale, +/-", unit="deg", low=0.0, high=90.0, low_open=True)
    angle_noise_deg: float = param(0.0, "angle noise standard deviation (before the quantization)", unit="deg", low=0.0, high=10.0)
    measure_current: bool = param(True, "a current sensor is fitted (false: the current is never valid)")
    current_resolution_a: float = param(0.0, "current sensor resolution (0: not quantized)", unit="A", low=0.0, high=10.0)
    current_noise_a: float = param(0.0, "current noise standard deviation (before the quantization)", unit="A", low=0.0, high=10.0)
    latency_s: float = param(0.0, "measurement latency, a whole number of periods", unit="s", low=0.0, high=0.1)
    seed: int = param(0, "noise seed: each source draws from default_rng([seed, mirror index, source])", low=0, high=MAX_SEED)

    def __post_init__(self) -> None:
        check_choice("mirror", self.mirror, MIRRORS)
        for p in declared(SensorConfig):
            p.check(getattr(self, p.name))
        whole_steps(self.latency_s, self.period_s, "latency_s")

    @property
    def angle_lsb_rad(self) -> float:
        """The encoder's LSB (rad); 0 when not quantized."""
        if self.angle_resolution_bits == 0:
            return 0.0
        return 2.0 * math.radians(self.angle_range_deg) / 2.0**self.angle_resolution_bits

    @property
    def latency_steps(self) -> int:
        return whole_steps(self.latency_s, self.period_s, "latency_s")

    @property
    def angle_std_rad(self) -> float:
        """Standard deviation of the angle error: ``sqrt(noise^2 + LSB^2 / 12)`` (rad)."""
        return math.sqrt(math.radians(self.angle_noise_deg) ** 2 + self.angle_lsb_rad**2 / 12.0)

    @property
    def current_std_a(self) -> float:
        """Standard deviation of the current error: ``sqrt(noise^2 + resolution^2 / 12)`` (A)."""
        return math.sqrt(self.current_noise_a**2 + self.current_resolution_a**2 / 12.0)


class Measurement(NamedTuple):
    """One published measurement (rad, A) and which entries hold a reading."""

    angle: float
    current: float
    angle_valid: bool
    current_valid: bool


NOTHING = Measurement(0.0, 0.0, False, False)


class Sensor:
    """Samples one mirror's state: call :meth:`sample` once per sampling period."""

    def __init__(self, config: SensorConfig) -> None:
        if not isinstance(config, SensorConfig):
            raise ValueError(f"config must be a SensorConfig, got {type(config).__name__}")
        self.config = config
        self._angle_sigma = math.radians(config.angle_noise_deg)
        self._angle_lsb = config.angle_lsb_rad
        self._angle_full_scale = math.radians(config.angle_range_deg)
        self._current_sigma = float(config.current_noise_a)
        self._current_lsb = float(config.current_resolution_a)
        self._angle_noise = noise_stream(config.seed, config.mirror, "angle") if self._angle_sigma > 0.0 else None
        on = config.measure_current and self._current_sigma > 0.0
        self._current_noise = noise_stream(config.seed, config.mirror, "current") if on else None
        self._delay: deque[Measurement] = deque([NOTHING] * config.latency_steps)

    def read(self, angle: float, current: float) -> Measurement:
        """The measurement taken now of ``angle`` (rad) and ``current`` (A), before any latency."""
        n = self._angle_noise.standard_normal() if self._angle_noise is not None else 0.0
        a, a_ok = _sk.channel(angle, self._angle_sigma, n, self._angle_lsb, self._angle_full_scale)
        if not self.config.measure_current:
            return Measurement(float(a), 0.0, bool(a_ok), False)
        n = self._current_noise.standard_normal() if self._current_noise is not None else 0.0
        c, c_ok = _sk.channel(current, self._current_sigma, n, self._current_lsb, math.inf)
        return Measurement(float(a), float(c), bool(a_ok), bool(c_ok))

    def sample(self, angle: float, current: float) -> Measurement:
        """The measurement to publish now: the one taken ``latency`` samples ago (:data:`NOTHING` before)."""
        taken = self.read(angle, current)
        if not self._delay:
            return taken
        self._delay.append(taken)
        return self._delay.popleft()

    def noise(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The standard normals of the next ``n_samples`` samples (angle, current; zeros for a source
        that is off), as :meth:`read` would draw them one by one: for compiled callers."""
        angle = self._angle_noise.standard_normal(n_samples) if self._angle_noise is not None else np.zeros(n_samples)
        current = self._current_noise.standard_normal(n_samples) if self._current_noise is not None else np.zeros(n_samples)
        return angle, current


def warm_up() -> None:
    """Compile (or load from numba's cache) the channel kernel, so a node's first sample is fast."""
    _sk.channel(0.0, 0.0, 0.0, 0.0, 1.0)

"""Demand angle signals of the two mirror tracking loops (report sections 2, 4.2.3, 5.1.2, 7).

A demand is ``amplitude * w(2 pi f t + phase)`` with ``w`` one of

- ``sine``: ``sin``;  ``cosine``: ``cos``;
- ``square``: the sign of the sine with its zeros given to the half-wave that starts there,
  i.e. ``+1`` for ``(arg mod 2 pi) in [0, pi)`` and ``-1`` for ``[pi, 2 pi)``;
- ``constant``: ``1`` (frequency and phase are ignored) -- the positioning demand.

The amplitude is signed: the report's small-mirror demand is ``-3.57 deg sin(2 pi 20 t)``
(model-facts, Table 2).  Degrees appear only in the configuration (``amplitude_deg``,
``phase_shift_deg``); every method returns radians.

The control loop sees the demand through a zero-order hold of period ``sample_period_s``
(4 ms in the report): ``sampled(t)`` is the value at the latest sample instant
``k Ts <= t``.  Sample instants are handled by their integer index ``k`` (``sample(k)``), so a
time that is ``k Ts`` up to float rounding counts as sample ``k`` (see ``sample_index``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .params import FLOAT, STRING, ParameterError, check_declared, param

__all__ = ["DEMAND_SAMPLE_PERIOD_S", "REPORT_DEMANDS", "WAVEFORMS", "DemandConfig", "default_demand", "SAMPLE_INSTANT_TOLERANCE"]

WAVEFORMS = ("sine", "cosine", "square", "constant")
# The report's demand sampling (4 ms, imposed by the scanning system, section 7.2), also the
# default period of the scan points.
DEMAND_SAMPLE_PERIOD_S = 0.004
# The report's demands (Tables 1 and 2, model-facts): large 8.35 deg cos(2 pi 2.5 t), small -3.57 deg sin(2 pi 20 t).
REPORT_DEMANDS: dict[str, dict[str, float | str]] = {
    "large": {"waveform": "cosine", "amplitude_deg": 8.35, "frequency_hz": 2.5},
    "small": {"waveform": "sine", "amplitude_deg": -3.57, "frequency_hz": 20.0},
}
# A time within this fraction of a sample period BELOW a sample instant counts as that instant:
# t = k*Ts evaluated in floating point can land one ulp short of it.
SAMPLE_INSTANT_TOLERANCE = 1e-9

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class DemandConfig:
    """A demand signal and its sampling.  All methods return radians.

    The fields are the demand generator's parameters (``sample_period_s`` once, the others once
    per mirror, prefixed ``large.`` / ``small.``; their defaults there are :data:`REPORT_DEMANDS`).
    """

    waveform: str = param(dataclasses.MISSING, "demand waveform", type=STRING, choices=WAVEFORMS)
    amplitude_deg: float = param(dataclasses.MISSING, "signed demand amplitude", type=FLOAT, unit="deg", low=-30.0, high=30.0)
    frequency_hz: float = param(0.0, "demand frequency", unit="Hz", low=0.0, high=500.0)
    phase_shift_deg: float = param(0.0, "phase lead added to the waveform's argument ('auto': the lead the loop needs, resolved before "
                                   "the run; may change while running: from the next sample)",
                                   unit="deg", low=-360.0, high=360.0, words=("auto",), read_only=False)
    sample_period_s: float = param(DEMAND_SAMPLE_PERIOD_S, "demand sampling period (zero-order hold)", unit="s", low=1e-5, high=1.0)

    def __post_init__(self) -> None:
        check_declared(self)  # the bounds are the parameter table's
        if self.waveform != "constant" and not self.frequency_hz > 0.0:
            raise ParameterError(f"frequency_hz must be > 0 Hz for a {self.waveform} demand, got {self.frequency_hz}")

    @property
    def amplitude_rad(self) -> float:
        return math.radians(self.amplitude_deg)

    @property
    def phase_shift_rad(self) -> float:
        return math.radians(self.phase_shift_deg)

    def angle(self, t: float | np.ndarray) -> float | np.ndarray:
        """Continuous demand angle (rad) at time ``t`` (s); scalar or numpy array."""
        amplitude = self.amplitude_rad
        if self.waveform == "constant":
            return amplitude * np.ones_like(t, dtype=float) if isinstance(t, np.ndarray) else amplitude
        arg = TWO_PI * self.frequency_hz * np.asarray(t, dtype=float) + self.phase_shift_rad
        if self.waveform == "sine":
            value = np.sin(arg)
        elif self.waveform == "cosine":
            value = np.cos(arg)
        else:
            value = np.where(np.mod(arg, TWO_PI) < math.pi, 1.0, -1.0)
        value = amplitude * value
        return float(value) if np.ndim(value) == 0 else value

    def sample_index(self, t: float) -> int:
        """Index ``k`` of the latest sample instant ``k Ts <= t`` (``t >= 0``)."""
        if not t >= 0.0:
            raise ValueError(f"t must be >= 0 s, got {t}")
        return int(math.floor(t / self.sample_period_s + SAMPLE_INSTANT_TOLERANCE))

    def sample_time(self, k: int) -> float:
        """Instant ``k Ts`` (s) of sample ``k``."""
        return k * self.sample_period_s

    def sample(self, k: int) -> float:
        """Demand angle (rad) of sample ``k``, i.e. the continuous demand at ``k Ts``."""
        if k < 0:
            raise ValueError(f"sample index k must be >= 0, got {k}")
        return float(self.angle(k * self.sample_period_s))

    def sampled(self, t: float) -> float:
        """Zero-order-hold demand (rad) at time ``t``: the latest sample at or before ``t``."""
        return self.sample(self.sample_index(t))


def default_demand(mirror: str, **overrides: float | str) -> DemandConfig:
    """The report's demand for ``mirror`` (Table 1/2), fields overridable by keyword.

    ``large``: ``8.35 deg cos(2 pi 2.5 t)``; ``small``: ``-3.57 deg sin(2 pi 20 t)``; 4 ms hold.
    """
    if mirror not in REPORT_DEMANDS:
        raise ValueError(f"mirror must be one of {', '.join(REPORT_DEMANDS)}, got {mirror!r}")
    return DemandConfig(**{**REPORT_DEMANDS[mirror], **overrides})  # type: ignore[arg-type]  # the table's values are typed per field only by DemandConfig

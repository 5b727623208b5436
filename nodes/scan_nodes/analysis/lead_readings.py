"""How the report may have measured its section-7.2 phase leads: every plausible reading, computed.

Section 7.1 adds to each demand sinusoid a positive phase shift "which corresponds to the phase
delay at the driven frequency"; section 7.2 prints 9.58 deg (large mirror) and 49.11 deg (small
mirror) for its 0.1 ms loops, without saying how it measured them. The project's automatic lead,
:func:`scan_nodes.core.phaselead.auto_phase_shift_deg`, fits the steady output's phase. This
module computes the lead under each reading of "phase delay" (:class:`LeadReading`):

- ``reference``: ``"demand"``, the continuous demand sinusoid (with the lead applied), or
  ``"held"``, the 4 ms zero-order-hold demand the controller sees;
- ``phase_by``: ``"fit"``, the least-squares sinusoid at the driven frequency over the steady
  window (as ``analyze`` does), or ``"zero crossings"``, the mean delay of the output's zero
  crossings behind the reference's crossings of the same direction;
- ``output_period_s``: the output sampled at every 0.1 ms plant state, or every 4 ms (the scan
  instants, the '*' samples of the report's Figures 71-72);
- ``friction``: the plant with Coulomb friction (the report's 7.2 systems) or without.

Delay means ``reference phase - output phase`` (deg, positive when the output is later), wrapped
to (-180, 180]. For each reading two leads are computed:

- the *synchronising lead*: the fixed point ``lead = delay measured with that lead applied``,
  i.e. what an engineer who iterates the measurement ends with. For the fitted phase against the
  demand at 0.1 ms this is exactly the root the automatic lead finds, so that reading calls
  :func:`auto_phase_shift_deg`; the others iterate ``s <- delay(s)`` from its result;
- the *open delay*: the delay of the loop run without a lead (one measurement).

Against the demand sinusoid, the fixed point is exactly the lead that brings the output onto the
*ideal* sinusoid (the demand without lead), and the open delay is the lag behind the ideal: reading
the delay against the ideal sinusoid is this reading.

Every run is the deterministic pure-core loop, so the study is repeatable value for value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from scan_nodes.analysis.metrics import (
    DEFAULT_STEADY_START_S,
    STAMP_TOLERANCE_S,
    fit_sinusoid,
    held_values,
    reference_sinusoid,
    steady_window,
    wrap_angle,
)
from scan_nodes.analysis.report_numbers import CONTROL_0_1MS_S, DEMAND_HOLD_S
from scan_nodes.core.closedloop import MirrorScenario, MirrorTrace, ScenarioConfig, simulate
from scan_nodes.core.phaselead import MIN_PERIODS, MIN_STEADY_S, auto_phase_shift_deg

REFERENCES = ("demand", "held")
PHASE_METHODS = ("fit", "zero crossings")
OUTPUT_PERIODS_S = (CONTROL_0_1MS_S, DEMAND_HOLD_S)  # every plant state at 0.1 ms control; the 4 ms scan instants
FIXED_POINT_TOLERANCE_DEG = 0.01  # the automatic lead's own tolerance
FIXED_POINT_ITERATIONS = 4


@dataclass(frozen=True)
class LeadReading:
    """One way of measuring the loop's phase delay (see the module docstring)."""

    reference: str
    phase_by: str
    output_period_s: float
    friction: bool

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {self.reference!r}")
        if self.phase_by not in PHASE_METHODS:
            raise ValueError(f"phase_by must be one of {', '.join(PHASE_METHODS)}, got {self.phase_by!r}")
        if not (isinstance(self.output_period_s, float) and math.isfinite(self.output_period_s) and self.output_period_s > 0.0):
            raise ValueError(f"output_period_s must be a finite number > 0 s, got {self.output_period_s!r}")

    @property
    def is_automatic(self) -> bool:
        """The reading of :func:`auto_phase_shift_deg`: fitted phase against the demand at every 0.1 ms state."""
        return self.reference == "demand" and self.phase_by == "fit" and self.output_period_s == OUTPUT_PERIODS_S[0]

    @property
    def label(self) -> str:
        ref = "demand sinusoid" if self.reference == "demand" else "held demand"
        return (f"{self.phase_by} vs {ref}, output every {self.output_period_s * 1e3:g} ms, "
                f"{'with' if self.friction else 'without'} friction")


def all_readings() -> list[LeadReading]:
    """Every combination of reference, phase method, output sampling and friction (16)."""
    return [LeadReading(ref, by, period, friction) for friction in (True, False) for ref in REFERENCES
            for by in PHASE_METHODS for period in OUTPUT_PERIODS_S]


@dataclass(frozen=True)
class DelayMeasurement:
    """A delay (deg) with its standard error over the steady window's crossings or periods."""

    delay_deg: float
    standard_error_deg: float
    count: int  # zero crossings, or whole periods, that the standard error is taken over


def _subsample(t: np.ndarray, period_s: float) -> np.ndarray:
    """Indices of the samples stamped on whole multiples of ``period_s``."""
    k = np.round(t / period_s)
    index = np.flatnonzero(np.abs(t - k * period_s) <= STAMP_TOLERANCE_S)
    if index.size < 2 or np.any(np.diff(k[index]) != 1):
        raise ValueError(f"output_period_s {period_s} s must be a whole multiple of the state period of the record")
    return index


def _crossings(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolated zero crossings of the samples ``y(t)`` and whether each is rising.

    Zero counts as non-negative, so a sample exactly at 0 makes one crossing, not two.
    """
    neg = y < 0.0
    i = np.flatnonzero(neg[:-1] != neg[1:])
    rising = neg[i]
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return tc, rising


def _stats(values_deg: np.ndarray) -> DelayMeasurement:
    values = np.asarray(values_deg, dtype=float)
    if values.size == 0:
        return DelayMeasurement(float("nan"), float("nan"), 0)
    se = float(np.std(values, ddof=1) / math.sqrt(values.size)) if values.size > 1 else float("nan")
    return DelayMeasurement(float(np.mean(values)), se, int(values.size))


def phase_delay(trace: MirrorTrace, reading: LeadReading, steady_start_s: float = DEFAULT_STEADY_START_S) -> DelayMeasurement:
    """The steady delay of ``trace``'s output behind the reference, as ``reading`` measures it (deg).

    The window is the steady window of :func:`scan_nodes.analysis.metrics.steady_window`; the
    standard error is over the window's zero crossings (``zero crossings``) or over fits of each
    whole period alone (``fit``).
    """
    demand = trace.demand_config
    f = float(demand.frequency_hz)
    period = 1.0 / f
    index = _subsample(trace.t, reading.output_period_s)
    t, y = trace.t[index], trace.angle[index]
    window = steady_window(t, period, steady_start_s)
    t, y = t[window], y[window]
    w = 2.0 * math.pi * f
    demand_sinusoid = reference_sinusoid(demand.waveform, math.radians(demand.amplitude_deg), f,
                                         math.radians(trace.phase_shift_deg))
    if reading.phase_by == "fit":
        def delay_of(mask: np.ndarray) -> float:
            out = fit_sinusoid(t[mask], y[mask], f).phase_rad
            if reading.reference == "demand":
                ref = demand_sinusoid.phase_rad
            else:
                ref = fit_sinusoid(t[mask], held_values(trace.t_demand, trace.demand_samples, t[mask]), f).phase_rad
            return math.degrees(wrap_angle(ref - out))

        whole = delay_of(np.ones(t.size, dtype=bool))
        n_periods = int(round((t[-1] - t[0]) / period))
        per_period = [delay_of((t >= t[0] + j * period - STAMP_TOLERANCE_S) & (t < t[0] + (j + 1) * period - STAMP_TOLERANCE_S))
                      for j in range(n_periods)]
        spread = _stats(np.array(per_period))
        return DelayMeasurement(whole, spread.standard_error_deg, spread.count)
    tc, rising = _crossings(t, y)
    if reading.reference == "demand":
        # The demand sinusoid A cos(w t + p) rises through zero at phase -pi/2 and falls at +pi/2:
        # the delay of a crossing is how far past that phase the sinusoid is at the crossing.
        phase_at = w * tc + demand_sinusoid.phase_rad
        delays = wrap_angle(np.where(rising, phase_at + math.pi / 2.0, phase_at - math.pi / 2.0))
    else:
        # The held demand changes sign exactly at the stamp of the first sample with the new sign.
        samples = trace.demand_samples
        neg = samples < 0.0
        j = np.flatnonzero(neg[:-1] != neg[1:]) + 1
        ref_t, ref_rising = trace.t_demand[j], neg[j - 1]
        crossing_delays: list[float] = []
        for tt, up in zip(tc, rising, strict=True):
            same = ref_t[ref_rising == up]
            nearest = same[np.argmin(np.abs(same - tt))]
            crossing_delays.append(float(wrap_angle(w * (tt - nearest))))
        delays = np.array(crossing_delays)
    return _stats(np.degrees(delays))


def record_s(frequency_hz: float, steady_start_s: float = DEFAULT_STEADY_START_S) -> float:
    """Record length of a delay measurement: the automatic lead's (steady start + whole periods)."""
    period = 1.0 / frequency_hz
    n_periods = math.ceil(max(MIN_STEADY_S, MIN_PERIODS * period) / period - 1e-9)
    return round((steady_start_s + n_periods * period) * 1e9) / 1e9


@dataclass(frozen=True)
class LeadResult:
    """One reading's leads for one mirror (deg)."""

    reading: LeadReading
    lead_deg: float  # the synchronising lead (fixed point)
    residual_deg: float  # delay measured with that lead minus the lead
    standard_error_deg: float  # of the delay measured with that lead
    open_delay_deg: float  # delay measured without a lead
    open_standard_error_deg: float
    runs: int  # loop runs measured for this reading (the automatic root finder's own not counted)


@dataclass
class LeadStudy:
    """Runs one mirror's loop under each reading, caching runs by (friction, lead)."""

    scenario: MirrorScenario  # the 7.2 loop: its demand, controller and plant (its friction level)
    steady_start_s: float = DEFAULT_STEADY_START_S
    _cache: dict[tuple[bool, float], MirrorTrace] = field(default_factory=dict, repr=False)
    _auto: dict[bool, float] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.scenario.demand.waveform not in ("sine", "cosine"):
            raise ValueError(f"a lead study needs a sine or cosine demand, got {self.scenario.demand.waveform!r}")
        if not self.scenario.friction_tc_nm > 0.0:
            raise ValueError(f"the scenario must have friction (friction_tc_nm > 0 N m), got {self.scenario.friction_tc_nm}")

    def loop(self, friction: bool) -> MirrorScenario:
        return self.scenario if friction else replace(self.scenario, friction_tc_nm=0.0)

    def trace(self, friction: bool, lead_deg: float) -> MirrorTrace:
        key = (friction, float(lead_deg))
        if key not in self._cache:
            ms = self.loop(friction)
            ms = replace(ms, demand=replace(ms.demand, phase_shift_deg=float(lead_deg)))
            name = ms.controller.mirror
            duration = record_s(ms.demand.frequency_hz, self.steady_start_s)
            self._cache[key] = simulate(ScenarioConfig(mirrors={name: ms}, duration_s=duration)).mirrors[name]
        return self._cache[key]

    def automatic_lead(self, friction: bool) -> float:
        """:func:`auto_phase_shift_deg` of the loop with or without friction."""
        if friction not in self._auto:
            self._auto[friction] = auto_phase_shift_deg(self.loop(friction))
        return self._auto[friction]

    def delay(self, reading: LeadReading, lead_deg: float) -> DelayMeasurement:
        return phase_delay(self.trace(reading.friction, lead_deg), reading, self.steady_start_s)

    def result(self, reading: LeadReading) -> LeadResult:
        before = len(self._cache)
        measure: Callable[[float], DelayMeasurement] = lambda s: self.delay(reading, s)  # noqa: E731 -- a one-line binding of this reading
        start = self.automatic_lead(reading.friction)
        if reading.is_automatic:
            history = [(start, measure(start))]
        else:
            history = fixed_point(measure, start)
        lead, at_lead = min(history, key=lambda h: abs(h[1].delay_deg - h[0]))
        opened = measure(0.0)
        return LeadResult(reading, lead, at_lead.delay_deg - lead, at_lead.standard_error_deg, opened.delay_deg,
                          opened.standard_error_deg, len(self._cache) - before)


def fixed_point(measure: Callable[[float], DelayMeasurement], start_deg: float,
                tolerance_deg: float = FIXED_POINT_TOLERANCE_DEG,
                max_iterations: int = FIXED_POINT_ITERATIONS) -> list[tuple[float, DelayMeasurement]]:
    """``s <- delay(s)`` from ``start_deg`` until ``|delay(s) - s| < tolerance_deg``; every (s, delay) tried.

    The delay depends little on the lead (the loop is close to linear in it), so the iteration
    contracts fast; a stepwise dependence (the output locking to the 4 ms samples) can make it
    cycle within the measurement's noise, hence the cap.
    """
    history: list[tuple[float, DelayMeasurement]] = []
    s = float(start_deg)
    for _ in range(max_iterations):
        m = measure(s)
        history.append((s, m))
        if not math.isfinite(m.delay_deg) or abs(m.delay_deg - s) < tolerance_deg:
            break
        s = m.delay_deg
    return history


def lead_study(scenario: MirrorScenario, readings: list[LeadReading] | None = None) -> list[LeadResult]:
    """Every reading's leads of ``scenario``'s loop (default: :func:`all_readings`)."""
    study = LeadStudy(scenario)
    return [study.result(r) for r in (all_readings() if readings is None else readings)]

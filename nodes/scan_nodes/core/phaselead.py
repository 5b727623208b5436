"""Automatic phase lead of a mirror's demand (report section 7.1): from the closed loop's own response.

The one implementation: the run description resolves ``phase_shift_deg: auto`` with it before
a run (graph and pure closed loop alike), so nodes only ever get a number.

The report synchronises each mirror with the ideal scan pattern by adding a positive phase
shift to its demand sinusoid, equal to the loop's phase delay at the driven frequency (9.58 deg
and 49.11 deg at 0.1 ms control, section 7.2). :func:`auto_phase_shift_deg` finds that shift
for any configured loop:

1. run the pure-core closed loop (:func:`scan_nodes.core.closedloop.simulate`) of this mirror
   alone with the current shift ``s`` (0 at first);
2. fit the steady output's sinusoid and take its phase lag ``L`` against the ideal sinusoid
   (the demand without shift), :func:`scan_nodes.core.sinusoid.sinusoid_tracking`;
3. find the root of ``L(s)``: ``s <- s + L`` while that makes progress, secant steps when it
   stalls, regula falsi once two runs bracket the root; stop at ``|L| < tolerance``.

The loop is nonlinear (saturation, friction, chattering), so the lag depends on the shift, in
places stepwise (the output locks to the 4 ms demand samples); the bracketing copes with that. Everything is deterministic: same configuration,
same shift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.sinusoid import (
    DEFAULT_STEADY_START_S,
    reference_sinusoid,
    sinusoid_tracking,
    steady_window,
)

DEFAULT_TOLERANCE_DEG = 0.01
DEFAULT_MAX_ITERATIONS = 8
# At least this long a steady record, and at least MIN_PERIODS periods: the chattering ripple
# averages out of the fitted phase.
MIN_STEADY_S = 1.6
MIN_PERIODS = 4


@dataclass(frozen=True)
class PhaseIteration:
    """One closed-loop run of the iteration: the shift used and the lag it left (deg)."""

    shift_deg: float
    lag_deg: float
    amplitude_error_deg: float


def _mirror_name(mirror_config: MirrorScenario) -> str:
    return mirror_config.controller.mirror


def steady_lag_deg(mirror_config: MirrorScenario, shift_deg: float, steady_start_s: float = DEFAULT_STEADY_START_S) -> PhaseIteration:
    """Run the mirror alone with demand phase shift ``shift_deg``; lag of its steady output vs the ideal."""
    demand = mirror_config.demand
    if demand.waveform not in ("sine", "cosine"):
        raise ValueError(f"an automatic phase shift needs a sine or cosine demand, got {demand.waveform!r}")
    period = 1.0 / demand.frequency_hz
    steady = max(MIN_STEADY_S, MIN_PERIODS * period)
    n_periods = math.ceil(steady / period - 1e-9)
    duration = steady_start_s + n_periods * period
    # Whole nanoseconds for the engine clock; the steady window takes whole periods anyway.
    duration = round(duration * 1e9) / 1e9
    ms = replace(mirror_config, demand=replace(demand, phase_shift_deg=float(shift_deg)))
    name = _mirror_name(mirror_config)
    tr = simulate(ScenarioConfig(mirrors={name: ms}, duration_s=duration)).mirrors[name]
    ideal = reference_sinusoid(demand.waveform, math.radians(demand.amplitude_deg), demand.frequency_hz, 0.0)
    window = steady_window(tr.t, period, steady_start_s)
    track = sinusoid_tracking(tr.t, tr.angle, ideal, window)
    return PhaseIteration(float(shift_deg), math.degrees(track.phase_lag_rad), math.degrees(track.amplitude_error_rad))


def phase_shift_iterations(
    mirror_config: MirrorScenario,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    steady_start_s: float = DEFAULT_STEADY_START_S,
) -> list[PhaseIteration]:
    """Root of ``lag(s)`` from ``s = 0``: fixed-point steps ``s + lag``, secant steps when they stall,
    regula falsi (Illinois) once a sign change brackets the root. Stops at ``|lag| < tolerance``,
    at a bracket narrower than the tolerance, or after ``max_iterations`` further runs.
    """
    if not tolerance_deg > 0.0:
        raise ValueError(f"tolerance_deg must be > 0 deg, got {tolerance_deg}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")

    def run(shift: float) -> PhaseIteration:
        return steady_lag_deg(mirror_config, shift, steady_start_s)

    history = [run(0.0)]
    low = high = None  # bracket ends: lag > 0 (shift too small) and lag < 0
    side = 0  # Illinois: which end was kept last time
    while abs(history[-1].lag_deg) >= tolerance_deg and len(history) <= max_iterations:
        last = history[-1]
        if last.lag_deg > 0.0 and (low is None or last.shift_deg > low.shift_deg):
            low = last
        if last.lag_deg < 0.0 and (high is None or last.shift_deg < high.shift_deg):
            high = last
        if low is not None and high is not None:
            if abs(high.shift_deg - low.shift_deg) < tolerance_deg:
                break
            fl, fh = low.lag_deg, high.lag_deg
            # Illinois: halve the value of an end kept twice, so the bracket keeps shrinking.
            if side == 1:
                fl *= 0.5
            elif side == -1:
                fh *= 0.5
            shift = low.shift_deg - fl * (high.shift_deg - low.shift_deg) / (fh - fl)
            side = 1 if last is high else -1
        elif len(history) >= 2 and abs(last.lag_deg) > 0.5 * abs(history[-2].lag_deg):
            prev = history[-2]
            slope = (last.lag_deg - prev.lag_deg) / (last.shift_deg - prev.shift_deg) if last.shift_deg != prev.shift_deg else 0.0
            # A stalled fixed point: secant towards the root, at most 4 lags far.
            step = -last.lag_deg / slope if slope < 0.0 else last.lag_deg
            shift = last.shift_deg + max(-4 * abs(last.lag_deg), min(4 * abs(last.lag_deg), step))
        else:
            shift = last.shift_deg + last.lag_deg
        history.append(run(shift))
    return history


@lru_cache(maxsize=32)  # deterministic and costly (seconds): a run and its reference ask for the same lead
def auto_phase_shift_deg(
    mirror_config: MirrorScenario,
    tolerance_deg: float = DEFAULT_TOLERANCE_DEG,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
) -> float:
    """The phase lead (deg) that puts this loop's steady output in phase with the ideal sinusoid.

    The shift of the run with the smallest remaining lag (every candidate was simulated);
    deterministic. The demand's own phase shift is ignored (the iteration starts from 0).
    """
    history = phase_shift_iterations(mirror_config, tolerance_deg, max_iterations)
    return min(history, key=lambda it: abs(it.lag_deg)).shift_deg

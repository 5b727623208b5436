"""Sinusoids: the demand as one, a least-squares fit at a known frequency, the steady window.

What the automatic phase lead (:mod:`scan_nodes.core.phaselead`) and the analysis's metrics
(:mod:`scan_nodes.analysis.metrics`, which documents the conventions) share. A *sinusoid* is
``offset + amplitude * cos(omega t + phase)`` with ``amplitude >= 0``; *phase lag* is
``reference phase - output phase``, wrapped to ``(-pi, pi]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Stamps in a bag are whole nanoseconds; two stamps within half a nanosecond are the same instant.
STAMP_TOLERANCE_S = 0.5e-9

# Default start of the steady state: the report says the transition to steady tracking takes
# "practically less than 0.2 s" (sections 6, 7.1, 7.2); twice that leaves a margin.
DEFAULT_STEADY_START_S = 0.4


@dataclass(frozen=True)
class Sinusoid:
    """``offset + amplitude * cos(2 pi frequency_hz t + phase_rad)`` with ``amplitude >= 0``."""

    amplitude: float
    frequency_hz: float
    phase_rad: float
    offset: float = 0.0

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return self.offset + self.amplitude * np.cos(2.0 * np.pi * self.frequency_hz * np.asarray(t) + self.phase_rad)


def wrap_angle(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """``angle_rad`` wrapped to ``(-pi, pi]``."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def reference_sinusoid(waveform: str, amplitude: float, frequency_hz: float, phase_shift_rad: float = 0.0) -> Sinusoid:
    """The demand description ``amplitude * sin|cos(2 pi f t + phase_shift)`` as a :class:`Sinusoid`.

    ``sin(x) = cos(x - pi/2)`` and a negative amplitude adds ``pi``.
    """
    if waveform not in ("sine", "cosine"):
        raise ValueError(f"waveform must be 'sine' or 'cosine' for a sinusoid, got {waveform!r}")
    if not frequency_hz > 0.0:
        raise ValueError(f"frequency_hz must be > 0 Hz, got {frequency_hz}")
    phase = phase_shift_rad - (np.pi / 2.0 if waveform == "sine" else 0.0)
    if amplitude < 0.0:
        phase += np.pi
    return Sinusoid(abs(float(amplitude)), float(frequency_hz), float(wrap_angle(phase)))


def fit_sinusoid(t: np.ndarray, y: np.ndarray, frequency_hz: float) -> Sinusoid:
    """Least-squares fit of ``offset + a cos(w t) + b sin(w t)`` at the known frequency.

    Exact for a pure sinusoid sampled anywhere (no need for whole periods); over whole periods
    of uniform samples it equals the first Fourier coefficient.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.size < 3:
        raise ValueError(f"fit_sinusoid needs matching t and y with >= 3 samples, got {t.shape} and {y.shape}")
    w = 2.0 * np.pi * frequency_hz
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    (offset, a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    # a cos + b sin = R cos(w t + p) with R cos p = a, -R sin p = b.
    return Sinusoid(float(math.hypot(a, b)), float(frequency_hz), float(math.atan2(-b, a)), float(offset))


def steady_window(t: np.ndarray, period_s: float, steady_start_s: float = DEFAULT_STEADY_START_S) -> np.ndarray:
    """Boolean mask of the steady window: ``[t_s, t_s + n T]`` with the most whole periods ``n``.

    ``t_s`` is ``steady_start_s``, moved earlier to half the record when the record is too
    short for one whole period after it; if even that does not hold one period, the window is
    the second half of the record (marked by the caller as not whole periods).
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    t0, t_end = float(t[0]), float(t[-1])
    start = max(t0, steady_start_s)
    if t_end - start < period_s:
        start = max(t0, t0 + 0.5 * (t_end - t0))
    n_periods = math.floor((t_end - start) / period_s + 1e-9)
    end = start + n_periods * period_s if n_periods >= 1 else t_end
    return (t >= start - STAMP_TOLERANCE_S) & (t <= end + STAMP_TOLERANCE_S)


@dataclass(frozen=True)
class SinusoidTracking:
    """How the steady output compares with a reference sinusoid (rad, s)."""

    phase_lag_rad: float  # reference phase - fitted output phase, wrapped
    delay_s: float  # the lag as a time: phase_lag / (2 pi f)
    amplitude_error_rad: float  # fitted output amplitude - reference amplitude
    offset_rad: float  # fitted output mean
    fitted: Sinusoid  # the fitted output sinusoid
    peak_excess_rad: float  # largest |output| in the window - reference amplitude


def sinusoid_tracking(t: np.ndarray, angle: np.ndarray, reference: Sinusoid, window: np.ndarray) -> SinusoidTracking:
    """Phase lag, amplitude error and peak excess of ``angle`` against ``reference`` over ``window``."""
    t_w, y_w = np.asarray(t)[window], np.asarray(angle)[window]
    fitted = fit_sinusoid(t_w, y_w, reference.frequency_hz)
    lag = float(wrap_angle(reference.phase_rad - fitted.phase_rad))
    return SinusoidTracking(
        phase_lag_rad=lag,
        delay_s=lag / (2.0 * np.pi * reference.frequency_hz),
        amplitude_error_rad=fitted.amplitude - reference.amplitude,
        offset_rad=fitted.offset,
        fitted=fitted,
        peak_excess_rad=float(np.max(np.abs(y_w)) - reference.amplitude),
    )

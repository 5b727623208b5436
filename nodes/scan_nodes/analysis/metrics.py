"""Tracking metrics of one mirror, computed from sampled time series (no ROS, no bag format).

Every function here works on plain numpy arrays in SI units (s, rad, V) and has a definition
that can be written down in one sentence; :data:`METRIC_DEFINITIONS` holds those sentences,
which ``analyze`` prints next to the numbers and the README quotes.

Conventions used throughout:

- a *sinusoid* is described as ``offset + amplitude * cos(omega t + phase)`` with
  ``amplitude >= 0``; :func:`reference_sinusoid` converts the demand's own description
  (``amplitude * sin|cos(2 pi f t + phase_shift)`` with a signed amplitude) into that form;
- the *ideal* sinusoid of a mirror is its demand waveform WITHOUT the phase shift (the scan
  pattern of report section 2); the *demand sinusoid* includes the shift;
- *phase lag* is ``reference phase - output phase``, wrapped to ``(-180, 180]`` deg: positive
  when the output comes later than the reference;
- the *held demand* at ``t`` is the latest demand sample whose stamp is ``<= t`` (zero-order
  hold, what the controller saw);
- the *steady window* is a whole number of demand periods starting at the steady start
  (:func:`steady_window`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

# The sinusoid fit and the steady window are the core's (the automatic phase lead uses them too).
from scan_nodes.core.sinusoid import (  # noqa: F401 - part of this module's interface
    DEFAULT_STEADY_START_S,
    STAMP_TOLERANCE_S,
    Sinusoid,
    SinusoidTracking,
    fit_sinusoid,
    reference_sinusoid,
    sinusoid_tracking,
    steady_window,
    wrap_angle,
)

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

# Band for "time to steady tracking": the residual must stay within BAND_FACTOR times its
# steady-state maximum, and never less than BAND_FLOOR_RAD (so an ideal, ripple-free output
# does not get an arbitrarily tight band).
BAND_FACTOR = 1.5
BAND_FLOOR_RAD = math.radians(0.01)


def held_values(sample_t: np.ndarray, sample_values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold: at each ``t`` the latest sample with stamp ``<= t`` (nan before the first)."""
    sample_t = np.asarray(sample_t, dtype=float)
    sample_values = np.asarray(sample_values, dtype=float)
    index = np.searchsorted(sample_t, np.asarray(t, dtype=float) + STAMP_TOLERANCE_S, side="right") - 1
    out = np.full(np.shape(t), np.nan)
    valid = index >= 0
    out[valid] = sample_values[index[valid]]
    return out


@dataclass(frozen=True)
class ErrorStats:
    """Largest absolute value and root mean square of an error signal [its unit]."""

    max_abs: float
    rms: float

    @staticmethod
    def of(error: np.ndarray) -> ErrorStats:
        error = np.asarray(error, dtype=float)
        error = error[np.isfinite(error)]
        if error.size == 0:
            return ErrorStats(float("nan"), float("nan"))
        return ErrorStats(float(np.max(np.abs(error))), float(np.sqrt(np.mean(error * error))))


def lag_removed_error(t: np.ndarray, angle: np.ndarray, reference: Sinusoid, delay_s: float) -> np.ndarray:
    """``angle(t) - reference(t - delay)``: the error left when the reference is delayed by the lag.

    The amplitude is NOT adjusted, so this error contains the amplitude error and the ripple.
    """
    return np.asarray(angle, dtype=float) - reference(np.asarray(t, dtype=float) - delay_s)


def time_to_steady(t: np.ndarray, residual: np.ndarray, band: float) -> float | None:
    """First time after which ``|residual| <= band`` holds for every later sample.

    ``t[0]`` when it always holds, ``None`` when the last sample is still outside the band.
    """
    t = np.asarray(t, dtype=float)
    outside = np.flatnonzero(np.abs(np.asarray(residual, dtype=float)) > band)
    if outside.size == 0:
        return float(t[0]) if t.size else None
    last = int(outside[-1])
    return None if last + 1 >= t.size else float(t[last + 1])


def steady_band(steady_residual_max: float, factor: float = BAND_FACTOR, floor: float = BAND_FLOOR_RAD) -> float:
    """The band for :func:`time_to_steady`: ``max(factor * steady max residual, floor)``."""
    return max(factor * steady_residual_max, floor)


@dataclass(frozen=True)
class StickPhase:
    """One sticking phase: from the first stuck sample to the first sliding sample after it (s)."""

    start_s: float
    end_s: float  # the record's end when it is still stuck there
    duration_s: float
    open_ended: bool  # still stuck at the end of the record


def stick_phases(t: np.ndarray, stuck: np.ndarray) -> list[StickPhase]:
    """The maximal runs of consecutive ``stuck`` samples, each closed by the next sliding sample.

    Resolution: one state sample period (a run's duration can be off by up to one period).
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(stuck, dtype=bool)
    if s.size == 0:
        return []
    edges = np.diff(np.concatenate([[False], s, [False]]).astype(np.int8))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    phases = []
    for i0, i1 in zip(starts, stops, strict=True):  # the padding closes every run it opens
        open_ended = i1 >= t.size
        end = float(t[-1]) if open_ended else float(t[i1])
        phases.append(StickPhase(float(t[i0]), end, end - float(t[i0]), bool(open_ended)))
    return phases


def share_true(flags: np.ndarray) -> float:
    """Fraction of samples that are true (nan for no samples)."""
    flags = np.asarray(flags, dtype=bool)
    return float(np.mean(flags)) if flags.size else float("nan")


def solve_time_stats(solve_time_s: np.ndarray) -> dict[str, float | int]:
    """Count, mean, median, 95th percentile and largest wall-clock solve time (s)."""
    x = np.asarray(solve_time_s, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"count": 0, "mean_s": float("nan"), "median_s": float("nan"), "p95_s": float("nan"), "max_s": float("nan")}
    return {
        "count": int(x.size),
        "mean_s": float(np.mean(x)),
        "median_s": float(np.median(x)),
        "p95_s": float(np.percentile(x, 95)),
        "max_s": float(np.max(x)),
    }


def error_at_samples(
    t_sample: np.ndarray, value: np.ndarray, t_state: np.ndarray, truth: np.ndarray, valid: np.ndarray | None = None
) -> np.ndarray:
    """``value - truth`` at each sample stamp: the true state held at the stamp (nan where not ``valid``).

    The sensor and the estimator stamp their outputs at plant instants, so the held state is the
    state of that very instant.
    """
    error = np.asarray(value, dtype=float) - held_values(t_state, truth, t_sample)
    if valid is not None:
        error = np.where(np.asarray(valid, dtype=bool), error, np.nan)
    return error


def as_dict(obj: DataclassInstance) -> dict:
    """A dataclass result as a plain dict (for JSON)."""
    return asdict(obj)

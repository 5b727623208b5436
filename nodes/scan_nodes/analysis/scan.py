"""Scan-picture metrics: recorded scan points against the ideal scan pattern (report sections 2, 6, 7).

The ideal pattern is the scan geometry of section 2 fed with the two *ideal* sinusoids (the
demand waveforms without phase shift) at the recorded instants and the recorded range. The
distance of a recorded point from the ideal point of the same instant is the Euclidean
distance in the vertical plane (m). A *pass* is half the large mirror's period (200 ms at
2.5 Hz): pass ``k`` (numbered from 1) covers ``[(k-1) P, k P)``; odd passes run one way,
even passes back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scan_nodes.analysis.metrics import STAMP_TOLERANCE_S, ErrorStats, Sinusoid
from scan_nodes.core.geometry import DEFAULT_MIRROR_DISTANCE_M, scan_point


def ideal_points(
    t: np.ndarray,
    large_ideal: Sinusoid,
    small_ideal: Sinusoid,
    range_m: float,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` of the ideal scan pattern at instants ``t`` (m), plane at ``range_m``."""
    x, y = scan_point(large_ideal(t), small_ideal(t), range_m=float(range_m), mirror_distance_m=mirror_distance_m)
    return np.asarray(x, dtype=float), np.asarray(y, dtype=float)


def pass_numbers(t: np.ndarray, pass_duration_s: float) -> np.ndarray:
    """Pass number (from 1) of each instant: pass ``k`` covers ``[(k-1) P, k P)``."""
    if not pass_duration_s > 0.0:
        raise ValueError(f"pass_duration_s must be > 0 s, got {pass_duration_s}")
    return np.floor(np.asarray(t, dtype=float) / pass_duration_s + STAMP_TOLERANCE_S / pass_duration_s).astype(int) + 1


@dataclass(frozen=True)
class PassMetrics:
    """Distance statistics of one pass (m)."""

    number: int
    parity: str  # "odd" or "even"
    start_s: float
    end_s: float
    points: int
    complete: bool  # the record covers the whole pass
    rms_m: float
    max_m: float


@dataclass(frozen=True)
class ScanMetrics:
    """Distances of the recorded scan points from the ideal pattern (m)."""

    overall: ErrorStats
    steady: ErrorStats  # over the complete passes that start at or after the steady start
    steady_from_s: float
    passes: list[PassMetrics]
    distance_m: np.ndarray  # per point, for plots and tests


def scan_metrics(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    x_ideal: np.ndarray,
    y_ideal: np.ndarray,
    pass_duration_s: float,
    steady_start_s: float,
    record_end_s: float | None = None,
) -> ScanMetrics:
    """Overall, per-pass and steady-state RMS and largest distance from the ideal points."""
    t = np.asarray(t, dtype=float)
    distance = np.hypot(np.asarray(x, dtype=float) - x_ideal, np.asarray(y, dtype=float) - y_ideal)
    end = float(t[-1]) if record_end_s is None else record_end_s
    numbers = pass_numbers(t, pass_duration_s)
    passes: list[PassMetrics] = []
    steady_mask = np.zeros(t.shape, dtype=bool)
    steady_from = None
    for k in np.unique(numbers):
        mask = numbers == k
        start, stop = (k - 1) * pass_duration_s, k * pass_duration_s
        # Complete when the record reaches the last sample instant before k P (one gap before it).
        complete = end >= stop - _sample_gap(t) - STAMP_TOLERANCE_S
        stats = ErrorStats.of(distance[mask])
        passes.append(
            PassMetrics(int(k), "odd" if k % 2 else "even", float(start), float(stop), int(mask.sum()), bool(complete), stats.rms, stats.max_abs)
        )
        if complete and start >= steady_start_s - STAMP_TOLERANCE_S:
            steady_mask |= mask
            steady_from = start if steady_from is None else steady_from
    return ScanMetrics(
        overall=ErrorStats.of(distance),
        steady=ErrorStats.of(distance[steady_mask]),
        steady_from_s=float("nan") if steady_from is None else float(steady_from),
        passes=passes,
        distance_m=distance,
    )


def _sample_gap(t: np.ndarray) -> float:
    """The typical spacing of the samples (0 for fewer than two)."""
    return float(np.median(np.diff(t))) if t.size >= 2 else 0.0

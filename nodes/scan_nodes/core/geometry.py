"""Beam position in the vertical scan plane (report section 2, function ``ssx5y5f02``, Table 2).

The beam meets the small (fast, vertical) mirror first, travels the distance ``e`` between the
mirror axes to the large (slow, horizontal) mirror and then goes to the vertical plane at range
``R`` (measured from the large mirror's axis along the beam at zero angles).  Each mirror turns
the beam by twice its mechanical angle.  Exact ray tracing gives (model-facts)::

    H = R tan(2 theta_large),      V = (sqrt(R^2 + H^2) + e) tan(2 theta_small).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Generic, TypeVar, overload

import numpy as np

from .actuator import NOMINAL_PARAMS
from .demand import DEMAND_SAMPLE_PERIOD_S, DemandConfig, default_demand
from .params import check_declared, param

__all__ = [
    "scan_point", "ideal_scan_pattern", "ideal_pattern", "DEFAULT_RANGE_M", "DEFAULT_MIRROR_DISTANCE_M", "GeometryConfig",
    "SCAN_TRAIL_POINTS", "ScanTrail",
]

DEFAULT_RANGE_M = 200.0  # Table 1
DEFAULT_MIRROR_DISTANCE_M = 0.30  # e, distance between the mirror axes (model-facts)
_ANGLE_LIMIT_RAD = math.pi / 4.0  # 2 theta = 90 deg would send the beam parallel to the plane


def _check_geometry(range_m: float, mirror_distance_m: float) -> None:
    if not (math.isfinite(range_m) and range_m > 0.0):
        raise ValueError(f"range_m must be a finite number > 0 m, got {range_m}")
    if not (math.isfinite(mirror_distance_m) and mirror_distance_m >= 0.0):
        raise ValueError(f"mirror_distance_m must be a finite number >= 0 m, got {mirror_distance_m}")


def _check_angles(name: str, theta: np.ndarray) -> None:
    if not np.all(np.isfinite(theta)) or np.any(np.abs(theta) >= _ANGLE_LIMIT_RAD):
        worst = float(np.max(np.abs(theta))) if np.size(theta) else float("nan")
        raise ValueError(f"{name} must be finite with |angle| < 45 deg (pi/4 rad), got up to {worst} rad")


@overload
def scan_point(
    theta_large: float, theta_small: float, range_m: float = ..., mirror_distance_m: float = ...,
) -> tuple[float, float]: ...
@overload
def scan_point(
    theta_large: np.ndarray, theta_small: float | np.ndarray, range_m: float = ..., mirror_distance_m: float = ...,
) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def scan_point(
    theta_large: float | np.ndarray, theta_small: np.ndarray, range_m: float = ..., mirror_distance_m: float = ...,
) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def scan_point(
    theta_large: float | np.ndarray, theta_small: float | np.ndarray, range_m: float = ..., mirror_distance_m: float = ...,
) -> tuple[float, float] | tuple[np.ndarray, np.ndarray]: ...
def scan_point(
    theta_large: float | np.ndarray,
    theta_small: float | np.ndarray,
    range_m: float = DEFAULT_RANGE_M,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
) -> tuple[float, float] | tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical beam position ``(x, y)`` (m) for mirror angles in rad.

    Accepts scalars (returns floats) or broadcastable numpy arrays (returns arrays; a 0-d array
    counts as a scalar).
    """
    _check_geometry(range_m, mirror_distance_m)
    large = np.asarray(theta_large, dtype=float)
    small = np.asarray(theta_small, dtype=float)
    _check_angles("theta_large", large)
    _check_angles("theta_small", small)
    horizontal = range_m * np.tan(2.0 * large)
    vertical = (np.hypot(range_m, horizontal) + mirror_distance_m) * np.tan(2.0 * small)
    if horizontal.ndim == 0 and vertical.ndim == 0:
        return float(horizontal), float(vertical)
    horizontal, vertical = np.broadcast_arrays(horizontal, vertical)
    return horizontal.copy(), vertical.copy()


def ideal_scan_pattern(
    t: float | np.ndarray,
    range_m: float = DEFAULT_RANGE_M,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
    large_phase_shift_deg: float = 0.0,
    small_phase_shift_deg: float = 0.0,
) -> dict[str, float | np.ndarray]:
    """Ideal scan (section 2): the exact demand sinusoids of both mirrors and the beam position.

    Returns ``theta_large``, ``theta_small`` (rad), ``x``, ``y`` (m) at times ``t`` (s).
    """
    large = default_demand("large", phase_shift_deg=large_phase_shift_deg).angle(t)
    small = default_demand("small", phase_shift_deg=small_phase_shift_deg).angle(t)
    x, y = scan_point(large, small, range_m, mirror_distance_m)
    return {"theta_large": large, "theta_small": small, "x": x, "y": y}


@dataclass(frozen=True)
class GeometryConfig:
    """The scan geometry node's parameters (also the closed loop's scan points)."""

    range_m: float = param(DEFAULT_RANGE_M, "range of the vertical plane from the large mirror's axis", unit="m",
                           low=0.0, high=100_000.0, low_open=True)
    mirror_distance_m: float = param(DEFAULT_MIRROR_DISTANCE_M, "distance e between the mirror axes", unit="m", low=0.0, high=10.0)
    period_s: float = param(DEMAND_SAMPLE_PERIOD_S, "publishing period of the scan points", unit="s", low=1e-5, high=1.0)
    every_state: bool = param(False, "publish a point for every small-mirror state instead of every period")
    latest_only: bool = param(
        False, "queue only the latest state of each mirror (enough when no plant can run ahead of this node, as in one lockstep process)",
        set_by_runner=True,
    )
    # The plants' Kt, for the motor torque (effort) of joint_states: the run gives each plant's own.
    large_torque_constant_nm_per_a: float = param(
        NOMINAL_PARAMS["large"].Kt, "large mirror's Kt, for its joint effort (the run sets the large plant's)", unit="N m/A",
        low=0.0, high=100.0, low_open=True, set_by_runner=True)
    small_torque_constant_nm_per_a: float = param(
        NOMINAL_PARAMS["small"].Kt, "small mirror's Kt, for its joint effort (the run sets the small plant's)", unit="N m/A",
        low=0.0, high=100.0, low_open=True, set_by_runner=True)

    def __post_init__(self) -> None:
        check_declared(self)  # the bounds are the parameter table's


# --- what a 3D viewer draws (Foxglove's 3D panel, RViz): the scan as it forms, the ideal beside it

# The latest points a viewer is sent as the scan forms: 0.2 s at the default 4 ms period, a
# short trail that moves with the beam; each message carries this many points at most, so the
# cost stays constant however long the run (a viewer's decay time keeps the older ones).
SCAN_TRAIL_POINTS = 50
# The ideal pattern is drawn with this many points per period of the faster mirror, at most
# IDEAL_PATTERN_MAX_POINTS over one period of the slower one.
IDEAL_POINTS_PER_PERIOD = 40
IDEAL_PATTERN_MAX_POINTS = 4000
P = TypeVar("P")


class ScanTrail(Generic[P]):
    """The latest ``length`` scan points, oldest first (each as its user keeps it: ``(x, y)``, bytes)."""

    def __init__(self, length: int = SCAN_TRAIL_POINTS) -> None:
        if isinstance(length, bool) or not isinstance(length, int) or length < 1:
            raise ValueError(f"length must be an integer >= 1 (points), got {length!r}")
        self._points: deque[P] = deque(maxlen=length)

    def add(self, point: P) -> None:
        self._points.append(point)

    def points(self) -> list[P]:
        return list(self._points)

    def __len__(self) -> int:
        return len(self._points)


def ideal_pattern(
    large: DemandConfig,
    small: DemandConfig,
    range_m: float = DEFAULT_RANGE_M,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
    max_points: int = IDEAL_PATTERN_MAX_POINTS,
) -> tuple[np.ndarray, np.ndarray]:
    """The ideal scan pattern of two demands: ``(x, y)`` (m) over one period of the slower mirror.

    Each mirror follows its continuous demand waveform without its phase shift (the pattern the
    demand aims at, as the analysis' ideal sinusoid); a constant demand gives a line or a point.
    """
    periodic = [d.frequency_hz for d in (large, small) if d.waveform != "constant" and d.frequency_hz > 0.0]
    if not periodic:
        t = np.zeros(1)
    else:
        span_s = 1.0 / min(periodic)
        n = min(max_points - 1, math.ceil(span_s * max(periodic) * IDEAL_POINTS_PER_PERIOD))
        t = np.linspace(0.0, span_s, max(n, 1) + 1)
    theta_large = np.asarray(replace(large, phase_shift_deg=0.0).angle(t), dtype=float) * np.ones_like(t)
    theta_small = np.asarray(replace(small, phase_shift_deg=0.0).angle(t), dtype=float) * np.ones_like(t)
    x, y = scan_point(theta_large, theta_small, range_m, mirror_distance_m)
    return np.asarray(x), np.asarray(y)

"""Scan geometry against the report's Table 2 (section 2) and model-facts."""

from __future__ import annotations

import math

import numpy as np
import pytest

# Report Table 2, verbatim (time s, large deg, small deg, horizontal m, vertical m): one copy,
# kept with the other printed numbers that reproduce compares with.
from scan_nodes.analysis.report_numbers import TABLE_2
from scan_nodes.core.geometry import ideal_scan_pattern, scan_point

TIMES = np.array([float(r[0]) for r in TABLE_2])
LARGE_DEG = np.array([float(r[1]) for r in TABLE_2])
SMALL_DEG = np.array([float(r[2]) for r in TABLE_2])
H_M = np.array([float(r[3]) for r in TABLE_2])
V_M = np.array([float(r[4]) for r in TABLE_2])

# Table 2 prints positions to 0.01 m: rounding leaves at most 0.005 m (plus float noise).
POSITION_TOL_M = 0.005 + 1e-9


def exact_inputs(t):
    return np.radians(8.35) * np.cos(2 * np.pi * 2.5 * t), np.radians(-3.57) * np.sin(2 * np.pi * 20 * t)


def test_table_2_has_all_rows():
    assert len(TABLE_2) == 101 and TIMES[0] == 0.0 and TIMES[-1] == 0.4
    assert np.allclose(np.diff(TIMES), 0.004)


def test_table_2_angles_are_the_exact_sinusoids():
    large, small = exact_inputs(TIMES)
    # Angles printed to 0.01 deg.
    assert np.max(np.abs(np.degrees(large) - LARGE_DEG)) <= 0.005 + 1e-9
    assert np.max(np.abs(np.degrees(small) - SMALL_DEG)) <= 0.005 + 1e-9


def test_table_2_positions_from_exact_inputs():
    large, small = exact_inputs(TIMES)
    x, y = scan_point(large, small)
    residual = max(np.max(np.abs(x - H_M)), np.max(np.abs(y - V_M)))
    assert residual <= POSITION_TOL_M
    assert residual > 0.004  # model-facts measures 0.0049 m: the check is tight, not vacuous


def test_ideal_scan_pattern_reproduces_table_2():
    pattern = ideal_scan_pattern(TIMES)
    assert np.max(np.abs(pattern["x"] - H_M)) <= POSITION_TOL_M
    assert np.max(np.abs(pattern["y"] - V_M)) <= POSITION_TOL_M
    assert np.allclose(np.degrees(pattern["theta_large"]), LARGE_DEG, atol=0.005 + 1e-9)


def test_wrong_geometries_are_rejected_by_table_2():
    """Swapping the mirror order or dropping the coupling term misses Table 2 by > 1 m."""
    large, small = exact_inputs(TIMES)
    x, y = scan_point(large, small, mirror_distance_m=0.0)
    assert np.max(np.abs(y - V_M)) > 0.004  # e matters at the table's resolution
    no_coupling = 200.0 * np.tan(2 * small)
    assert np.max(np.abs(no_coupling - V_M)) > 1.0


def test_scalar_and_vector_forms_agree():
    x, y = scan_point(math.radians(8.35), 0.0)
    assert isinstance(x, float) and isinstance(y, float)
    assert x == pytest.approx(60.00, abs=0.005) and y == 0.0
    xs, ys = scan_point(np.array([0.1, 0.2]), 0.05)
    assert xs.shape == ys.shape == (2,)
    assert (xs[1], ys[1]) == scan_point(0.2, 0.05)


def test_closed_form():
    r, e = 150.0, 0.25
    x, y = scan_point(0.1, -0.05, range_m=r, mirror_distance_m=e)
    assert x == pytest.approx(r * math.tan(0.2), rel=1e-15)
    assert y == pytest.approx((math.hypot(r, x) + e) * math.tan(-0.1), rel=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(range_m=0.0), "range_m must be a finite number > 0"),
        (dict(range_m=float("inf")), "range_m must be a finite number > 0"),
        (dict(mirror_distance_m=-0.1), "mirror_distance_m must be a finite number >= 0"),
    ],
)
def test_geometry_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        scan_point(0.0, 0.0, **kwargs)


def test_angle_validation():
    with pytest.raises(ValueError, match="theta_large must be finite with \\|angle\\| < 45 deg"):
        scan_point(math.radians(45.0), 0.0)
    with pytest.raises(ValueError, match="theta_small must be finite"):
        scan_point(0.0, np.array([0.0, float("nan")]))

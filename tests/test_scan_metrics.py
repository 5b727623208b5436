"""Scan-picture metrics against patterns whose distances are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.analysis.metrics import reference_sinusoid
from scan_nodes.analysis.report import scan_summary
from scan_nodes.analysis.runs import DemandDescription, MirrorRun, Run, ScanRun
from scan_nodes.analysis.scan import ideal_points, pass_numbers, scan_metrics

LARGE = DemandDescription("cosine", math.radians(8.35), 2.5, 0.0, 0.004)
SMALL = DemandDescription("sine", math.radians(-3.57), 20.0, 0.0, 0.004)
T = np.arange(0, 501) * 0.004  # 0 .. 2 s, the scan's 4 ms grid


def test_ideal_points_match_table_2_rows() -> None:
    x, y = ideal_points(np.array([0.0, 0.004, 0.012, 0.1, 0.188]), LARGE.ideal(), SMALL.ideal(), 200.0)
    # Report Table 2, printed to 0.01 m: half a unit of the last digit.
    np.testing.assert_allclose(x, [60.00, 59.88, 58.88, 0.00, -58.88], atol=0.005)
    np.testing.assert_allclose(y, [0.00, -12.57, -26.10, 0.00, 26.10], atol=0.005)


def test_pass_numbers_half_open() -> None:
    np.testing.assert_array_equal(pass_numbers(np.array([0.0, 0.196, 0.2, 0.396, 0.4, 2.0]), 0.2), [1, 1, 2, 2, 3, 11])


def test_constant_offset_gives_known_distance() -> None:
    x_id, y_id = ideal_points(T, LARGE.ideal(), SMALL.ideal(), 200.0)
    sm = scan_metrics(T, x_id + 3.0, y_id - 4.0, x_id, y_id, 0.2, 0.4)
    assert sm.overall.rms == pytest.approx(5.0) and sm.overall.max_abs == pytest.approx(5.0)
    assert sm.steady.rms == pytest.approx(5.0)
    assert len(sm.passes) == 11 and not sm.passes[-1].complete  # the t = 2.0 s point opens pass 11
    assert all(p.complete for p in sm.passes[:-1])


def test_per_pass_offsets_and_steady_state() -> None:
    x_id, y_id = ideal_points(T, LARGE.ideal(), SMALL.ideal(), 200.0)
    k = pass_numbers(T, 0.2)
    offset = np.where(k <= 2, 10.0 * k, 1.0)  # passes 1, 2 off by 10 and 20 m, then 1 m
    sm = scan_metrics(T, x_id, y_id + offset, x_id, y_id, 0.2, 0.4)
    assert [p.rms_m for p in sm.passes[:4]] == pytest.approx([10.0, 20.0, 1.0, 1.0])
    assert [p.parity for p in sm.passes[:3]] == ["odd", "even", "odd"]
    assert sm.steady_from_s == pytest.approx(0.4)
    assert sm.steady.max_abs == pytest.approx(1.0) and sm.overall.max_abs == pytest.approx(20.0)
    n1, n2, n_all = np.sum(k == 1), np.sum(k == 2), T.size
    assert sm.overall.rms == pytest.approx(math.sqrt((n1 * 100 + n2 * 400 + (n_all - n1 - n2)) / n_all))


def _mirror(name: str, demand: DemandDescription) -> MirrorRun:
    z = np.zeros(T.size)
    ideal = demand.ideal()
    return MirrorRun(name=name, demand=demand, t_demand=T, demand_angle=ideal(T), t_state=T, angle=ideal(T),
                     velocity=z, current=z, voltage=z, friction_torque=z, stuck=z.astype(bool),
                     t_command=T, command_voltage=z, saturated=z.astype(bool))


def _beam(theta_large: np.ndarray, theta_small: np.ndarray, range_m: float = 200.0,
          mirror_distance_m: float = 0.30) -> tuple[np.ndarray, np.ndarray]:
    """The section-2 geometry written out here (model-facts), not the package's scan_point:
    H = R tan(2 theta_large), V = (sqrt(R^2 + H^2) + e) tan(2 theta_small)."""
    h = range_m * np.tan(2.0 * theta_large)
    return h, (np.sqrt(range_m**2 + h**2) + mirror_distance_m) * np.tan(2.0 * theta_small)


def _angles(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ideal demand angles written out: 8.35 deg cos(2 pi 2.5 t), -3.57 deg sin(2 pi 20 t)."""
    return (math.radians(8.35) * np.cos(2 * np.pi * 2.5 * t),
            math.radians(-3.57) * np.sin(2 * np.pi * 20.0 * t))


def test_scan_summary_of_delayed_pattern() -> None:
    """Scan points of the pattern 1 ms late: every distance is computed here independently, from
    the geometry and demand written out in this test, and the summary must agree exactly."""
    delay = 1e-3
    la, sa = _angles(T - delay)
    x, y = _beam(la, sa)
    run = Run(mirrors={"large": _mirror("large", LARGE), "small": _mirror("small", SMALL)},
              scan=ScanRun(T, x, y, np.full(T.size, 200.0), la, sa), source="synthetic", duration_s=2.0)
    s = scan_summary(run)
    x_id, y_id = _beam(*_angles(T))
    d = np.hypot(x - x_id, y - y_id)
    # Same formula, different evaluation order: agreement to rounding (1e-12 relative).
    assert s["overall"]["max_m"] == pytest.approx(np.max(d), rel=1e-12)
    assert s["overall"]["rms_m"] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)
    k = np.floor(T / 0.2 + 1e-9).astype(int) + 1  # passes of 0.2 s, half-open
    for p in s["passes"][:10]:
        mine = d[k == p["number"]]
        assert p["points"] == mine.size == 50
        assert p["rms_m"] == pytest.approx(np.sqrt(np.mean(mine**2)), rel=1e-12)
        assert p["max_m"] == pytest.approx(np.max(mine), rel=1e-12)
    steady = d[(T >= 0.4 - 1e-9) & (k <= 10)]  # complete passes from the steady start 0.4 s
    assert s["steady"]["rms_m"] == pytest.approx(np.sqrt(np.mean(steady**2)), rel=1e-12)
    # The recorded points are the geometry of their own angles: the package's geometry
    # agrees with the one written here to rounding (200 m * 1e-15).
    assert s["geometry_check_m"] == pytest.approx(0.0, abs=1e-9)
    assert s["pass_duration_s"] == pytest.approx(0.2) and len(s["passes"]) == 11
    # Hand bounds on the largest distance (speed x 1 ms): at least the vertical speed at a zero
    # crossing of the small mirror, 2 R A_s w_s = 2 * 200 * 0.0623 * 125.7 = 3132 m/s; at most
    # the peak vertical plus horizontal speeds with their sec^2 factors, about 4450 m/s.
    assert 3.1 < s["overall"]["max_m"] < 4.5


def test_geometry_check_catches_points_off_their_angles() -> None:
    """The geometry check above can fail: points 1 cm off their angles' geometry show as 1 cm."""
    la, sa = _angles(T)
    x, y = _beam(la, sa)
    run = Run(mirrors={"large": _mirror("large", LARGE), "small": _mirror("small", SMALL)},
              scan=ScanRun(T, x + 0.01, y, np.full(T.size, 200.0), la, sa), source="synthetic", duration_s=2.0)
    assert scan_summary(run)["geometry_check_m"] == pytest.approx(0.01, rel=1e-9)


def test_reference_of_small_mirror_is_minus_sine() -> None:
    ref = reference_sinusoid("sine", math.radians(-3.57), 20.0)
    assert ref(0.0125) == pytest.approx(math.radians(-3.57))  # quarter period: -A

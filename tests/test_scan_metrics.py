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


def test_scan_summary_of_delayed_pattern() -> None:
    """Scan points of the pattern 1 ms late: the distance is the pattern's speed times 1 ms (to first order)."""
    delay = 1e-3
    la, sa = LARGE.ideal()(T - delay), SMALL.ideal()(T - delay)
    from scan_nodes.core.geometry import scan_point

    x, y = scan_point(la, sa, 200.0)
    run = Run(mirrors={"large": _mirror("large", LARGE), "small": _mirror("small", SMALL)},
              scan=ScanRun(T, x, y, np.full(T.size, 200.0), la, sa), source="synthetic", duration_s=2.0)
    s = scan_summary(run)
    x_id, y_id = ideal_points(T, LARGE.ideal(), SMALL.ideal(), 200.0)
    x_d, y_d = ideal_points(T + 1e-7, LARGE.ideal(), SMALL.ideal(), 200.0)
    speed = np.hypot(x_d - x_id, y_d - y_id) / 1e-7
    assert s["overall"]["max_m"] == pytest.approx(np.max(speed) * delay, rel=0.02)
    assert s["geometry_check_m"] == pytest.approx(0.0, abs=1e-9)
    assert s["pass_duration_s"] == pytest.approx(0.2) and len(s["passes"]) == 11


def test_reference_of_small_mirror_is_minus_sine() -> None:
    ref = reference_sinusoid("sine", math.radians(-3.57), 20.0)
    assert ref(0.0125) == pytest.approx(math.radians(-3.57))  # quarter period: -A

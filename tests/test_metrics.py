"""Tracking metrics on synthetic series whose answers are known in closed form.

Tolerances: the fits are linear least squares on exact samples, so they recover the true
values to rounding (1e-9 relative, a few hundred ulps of accumulation); quantities that depend
on where samples fall (peaks, first sample after a threshold) are allowed one sample step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.analysis import metrics as mt
from scan_nodes.analysis.report import DEFINITIONS, definitions_markdown, mirror_metrics
from scan_nodes.analysis.runs import DemandDescription, MirrorRun
from scan_nodes.core.demand import DemandConfig

F_SMALL = 20.0
A_SMALL = math.radians(-3.57)


def test_wrap_angle_range() -> None:
    assert mt.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert mt.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert mt.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert mt.wrap_angle(0.1 + 4 * math.pi) == pytest.approx(0.1)


@pytest.mark.parametrize("waveform,amplitude_deg,shift_deg", [("sine", -3.57, 0.0), ("cosine", 8.35, 9.58), ("sine", 2.0, 49.11), ("cosine", -1.0, -30.0)])
def test_reference_sinusoid_equals_demand_waveform(waveform: str, amplitude_deg: float, shift_deg: float) -> None:
    demand = DemandConfig(waveform, amplitude_deg, 2.5, shift_deg)
    ref = mt.reference_sinusoid(waveform, math.radians(amplitude_deg), 2.5, math.radians(shift_deg))
    t = np.linspace(0.0, 1.0, 1001)
    assert ref.amplitude >= 0.0
    np.testing.assert_allclose(ref(t), demand.angle(t), atol=1e-15)


def test_reference_sinusoid_rejects_square() -> None:
    with pytest.raises(ValueError, match="waveform"):
        mt.reference_sinusoid("square", 1.0, 1.0)


def test_fit_sinusoid_recovers_known_sine() -> None:
    t = np.arange(0.0, 0.137, 1e-4)  # not a whole number of periods on purpose
    y = 0.01 + 0.05 * np.cos(2 * np.pi * F_SMALL * t + 0.7)
    fit = mt.fit_sinusoid(t, y, F_SMALL)
    assert fit.amplitude == pytest.approx(0.05, rel=1e-9)
    assert fit.phase_rad == pytest.approx(0.7, rel=1e-9)
    assert fit.offset == pytest.approx(0.01, rel=1e-9)


def test_sinusoid_tracking_known_delay_and_gain() -> None:
    ideal = mt.reference_sinusoid("sine", A_SMALL, F_SMALL)
    delay, gain = 0.0021, math.radians(0.05)
    t = np.arange(0.0, 0.5 + 1e-12, 1e-4)
    out = mt.Sinusoid(ideal.amplitude + gain, F_SMALL, ideal.phase_rad)(t - delay)
    window = mt.steady_window(t, 1 / F_SMALL, 0.2)
    tr = mt.sinusoid_tracking(t, out, ideal, window)
    assert math.degrees(tr.phase_lag_rad) == pytest.approx(360 * F_SMALL * delay, rel=1e-9)
    assert tr.delay_s == pytest.approx(delay, rel=1e-9)
    assert tr.amplitude_error_rad == pytest.approx(gain, rel=1e-9)
    # The peaks fall between samples: within the cosine's drop over half a sample step.
    assert tr.peak_excess_rad == pytest.approx(gain, abs=ideal.amplitude * (1 - math.cos(math.pi * F_SMALL * 1e-4)) + 1e-12)
    lag_removed = mt.lag_removed_error(t, out, ideal, tr.delay_s)[window]
    np.testing.assert_allclose(np.max(np.abs(lag_removed)), gain, rtol=1e-6)
    # The window holds both end points of its whole periods: one extra sample in ~3000 biases the RMS.
    assert mt.ErrorStats.of(lag_removed).rms == pytest.approx(gain / math.sqrt(2), rel=1e-3)


def test_held_values_zero_order_hold() -> None:
    st, sv = np.array([0.0, 0.004, 0.008]), np.array([1.0, 2.0, 3.0])
    t = np.array([-0.001, 0.0, 0.0039, 0.004, 0.00799999999999, 0.5])
    np.testing.assert_array_equal(mt.held_values(st, sv, t)[1:], [1.0, 1.0, 2.0, 3.0, 3.0])
    assert math.isnan(mt.held_values(st, sv, t)[0])


def test_steady_window_whole_periods() -> None:
    t = np.arange(0, 10001) * 1e-4  # 0 .. 1 s
    w = mt.steady_window(t, 0.4, 0.4)  # 0.4 .. 0.8: one whole 0.4 s period fits
    assert t[w][0] == pytest.approx(0.4) and t[w][-1] == pytest.approx(0.8)
    w = mt.steady_window(t, 0.05, 0.4)  # 12 whole periods of 50 ms in 0.4 .. 1.0
    assert t[w][-1] == pytest.approx(1.0)
    short = np.arange(0, 3001) * 1e-4  # 0.3 s record: moves to half of it
    w = mt.steady_window(short, 0.05, 0.4)
    assert short[w][0] == pytest.approx(0.15) and short[w][-1] == pytest.approx(0.3)


def test_time_to_steady_exponential() -> None:
    tau, e0, band = 0.05, math.radians(2.0), math.radians(0.01)
    t = np.arange(0.0, 1.0, 1e-4)
    residual = e0 * np.exp(-t / tau)
    expected = tau * math.log(e0 / band)
    assert mt.time_to_steady(t, residual, band) == pytest.approx(expected, abs=1e-4)
    assert mt.time_to_steady(t, np.zeros_like(t), band) == 0.0
    growing = np.linspace(0, 1, t.size)
    assert mt.time_to_steady(t, growing, 0.5) is None


def test_steady_band_floor_and_factor() -> None:
    assert mt.steady_band(0.0) == mt.BAND_FLOOR_RAD
    assert mt.steady_band(0.01) == pytest.approx(0.015)


def test_stick_phases_known_intervals() -> None:
    t = np.arange(0, 1001) * 1e-3  # 1 ms samples
    stuck = np.zeros(t.size, dtype=bool)
    stuck[0:5] = True  # 0 .. 5 ms
    stuck[100:130] = True  # 100 .. 130 ms
    stuck[990:] = True  # 990 ms .. end, still stuck
    phases = mt.stick_phases(t, stuck)
    assert [v for p in phases for v in (p.start_s, p.end_s)] == pytest.approx([0.0, 0.005, 0.1, 0.13, 0.99, 1.0])
    assert [p.open_ended for p in phases] == [False, False, True]
    assert sum(p.duration_s for p in phases) == pytest.approx(0.045)
    assert mt.stick_phases(t, np.zeros(t.size, dtype=bool)) == []


def test_share_and_solve_stats() -> None:
    assert mt.share_true(np.array([True, False, True, True])) == 0.75
    s = mt.solve_time_stats(np.array([1e-5, 2e-5, 3e-5, 4e-5]))
    assert s["count"] == 4 and s["mean_s"] == pytest.approx(2.5e-5) and s["max_s"] == 4e-5
    assert mt.solve_time_stats(np.zeros(0))["count"] == 0


def _synthetic_mirror(delay: float, gain: float, stuck_until: float = 0.0) -> MirrorRun:
    """Small mirror whose angle is the ideal sine delayed by ``delay`` with amplitude + ``gain``."""
    demand = DemandDescription("sine", A_SMALL, F_SMALL, 0.0, 0.004)
    ideal = demand.ideal()
    t = np.arange(0, 6001) * 1e-4  # 0 .. 0.6 s
    t_d = np.arange(0, 151) * 0.004
    angle = mt.Sinusoid(ideal.amplitude + gain, F_SMALL, ideal.phase_rad)(t - delay)
    n_cmd = t.size
    return MirrorRun(
        name="small", demand=demand, t_demand=t_d, demand_angle=ideal(t_d), t_state=t, angle=angle,
        velocity=np.zeros(t.size), current=np.zeros(t.size), voltage=np.zeros(t.size),
        friction_torque=np.zeros(t.size), stuck=t < stuck_until - 1e-12, t_command=t,
        command_voltage=np.zeros(n_cmd), saturated=(np.arange(n_cmd) % 4) != 0,
        t_status=t, solve_time=np.full(n_cmd, 2e-5), fallback=np.zeros(n_cmd, dtype=bool),
        failed=np.zeros(n_cmd, dtype=bool),
    )


def test_mirror_metrics_known_delay_gain_and_stick() -> None:
    delay, gain = 0.0065, math.radians(0.02)
    r = mirror_metrics(_synthetic_mirror(delay, gain, stuck_until=0.0123), steady_start_s=0.4)
    assert r["phase_lag_deg"] == pytest.approx(360 * F_SMALL * delay, rel=1e-9)
    assert r["phase_lag_vs_demand_deg"] == pytest.approx(360 * F_SMALL * delay, rel=1e-9)
    assert r["amplitude_error_deg"] == pytest.approx(0.02, rel=1e-9)
    assert r["lag_removed_error"]["max_deg"] == pytest.approx(0.02, rel=1e-6)
    assert r["fit_residual"]["max_deg"] == pytest.approx(0.0, abs=1e-9)
    # Against the ideal: |(A+g) cos(x - wd) - A cos x| peaks near 2 A sin(wd/2) for small g.
    assert r["error_vs_ideal"]["max_deg"] == pytest.approx(2 * 3.57 * math.sin(math.pi * F_SMALL * delay), rel=0.01)
    assert r["time_to_steady_s"] == 0.0  # a pure sinusoid is steady from the start
    assert r["saturated_share"]["run"] == pytest.approx(0.75, abs=1e-3)
    assert r["sticking"]["count"] == 1 and r["sticking"]["total_s"] == pytest.approx(0.0123)
    assert r["sticking"]["steady_count"] == 0
    assert r["controller"]["fallbacks"] == 0 and r["controller"]["solve_time"]["mean_s"] == pytest.approx(2e-5)


def test_mirror_metrics_phase_shift_is_separated() -> None:
    """A demand shifted by 10 deg, output equal to the ideal: lag 0 vs ideal, 10 deg vs demand."""
    run = _synthetic_mirror(0.0, 0.0)
    run.demand = DemandDescription("sine", A_SMALL, F_SMALL, math.radians(10.0), 0.004)
    r = mirror_metrics(run)
    assert r["phase_lag_deg"] == pytest.approx(0.0, abs=1e-9)
    assert r["phase_lag_vs_demand_deg"] == pytest.approx(10.0, rel=1e-9)


def test_definitions_cover_reported_metrics() -> None:
    r = mirror_metrics(_synthetic_mirror(0.001, 0.0))
    for key in ("phase_lag_deg", "amplitude_error_deg", "error_vs_demand", "lag_removed_error", "time_to_steady_s",
                "saturated_share", "sticking", "controller"):
        assert key in r and key in DEFINITIONS
    md = definitions_markdown()
    assert md.count("\n") == len(DEFINITIONS) + 1 and "| `phase_lag_deg` |" in md

"""The 7.2 lead readings: each delay measure against a closed form, the automatic reading against
the automatic lead, and the fixed-point iteration on known functions."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from scan_nodes.analysis.lead_readings import (
    DelayMeasurement,
    LeadReading,
    LeadStudy,
    all_readings,
    fixed_point,
    phase_delay,
)
from scan_nodes.analysis.report_numbers import CONTROL_0_1MS_S, DEMAND_HOLD_S
from scan_nodes.core.closedloop import MirrorScenario
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand
from scan_nodes.core.phaselead import auto_phase_shift_deg, steady_lag_deg

DT = CONTROL_0_1MS_S
HOLD = DEMAND_HOLD_S


def _synthetic(mirror: str, delay_s: float, lead_deg: float = 0.0, duration_s: float = 2.0) -> SimpleNamespace:
    """A record whose output is the demand sinusoid delayed by exactly ``delay_s`` (what phase_delay reads)."""
    demand = default_demand(mirror, phase_shift_deg=lead_deg, sample_period_s=HOLD)
    t = np.arange(round(duration_s / DT) + 1) * DT
    t_demand = np.arange(round(duration_s / HOLD) + 1) * HOLD
    return SimpleNamespace(demand_config=demand, phase_shift_deg=lead_deg, t=t, angle=demand.angle(t - delay_s),
                           t_demand=t_demand, demand_samples=demand.angle(t_demand))


def _chord_bound_deg(frequency_hz: float, period_s: float) -> float:
    """Largest error of a linearly interpolated zero crossing of a sinusoid, samples ``period_s`` apart.

    Samples at phases -a and b around the zero (a + b = d): the chord crosses at a b (b - a) / 6 + O(d^5),
    largest d^3 / (36 sqrt 3) at b - a = d / sqrt 3.
    """
    d = 2 * math.pi * frequency_hz * period_s
    return math.degrees(d ** 3 / (36 * math.sqrt(3))) * 1.01


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("period", [1e-4, 4e-3])
def test_demand_readings_measure_a_known_delay(mirror: str, period: float) -> None:
    f = default_demand(mirror).frequency_hz
    delay_s = 1.234e-3
    trace = _synthetic(mirror, delay_s, lead_deg=7.0)
    expected = 360.0 * f * delay_s
    fit = phase_delay(trace, LeadReading("demand", "fit", period, True))
    assert fit.delay_deg == pytest.approx(expected, abs=1e-9)  # least squares of an exact sinusoid
    crossings = phase_delay(trace, LeadReading("demand", "zero crossings", period, True))
    assert abs(crossings.delay_deg - expected) <= _chord_bound_deg(f, period)
    assert crossings.count == round(2 * f * 1.6)  # two crossings a period over the 1.6 s steady window


def test_held_fit_sees_the_zero_order_hold_lag() -> None:
    """The 4 ms staircase sampled every 0.1 ms lags its sinusoid by w (Ts - dt) / 2 exactly (its fundamental)."""
    trace = _synthetic("small", 0.0)
    m = phase_delay(trace, LeadReading("held", "fit", 1e-4, True))
    lag = math.degrees(2 * math.pi * 20.0 * (HOLD - DT) / 2)
    # The steady window holds one sample beyond whole periods: O(1/N) of the fit, N = 16001.
    assert m.delay_deg == pytest.approx(-lag, abs=0.01)
    # Sampled at the 4 ms instants the staircase is the demand's samples: no lag is left.
    assert phase_delay(trace, LeadReading("held", "fit", 4e-3, True)).delay_deg == pytest.approx(0.0, abs=1e-9)


def test_held_crossings_are_the_sign_changes_of_the_samples() -> None:
    """Against the held demand a crossing counts at the stamp of the first sample with the new sign."""
    # With a 1 deg lead, cos(2 pi 2.5 t + 1 deg) crosses zero 1/900 s before a 4 ms sample (0.1 s, 0.3 s, ...):
    # the held demand changes sign at that sample, so an output on the sinusoid is 1 deg early.
    trace = _synthetic("large", 0.0, lead_deg=1.0)
    for period in (1e-4, 4e-3):
        m = phase_delay(trace, LeadReading("held", "zero crossings", period, True))
        assert m.delay_deg == pytest.approx(-1.0, abs=_chord_bound_deg(2.5, period))


def test_output_period_must_divide_the_record() -> None:
    trace = _synthetic("large", 0.0)
    with pytest.raises(ValueError, match="whole multiple"):
        phase_delay(trace, LeadReading("demand", "fit", 2.5e-4 / 3, True))


def test_readings_are_checked() -> None:
    with pytest.raises(ValueError, match="reference"):
        LeadReading("ideal", "fit", 1e-4, True)
    with pytest.raises(ValueError, match="phase_by"):
        LeadReading("demand", "peaks", 1e-4, True)
    assert len(set(all_readings())) == 16 and sum(r.is_automatic for r in all_readings()) == 2


def _loop(mirror: str = "large") -> MirrorScenario:
    return MirrorScenario(default_demand(mirror, sample_period_s=HOLD), ControllerConfig(mirror, u0_v=20.0, control_period_s=1e-4),
                          friction_tc_nm=0.1, plant_period_s=1e-4)


def test_automatic_reading_is_the_automatic_lead() -> None:
    """Second implementation: the fitted delay against the demand is the shift plus phase.steady_lag_deg's lag."""
    study = LeadStudy(_loop())
    reading = LeadReading("demand", "fit", 1e-4, True)
    for shift in (0.0, 9.58):
        assert study.delay(reading, shift).delay_deg == pytest.approx(shift + steady_lag_deg(_loop(), shift).lag_deg, abs=1e-9)
    result = study.result(reading)
    assert result.lead_deg == auto_phase_shift_deg(_loop())
    assert abs(result.residual_deg) < 0.02  # the automatic lead's own tolerance is 0.01 deg


def test_study_needs_friction_in_its_loop() -> None:
    with pytest.raises(ValueError, match="friction"):
        LeadStudy(replace(_loop(), friction_tc_nm=0.0))


def test_fixed_point_converges_and_is_capped() -> None:
    linear = lambda s: DelayMeasurement(5.0 + 0.1 * s, 0.0, 1)  # noqa: E731 -- fixed point 50/9
    history = fixed_point(linear, 0.0)
    assert [s for s, _ in history] == pytest.approx([0.0, 5.0, 5.5, 5.55])  # stops at |delay - s| = 0.005 < 0.01
    assert abs(history[-1][0] - 50 / 9) < 0.01
    cycle = lambda s: DelayMeasurement(1.0 if s != 1.0 else 2.0, 0.0, 1)  # noqa: E731 -- no fixed point
    assert len(fixed_point(cycle, 0.0)) == 4

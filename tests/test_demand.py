"""Demand signals: waveforms, signs, phase shift, zero-order-hold sampling, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.core.demand import WAVEFORMS, DemandConfig, default_demand


def test_report_defaults():
    large = default_demand("large")
    small = default_demand("small")
    assert (large.waveform, large.amplitude_deg, large.frequency_hz) == ("cosine", 8.35, 2.5)
    assert (small.waveform, small.amplitude_deg, small.frequency_hz) == ("sine", -3.57, 20.0)
    assert large.sample_period_s == small.sample_period_s == 0.004
    # Table 2 rows (printed to 0.01 deg): t = 0.004 s gives 8.33 / -1.72 deg.
    assert math.degrees(large.angle(0.004)) == pytest.approx(8.33, abs=0.005)
    assert math.degrees(small.angle(0.004)) == pytest.approx(-1.72, abs=0.005)
    assert math.degrees(small.angle(0.012)) == pytest.approx(-3.56, abs=0.005)
    assert default_demand("large", phase_shift_deg=9.58).phase_shift_deg == 9.58
    with pytest.raises(ValueError, match="mirror must be one of large, small"):
        default_demand("medium")


def test_waveforms_in_radians():
    t = np.linspace(0.0, 0.3, 31)
    amp = math.radians(3.0)
    sine = DemandConfig("sine", 3.0, 5.0)
    assert np.allclose(sine.angle(t), amp * np.sin(2 * np.pi * 5 * t), rtol=0, atol=1e-15)
    cosine = DemandConfig("cosine", 3.0, 5.0)
    assert np.allclose(cosine.angle(t), amp * np.cos(2 * np.pi * 5 * t), rtol=0, atol=1e-15)
    assert DemandConfig("constant", 8.35).angle(1.7) == math.radians(8.35)
    assert np.all(DemandConfig("constant", 8.35).angle(t) == math.radians(8.35))


def test_square_convention():
    square = DemandConfig("square", 2.0, 1.0)
    amp = math.radians(2.0)
    # +A on [0, T/2), -A on [T/2, T): the zeros of the sine belong to the half-wave they open.
    assert square.angle(0.0) == amp
    assert square.angle(0.25) == amp
    assert square.angle(0.5 + 1e-12) == -amp
    assert square.angle(0.75) == -amp
    assert square.angle(1.0 + 1e-12) == amp
    t = np.linspace(0.001, 2.999, 500)
    s = np.sin(2 * np.pi * t)
    keep = np.abs(s) > 1e-9
    assert np.all(square.angle(t)[keep] == amp * np.sign(s[keep]))


def test_signed_amplitude_and_phase_shift():
    plain = DemandConfig("sine", 3.57, 20.0)
    negative = DemandConfig("sine", -3.57, 20.0)
    shifted = DemandConfig("sine", -3.57, 20.0, phase_shift_deg=49.11)
    for t in (0.0, 0.0031, 0.017):
        assert negative.angle(t) == -plain.angle(t)
        # The shift adds to the argument: -A sin(2 pi f t + dphi).
        assert shifted.angle(t) == pytest.approx(
            math.radians(-3.57) * math.sin(2 * math.pi * 20 * t + math.radians(49.11)), abs=1e-15
        )
    # A positive shift is a lead: the shifted signal reaches a value dphi/(2 pi f) earlier.
    lead_s = math.radians(49.11) / (2 * math.pi * 20)
    assert shifted.angle(0.01) == pytest.approx(negative.angle(0.01 + lead_s), abs=1e-12)


def test_zero_order_hold_sampling():
    demand = default_demand("large")
    ts = demand.sample_period_s
    assert demand.sample_index(0.0) == 0
    assert demand.sample_index(0.0039999) == 0
    # k*Ts in floating point may fall one ulp short of the instant: still sample k.
    for k in (1, 3, 7, 10, 25, 100, 249, 1000, 123457):
        t = k * 0.004
        assert demand.sample_index(t) == k
        assert demand.sample_index(math.nextafter(t, 0.0)) == k
        assert demand.sample_index(t + 0.5 * ts) == k
        assert demand.sample_index(t - 0.5 * ts) == k - 1
    # 1 ms and 0.1 ms control instants built from integer counts.
    for i in range(0, 4000):
        assert demand.sample_index(i * 1e-4) == i // 40
    assert demand.sampled(0.0059) == demand.sample(1) == demand.angle(0.004)
    assert demand.sample_time(3) == pytest.approx(0.012, abs=1e-18)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("triangle", 1.0, 1.0), "waveform must be one of sine, cosine, square, constant"),
        (("sine", float("nan"), 1.0), "amplitude_deg must be a number in \\[-30, 30\\] deg, got nan"),
        (("sine", 45.0, 1.0), "amplitude_deg must be a number in \\[-30, 30\\] deg, got 45.0"),
        (("sine", 3.0, 0.0), "frequency_hz must be > 0 Hz for a sine demand"),
        (("constant", 3.0, -1.0), "frequency_hz must be a number in \\[0, 500\\] Hz, got -1.0"),
        (("cosine", 3.0, 1.0, float("inf")), "phase_shift_deg must be a number in \\[-360, 360\\] deg"),
        (("cosine", 3.0, 1.0, 0.0, 0.0), "sample_period_s must be a number in \\[1e-05, 1\\] s, got 0.0"),
    ],
)
def test_validation(args, message):
    with pytest.raises(ValueError, match=message):
        DemandConfig(*args)


def test_sampling_validation():
    with pytest.raises(ValueError, match="t must be >= 0 s"):
        default_demand("small").sample_index(-1e-3)
    with pytest.raises(ValueError, match="sample index k must be >= 0"):
        default_demand("small").sample(-1)
    assert set(WAVEFORMS) == {"sine", "cosine", "square", "constant"}

"""The whole graph, in process, positions and tracks; its bag decodes the same with both readers.

Positioning: ``positioning-u20`` (8.35 / 3.57 deg from rest, 1 ms control, u0 = 20 V,
friction) for 0.15 s. Tracking: ``sine-1ms-u20`` (large 8.35 deg cos 2.5 Hz, small
-3.57 deg sin 20 Hz) for 0.3 s. Bands are derived from the actuator models, not fitted to
the runs (see the comments at each one).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

POSITION_TARGET_DEG = {"large": 8.35, "small": 3.57}
TS_S = 1e-3  # control period of both scenarios


def run(name: str, duration_s: float, bag: Path) -> None:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    summary = run_in_process(scenario(name).spec.with_overrides({}, duration_s), str(bag))
    assert not summary.interrupted


@pytest.fixture(scope="module")
def positioning_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("tracking") / "positioning"
    run("positioning-u20", 0.15, bag)
    return bag


@pytest.fixture(scope="module")
def sine_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("tracking") / "sine"
    run("sine-1ms-u20", 0.3, bag)
    return bag


def chattering_band_deg(mirror: str) -> float:
    """How far the mirror can swing about the target in the sliding mode.

    At the target the controller outputs +/- u0 for whole periods (the report's "sliding
    mode"): the angle oscillates with a sign change at least every second period. The swing
    is then bounded by the angle two full periods of +u0 move the mirror from rest, through
    the frictionless c = 0 model (friction only shortens it).
    """
    from scan_nodes.core.actuator import linear_model

    phi, gamma = linear_model(mirror, "c0", 3).zoh(TS_S)
    x = np.zeros(3)
    for _ in range(2):
        x = phi @ x + np.ravel(gamma) * 20.0
    return math.degrees(x[0])


@pytest.mark.parametrize("mirror", ["large", "small"])
def test_positioning_reaches_the_target_within_the_chattering_band(positioning_bag: Path, mirror: str) -> None:
    from scan_nodes.bag import load_bag

    state = load_bag(positioning_bag, [f"/{mirror}/state"])[f"/{mirror}/state"]
    assert state["stamp_ns"][-1] == 150_000_000
    angle_deg = np.degrees(state["angle"])
    band = chattering_band_deg(mirror)  # large ~0.010 deg, small ~0.069 deg
    # The last 20 ms (several chattering cycles) stay in the band, and so does the end.
    tail = angle_deg[state["stamp_s"] >= 0.13]
    assert np.abs(tail - POSITION_TARGET_DEG[mirror]).max() <= band, (mirror, tail, band)
    # It got there from rest: the start was far outside the band.
    assert abs(angle_deg[0] - POSITION_TARGET_DEG[mirror]) > 10 * band


def test_the_controller_aims_at_the_position_demand(positioning_bag: Path) -> None:
    from scan_nodes.bag import load_bag

    data = load_bag(positioning_bag, ["/large/controller_status", "/small/controller_status"])
    for mirror, target in POSITION_TARGET_DEG.items():
        status = data[f"/{mirror}/controller_status"]
        np.testing.assert_allclose(status["demand_angle"], math.radians(target), rtol=0, atol=1e-15)
        assert not status["failed"].any()


DEMAND_AMPLITUDE_DEG = {"large": 8.35, "small": -3.57}
DEMAND_FREQUENCY_HZ = {"large": 2.5, "small": 20.0}
# Phase leads that reproduce section 7.1's run with 4 ms control, i.e. that run's phase lags;
# with 1 ms control the lag can only be smaller.
LAG_4MS_DEG = {"large": 11.85, "small": 51.2}
TRANSIENT_S = {"large": 0.15, "small": 0.1}  # small: 2 of its periods; large: half its slow mode


def demand_deg(mirror: str, t: np.ndarray) -> np.ndarray:
    w = 2 * math.pi * DEMAND_FREQUENCY_HZ[mirror] * t
    return DEMAND_AMPLITUDE_DEG[mirror] * (np.cos(w) if mirror == "large" else np.sin(w))


def test_large_mirror_sine_tracking_error_is_bounded_after_the_transient(sine_bag: Path) -> None:
    """The large mirror is not yet steady in 0.3 s (its slow mode): its error against the demand
    is bounded by the lag of section 7.1's 4 ms control (1 ms control can only lag less):
    |A cos(wt) - A cos(wt - phi)| <= 2|A| sin(phi/2) = 1.72 deg on 8.35 deg."""
    from scan_nodes.bag import load_bag

    mirror = "large"
    data = load_bag(sine_bag, [f"/{mirror}/state", f"/{mirror}/demand"])
    state, demand = data[f"/{mirror}/state"], data[f"/{mirror}/demand"]
    np.testing.assert_array_equal(state["stamp_ns"], demand["stamp_ns"])
    after = state["stamp_s"] >= TRANSIENT_S[mirror]
    error = np.degrees(state["angle"] - demand["angle"])[after]
    bound = 2 * abs(DEMAND_AMPLITUDE_DEG[mirror]) * math.sin(math.radians(LAG_4MS_DEG[mirror]) / 2)
    assert np.abs(error).max() <= bound, (np.abs(error).max(), bound)


def test_small_mirror_sine_tracking_is_the_independently_predicted_sinusoid(sine_bag: Path) -> None:
    """After the transient the small mirror's angle is the steady sinusoid predicted by a second,
    independent computation: the pure-core closed loop of this mirror alone over 2 s, its steady
    output fitted by least squares (phase lag ~36.5 deg and amplitude error against the ideal,
    core.phaselead.steady_lag_deg). What is left is the chattering band plus what the 1 ms
    sample-and-hold demand moves in one sample (the fit absorbs the mean delay): 0.52 deg on
    3.57 deg, where the error against the demand itself includes the whole lag (~2.4 deg)."""
    from scan_nodes.bag import load_bag
    from scan_nodes.core.closedloop import MirrorScenario
    from scan_nodes.core.controller import ControllerConfig
    from scan_nodes.core.demand import DemandConfig
    from scan_nodes.core.phaselead import steady_lag_deg

    mirror = "small"
    amplitude, frequency = DEMAND_AMPLITUDE_DEG[mirror], DEMAND_FREQUENCY_HZ[mirror]
    alone = MirrorScenario(DemandConfig("sine", amplitude, frequency, 0.0, TS_S),
                           ControllerConfig(mirror, u0_v=20.0, control_period_s=TS_S), plant_design="c0", friction_tc_nm=0.1)
    steady = steady_lag_deg(alone, 0.0)
    assert 360 * frequency * TS_S <= steady.lag_deg <= LAG_4MS_DEG[mirror]  # at least the computation delay
    state = load_bag(sine_bag, [f"/{mirror}/state"])[f"/{mirror}/state"]
    t = state["stamp_s"]
    after = t >= TRANSIENT_S[mirror]
    fitted_amplitude = amplitude + math.copysign(steady.amplitude_error_deg, amplitude)
    predicted = fitted_amplitude * np.sin(2 * math.pi * frequency * t[after] - math.radians(steady.lag_deg))
    max_slope_deg_s = abs(amplitude) * 2 * math.pi * frequency
    bound = chattering_band_deg(mirror) + max_slope_deg_s * TS_S
    deviation = np.abs(np.degrees(state["angle"][after]) - predicted).max()
    assert deviation <= bound, (deviation, bound)
    # And it does move with the demand: the swing after the transient is most of the demand's.
    assert np.ptp(np.degrees(state["angle"][after])) >= 0.9 * 2 * abs(amplitude)


@pytest.mark.parametrize("mirror", ["large", "small"])
def test_sine_tracking_is_the_demand_delayed(sine_bag: Path, mirror: str) -> None:
    from scan_nodes.bag import load_bag

    state = load_bag(sine_bag, [f"/{mirror}/state"])[f"/{mirror}/state"]
    t = state["stamp_s"]
    after = t >= TRANSIENT_S[mirror]
    angle_deg = np.degrees(state["angle"][after])
    lags = np.arange(0.0, 0.02, 1e-5)
    residuals = [np.abs(angle_deg - demand_deg(mirror, t[after] - lag)).max() for lag in lags]
    best = int(np.argmin(residuals))
    lag_s = lags[best]
    # The controller acts one control period late (computation delay): the lag is at least Ts;
    # and no more than the 4 ms-control lag of section 7.1.
    max_lag_s = LAG_4MS_DEG[mirror] / 360 / DEMAND_FREQUENCY_HZ[mirror]
    assert TS_S <= lag_s <= max_lag_s, (mirror, lag_s)
    # Around that lag, the shape deviates by at most what the demand moves in two control
    # periods (it is seen as a 1 ms sample-and-hold, and the lag is only constant to a period).
    max_slope_deg_s = abs(DEMAND_AMPLITUDE_DEG[mirror]) * 2 * math.pi * DEMAND_FREQUENCY_HZ[mirror]
    assert residuals[best] <= 2 * max_slope_deg_s * TS_S, (mirror, residuals[best])


def assert_same_columns(a, b) -> None:
    assert a.msgtypes == b.msgtypes
    assert set(a.topics) == set(b.topics)
    for topic in a.topics:
        ca, cb = a[topic], b[topic]
        assert set(ca) == set(cb), topic
        for name in ca:
            if isinstance(ca[name], np.ndarray):
                assert ca[name].dtype == cb[name].dtype, (topic, name)
                np.testing.assert_array_equal(ca[name], cb[name], err_msg=f"{topic} {name}")
            else:
                assert normalised(ca[name]) == normalised(cb[name]), (topic, name)


def normalised(column: list) -> list:
    """A list column with every element as a tuple or a plain value."""
    return [tuple(v) if not isinstance(v, str) and hasattr(v, "__len__") else v for v in column]


@pytest.mark.parametrize("which", ["positioning", "sine"])
def test_rosbags_and_mcap_ros2_decode_the_same_values(which: str, request: pytest.FixtureRequest) -> None:
    from scan_nodes.bag import load_bag, load_bag_mcap

    bag = request.getfixturevalue(f"{which}_bag")
    by_rosbags, by_mcap = load_bag(bag), load_bag_mcap(bag)
    assert len(by_rosbags.topics) == 10
    assert all(by_rosbags.count(t) > 0 for t in by_rosbags.topics)
    assert_same_columns(by_rosbags, by_mcap)

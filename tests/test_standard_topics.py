"""What Foxglove's 3D panel and RViz draw: standard-type topics beside the scanner's own.

The geometry node publishes, at its instants, ``joint_states`` (``sensor_msgs/JointState``:
angle, velocity and motor torque Kt i of both mirrors), ``scan/trail`` (``sensor_msgs/PointCloud2``
in frame ``scan_plane``: the latest points) and now and then ``scan/ideal`` (the demands' ideal
pattern); the recorder records them by default. Which points and the ideal pattern are the
core's (:mod:`scan_nodes.core.geometry`), tested here against closed forms.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

from scan_nodes.core.demand import DemandConfig, default_demand
from scan_nodes.core.geometry import (
    IDEAL_PATTERN_MAX_POINTS,
    SCAN_TRAIL_POINTS,
    ScanTrail,
    ideal_pattern,
    scan_point,
)


def test_the_trail_keeps_the_latest_points_oldest_first() -> None:
    trail: ScanTrail[tuple[float, float]] = ScanTrail(3)
    for k in range(5):
        trail.add((float(k), -float(k)))
    assert trail.points() == [(2.0, -2.0), (3.0, -3.0), (4.0, -4.0)]
    assert len(ScanTrail()) == 0 and SCAN_TRAIL_POINTS >= 1


@pytest.mark.parametrize("length", [0, -1, 2.5, True])
def test_a_trail_of_no_points_is_refused(length) -> None:
    with pytest.raises(ValueError, match="length must be an integer >= 1"):
        ScanTrail(length)


def test_the_ideal_pattern_is_the_demands_without_their_phase_shift_over_the_slower_period() -> None:
    large = default_demand("large", phase_shift_deg=30.0)  # 8.35 deg cos(2 pi 2.5 t): 0.4 s period
    small = default_demand("small", phase_shift_deg=-10.0)  # -3.57 deg sin(2 pi 20 t)
    x, y = ideal_pattern(large, small, 200.0, 0.3)
    t = np.linspace(0.0, 0.4, len(x))
    ex, ey = scan_point(math.radians(8.35) * np.cos(2 * math.pi * 2.5 * t), math.radians(-3.57) * np.sin(2 * math.pi * 20 * t), 200.0, 0.3)
    assert len(x) == 0.4 * 20 * 40 + 1  # 40 points per period of the faster mirror
    np.testing.assert_allclose(x, ex, rtol=0, atol=1e-9)  # the same formula: rounding only
    np.testing.assert_allclose(y, ey, rtol=0, atol=1e-9)
    assert x[0] == pytest.approx(200.0 * math.tan(2 * math.radians(8.35)), abs=1e-9) and y[0] == 0.0


def test_the_ideal_pattern_of_constant_demands_is_a_point_and_its_size_is_bounded() -> None:
    still = DemandConfig(waveform="constant", amplitude_deg=2.0)
    x, y = ideal_pattern(still, DemandConfig(waveform="constant", amplitude_deg=-1.0))
    assert len(x) == len(y) == 1
    fast = DemandConfig(waveform="sine", amplitude_deg=1.0, frequency_hz=500.0)
    slow = DemandConfig(waveform="sine", amplitude_deg=1.0, frequency_hz=0.01)
    assert len(ideal_pattern(slow, fast)[0]) == IDEAL_PATTERN_MAX_POINTS


def _cloud_points(data) -> np.ndarray:
    return np.frombuffer(bytes(data), dtype="<f4").reshape(-1, 3)


@requires_ros
def test_a_run_records_joint_states_and_the_scan_as_point_clouds(tmp_path: Path) -> None:
    from scan_nodes.bag import bag_msgtypes, load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    # The large plant's own Kt (not the report's) makes its joint's effort.
    spec = resolve_run("section6", overrides=["large_plant.torque_constant_nm_per_a=0.5"], duration_s=1.2).spec
    run_in_process(spec, str(tmp_path / "bag"))
    types = bag_msgtypes(tmp_path / "bag")
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"
    assert types["/scan/trail"] == types["/scan/ideal"] == "sensor_msgs/msg/PointCloud2"
    data = load_bag(tmp_path / "bag")
    joints, point = data["/joint_states"], data["/scan/point"]
    large, small = data["/large/state"], data["/small/state"]
    assert len(joints["stamp_ns"]) == len(point["stamp_ns"]) == 301  # at the geometry's 4 ms instants
    assert set(joints["name"]) == {("large_mirror", "small_mirror")}
    at = {int(t): k for k, t in enumerate(small["stamp_ns"])}
    for k in (0, 7, 300):
        t = int(joints["stamp_ns"][k])
        i, j = list(large["stamp_ns"]).index(t), at[t]
        assert joints["position"][k] == (large["angle"][i], small["angle"][j])
        assert joints["velocity"][k] == (large["velocity"][i], small["velocity"][j])
        assert joints["effort"][k] == (0.5 * large["current"][i], 0.283 * small["current"][j])
    trail = data["/scan/trail"]
    assert set(trail["frame_id"]) == {"scan_plane"} and max(trail["width"]) == SCAN_TRAIL_POINTS
    last = _cloud_points(trail["data"][-1])
    np.testing.assert_allclose(last[:, 0], point["x"][-SCAN_TRAIL_POINTS:], rtol=1e-6)  # float32
    np.testing.assert_allclose(last[:, 1], point["y"][-SCAN_TRAIL_POINTS:], rtol=1e-6)
    ideal = data["/scan/ideal"]
    assert list(ideal["stamp_ns"]) == [0, 1_000_000_000]  # at the start, then once a simulated second
    x, y = ideal_pattern(default_demand("large"), default_demand("small"))
    np.testing.assert_allclose(_cloud_points(ideal["data"][0])[:, :2], np.column_stack([x, y]), rtol=1e-6)


def test_both_decoders_read_the_standard_types_alike(tmp_path: Path) -> None:
    """Sequences of messages (PointCloud2's fields) are columns of plain values: equal whichever decoder read them."""
    from scan_nodes.bag import BagWriter, load_bag, load_bag_mcap
    from scan_nodes.bag.columns import compare_columns
    from scan_nodes.bag.samples import sample_stream
    from scan_nodes.bag.typesys import STANDARD_TOPICS

    with BagWriter(tmp_path / "bag", STANDARD_TOPICS) as writer:
        for sample in sample_stream(24, STANDARD_TOPICS):
            writer.write_message(sample.topic, sample.timestamp_ns, sample.message)
    a, b = load_bag(tmp_path / "bag"), load_bag_mcap(tmp_path / "bag")
    assert compare_columns(a.topics, b.topics) == []
    fields = a["/scan/trail"]["fields"][0]
    assert fields == (("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1))
    assert a.count("/joint_states") == 8 and max(a["/scan/ideal"]["width"]) == 3

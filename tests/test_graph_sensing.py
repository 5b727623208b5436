"""Sensors and estimators in the node graph (issue 18): the graph records what the core loop computes.

A sensed run (controllers with ``feedback: estimate``) adds each mirror's sensor and estimator
between its plant and its controller; its recorded state, commands, measurements and estimates
must equal the core closed loop's value for value, run after run. A run that does not use them
has neither the nodes nor their topics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

SENSED = "section7.2-sensed"
# Everything at once: disturbance sine and noise, current noise and quantization, a latency.
HARDER = {
    "large_plant": {"disturbance_sine_nm": 0.005, "disturbance_sine_hz": 50.0, "disturbance_noise_nm": 0.001, "seed": 4},
    "small_plant": {"disturbance_sine_nm": 0.005, "disturbance_sine_hz": 50.0, "disturbance_noise_nm": 0.001, "seed": 4},
    "small_sensor": {"current_noise_a": 0.002, "current_resolution_a": 0.001, "latency_s": 0.0002},
    "large_estimator": {"disturbance": "none"},
}


def run(tmp_path: Path, name: str, overrides: dict, duration_s: float):
    from scan_nodes.bag.reader import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    spec = scenario(SENSED).spec.with_overrides(overrides, duration_s)
    run_in_process(spec, str(tmp_path / name))
    return spec, load_bag(tmp_path / name)


@pytest.mark.parametrize("overrides", [{}, HARDER], ids=["scenario", "disturbed-latency-current-noise"])
def test_sensed_graph_records_the_core_closed_loop(tmp_path: Path, overrides: dict) -> None:
    from scan_nodes.core.closedloop import simulate
    from scan_nodes.sim.reference import closedloop_config

    spec, bag = run(tmp_path, "bag", overrides, 0.02)
    ref = simulate(closedloop_config(spec))
    for mirror in ("large", "small"):
        trace = ref.mirrors[mirror]
        state = bag[f"/{mirror}/state"]
        for field in ("angle", "velocity", "current", "voltage", "friction_torque", "stuck"):
            np.testing.assert_array_equal(state[field], getattr(trace, field), err_msg=f"{mirror} {field}")
        np.testing.assert_array_equal(bag[f"/{mirror}/command"]["voltage"], trace.command_voltage)
        measurement = bag[f"/{mirror}/measurement"]
        np.testing.assert_array_equal(measurement["stamp_ns"], np.round(trace.t_measurement * 1e9).astype(np.int64))
        for field, ours in (("angle", "measured_angle"), ("current", "measured_current"), ("angle_valid", "angle_valid"),
                            ("current_valid", "current_valid")):
            np.testing.assert_array_equal(measurement[field], getattr(trace, ours), err_msg=f"{mirror} {field}")
        estimate = bag[f"/{mirror}/estimate"]
        for field in ("angle", "velocity", "current"):
            np.testing.assert_array_equal(estimate[field], getattr(trace, f"estimated_{field}"), err_msg=f"{mirror} {field}")
        np.testing.assert_array_equal(estimate["disturbance_torque"], trace.estimated_torque)
        np.testing.assert_array_equal(estimate["measurement_used"], trace.estimate_used)
    # The encoder's LSB: 30 deg / 2^16.
    lsb = math.radians(30.0) / 2**16
    codes = bag["/large/measurement"]["angle"] / lsb
    np.testing.assert_allclose(codes, np.round(codes), rtol=0, atol=1e-6)


def test_two_sensed_runs_record_identical_values(tmp_path: Path) -> None:
    from test_graph_determinism import differences

    _, first = run(tmp_path, "first", HARDER, 0.01)
    _, second = run(tmp_path, "second", HARDER, 0.01)
    assert {"/large/measurement", "/small/measurement", "/large/estimate", "/small/estimate"} <= set(first.topics)
    assert differences(first, second) == []


def test_a_run_on_the_true_state_has_no_sensing_nodes_or_topics() -> None:
    from scan_nodes.sim.scenarios import scenario

    spec = scenario("section7.2").spec
    assert not any(n.endswith(("_sensor", "_estimator")) for n in spec.active_nodes())
    assert not any("measurement" in a or "estimate" in a for a in spec.ros_args("recorder"))
    one = scenario(SENSED).spec.with_overrides({"small_controller": {"feedback": "state"}})
    assert [n for n in one.active_nodes() if n.endswith(("_sensor", "_estimator"))] == ["large_sensor", "large_estimator"]


def test_the_estimator_gets_its_controllers_model_and_its_sensors_noise() -> None:
    from scan_nodes.sim.scenarios import scenario

    spec = scenario(SENSED).spec
    values = spec.runner_values("small_estimator")
    assert (values["design"], values["order"], values["period_s"]) == ("c0", 3, 1e-4)
    lsb_deg = 30.0 / 2**16
    assert values["angle_std_deg"] == pytest.approx(math.sqrt((0.5 * lsb_deg) ** 2 + lsb_deg**2 / 12), rel=1e-12)


@pytest.mark.parametrize(("overrides", "words"), [
    ({"large_sensor": {"angle_resolution_bits": 40}}, "large_sensor.angle_resolution_bits must be an integer in [0, 32], got 40"),
    ({"large_sensor": {"period_s": 0.001}}, "large_sensor.period_s must be large_controller.control_period_s (0.0001 s)"),
    ({"large_sensor": {"latency_s": 0.00015}}, "large_sensor: latency_s must be a whole number of periods"),
    ({"small_estimator": {"disturbance": "bias"}}, "small_estimator.disturbance must be one of none, torque, got 'bias'"),
    ({"small_estimator": {"period_s": 0.001}}, "small_estimator.period_s is set by the runner"),
    ({"small_controller": {"feedback": "measured"}}, "small_controller.feedback must be one of state, estimate"),
])
def test_bad_sensing_parameters_are_refused_in_one_line(overrides: dict, words: str) -> None:
    from scan_nodes.sim.errors import GraphError
    from scan_nodes.sim.scenarios import scenario

    with pytest.raises(GraphError) as info:
        scenario(SENSED).spec.with_overrides(overrides)
    assert words in str(info.value) and "\n" not in str(info.value)

"""Sensors, the Kalman estimator and the disturbance torque (issue 18), against independent values.

The steady-state gain against python-control's ``dlqe``; the estimate against the true state of
an exact, noise-free run; the encoder's output against its LSB; the stick-slip plant under a
disturbance torque against scipy's adaptive integrator; the compiled closed loop against the
core objects stepped in Python on the loop's schedule.
"""

from __future__ import annotations

import dataclasses
import math
from collections import defaultdict

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scan_nodes.core.actuator import linear_model
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig, TrackingController
from scan_nodes.core.demand import default_demand
from scan_nodes.core.disturbance import TorqueDisturbance
from scan_nodes.core.estimator import EstimatorConfig, KalmanEstimator
from scan_nodes.core.sensor import Sensor, SensorConfig, noise_stream
from scan_nodes.core.stickslip import StickSlipPlant


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("disturbance", ["none", "torque"])
@pytest.mark.parametrize("order", [3, 2])
def test_steady_state_gain_equals_dlqe(mirror: str, disturbance: str, order: int) -> None:
    config = EstimatorConfig(mirror, order=order, period_s=1e-4, disturbance=disturbance, angle_std_deg=2.6e-4, current_std_a=1e-3)
    import control  # here, not at the top: a second of imports (scipy.signal) for every worker's collection

    est = KalmanEstimator(config)
    size = est.phi.shape[0]
    # dlqe's L is the predictor's gain A P C^T (C P C^T + R)^-1; ours is the filter's K = L / A.
    gain, prior, _eigenvalues = control.dlqe(est.phi, np.eye(size), est.h, est.q, est.r)
    # Both solve the same Riccati equation (SLICOT through scipy vs scipy): agreement to ~1e-12 of the largest entry.
    np.testing.assert_allclose(est.phi @ est.gain, gain, rtol=1e-9, atol=1e-12 * np.abs(gain).max())
    np.testing.assert_allclose(est.prior_covariance, prior, rtol=1e-9, atol=1e-12 * np.abs(prior).max())


def test_the_filter_model_is_the_controllers() -> None:
    config = EstimatorConfig("small", period_s=1e-4)
    phi, gamma = linear_model("small", "c0", 3).zoh(1e-4)
    est = KalmanEstimator(config)
    np.testing.assert_array_equal(est.phi, phi)
    np.testing.assert_array_equal(est.gamma, gamma)
    torque = KalmanEstimator(dataclasses.replace(config, disturbance="torque"))
    np.testing.assert_array_equal(torque.phi[:3, :3], phi)
    # A torque d held over Ts moves omega by d Ts / J (J = 0.7e-3 kg m^2), less the back-EMF's
    # damping over the period (poles at -58.7 and -1651 1/s: a few 1e-3 of it over 0.1 ms).
    assert torque.phi[1, 3] == pytest.approx(1e-4 / 0.7e-3, rel=1e-2)
    assert torque.phi[1, 3] < 1e-4 / 0.7e-3


@pytest.mark.parametrize("disturbance", ["none", "torque"])
def test_exact_model_without_noise_converges_to_the_true_state(disturbance: str) -> None:
    # Plant = the controller's model (no friction), exact sensor: the estimate converges to the state.
    model = linear_model("large", "c0", 3)
    plant = StickSlipPlant(model, friction_tc_nm=0.0, x0=[0.05, 3.0, 0.5])  # the estimator starts from 0
    sensor = Sensor(SensorConfig("large", period_s=1e-4))
    est = KalmanEstimator(EstimatorConfig("large", period_s=1e-4, disturbance=disturbance))
    rng = np.random.default_rng(7)
    voltage = 0.0
    errors = []
    for k in range(3000):
        if k:
            plant.step(voltage, 1e-4)
        m = sensor.sample(plant.angle, plant.current)
        e = est.step(voltage, *m)
        errors.append(np.abs(np.array([e.angle, e.velocity, e.current]) - plant.state))
        voltage = float(rng.choice([-20.0, 20.0]))
    late = np.max(errors[-500:], axis=0)
    scale = np.max(np.abs(errors[:50]), axis=0)
    # Rounding of float64 arithmetic on states of ~0.3 rad, ~30 rad/s, ~3 A: 1e-9 of them.
    assert np.all(late <= [1e-10, 1e-7, 1e-9]), late
    assert scale[1] > 1e3 * late[1]  # it did start wrong (the velocity is not measured)


def test_measured_angles_are_multiples_of_the_lsb() -> None:
    config = SensorConfig("small", period_s=1e-4, angle_resolution_bits=12, angle_range_deg=15.0, angle_noise_deg=0.01, seed=3)
    lsb = config.angle_lsb_rad
    assert lsb == pytest.approx(math.radians(30.0) / 4096, rel=1e-15)
    sensor = Sensor(config)
    angles = np.linspace(-0.2, 0.2, 2001)
    measured = np.array([sensor.sample(a, 0.0).angle for a in angles])
    codes = measured / lsb
    np.testing.assert_allclose(codes, np.round(codes), rtol=0, atol=1e-9)
    # Nearest LSB after the noise: within half an LSB of the noisy angle.
    noise = noise_stream(3, "small", "angle").standard_normal(angles.size) * math.radians(0.01)
    assert np.max(np.abs(measured - (angles + noise))) <= 0.5 * lsb * (1 + 1e-12)


def test_encoder_saturates_out_of_range_and_says_not_valid() -> None:
    sensor = Sensor(SensorConfig("large", angle_resolution_bits=10, angle_range_deg=5.0))
    inside, outside = sensor.sample(math.radians(4.0), 0.1), sensor.sample(math.radians(6.0), 0.1)
    assert inside.angle_valid and inside.current_valid
    assert not outside.angle_valid and outside.angle == pytest.approx(math.radians(5.0))


def test_latency_delays_by_whole_samples() -> None:
    sensor = Sensor(SensorConfig("large", period_s=1e-3, latency_s=3e-3))
    out = [sensor.sample(0.001 * k, 0.0) for k in range(6)]
    assert [m.angle_valid for m in out] == [False, False, False, True, True, True]
    assert [m.angle for m in out[3:]] == [0.0, 0.001, 0.002]


def test_no_current_sensor_gives_no_valid_current() -> None:
    m = Sensor(SensorConfig("large", measure_current=False)).sample(0.01, 2.0)
    assert m.angle_valid and not m.current_valid


def test_each_noise_source_has_its_own_stream() -> None:
    draws = {(m, s): noise_stream(5, m, s).standard_normal(4).tolist()
             for m in ("large", "small") for s in ("angle", "current", "disturbance")}
    assert len({tuple(v) for v in draws.values()}) == 6
    # Bulk draws (the closed loop's) equal draws one by one (the nodes').
    one = noise_stream(5, "small", "angle")
    assert [one.standard_normal() for _ in range(4)] == draws[("small", "angle")]
    sensor = Sensor(SensorConfig("small", angle_noise_deg=0.1, current_noise_a=0.01, seed=5))
    angle, current = sensor.noise(4)
    assert angle.tolist() == draws[("small", "angle")] and current.tolist() == draws[("small", "current")]


def test_disturbance_is_a_held_sine_plus_seeded_noise() -> None:
    d = TorqueDisturbance("large", 0.005, 50.0, 0.001, seed=9)
    values = d.torques(4, 1_000_000)
    noise = noise_stream(9, "large", "disturbance").standard_normal(4)
    expected = [0.005 * math.sin(2 * math.pi * 50.0 * j * 1e-3) + 0.001 * n for j, n in zip(range(4), noise, strict=True)]
    np.testing.assert_allclose(values, expected, rtol=0, atol=1e-18)
    assert not TorqueDisturbance("large", 0.0, 50.0, 0.0, 0).active


@pytest.mark.parametrize(("bad", "words"), [
    (lambda: SensorConfig(latency_s=1.5e-3), "latency_s must be a whole number of periods"),
    (lambda: SensorConfig(angle_resolution_bits=40), "angle_resolution_bits must be an integer in [0, 32]"),
    (lambda: SensorConfig(angle_noise_deg=-1.0), "angle_noise_deg must be a number in [0, 10] deg"),
    (lambda: SensorConfig(angle_range_deg=0.0), "angle_range_deg must be a number in (0, 90] deg"),
    (lambda: EstimatorConfig(disturbance="bias"), "disturbance must be one of none, torque"),
    (lambda: EstimatorConfig(disturbance="torque", torque_walk_nm=0.0), "torque_walk_nm must be > 0 N m"),
    (lambda: EstimatorConfig(process_torque_nm=math.nan), "process_torque_nm must be a number in [0, 10] N m"),
    (lambda: ControllerConfig(feedback="measurement"), "feedback must be one of state, estimate"),
])
def test_bad_sensing_parameters_are_refused_with_their_name(bad, words: str) -> None:
    with pytest.raises(ValueError, match=None) as info:
        bad()
    assert words in str(info.value)


# --- the stick-slip plant under a disturbance torque --------------------------------------


def reference_with_torque(model, tc: float, td: float, u: float, x0, duration: float):
    """Sliding only: scipy's DOP853 on ``dx/dt = A x + B u + e_1 (T_D - s T_C)/J``."""
    a, b, j = np.array(model.A), np.array(model.B), model.params.J
    s = 1.0 if x0[1] > 0 else -1.0

    def rhs(t, y):
        dy = a @ y + b * u
        dy[1] += (td - s * tc) / j
        return dy

    return solve_ivp(rhs, (0.0, duration), x0, method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]


@pytest.mark.parametrize("order", [3, 2])
def test_disturbance_torque_enters_the_exact_integration(order: int) -> None:
    model = linear_model("small", "c0", order)
    plant = StickSlipPlant(model, 0.1, x0=[0.0, 5.0, 1.0][:order])
    plant.disturbance_nm = 0.05
    plant.step(10.0, 1e-3)  # stays sliding forward
    expected = reference_with_torque(model, 0.1, 0.05, 10.0, [0.0, 5.0, 1.0][:order], 1e-3)
    np.testing.assert_allclose(plant.state, expected, rtol=1e-9, atol=1e-12)
    assert plant.linear_torque == pytest.approx(model.params.J * (model.A[1] @ plant.state + model.B[1] * 10.0) + 0.05)


def test_a_stuck_mirror_breaks_away_when_the_disturbance_leaves_the_band() -> None:
    plant = StickSlipPlant(linear_model("large", "c0", 3), 0.1)
    plant.disturbance_nm = 0.09  # inside the friction band: stays stuck
    plant.step(0.0, 1e-3)
    assert plant.stuck and plant.friction_torque == pytest.approx(0.09)
    plant.disturbance_nm = 0.11  # outside: breaks away forward at once
    plant.step(0.0, 1e-3)
    assert not plant.stuck and plant.velocity > 0.0
    assert [k for _, k in plant.pop_events()] == ["break"]


# --- the compiled closed loop with sensing equals the core objects stepped in Python ------


def sensed_scenario(mirror: str, order: int = 3, disturbance: str = "torque", latency_s: float = 0.0) -> MirrorScenario:
    controller = ControllerConfig(mirror, order=order, control_period_s=1e-4, feedback="estimate")
    sensor = SensorConfig(mirror, period_s=1e-4, angle_resolution_bits=14, angle_noise_deg=0.001, current_noise_a=0.001,
                          current_resolution_a=0.0005, latency_s=latency_s, seed=11)
    estimator = EstimatorConfig(mirror, order=order, period_s=1e-4, disturbance=disturbance,
                                angle_std_deg=math.degrees(sensor.angle_std_rad), current_std_a=sensor.current_std_a)
    return MirrorScenario(default_demand(mirror), controller, sensor=sensor, estimator=estimator,
                          disturbance_sine_nm=0.005, disturbance_sine_hz=50.0, disturbance_noise_nm=0.001, plant_seed=11)


def stepped_in_python(name: str, ms: MirrorScenario, duration_s: float) -> dict[str, list]:
    dt = 100_000
    demand_ticks = round(ms.demand.sample_period_s * 1e9) // dt
    plant = StickSlipPlant(linear_model(name, ms.plant_design, ms.plant_order), friction_tc_nm=ms.friction_tc_nm)
    disturbance = TorqueDisturbance(name, ms.disturbance_sine_nm, ms.disturbance_sine_hz, ms.disturbance_noise_nm, ms.plant_seed)
    assert ms.sensor is not None and ms.estimator is not None
    sensor, est = Sensor(ms.sensor), KalmanEstimator(ms.estimator)
    controller = TrackingController(ms.controller)
    rec: dict[str, list] = defaultdict(list)
    demand, command = math.nan, 0.0
    for k in range(round(duration_s * 1e9) // dt + 1):
        if k % demand_ticks == 0:
            demand = ms.demand.sample(k // demand_ticks)
        if k > 0:
            plant.disturbance_nm = disturbance.torque((k - 1) * dt)
            plant.step(command, 1e-4)
        rec["angle"].append(plant.angle)
        m = sensor.sample(plant.angle, plant.current)
        rec["measured_angle"].append(m.angle)
        rec["measured_current"].append(m.current)
        e = est.step(command, *m)
        for field in ("angle", "velocity", "current"):
            rec[f"estimated_{field}"].append(getattr(e, field))
        rec["estimated_torque"].append(e.disturbance_torque)
        state = [e.angle, e.velocity, e.current][: ms.controller.order]
        command = controller.step(state, demand).voltage
        rec["command_voltage"].append(command)
    return rec


@pytest.mark.parametrize(("mirror", "order", "disturbance", "latency_s"), [
    ("small", 3, "torque", 0.0), ("large", 3, "none", 2e-4), ("small", 2, "torque", 0.0),
])
def test_compiled_sensed_loop_equals_the_node_objects(mirror: str, order: int, disturbance: str, latency_s: float) -> None:
    ms = sensed_scenario(mirror, order, disturbance, latency_s)
    trace = simulate(ScenarioConfig({mirror: ms}, 0.05)).mirrors[mirror]
    rec = stepped_in_python(mirror, ms, 0.05)
    for field, values in rec.items():
        np.testing.assert_array_equal(getattr(trace, field), np.asarray(values), err_msg=field, strict=True)


def test_estimate_beats_the_measurement_on_a_noisy_run() -> None:
    ms = sensed_scenario("small")
    ms = dataclasses.replace(ms, sensor=dataclasses.replace(ms.sensor, angle_noise_deg=0.005))
    ms = dataclasses.replace(ms, estimator=dataclasses.replace(ms.estimator, angle_std_deg=math.degrees(ms.sensor.angle_std_rad)))
    trace = simulate(ScenarioConfig({"small": ms}, 0.3)).mirrors["small"]
    late = trace.t_control >= 0.1
    estimate_rms = np.sqrt(np.mean((trace.estimated_angle - trace.angle)[late] ** 2))
    measurement_rms = np.sqrt(np.mean((trace.measured_angle - trace.angle)[late] ** 2))
    assert estimate_rms < 0.5 * measurement_rms, (estimate_rms, measurement_rms)

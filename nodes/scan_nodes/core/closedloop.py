"""The node graph's closed loop in pure Python: the fast reference for reproduce and equality tests.

It steps exactly what the graph's engine steps (same order, same periods, same values), without
ROS. The engine step ``dt`` is the smallest period of all nodes; every period must be a whole
multiple of it. Time is counted in integer nanoseconds (``t_k = k dt_ns``, ``t = ns / 1e9``),
as the graph stamps its messages. Per step ``k`` at ``t_k``, in this order, each node seeing
what the earlier ones published in the same step:

1. demand generator (every ``sample_period_s`` of the mirror's demand): the held sample
   ``d(t_k)`` sampled at ``t_k``;
2. plant (every ``plant_period_s``): integrates ``[t_k - Tp, t_k)`` with the latest command it
   had before this step (0 V before any), then publishes ``x(t_k)``; at ``k = 0`` it only
   publishes ``x(0)``;
3. controller (every ``control_period_s``): ``TrackingController.step(x(t_k), latest demand)``;
   its ``decision.voltage`` is the command applied from ``t_k`` (prediction and the one-period
   delay are inside the controller);
4. scan geometry (every ``scan_period_s``, only when both mirrors run): the scan point of the
   latest published states.

A mirror whose controller has ``feedback: estimate`` also runs its sensor and estimator (the
graph's ``<mirror>_sensor`` and ``<mirror>_estimator``), between the plant and the controller:

2a. sensor (every sensor ``period_s``, which must be the controller's): samples the latest
    published state (:mod:`scan_nodes.core.sensor`);
2b. estimator (every ``control_period_s``): predicts with the latest command (the voltage held
    over the last period) and corrects with the latest measurement
    (:mod:`scan_nodes.core.estimator`); the controller then reads the estimate instead of the state.

The plant's disturbance torque (:mod:`scan_nodes.core.disturbance`) is held over each plant step.

The result keeps every published value: states at plant instants, demand samples, commands
and controller decisions at control instants, scan points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from scan_nodes.core import controller as controller_module
from scan_nodes.core._deferred import deferred_module
from scan_nodes.core.actuator import MIRRORS, ActuatorParams, check_choice, linear_model
from scan_nodes.core.controller import ControllerConfig, TrackingController
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.disturbance import TorqueDisturbance
from scan_nodes.core.estimator import EstimatorConfig, KalmanEstimator
from scan_nodes.core.geometry import GeometryConfig, scan_point
from scan_nodes.core.plant import PlantConfig
from scan_nodes.core.sensor import Sensor, SensorConfig

if TYPE_CHECKING:
    from scan_nodes.core import _closedloop_kernel as _lk
    from scan_nodes.core import stickslip, timeoptimal
    from scan_nodes.core.stickslip import StickSlipPlant
else:  # numba at the first simulation: the traces' types (./scanner analyze) need none
    _lk = deferred_module("scan_nodes.core._closedloop_kernel")
    stickslip = deferred_module("scan_nodes.core.stickslip")
    timeoptimal = deferred_module("scan_nodes.core.timeoptimal")

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class MirrorScenario:
    """One mirror's part of a scenario: demand, controller, plant and its output period.

    The plant fields are those of :class:`~scan_nodes.core.plant.PlantConfig` (same defaults);
    ``plant_period_s = None`` means the controller's period; ``plant_physics = None`` the report's
    physical parameters. The demand's phase shift is a number: an automatic lead is resolved
    before (:func:`scan_nodes.core.phaselead.resolve_phase_leads`).
    """

    demand: DemandConfig
    controller: ControllerConfig
    plant_design: str = PlantConfig.design
    plant_order: int = PlantConfig.order
    friction_tc_nm: float = PlantConfig.friction_tc_nm
    plant_period_s: float | None = None
    plant_physics: ActuatorParams | None = None
    disturbance_sine_nm: float = PlantConfig.disturbance_sine_nm
    disturbance_sine_hz: float = PlantConfig.disturbance_sine_hz
    disturbance_noise_nm: float = PlantConfig.disturbance_noise_nm
    plant_seed: int = PlantConfig.seed
    # Used when the controller's feedback is 'estimate' (then both are required).
    sensor: SensorConfig | None = None
    estimator: EstimatorConfig | None = None

    @property
    def sensed(self) -> bool:
        """The controller reads the estimate: the sensor and the estimator run."""
        return self.controller.feedback == "estimate"

    @property
    def plant_period(self) -> float:
        return float(self.controller.control_period_s if self.plant_period_s is None else self.plant_period_s)


@dataclass(frozen=True)
class ScenarioConfig:
    """A closed-loop scenario: one or both mirrors, the duration and the scan geometry."""

    mirrors: dict[str, MirrorScenario]
    duration_s: float
    scan_period_s: float = GeometryConfig.period_s
    range_m: float = GeometryConfig.range_m
    mirror_distance_m: float = GeometryConfig.mirror_distance_m


@dataclass
class MirrorTrace:
    """Everything one mirror's nodes published (SI units, times in s)."""

    name: str
    demand_config: DemandConfig  # with the phase shift resolved to a number
    phase_shift_deg: float
    # plant output, at plant instants
    t: np.ndarray
    angle: np.ndarray
    velocity: np.ndarray
    current: np.ndarray
    voltage: np.ndarray  # held over the plant step that ended at t (0 at t = 0)
    friction_torque: np.ndarray
    stuck: np.ndarray
    demand: np.ndarray  # latest demand sample at each plant instant
    # demand generator output
    t_demand: np.ndarray
    demand_samples: np.ndarray
    # controller output, at control instants
    t_control: np.ndarray
    command_voltage: np.ndarray
    saturated: np.ndarray
    first_sign: np.ndarray
    total_time: np.ndarray
    solve_time: np.ndarray
    fallback: np.ndarray
    failed: np.ndarray
    terminal_error: np.ndarray
    decisions: list[Any] = field(default_factory=list)  # the ControlDecision objects (kept only on request)
    disturbance_torque: np.ndarray | None = None  # held over the plant step that ended at t (0 at t = 0); None: no disturbance
    # sensor output, at sensor instants (None: the loop reads the true state)
    t_measurement: np.ndarray | None = None
    measured_angle: np.ndarray | None = None
    measured_current: np.ndarray | None = None
    angle_valid: np.ndarray | None = None
    current_valid: np.ndarray | None = None
    # estimator output, at control instants
    estimated_angle: np.ndarray | None = None
    estimated_velocity: np.ndarray | None = None
    estimated_current: np.ndarray | None = None
    estimated_torque: np.ndarray | None = None
    estimate_used: np.ndarray | None = None


@dataclass
class ScanTrace:
    """Scan points, at scan instants (m, rad)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    range_m: np.ndarray
    large_angle: np.ndarray
    small_angle: np.ndarray


@dataclass
class ClosedLoopResult:
    """The run: per mirror a :class:`MirrorTrace`, the scan points (both mirrors only)."""

    mirrors: dict[str, MirrorTrace]
    scan: ScanTrace | None
    duration_s: float
    dt_s: float


def _ns(period_s: float, name: str) -> int:
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"{name} must be a finite number > 0 s, got {period_s!r}")
    ns = round(period_s * NS_PER_S)
    if ns < 1 or abs(ns - period_s * NS_PER_S) > 1e-6 * ns:
        raise ValueError(f"{name} must be a whole number of nanoseconds, got {period_s!r} s")
    return int(ns)


def _ticks(period_ns: int, dt_ns: int, name: str) -> int:
    if period_ns % dt_ns:
        raise ValueError(f"{name} ({period_ns} ns) must be a whole multiple of the engine step {dt_ns} ns")
    return period_ns // dt_ns


def _instants(ticks: int, n_steps: int, dt_ns: int) -> np.ndarray:
    """``t_k = k dt_ns / 1e9`` (s) for ``k = 0, ticks, 2 ticks, ... <= n_steps``, as the graph stamps them."""
    k = np.arange(0, n_steps + 1, ticks, dtype=np.int64)
    if n_steps * dt_ns < 2**53:
        # Both operands exact in float64 and one correctly rounded division: Python's int / int.
        return (k * dt_ns) / NS_PER_S
    return np.array([(int(j) * dt_ns) / NS_PER_S for j in k])


@dataclass
class _Sensing:
    """What a sensed mirror's loop adds to the compiled loop's arguments."""

    disturbance: np.ndarray
    sensor_ticks: int = 0
    sensor: np.ndarray = field(default_factory=lambda: np.zeros(_lk.SENSOR_SIZE))
    angle_noise: np.ndarray = field(default_factory=lambda: np.zeros(0))
    current_noise: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimator_ws: np.ndarray = field(default_factory=lambda: np.zeros(1))
    n_samples: int = 0


def _sensing(ms: MirrorScenario, name: str, n_steps: int, plant_ticks: int, plant_period_ns: int,
             control_ticks: int, control_period_ns: int, dt_ns: int) -> _Sensing:
    """The disturbance torques, the sensor's settings and noise and the estimator's workspace of one mirror."""
    disturbance = TorqueDisturbance(name, ms.disturbance_sine_nm, ms.disturbance_sine_hz, ms.disturbance_noise_nm, ms.plant_seed)
    torques = disturbance.torques(n_steps // plant_ticks, plant_period_ns) if disturbance.active else np.zeros(0)
    if not ms.sensed:
        return _Sensing(torques)
    sensor_config, estimator_config, controller = ms.sensor, ms.estimator, ms.controller
    if sensor_config is None or estimator_config is None:
        raise ValueError(f"{name}: feedback estimate needs the mirror's sensor and estimator")
    if sensor_config.mirror != name or estimator_config.mirror != name:
        raise ValueError(f"{name}: the sensor and the estimator must be the {name} mirror's")
    sensor_ns = _ns(sensor_config.period_s, f"{name} sensor period_s")
    if sensor_ns != control_period_ns:
        raise ValueError(f"{name} sensor period_s ({sensor_config.period_s:g} s) must be the controller's control_period_s "
                         f"({controller.control_period_s:g} s)")
    model = (estimator_config.design, estimator_config.order, _ns(estimator_config.period_s, f"{name} estimator period_s"))
    if model != (controller.design, controller.order, control_period_ns):
        raise ValueError(f"{name}: the estimator's design, order and period_s must be the controller's "
                         f"({controller.design}, {controller.order}, {controller.control_period_s:g} s), got "
                         f"({estimator_config.design}, {estimator_config.order}, {estimator_config.period_s:g} s)")
    sensor = Sensor(sensor_config)
    n_samples = n_steps // control_ticks + 1
    angle_noise, current_noise = sensor.noise(n_samples)
    settings = np.zeros(_lk.SENSOR_SIZE)
    settings[_lk.S_ANGLE_SIGMA] = math.radians(sensor_config.angle_noise_deg)
    settings[_lk.S_ANGLE_LSB] = sensor_config.angle_lsb_rad
    settings[_lk.S_ANGLE_FULL_SCALE] = math.radians(sensor_config.angle_range_deg)
    settings[_lk.S_CURRENT_SIGMA] = sensor_config.current_noise_a
    settings[_lk.S_CURRENT_LSB] = sensor_config.current_resolution_a
    settings[_lk.S_MEASURE_CURRENT] = 1.0 if sensor_config.measure_current else 0.0
    settings[_lk.S_LATENCY] = sensor_config.latency_steps
    estimator = KalmanEstimator(estimator_config)
    return _Sensing(torques, control_ticks, settings, angle_noise, current_noise, estimator.fast_path().copy(), n_samples)


def _run_mirror(
    plant: StickSlipPlant,
    controller: TrackingController,
    demand_samples: np.ndarray,
    n_steps: int,
    demand_ticks: int,
    plant_ticks: int,
    control_ticks: int,
    plant_period_s: float,
    sensing: _Sensing | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One mirror through the compiled loop: ``(plant_record, control_record, measurement_record,
    estimate_record)`` (rows: ``_closedloop_kernel``; the last two empty without sensing)."""
    if controller.config.aim == "next":
        raise ValueError("next_demand_angle is required when aim is 'next'")  # the loop holds the latest sample
    if sensing is None:
        sensing = _Sensing(np.zeros(0))
    plant_record = np.empty((_lk.PLANT_ROWS, n_steps // plant_ticks + 1))
    control_record = np.empty((_lk.CONTROL_ROWS, n_steps // control_ticks + 1))
    measurement_record = np.empty((_lk.MEASUREMENT_ROWS, sensing.n_samples))
    taken = np.empty((_lk.MEASUREMENT_ROWS, sensing.n_samples))
    estimate_record = np.empty((_lk.ESTIMATE_ROWS, n_steps // control_ticks + 1 if sensing.sensor_ticks else 0))
    plant_ws, plant_cws, plant_events = plant.fast_path(plant_period_s)
    control_ws, solver_ws, (committed, last_sign, last_output) = controller.fast_path()
    _lk.run_mirror(
        plant_ws, plant_cws, plant_events, control_ws, solver_ws, demand_samples, n_steps, demand_ticks,
        plant_ticks, control_ticks, plant_period_s, committed, last_sign, last_output, plant_record, control_record,
        sensing.disturbance, sensing.sensor_ticks, sensing.sensor, sensing.angle_noise, sensing.current_noise,
        sensing.estimator_ws, taken, measurement_record, estimate_record,
    )
    return plant_record, control_record, measurement_record, estimate_record


def _decisions(controller: TrackingController, control_record: np.ndarray) -> list[Any]:
    """The :class:`~scan_nodes.core.controller.ControlDecision` of every control instant of the record."""
    decisions = []
    for c in control_record.T.tolist():
        nint = int(c[_lk.C_INTERVALS])
        decisions.append(controller.decision(
            c[_lk.C_VOLTAGE], c[_lk.C_NEXT_VOLTAGE], c[_lk.C_SATURATED] != 0.0, int(c[_lk.C_FIRST_SIGN]),
            tuple(c[_lk.C_INTERVAL : _lk.C_INTERVAL + nint]), c[_lk.C_TOTAL_TIME],
            tuple(c[_lk.C_START : _lk.C_START + 3]), c[_lk.C_DEMAND], c[_lk.C_TARGET_CURRENT], c[_lk.C_HOLD],
            c[_lk.C_SOLVE_TIME], c[_lk.C_TERMINAL_ERROR], c[_lk.C_FAILED] != 0.0,
        ))
    return decisions


def simulate(config: ScenarioConfig, keep_decisions: bool = False) -> ClosedLoopResult:
    """Run ``config`` and return every published value (see the module docstring for the timing).

    Each mirror runs through one compiled loop (:mod:`scan_nodes.core._closedloop_kernel`) over the
    plant's and the control law's kernels, the ones the plant and controller nodes call.
    """
    if not config.mirrors:
        raise ValueError("a scenario needs at least one mirror")
    for name in config.mirrors:
        check_choice("mirror", name, MIRRORS)
    duration_ns = _ns(config.duration_s, "duration_s")
    with_scan = {"large", "small"} <= set(config.mirrors)
    periods: dict[str, int] = {}
    for name, ms in config.mirrors.items():
        periods[f"{name} demand sample_period_s"] = _ns(ms.demand.sample_period_s, f"{name} demand sample_period_s")
        periods[f"{name} plant_period_s"] = _ns(ms.plant_period, f"{name} plant_period_s")
        periods[f"{name} control_period_s"] = _ns(ms.controller.control_period_s, f"{name} control_period_s")
    if with_scan:
        periods["scan_period_s"] = _ns(config.scan_period_s, "scan_period_s")
    dt_ns = min(periods.values())
    ticks = {k: _ticks(v, dt_ns, k) for k, v in periods.items()}
    n_steps = duration_ns // dt_ns

    # The mirrors do not interact (the scan geometry only reads their published angles), so each
    # runs through the whole duration on its own: the same values as stepping them side by side.
    mirrors = {}
    for name, ms in config.mirrors.items():
        demand_ticks = ticks[f"{name} demand sample_period_s"]
        plant_ticks = ticks[f"{name} plant_period_s"]
        control_ticks = ticks[f"{name} control_period_s"]
        # Sample j = k / demand_ticks is the continuous demand at j Ts (DemandConfig.sample).
        samples = np.array([float(ms.demand.sample(j)) for j in range(n_steps // demand_ticks + 1)])
        controller = TrackingController(ms.controller)
        plant = stickslip.StickSlipPlant(linear_model(name, ms.plant_design, ms.plant_order, ms.plant_physics), friction_tc_nm=ms.friction_tc_nm)
        sensing = _sensing(ms, name, n_steps, plant_ticks, plant_ticks * dt_ns, control_ticks, control_ticks * dt_ns, dt_ns)
        p, c, m, e = _run_mirror(plant, controller, samples, n_steps, demand_ticks, plant_ticks, control_ticks, ms.plant_period, sensing)
        failed = c[_lk.C_FAILED] != 0.0
        extra: dict[str, Any] = {}
        if sensing.disturbance.size:
            extra["disturbance_torque"] = np.concatenate(([0.0], sensing.disturbance))
        if ms.sensed:
            t_control = _instants(control_ticks, n_steps, dt_ns)
            estimated_current = e[_lk.E_CURRENT]
            if ms.controller.order == 2:  # the simplified model's quasi-static current with the last command
                physics = linear_model(name, ms.controller.design, 2).params
                held = np.concatenate(([0.0], c[_lk.C_VOLTAGE][:-1]))
                estimated_current = (held - physics.Kb * e[_lk.E_VELOCITY]) / physics.Rm
            extra.update(
                t_measurement=t_control, measured_angle=m[_lk.M_ANGLE], measured_current=m[_lk.M_CURRENT],
                angle_valid=m[_lk.M_ANGLE_VALID] != 0.0, current_valid=m[_lk.M_CURRENT_VALID] != 0.0,
                estimated_angle=e[_lk.E_ANGLE], estimated_velocity=e[_lk.E_VELOCITY], estimated_current=estimated_current,
                estimated_torque=e[_lk.E_TORQUE], estimate_used=e[_lk.E_USED] != 0.0,
            )
        mirrors[name] = MirrorTrace(
            name=name, demand_config=ms.demand, phase_shift_deg=float(ms.demand.phase_shift_deg),
            t=_instants(plant_ticks, n_steps, dt_ns), angle=p[_lk.P_ANGLE], velocity=p[_lk.P_VELOCITY],
            current=p[_lk.P_CURRENT], voltage=p[_lk.P_VOLTAGE], friction_torque=p[_lk.P_FRICTION_TORQUE],
            stuck=p[_lk.P_STUCK] != 0.0, demand=p[_lk.P_DEMAND],
            t_demand=_instants(demand_ticks, n_steps, dt_ns), demand_samples=samples,
            t_control=_instants(control_ticks, n_steps, dt_ns), command_voltage=c[_lk.C_VOLTAGE],
            saturated=c[_lk.C_SATURATED] != 0.0, first_sign=c[_lk.C_FIRST_SIGN].astype(int),
            total_time=c[_lk.C_TOTAL_TIME], solve_time=c[_lk.C_SOLVE_TIME], fallback=failed.copy(), failed=failed,
            terminal_error=c[_lk.C_TERMINAL_ERROR], decisions=_decisions(controller, c) if keep_decisions else [],
            **extra,
        )
    scan = None
    if with_scan:
        scan_ticks = ticks["scan_period_s"]
        k = np.arange(0, n_steps + 1, scan_ticks)
        # The latest published states: each plant publishes before the geometry runs in a step.
        large = mirrors["large"].angle[k // ticks["large plant_period_s"]]
        small = mirrors["small"].angle[k // ticks["small plant_period_s"]]
        x, y = scan_point(large, small, range_m=config.range_m, mirror_distance_m=config.mirror_distance_m)
        scan = ScanTrace(
            t=_instants(scan_ticks, n_steps, dt_ns), x=x, y=y, range_m=np.full(k.size, float(config.range_m)),
            large_angle=large, small_angle=small,
        )
    return ClosedLoopResult(mirrors=mirrors, scan=scan, duration_s=n_steps * dt_ns / NS_PER_S, dt_s=dt_ns / NS_PER_S)


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of the loop and of the plant and controller nodes."""
    stickslip.warm_up()
    controller_module.warm_up()
    timeoptimal.warm_up()  # the solver's checked and batch solves, beside the controller's fast path
    for order in (2, 3):
        plant = stickslip.StickSlipPlant(linear_model("small", "c0", order))
        controller = TrackingController(ControllerConfig("small", order=order, control_period_s=1e-4))
        _run_mirror(plant, controller, np.full(2, 0.01), 40, 40, 1, 1, 1e-4)
        config = ControllerConfig("small", order=order, control_period_s=1e-4, feedback="estimate")
        sensed = MirrorScenario(DemandConfig("constant", 1.0), config, sensor=SensorConfig("small", period_s=1e-4),
                                estimator=EstimatorConfig("small", order=order, period_s=1e-4), disturbance_sine_nm=0.001,
                                disturbance_sine_hz=50.0)
        plant = stickslip.StickSlipPlant(linear_model("small", "c0", order))
        _run_mirror(plant, TrackingController(config), np.full(2, 0.01), 40, 40, 1, 1, 1e-4,
                    _sensing(sensed, "small", 40, 1, 100_000, 1, 100_000, 100_000))

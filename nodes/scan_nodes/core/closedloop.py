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

The result keeps every published value: states at plant instants, demand samples, commands
and controller decisions at control instants, scan points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scan_nodes.core.actuator import MIRRORS, ActuatorParams, check_choice, linear_model
from scan_nodes.core.controller import ControllerConfig, TrackingController
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.geometry import GeometryConfig, scan_point
from scan_nodes.core.plant import PlantConfig
from scan_nodes.core.stickslip import StickSlipPlant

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


def simulate(config: ScenarioConfig, keep_decisions: bool = False) -> ClosedLoopResult:
    """Run ``config`` and return every published value (see the module docstring for the timing)."""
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

    loops = {}
    for name, ms in config.mirrors.items():
        model = linear_model(name, ms.plant_design, ms.plant_order, ms.plant_physics)
        loops[name] = {
            "cfg": ms,
            "plant": StickSlipPlant(model, friction_tc_nm=ms.friction_tc_nm),
            "ctrl": TrackingController(ms.controller),
            "order": ms.controller.order,
            "demand_ticks": ticks[f"{name} demand sample_period_s"],
            "plant_ticks": ticks[f"{name} plant_period_s"],
            "ctrl_ticks": ticks[f"{name} control_period_s"],
            "tp": ms.plant_period,
            "demand": math.nan,
            "command": 0.0,
            "rec": {k: [] for k in ("t", "angle", "velocity", "current", "voltage", "friction_torque", "stuck", "demand",
                                    "t_demand", "demand_samples", "t_control", "command_voltage", "saturated",
                                    "first_sign", "total_time", "solve_time", "fallback", "failed", "terminal_error")},
            "decisions": [],
        }
    scan_ticks = ticks.get("scan_period_s", 0)
    scan_rec: dict[str, list] = {k: [] for k in ("t", "x", "y", "large_angle", "small_angle")}

    for k in range(n_steps + 1):
        t = (k * dt_ns) / NS_PER_S
        for lp in loops.values():
            rec = lp["rec"]
            if k % lp["demand_ticks"] == 0:
                # Sample j = k / demand_ticks is the continuous demand at j Ts (DemandConfig.sample).
                lp["demand"] = float(lp["cfg"].demand.sample(k // lp["demand_ticks"]))
                rec["t_demand"].append(t)
                rec["demand_samples"].append(lp["demand"])
            if k % lp["plant_ticks"] == 0:
                plant = lp["plant"]
                if k > 0:
                    plant.step(lp["command"], lp["tp"])
                rec["t"].append(t)
                rec["angle"].append(plant.angle)
                rec["velocity"].append(plant.velocity)
                rec["current"].append(plant.current)
                rec["voltage"].append(plant.voltage)
                rec["friction_torque"].append(plant.friction_torque)
                rec["stuck"].append(plant.stuck)
                rec["demand"].append(lp["demand"])
            if k % lp["ctrl_ticks"] == 0:
                # The controller measures the latest PUBLISHED state, as the engine's node does.
                state = np.array([rec["angle"][-1], rec["velocity"][-1], rec["current"][-1]][: lp["order"]])
                decision = lp["ctrl"].step(state, lp["demand"])
                lp["command"] = float(decision.voltage)
                rec["t_control"].append(t)
                rec["command_voltage"].append(lp["command"])
                rec["saturated"].append(bool(decision.saturated))
                rec["first_sign"].append(int(decision.first_sign))
                rec["total_time"].append(float(decision.total_time_s))
                rec["solve_time"].append(float(decision.solve_time_s))
                rec["fallback"].append(bool(decision.fallback))
                rec["failed"].append(bool(decision.failed))
                rec["terminal_error"].append(float(decision.terminal_error))
                if keep_decisions:
                    lp["decisions"].append(decision)
        if scan_ticks and k % scan_ticks == 0:
            la, sa = loops["large"]["rec"]["angle"][-1], loops["small"]["rec"]["angle"][-1]
            x, y = scan_point(la, sa, range_m=config.range_m, mirror_distance_m=config.mirror_distance_m)
            scan_rec["t"].append(t)
            scan_rec["x"].append(float(x))
            scan_rec["y"].append(float(y))
            scan_rec["large_angle"].append(la)
            scan_rec["small_angle"].append(sa)

    mirrors = {}
    for name, lp in loops.items():
        rec = lp["rec"]
        arrays = {k: np.asarray(v, dtype=bool if k in ("stuck", "saturated", "fallback", "failed")
                                else int if k == "first_sign" else float) for k, v in rec.items()}
        demand_cfg = lp["cfg"].demand
        mirrors[name] = MirrorTrace(
            name=name, demand_config=demand_cfg, phase_shift_deg=float(demand_cfg.phase_shift_deg),
            decisions=lp["decisions"], **arrays,
        )
    scan = None
    if with_scan:
        n = len(scan_rec["t"])
        scan = ScanTrace(
            t=np.asarray(scan_rec["t"]), x=np.asarray(scan_rec["x"]), y=np.asarray(scan_rec["y"]),
            range_m=np.full(n, float(config.range_m)), large_angle=np.asarray(scan_rec["large_angle"]),
            small_angle=np.asarray(scan_rec["small_angle"]),
        )
    return ClosedLoopResult(mirrors=mirrors, scan=scan, duration_s=n_steps * dt_ns / NS_PER_S, dt_s=dt_ns / NS_PER_S)

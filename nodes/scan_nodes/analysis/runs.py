"""The time series of one run, as the analysis needs them, from a bag or from the pure-core loop.

A run is what the graph publishes: per mirror the demand samples, the plant states, the
commands and the controller statuses, each with its own stamps (simulated time, s), plus the
scan points. :func:`run_from_bag` reads them from a recorded bag (topic layout of the graph);
:func:`run_from_closedloop` takes them from :func:`scan_nodes.core.closedloop.simulate`, so the
same metric code serves ``analyze`` and ``reproduce``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.analysis.metrics import Sinusoid, reference_sinusoid

# Recorded scan points (m, rad): the same series the core closed loop produces.
from scan_nodes.core.actuator import MIRRORS as MIRROR_NAMES
from scan_nodes.core.closedloop import ScanTrace as ScanRun


@dataclass(frozen=True)
class DemandDescription:
    """What the demand generator said it generates (from its messages or its config)."""

    waveform: str  # "sine", "cosine", "square" or "constant"
    amplitude_rad: float  # signed
    frequency_hz: float
    phase_shift_rad: float
    sample_period_s: float

    @property
    def is_sinusoid(self) -> bool:
        return self.waveform in ("sine", "cosine") and self.frequency_hz > 0.0

    def ideal(self) -> Sinusoid:
        """The waveform without its phase shift: the scan pattern's sinusoid."""
        return reference_sinusoid(self.waveform, self.amplitude_rad, self.frequency_hz, 0.0)

    def demand_sinusoid(self) -> Sinusoid:
        """The continuous waveform the demand samples are taken from (with the shift)."""
        return reference_sinusoid(self.waveform, self.amplitude_rad, self.frequency_hz, self.phase_shift_rad)


@dataclass
class MirrorRun:
    """All recorded series of one mirror (SI units; stamps in s)."""

    name: str
    demand: DemandDescription
    t_demand: np.ndarray
    demand_angle: np.ndarray
    t_state: np.ndarray
    angle: np.ndarray
    velocity: np.ndarray
    current: np.ndarray
    voltage: np.ndarray  # voltage held over the plant step that ended at the stamp
    friction_torque: np.ndarray
    stuck: np.ndarray
    t_command: np.ndarray
    command_voltage: np.ndarray
    saturated: np.ndarray
    t_status: np.ndarray = field(default_factory=lambda: np.zeros(0))
    solve_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    failed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    first_sign: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    total_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sensing: SensingRun | None = None  # only when the controller read the estimate


@dataclass
class SensingRun:
    """What a sensed mirror's sensor and estimator published (SI units; stamps in s)."""

    t_measurement: np.ndarray
    measured_angle: np.ndarray
    measured_current: np.ndarray
    angle_valid: np.ndarray
    current_valid: np.ndarray
    t_estimate: np.ndarray
    estimated_angle: np.ndarray
    estimated_velocity: np.ndarray
    estimated_current: np.ndarray


@dataclass
class Run:
    """One run: the mirrors present and the scan points (``None`` without both mirrors)."""

    mirrors: dict[str, MirrorRun]
    scan: ScanRun | None
    source: str
    duration_s: float


def _arr(topic: dict[str, Any], key: str, dtype: Any = float) -> np.ndarray:
    if key not in topic:
        raise KeyError(f"field {key!r} missing from topic data (have {sorted(topic)})")
    return np.asarray(topic[key], dtype=dtype)


def _stamps(topic: dict[str, Any]) -> np.ndarray:
    return np.asarray(topic["stamp_s"], dtype=float)


def _demand_description(topic: dict[str, Any]) -> DemandDescription:
    waveforms = list(topic["waveform"])
    if not waveforms:
        raise ValueError("the demand topic has no messages")
    # The description is constant within a run; the first message holds it.
    return DemandDescription(
        waveform=str(waveforms[0]),
        amplitude_rad=float(topic["amplitude"][0]),
        frequency_hz=float(topic["frequency"][0]),
        phase_shift_rad=float(topic["phase_shift"][0]),
        sample_period_s=float(topic["sample_period"][0]),
    )


def topics_of_run() -> list[str]:
    """Every topic the analysis reads."""
    names = []
    for m in MIRROR_NAMES:
        names += [f"/{m}/demand", f"/{m}/state", f"/{m}/command", f"/{m}/controller_status", f"/{m}/measurement", f"/{m}/estimate"]
    return names + ["/scan/point"]


def _sensing_from_bag(measurement: dict[str, Any] | None, estimate: dict[str, Any] | None) -> SensingRun | None:
    if not measurement or not estimate or len(_stamps(measurement)) == 0 or len(_stamps(estimate)) == 0:
        return None
    return SensingRun(
        t_measurement=_stamps(measurement), measured_angle=_arr(measurement, "angle"), measured_current=_arr(measurement, "current"),
        angle_valid=_arr(measurement, "angle_valid", bool), current_valid=_arr(measurement, "current_valid", bool),
        t_estimate=_stamps(estimate), estimated_angle=_arr(estimate, "angle"), estimated_velocity=_arr(estimate, "velocity"),
        estimated_current=_arr(estimate, "current"),
    )


def run_from_bag(path: str | Path) -> Run:
    """Read a bag recorded by the graph into a :class:`Run` (only the bag, nothing else)."""
    # deferred: the bag package is only needed for bags
    from scan_nodes.bag import BagReader

    with BagReader(path) as reader:
        present = reader.msgtypes
        # The graph's topics under the namespace the bag's run had (/sc1/large/state), read as /large/state.
        namespace = reader.namespace
        stored = {namespace + t: t for t in topics_of_run() if namespace + t in present}
        data = reader.load(topics=list(stored))
    topics = {stored[t]: columns for t, columns in data.topics.items()}
    mirrors: dict[str, MirrorRun] = {}
    for m in MIRROR_NAMES:
        state = topics.get(f"/{m}/state")
        demand = topics.get(f"/{m}/demand")
        if not state or not demand or len(_stamps(state)) == 0 or len(_stamps(demand)) == 0:
            continue
        command = topics.get(f"/{m}/command") or {}
        status = topics.get(f"/{m}/controller_status") or {}
        has_cmd = bool(command) and len(command.get("stamp_s", [])) > 0
        has_status = bool(status) and len(status.get("stamp_s", [])) > 0
        mirrors[m] = MirrorRun(
            name=m,
            demand=_demand_description(demand),
            t_demand=_stamps(demand),
            demand_angle=_arr(demand, "angle"),
            t_state=_stamps(state),
            angle=_arr(state, "angle"),
            velocity=_arr(state, "velocity"),
            current=_arr(state, "current"),
            voltage=_arr(state, "voltage"),
            friction_torque=_arr(state, "friction_torque"),
            stuck=_arr(state, "stuck", bool),
            t_command=_stamps(command) if has_cmd else np.zeros(0),
            command_voltage=_arr(command, "voltage") if has_cmd else np.zeros(0),
            saturated=_arr(command, "saturated", bool) if has_cmd else np.zeros(0, dtype=bool),
            t_status=_stamps(status) if has_status else np.zeros(0),
            solve_time=_arr(status, "solve_time") if has_status else np.zeros(0),
            fallback=_arr(status, "fallback", bool) if has_status else np.zeros(0, dtype=bool),
            failed=_arr(status, "failed", bool) if has_status else np.zeros(0, dtype=bool),
            first_sign=_arr(status, "first_sign", int) if has_status else np.zeros(0, dtype=int),
            total_time=_arr(status, "total_time") if has_status else np.zeros(0),
            sensing=_sensing_from_bag(topics.get(f"/{m}/measurement"), topics.get(f"/{m}/estimate")),
        )
    if not mirrors:
        raise ValueError(f"bag {path} has no mirror with both /<mirror>/state and /<mirror>/demand messages")
    scan_topic = topics.get("/scan/point")
    scan = None
    if scan_topic and len(scan_topic.get("stamp_s", [])) > 0:
        scan = ScanRun(
            t=_stamps(scan_topic),
            x=_arr(scan_topic, "x"),
            y=_arr(scan_topic, "y"),
            range_m=_arr(scan_topic, "range"),
            large_angle=_arr(scan_topic, "large_angle"),
            small_angle=_arr(scan_topic, "small_angle"),
        )
    duration = max(float(mr.t_state[-1]) for mr in mirrors.values())
    return Run(mirrors=mirrors, scan=scan, source=str(path), duration_s=duration)


def run_from_closedloop(result: Any, source: str = "closedloop") -> Run:
    """A :class:`Run` from a :class:`scan_nodes.core.closedloop.ClosedLoopResult`."""
    mirrors: dict[str, MirrorRun] = {}
    for m, tr in result.mirrors.items():
        cfg = tr.demand_config
        mirrors[m] = MirrorRun(
            name=m,
            demand=DemandDescription(
                waveform=cfg.waveform,
                amplitude_rad=math.radians(cfg.amplitude_deg),
                frequency_hz=float(cfg.frequency_hz),
                phase_shift_rad=math.radians(tr.phase_shift_deg),
                sample_period_s=float(cfg.sample_period_s),
            ),
            t_demand=tr.t_demand,
            demand_angle=tr.demand_samples,
            t_state=tr.t,
            angle=tr.angle,
            velocity=tr.velocity,
            current=tr.current,
            voltage=tr.voltage,
            friction_torque=tr.friction_torque,
            stuck=tr.stuck,
            t_command=tr.t_control,
            command_voltage=tr.command_voltage,
            saturated=tr.saturated,
            t_status=tr.t_control,
            solve_time=tr.solve_time,
            fallback=tr.fallback,
            failed=tr.failed,
            first_sign=tr.first_sign,
            total_time=tr.total_time,
            sensing=None if tr.t_measurement is None else SensingRun(
                t_measurement=tr.t_measurement, measured_angle=tr.measured_angle, measured_current=tr.measured_current,
                angle_valid=tr.angle_valid, current_valid=tr.current_valid, t_estimate=tr.t_control,
                estimated_angle=tr.estimated_angle, estimated_velocity=tr.estimated_velocity,
                estimated_current=tr.estimated_current,
            ),
        )
    return Run(mirrors=mirrors, scan=result.scan, source=source, duration_s=float(result.duration_s))

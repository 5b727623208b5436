"""Write a pure-core closed-loop run as a bag with the graph's topics and message layout.

Used by the tests (``analyze`` on a bag must agree with the core's own values) and by
``reproduce`` (each experiment can be kept as a bag that ``./scanner analyze`` reads). Message
stamps and log times are the simulated instants in integer nanoseconds; within one instant
the messages come in the graph's node order (demand, state, command, status, scan point).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.core.closedloop import NS_PER_S, ClosedLoopResult

_ORDER = {"demand": 0, "state": 1, "command": 2, "controller_status": 3, "scan": 4}


def _ns(t: float) -> int:
    return int(round(t * NS_PER_S))


def write_closedloop_bag(result: ClosedLoopResult, path: str | Path) -> Path:
    """Write ``result`` to a new bag directory ``path``; returns the path."""
    from scan_nodes.bag import SCAN_TOPICS, BagWriter, scanner_typestore

    ts = scanner_typestore()
    types = ts.types
    header_t, time_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    demand_t, state_t = types["scan_msgs/msg/MirrorDemand"], types["scan_msgs/msg/MirrorState"]
    command_t, status_t = types["scan_msgs/msg/MirrorCommand"], types["scan_msgs/msg/ControllerStatus"]
    point_t = types["scan_msgs/msg/ScanPoint"]

    def header(t_ns: int, frame: str) -> Any:
        return header_t(stamp=time_t(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S), frame_id=frame)

    messages: list[tuple[int, int, str, Any]] = []
    topics: dict[str, str] = {}
    for m, tr in result.mirrors.items():
        cfg = tr.demand_config
        for name in ("demand", "state", "command", "controller_status"):
            topics[f"/{m}/{name}"] = SCAN_TOPICS[f"/{m}/{name}"]
        for t, value in zip(tr.t_demand, tr.demand_samples, strict=True):
            n = _ns(t)
            messages.append((n, _ORDER["demand"], f"/{m}/demand", demand_t(
                header=header(n, m), angle=float(value), waveform=cfg.waveform,
                amplitude=math.radians(cfg.amplitude_deg), frequency=float(cfg.frequency_hz),
                phase_shift=math.radians(tr.phase_shift_deg), sample_period=float(cfg.sample_period_s))))
        for i, t in enumerate(tr.t):
            n = _ns(t)
            messages.append((n, _ORDER["state"], f"/{m}/state", state_t(
                header=header(n, m), angle=float(tr.angle[i]), velocity=float(tr.velocity[i]),
                current=float(tr.current[i]), voltage=float(tr.voltage[i]),
                friction_torque=float(tr.friction_torque[i]), stuck=bool(tr.stuck[i]))))
        for i, t in enumerate(tr.t_control):
            n = _ns(t)
            messages.append((n, _ORDER["command"], f"/{m}/command", command_t(
                header=header(n, m), voltage=float(tr.command_voltage[i]), saturated=bool(tr.saturated[i]))))
            d = tr.decisions[i] if tr.decisions else None
            messages.append((n, _ORDER["controller_status"], f"/{m}/controller_status", status_t(
                header=header(n, m), first_sign=int(tr.first_sign[i]),
                intervals=np.asarray(d.intervals_s if d is not None else [], dtype=np.float64),
                total_time=float(tr.total_time[i]),
                solved_from=np.asarray(d.solved_from if d is not None else [], dtype=np.float64),
                predicted=bool(d.predicted) if d is not None else False,
                target=np.asarray(d.target if d is not None else [], dtype=np.float64),
                demand_angle=float(d.demand_angle) if d is not None else float("nan"),
                u_min=float(d.u_min) if d is not None else float("nan"),
                u_max=float(d.u_max) if d is not None else float("nan"),
                solve_time=float(tr.solve_time[i]), terminal_error=float(tr.terminal_error[i]),
                fallback=bool(tr.fallback[i]), failed=bool(tr.failed[i]), rejected_inputs=0)))
    if result.scan is not None:
        topics["/scan/point"] = SCAN_TOPICS["/scan/point"]
        s = result.scan
        for i, t in enumerate(s.t):
            n = _ns(t)
            messages.append((n, _ORDER["scan"], "/scan/point", point_t(
                header=header(n, "scan_plane"), x=float(s.x[i]), y=float(s.y[i]), range=float(s.range_m[i]),
                large_angle=float(s.large_angle[i]), small_angle=float(s.small_angle[i]))))
    messages.sort(key=lambda item: (item[0], item[1]))
    path = Path(path)
    with BagWriter(path, topics) as writer:
        for n, _, topic, msg in messages:
            writer.write_message(topic, n, msg)
    return path

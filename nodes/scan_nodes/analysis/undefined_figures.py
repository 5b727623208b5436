"""Candidate definitions of the figures and words the report uses without defining them (section 5.1.2).

Three kinds of claim have no definition in the report:

- 5.1.2.2's tracking "accuracy" of the small mirror (0.0217, 0.1181, 0.0775, 0.1759 deg):
  :func:`accuracy_candidates` evaluates every tracking metric ``analyze`` reports
  (:func:`scan_nodes.analysis.report.mirror_metrics`) over each window the report's figures of
  the small mirror show;
- 5.1.2.1's steady oscillation "with amplitude around 0.5 deg": :func:`oscillation_candidates`
  (the usual meanings of an oscillation's amplitude, over windows after the transition);
- 4.2.3.1's and 5.1.2.1's closed loop "(very) close to" the time-optimal transition:
  :func:`transition_candidates` (when the closed loop arrives, by several definitions, against
  the plan's total time; and how far its angle strays from the plan's).

Each function returns named values only; which value has to match what, and how closely, is the
caller's rule (``reproduce`` states it in each row). Names carry the window, so a reader can
recompute any candidate.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from scan_nodes.analysis.report import mirror_metrics
from scan_nodes.analysis.runs import run_from_closedloop
from scan_nodes.core.actuator import LinearModel
from scan_nodes.core.closedloop import ClosedLoopResult, MirrorScenario, MirrorTrace, ScenarioConfig, simulate
from scan_nodes.core.timeoptimal import Plan, simulate_plan

# Windows (start, end, s) of the small mirror's tracking figures: Figure 92b shows [0.15, 0.3] s;
# Figure 91 shows [0, 0.25] s, steady after its "less than 0.1 s" transition; the project's steady
# window starts at 0.4 s (analysis.metrics.DEFAULT_STEADY_START_S) and ends at the record's end.
ACCURACY_WINDOWS_S: tuple[tuple[float, float], ...] = ((0.15, 0.3), (0.1, 0.25), (0.4, 1.2))

# Windows after the positioning transition (16-23 ms for the small mirror, 63-89 ms for the large):
# the report's Figures 63-66 give no time axis, so three windows of a 0.3 s record.
OSCILLATION_WINDOWS_S: tuple[tuple[float, float], ...] = ((0.05, 0.1), (0.1, 0.2), (0.15, 0.3))

# "Within" for the arrival candidates: the first state sample within this of the demand.
ARRIVAL_BAND_DEG = 0.01

# mirror_metrics key (and sub-key) -> the name a candidate is listed under.
TRACKING_METRICS: tuple[tuple[str, str | None, str], ...] = (
    ("peak_excess_deg", None, "peak_excess"),
    ("amplitude_error_deg", None, "|amplitude_error|"),
    ("fit_residual", "max_deg", "fit_residual max"),
    ("fit_residual", "rms_deg", "fit_residual rms"),
    ("lag_removed_error", "max_deg", "lag_removed_error max"),
    ("lag_removed_error", "rms_deg", "lag_removed_error rms"),
    ("error_vs_ideal", "max_deg", "error_vs_ideal max"),
    ("error_vs_ideal", "rms_deg", "error_vs_ideal rms"),
    ("error_vs_demand", "max_deg", "error_vs_demand max"),
    ("error_vs_demand", "rms_deg", "error_vs_demand rms"),
)


def window_label(start_s: float, end_s: float) -> str:
    return f"[{start_s:g}, {end_s:g}] s"


def _simulate_one(scenario: MirrorScenario, duration_s: float) -> ClosedLoopResult:
    return simulate(ScenarioConfig(mirrors={scenario.controller.mirror: scenario}, duration_s=duration_s))


def accuracy_candidates(scenario: MirrorScenario,
                        windows_s: tuple[tuple[float, float], ...] = ACCURACY_WINDOWS_S) -> dict[str, float]:
    """Every ``analyze`` tracking metric (deg, absolute values) over each window ``[start, end]``.

    Each window is the steady window of a record that ends at ``end`` with the steady start at
    ``start`` (whole demand periods, as ``analyze`` takes them); the loop is deterministic, so
    the shorter records are prefixes of the longer ones.
    """
    out: dict[str, float] = {}
    name = scenario.controller.mirror
    for start, end in windows_s:
        metrics = mirror_metrics(run_from_closedloop(_simulate_one(scenario, end)).mirrors[name], steady_start_s=start)
        steady_key = {"error_vs_demand": metrics["error_vs_demand"]["steady"]}
        for key, sub, label in TRACKING_METRICS:
            value = steady_key.get(key, metrics[key])
            value = value if sub is None else value[sub]
            out[f"{label} {window_label(start, end)}"] = abs(float(value))
    return out


def oscillation_candidates(trace: MirrorTrace, demand_deg: float,
                           windows_s: tuple[tuple[float, float], ...] = OSCILLATION_WINDOWS_S) -> dict[str, float]:
    """Amplitudes (deg) of the steady oscillation about a constant demand, by four definitions per window."""
    out: dict[str, float] = {}
    angle = np.degrees(trace.angle)
    for start, end in windows_s:
        w = (trace.t >= start - 1e-12) & (trace.t <= end + 1e-12)
        if not w.any():
            raise ValueError(f"window {window_label(start, end)} holds no state sample of the record (0-{trace.t[-1]:g} s)")
        err = angle[w] - demand_deg
        label = window_label(start, end)
        out[f"largest |angle - demand| {label}"] = float(np.max(np.abs(err)))
        out[f"half peak-to-peak {label}"] = float(np.ptp(err) / 2.0)
        out[f"peak-to-peak {label}"] = float(np.ptp(err))
        out[f"sqrt(2) x RMS of angle - demand {label}"] = float(math.sqrt(2.0) * np.sqrt(np.mean(err * err)))
    return out


def plan_angle(model: LinearModel, plan: Plan, t: np.ndarray) -> np.ndarray:
    """Angle (rad) of ``plan`` from the zero state at the instants ``t`` (held at the target after it).

    Each instant is the exact state after the plan's intervals cut at that instant
    (:func:`scan_nodes.core.timeoptimal.simulate_plan`).
    """
    out = np.empty(len(t))
    for n, instant in enumerate(np.asarray(t, dtype=float)):
        intervals, voltages, elapsed = [], [], 0.0
        for duration, u in zip(plan.intervals_s, plan.u_values, strict=True):
            take = min(duration, max(0.0, instant - elapsed))
            elapsed += duration
            if take > 0.0:
                intervals.append(take)
                voltages.append(u)
        cut = replace(plan, intervals_s=tuple(intervals), u_values=tuple(voltages), total_time_s=float(sum(intervals)))
        out[n] = simulate_plan(model, np.zeros(model.order), cut)[0]
    return out


def transition_candidates(trace: MirrorTrace, duration_s: float, demand_deg: float, model: LinearModel,
                          plan: Plan) -> dict[str, float | None]:
    """Arrival times (s) of the closed loop by three definitions, and its largest distance from the plan (deg).

    - ``first within 0.01 deg``: the first state sample within :data:`ARRIVAL_BAND_DEG` of the demand;
    - ``first at the demand``: the first state sample at or past the demand angle;
    - ``time_to_steady_s``: ``analyze``'s settling time (the residual against the held demand stays in
      its band for the rest of the record);
    - ``largest |angle - plan angle|``: over the plan's duration, against the plan from rest (deg).
    ``None`` when the loop never arrives.
    """
    angle = np.degrees(trace.angle)
    err = angle - demand_deg
    near = np.flatnonzero(np.abs(err) <= ARRIVAL_BAND_DEG)
    reached = np.flatnonzero(np.sign(demand_deg) * err >= 0.0)
    result = ClosedLoopResult(mirrors={trace.name: trace}, scan=None, duration_s=duration_s, dt_s=float(trace.t[1] - trace.t[0]))
    metrics = mirror_metrics(run_from_closedloop(result).mirrors[trace.name])
    during = trace.t <= plan.total_time_s
    distance = np.max(np.abs(trace.angle[during] - plan_angle(model, plan, trace.t[during])))
    return {
        "first within 0.01 deg": float(trace.t[near[0]]) if near.size else None,
        "first at the demand": float(trace.t[reached[0]]) if reached.size else None,
        "time_to_steady_s": metrics["time_to_steady_s"],
        "largest |angle - plan angle|": math.degrees(float(distance)),
    }

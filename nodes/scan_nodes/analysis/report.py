"""``analyze``'s results: every metric of a run, with its definition and the report figure it matches.

:func:`analyze_bag` reads only the bag; :func:`analyze_run` does the same for any
:class:`~scan_nodes.analysis.runs.Run` (the pure-core loop too). The result is a plain,
JSON-ready dict; :func:`format_summary` prints it for people and :func:`definitions_markdown`
gives the definitions block for the README. Angles are reported in degrees, times in s,
distances in m (SI inside, degrees at this edge only).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.analysis import metrics as mt
from scan_nodes.analysis.runs import MirrorRun, Run, run_from_bag
from scan_nodes.analysis.scan import DEFAULT_MIRROR_DISTANCE_M, ideal_points, scan_metrics

# key -> (unit, definition, the report's figures/sections it corresponds to)
DEFINITIONS: dict[str, tuple[str, str, str]] = {
    "steady_window": (
        "s",
        "The steady window: from the steady start (default 0.4 s, twice the report's '< 0.2 s' transition; "
        "moved to half the record when the record is shorter) over the largest whole number of demand periods "
        "that fits in the record. All 'steady' figures use only state samples in it.",
        "sections 6, 7.1, 7.2 ('transition to steady tracking lasts practically less than 0.2 s')",
    ),
    "phase_lag_deg": (
        "deg",
        "Steady phase lag of the output against the IDEAL sinusoid (the demand waveform without phase shift): "
        "ideal phase minus the phase of the least-squares sinusoid (at the demand frequency, with offset) fitted "
        "to the angle over the steady window, wrapped to (-180, 180]; positive = output later. Zero means the "
        "scan is phase-synchronised.",
        "Figures 79-82, 90, 92 (phase synchronisation); section 7.1/7.2",
    ),
    "phase_lag_vs_demand_deg": (
        "deg",
        "The same fit's phase lag against the DEMAND sinusoid (with its phase shift): phase_lag_deg + phase shift. "
        "This is the lead a controller needs; the report compensates it with 9.58/49.11 deg (7.2).",
        "section 7.1, 7.2 (phase shifts 9.58 and 49.11 deg)",
    ),
    "delay_s": ("s", "phase_lag_deg expressed as a time: lag / (360 f).", "Figures 90, 92"),
    "amplitude_error_deg": (
        "deg",
        "Amplitude of the fitted steady sinusoid minus the demand amplitude (|8.35| or |3.57| deg).",
        "Figures 90, 92; candidate for the small mirror's 'accuracy' figures of 5.1.2.2",
    ),
    "peak_excess_deg": (
        "deg",
        "Largest |angle| in the steady window minus the demand amplitude: how far the peaks overshoot.",
        "closest candidate for the 'accuracy' 0.0217 deg of 5.1.2.2 (see reproduce)",
    ),
    "error_vs_demand": (
        "deg",
        "angle(t) minus the held demand at t (the latest demand sample stamped <= t, what the controller aimed "
        "at), at every state sample: largest |.| and RMS, over the whole run and over the steady window. "
        "Includes the lag, so it is large for a sinusoid.",
        "Figures 47-60, 67-72 (output vs discretised demand); not the report's 'accuracy' (lag alone > 1 deg)",
    ),
    "error_vs_ideal": (
        "deg",
        "angle(t) minus the ideal sinusoid at t, over the steady window: largest |.| and RMS (what the scan sees).",
        "Figures 79-82, 90, 92",
    ),
    "lag_removed_error": (
        "deg",
        "angle(t) minus the ideal sinusoid delayed by the fitted lag, ideal(t - delay_s), over the steady window: "
        "largest |.| and RMS. The amplitude is not adjusted: this is amplitude error plus ripple.",
        "candidate for the 'accuracy' figures of 5.1.2.2 (see reproduce)",
    ),
    "fit_residual": (
        "deg",
        "angle(t) minus the fitted steady sinusoid, over the steady window: largest |.| and RMS (the ripple of "
        "the sliding mode alone).",
        "sliding mode of 4.2.3, 5.1.2",
    ),
    "time_to_steady_s": (
        "s",
        "First instant after which |angle - fitted steady sinusoid| (for a constant or square demand: "
        "|angle - held demand|) stays within the band for the rest of the record; band = max(1.5 x its largest "
        "value in the steady window, 0.01 deg). null when the last sample is outside the band.",
        "sections 6, 7.1, 7.2 and 8 ('less than 0.2 s', 'less than 0.1 s')",
    ),
    "saturated_share": (
        "1",
        "Fraction of the controller's commands (/<mirror>/command) flagged saturated, over the run and over "
        "the commands stamped in the steady window.",
        "control signal panels e) of Figures 36, 47-49, 89, 91 (bang-bang at +/- u0)",
    ),
    "sticking": (
        "count, s",
        "Sticking phases: maximal runs of consecutive state samples with stuck = true, each lasting from its "
        "first stuck sample to the next sliding sample (resolution one plant period): count, total time, count "
        "inside the steady window, and the phases (first 20).",
        "Figure 20 (3 phases under 5 cos), 31c, 47d, 48d, 65c, 66c ('only one sticking phase at the beginning')",
    ),
    "controller": (
        "s, count",
        "From /<mirror>/controller_status: wall-clock solve time (count, mean, median, 95th percentile, largest; "
        "not deterministic), number of statuses with fallback = true and with failed = true.",
        "section 7.2 (the number of problems solved grows with the sampling rate); no figure",
    ),
    "measurement_error": (
        "deg, A",
        "A sensed mirror's measurement (/<mirror>/measurement) minus the true state (/<mirror>/state) at the "
        "measurement's stamp, for the angle and the current, valid readings only: largest |.| and RMS over the run "
        "and over the measurements stamped in the steady window. With a latency it includes the delay.",
        "issue 18 (sensing); no report figure (the report's controllers read the true state)",
    ),
    "estimation_error": (
        "deg, deg/s, A",
        "A sensed mirror's estimate (/<mirror>/estimate) minus the true state at the estimate's stamp, for the "
        "angle, the velocity and the current: largest |.| and RMS over the run and over the estimates stamped in "
        "the steady window.",
        "issue 18 (sensing); no report figure",
    ),
    "scan_distance": (
        "m",
        "Distance in the vertical plane between each recorded scan point and the ideal point of the same instant "
        "(section-2 geometry fed with the two ideal sinusoids, at the recorded range, mirror distance "
        f"{DEFAULT_MIRROR_DISTANCE_M:.2f} m): "
        "RMS and largest over all points, per pass (pass k covers [(k-1) P, k P), P = half the large mirror's "
        "period = 200 ms; odd passes one way, even back) and in steady state (complete passes starting at or "
        "after the steady start).",
        "Figures 73-78 (section 6), 83-88 (7.1), 93-96 (7.2); Tables 9, 10 (withheld)",
    ),
    "geometry_check_m": (
        "m",
        "Largest distance between a recorded scan point and the geometry recomputed from its own recorded "
        "mirror angles and range: 0 up to rounding when the bag's geometry is the section-2 one.",
        "Table 2 geometry",
    ),
}

STICK_PHASES_LISTED = 20
PASSES_PRINTED = 20


def _deg(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else math.degrees(x)


def _stats_deg(error: np.ndarray) -> dict[str, float | None]:
    s = mt.ErrorStats.of(error)
    return {"max_deg": _deg(s.max_abs), "rms_deg": _deg(s.rms)}


def mirror_metrics(mirror: MirrorRun, steady_start_s: float = mt.DEFAULT_STEADY_START_S) -> dict[str, Any]:
    """Every tracking metric of one mirror (see :data:`DEFINITIONS`)."""
    d = mirror.demand
    t, angle = mirror.t_state, mirror.angle
    period = 1.0 / d.frequency_hz if d.frequency_hz > 0.0 else max(float(t[-1] - t[0]), 1e-9) / 2.0
    window = mt.steady_window(t, period, steady_start_s)
    held = mt.held_values(mirror.t_demand, mirror.demand_angle, t)
    out: dict[str, Any] = {
        "demand": {
            "waveform": d.waveform,
            "amplitude_deg": math.degrees(d.amplitude_rad),
            "frequency_hz": d.frequency_hz,
            "phase_shift_deg": math.degrees(d.phase_shift_rad),
            "sample_period_s": d.sample_period_s,
        },
        "samples": {"state": int(t.size), "demand": int(mirror.t_demand.size), "command": int(mirror.t_command.size)},
        "steady_window": {
            "start_s": float(t[window][0]) if window.any() else None,
            "end_s": float(t[window][-1]) if window.any() else None,
            "periods": round(float(t[window][-1] - t[window][0]) / period, 6) if window.any() else 0.0,
        },
        "error_vs_demand": {"run": _stats_deg(angle - held), "steady": _stats_deg((angle - held)[window])},
    }
    if d.is_sinusoid and window.sum() >= 3:
        ideal = d.ideal()
        tr = mt.sinusoid_tracking(t, angle, ideal, window)
        fitted = tr.fitted
        residual = angle - fitted(t)
        lag_vs_demand = mt.wrap_angle(d.demand_sinusoid().phase_rad - fitted.phase_rad)
        out.update(
            {
                "phase_lag_deg": math.degrees(tr.phase_lag_rad),
                "phase_lag_vs_demand_deg": math.degrees(lag_vs_demand),
                "delay_s": tr.delay_s,
                "amplitude_error_deg": math.degrees(tr.amplitude_error_rad),
                "offset_deg": math.degrees(tr.offset_rad),
                "peak_excess_deg": math.degrees(tr.peak_excess_rad),
                "error_vs_ideal": _stats_deg((angle - ideal(t))[window]),
                "lag_removed_error": _stats_deg(mt.lag_removed_error(t, angle, ideal, tr.delay_s)[window]),
                "fit_residual": _stats_deg(residual[window]),
            }
        )
    else:
        residual = angle - held
        out.update({k: None for k in ("phase_lag_deg", "phase_lag_vs_demand_deg", "delay_s", "amplitude_error_deg",
                                      "offset_deg", "peak_excess_deg", "error_vs_ideal", "lag_removed_error",
                                      "fit_residual")})
    finite = np.isfinite(residual)
    band = mt.steady_band(float(np.max(np.abs(residual[window & finite]))) if (window & finite).any() else 0.0)
    out["time_to_steady_s"] = mt.time_to_steady(t[finite], residual[finite], band)
    out["time_to_steady_band_deg"] = math.degrees(band)

    steady_start = out["steady_window"]["start_s"]
    steady_cmd = mirror.t_command >= (steady_start if steady_start is not None else np.inf) - mt.STAMP_TOLERANCE_S
    out["saturated_share"] = {"run": mt.share_true(mirror.saturated), "steady": mt.share_true(mirror.saturated[steady_cmd])}
    phases = mt.stick_phases(t, mirror.stuck)
    in_steady = [p for p in phases if steady_start is not None and p.end_s > steady_start]
    out["sticking"] = {
        "count": len(phases),
        "total_s": float(sum(p.duration_s for p in phases)),
        "steady_count": len(in_steady),
        "phases": [mt.as_dict(p) for p in phases[:STICK_PHASES_LISTED]],
    }
    out["controller"] = {
        "statuses": int(mirror.t_status.size),
        "solve_time": mt.solve_time_stats(mirror.solve_time),
        "fallbacks": int(np.count_nonzero(mirror.fallback)),
        "failures": int(np.count_nonzero(mirror.failed)),
    }
    out.update(_sensing_metrics(mirror, steady_start))
    return out


def _error_stats(error: np.ndarray, t: np.ndarray, steady_start: float | None, scale: float, unit: str) -> dict[str, Any]:
    steady = t >= (steady_start if steady_start is not None else np.inf) - mt.STAMP_TOLERANCE_S

    def stats(e: np.ndarray) -> dict[str, float | None]:
        s = mt.ErrorStats.of(e)
        return {f"max_{unit}": None if not math.isfinite(s.max_abs) else s.max_abs * scale,
                f"rms_{unit}": None if not math.isfinite(s.rms) else s.rms * scale}

    return {"run": stats(error), "steady": stats(error[steady])}


def _sensing_metrics(mirror: MirrorRun, steady_start: float | None) -> dict[str, Any]:
    """``measurement_error`` and ``estimation_error`` (see :data:`DEFINITIONS`), ``None`` for a mirror on its true state."""
    s = mirror.sensing
    if s is None:
        return {"measurement_error": None, "estimation_error": None}
    deg = math.degrees(1.0)
    t_state, tm, te = mirror.t_state, s.t_measurement, s.t_estimate
    return {
        "measurement_error": {
            "angle": _error_stats(mt.error_at_samples(tm, s.measured_angle, t_state, mirror.angle, s.angle_valid), tm, steady_start, deg, "deg"),
            "current": _error_stats(mt.error_at_samples(tm, s.measured_current, t_state, mirror.current, s.current_valid), tm, steady_start,
                                    1.0, "a"),
        },
        "estimation_error": {
            "angle": _error_stats(mt.error_at_samples(te, s.estimated_angle, t_state, mirror.angle), te, steady_start, deg, "deg"),
            "velocity": _error_stats(mt.error_at_samples(te, s.estimated_velocity, t_state, mirror.velocity), te, steady_start, deg,
                                     "deg_s"),
            "current": _error_stats(mt.error_at_samples(te, s.estimated_current, t_state, mirror.current), te, steady_start, 1.0, "a"),
        },
    }


def scan_summary(
    run: Run,
    steady_start_s: float = mt.DEFAULT_STEADY_START_S,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
) -> dict[str, Any] | None:
    """Scan-picture metrics (see ``scan_distance``), or ``None`` without scan points or sinusoids."""
    if run.scan is None or not {"large", "small"} <= set(run.mirrors):
        return None
    large, small = run.mirrors["large"].demand, run.mirrors["small"].demand
    if not (large.is_sinusoid and small.is_sinusoid):
        return None
    from scan_nodes.core.geometry import scan_point

    s = run.scan
    ranges = np.unique(s.range_m)
    if ranges.size != 1:
        raise ValueError(f"the scan points use {ranges.size} different ranges; the analysis needs one plane")
    range_m = float(ranges[0])
    x_id, y_id = ideal_points(s.t, large.ideal(), small.ideal(), range_m, mirror_distance_m)
    pass_duration = 0.5 / large.frequency_hz
    sm = scan_metrics(s.t, s.x, s.y, x_id, y_id, pass_duration, steady_start_s, record_end_s=run.duration_s)
    x_re, y_re = scan_point(s.large_angle, s.small_angle, range_m=range_m, mirror_distance_m=mirror_distance_m)
    return {
        "points": int(s.t.size),
        "range_m": range_m,
        "mirror_distance_m": mirror_distance_m,
        "pass_duration_s": pass_duration,
        "overall": {"rms_m": sm.overall.rms, "max_m": sm.overall.max_abs},
        "steady": {"rms_m": sm.steady.rms, "max_m": sm.steady.max_abs, "from_s": sm.steady_from_s},
        "passes": [mt.as_dict(p) for p in sm.passes],
        "geometry_check_m": float(np.max(np.hypot(np.asarray(x_re) - s.x, np.asarray(y_re) - s.y))),
    }


def analyze_run(
    run: Run,
    plots_dir: str | Path | None = None,
    steady_start_s: float = mt.DEFAULT_STEADY_START_S,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
) -> dict[str, Any]:
    """All metrics of ``run`` (and its plots in ``plots_dir`` when given)."""
    result: dict[str, Any] = {
        "source": run.source,
        "duration_s": run.duration_s,
        "steady_start_s": steady_start_s,
        "mirrors": {m: mirror_metrics(mr, steady_start_s) for m, mr in run.mirrors.items()},
        "scan": scan_summary(run, steady_start_s, mirror_distance_m),
        "definitions": {k: {"unit": u, "definition": dfn, "report": rep} for k, (u, dfn, rep) in DEFINITIONS.items()},
    }
    if plots_dir is not None:
        from scan_nodes.analysis.plots import plot_run

        result["plots"] = [str(p) for p in plot_run(run, plots_dir, mirror_distance_m=mirror_distance_m)]
    return result


def analyze_bag(
    path: str | Path,
    plots_dir: str | Path | None = None,
    steady_start_s: float = mt.DEFAULT_STEADY_START_S,
    mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M,
) -> dict[str, Any]:
    """All metrics of the bag at ``path``, read from the bag alone; plots go to ``plots_dir``."""
    return analyze_run(run_from_bag(path), plots_dir, steady_start_s, mirror_distance_m)


def _f(x: Any, fmt: str = ".4f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def format_summary(result: dict[str, Any]) -> str:
    """A readable text summary of an :func:`analyze_bag` result (definitions: see --json)."""
    lines = [f"analysis of {result['source']}  (duration {result['duration_s']:.3f} s, steady start {result['steady_start_s']} s)"]
    for m, r in result["mirrors"].items():
        d, w = r["demand"], r["steady_window"]
        lines.append(
            f"[{m}] demand {d['waveform']} {d['amplitude_deg']:+.4g} deg {d['frequency_hz']:g} Hz, "
            f"shift {d['phase_shift_deg']:.4g} deg, sampled every {d['sample_period_s'] * 1e3:g} ms; "
            f"steady window {_f(w['start_s'], '.3f')}-{_f(w['end_s'], '.3f')} s ({w['periods']:g} periods)"
        )
        if r["phase_lag_deg"] is not None:
            lines.append(
                f"  phase lag vs ideal {r['phase_lag_deg']:+.3f} deg ({r['delay_s'] * 1e3:+.3f} ms), vs demand "
                f"{r['phase_lag_vs_demand_deg']:+.3f} deg; amplitude error {r['amplitude_error_deg']:+.4f} deg; "
                f"peak excess {r['peak_excess_deg']:+.4f} deg"
            )
            lines.append(
                f"  error vs ideal (steady) max {_f(r['error_vs_ideal']['max_deg'])} rms {_f(r['error_vs_ideal']['rms_deg'])} deg; "
                f"lag removed max {_f(r['lag_removed_error']['max_deg'])} rms {_f(r['lag_removed_error']['rms_deg'])} deg; "
                f"ripple max {_f(r['fit_residual']['max_deg'])} deg"
            )
        e = r["error_vs_demand"]
        lines.append(
            f"  error vs held demand: run max {_f(e['run']['max_deg'])} rms {_f(e['run']['rms_deg'])} deg, "
            f"steady max {_f(e['steady']['max_deg'])} rms {_f(e['steady']['rms_deg'])} deg"
        )
        st, c = r["sticking"], r["controller"]
        lines.append(
            f"  time to steady {_f(r['time_to_steady_s'], '.3f')} s (band {r['time_to_steady_band_deg']:.4f} deg); "
            f"saturated {_f(r['saturated_share']['run'], '.3f')} of commands (steady {_f(r['saturated_share']['steady'], '.3f')}); "
            f"sticking {st['count']} phases, {st['total_s'] * 1e3:.2f} ms total, {st['steady_count']} in steady state"
        )
        if r.get("estimation_error") is not None:
            me, ee = r["measurement_error"], r["estimation_error"]

            def pair(block: dict[str, Any], unit: str, fmt: str = ".2e") -> str:
                run, steady = block["run"], block["steady"]
                return (f"run rms {_f(run[f'rms_{unit}'], fmt)} max {_f(run[f'max_{unit}'], fmt)}, "
                        f"steady rms {_f(steady[f'rms_{unit}'], fmt)} max {_f(steady[f'max_{unit}'], fmt)}")

            lines.append(f"  measurement error: angle {pair(me['angle'], 'deg')} deg; current {pair(me['current'], 'a')} A")
            lines.append(f"  estimation error:  angle {pair(ee['angle'], 'deg')} deg; current {pair(ee['current'], 'a')} A")
            lines.append(f"                     velocity {pair(ee['velocity'], 'deg_s')} deg/s")
        sv = c["solve_time"]
        lines.append(
            f"  controller: {c['statuses']} statuses, solve time mean {_f(sv['mean_s'] * 1e6 if sv['count'] else None, '.1f')} us "
            f"p95 {_f(sv['p95_s'] * 1e6 if sv['count'] else None, '.1f')} us max {_f(sv['max_s'] * 1e6 if sv['count'] else None, '.1f')} us; "
            f"{c['fallbacks']} fallbacks, {c['failures']} failures"
        )
    s = result["scan"]
    if s is not None:
        lines.append(
            f"[scan] {s['points']} points at {s['range_m']:g} m: distance to ideal pattern rms {s['overall']['rms_m']:.3f} m "
            f"max {s['overall']['max_m']:.3f} m; steady (from {_f(s['steady']['from_s'], '.1f')} s) rms {_f(s['steady']['rms_m'], '.3f')} m "
            f"max {_f(s['steady']['max_m'], '.3f')} m; geometry check {s['geometry_check_m']:.2e} m"
        )
        for p in s["passes"][:PASSES_PRINTED]:
            lines.append(
                f"  pass {p['number']:3d} ({p['parity']:4s}) {p['start_s']:.1f}-{p['end_s']:.1f} s: rms {p['rms_m']:.3f} m "
                f"max {p['max_m']:.3f} m{'' if p['complete'] else '  (incomplete)'}"
            )
    if s is not None and len(s["passes"]) > PASSES_PRINTED:
        lines.append(f"  ... {len(s['passes']) - PASSES_PRINTED} more passes in --json")
    if result.get("plots"):
        lines.append("plots: " + ", ".join(result["plots"]))
    return "\n".join(lines)


def definitions_markdown() -> str:
    """The metric definitions as a markdown table (for the README)."""
    rows = ["| metric | unit | definition | report |", "|---|---|---|---|"]
    esc = lambda text: text.replace("|", "\\|")  # noqa: E731 -- a literal | would end the cell
    rows += [f"| `{k}` | {esc(u)} | {esc(dfn)} | {esc(rep)} |" for k, (u, dfn, rep) in DEFINITIONS.items()]
    return "\n".join(rows)

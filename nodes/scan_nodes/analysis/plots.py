"""PNG figures of a run, matching the report's figures (matplotlib, Agg backend, no display).

Each ``plot_*`` function writes one PNG and returns ``(path, data)`` where ``data`` holds the
exact arrays it drew (label -> array), so tests can compare the picture's content with the
bag. Angles are drawn in degrees, distances in m, times in s.

- :func:`plot_scan_passes`: scan picture in the vertical plane, odd or even passes, against the
  ideal pass (report Figures 77-78, 87-88, 95-96);
- :func:`plot_mirror_tracking`: angle vs held demand vs ideal sinusoid (Figures 79-82, 90, 92);
- :func:`plot_voltage_current`: LAT voltage and current (panels d, e of Figures 89, 91);
- :func:`plot_friction`: friction torque, velocity and stick flag (Figure 20, panels c of 89, 91);
- :func:`plot_scan_comparison`: two runs' scan pictures side by side (e.g. without and with the
  automatic phase shift; Figures 77 vs 87).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: never needs a display
import matplotlib.pyplot as plt  # noqa: E402 - imported after matplotlib.use("Agg")
import numpy as np  # noqa: E402 - imported after matplotlib.use("Agg")

from scan_nodes.analysis.metrics import held_values  # noqa: E402 - imported after matplotlib.use("Agg")
from scan_nodes.analysis.runs import MirrorRun, Run  # noqa: E402 - imported after matplotlib.use("Agg")
from scan_nodes.analysis.scan import DEFAULT_MIRROR_DISTANCE_M, ideal_points, pass_numbers  # noqa: E402 - imported after matplotlib.use("Agg")

PlotData = dict[str, Any]
DPI = 110
MAX_PASSES_DRAWN = 15  # the report draws up to 15 odd and 15 even passes (Figures 93-96)
MIN_PASS_POINTS = 3


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _scan_pass_data(run: Run, parity: str, mirror_distance_m: float) -> PlotData:
    if parity not in ("odd", "even"):
        raise ValueError(f"parity must be 'odd' or 'even', got {parity!r}")
    if run.scan is None or not {"large", "small"} <= set(run.mirrors):
        raise ValueError("plot_scan_passes needs scan points and both mirrors in the run")
    s = run.scan
    large, small = run.mirrors["large"].demand, run.mirrors["small"].demand
    pass_duration = 0.5 / large.frequency_hz
    numbers = pass_numbers(s.t, pass_duration)
    # A pass with fewer than MIN_PASS_POINTS points (the record's end opening a new pass) is left out.
    counts = {int(k): int(np.sum(numbers == k)) for k in np.unique(numbers)}
    wanted = [k for k, c in counts.items() if (k % 2 == 1) == (parity == "odd") and c >= MIN_PASS_POINTS][:MAX_PASSES_DRAWN]
    data: PlotData = {"passes": {}}
    for k in wanted:
        mask = numbers == k
        data["passes"][int(k)] = {"t": s.t[mask], "x": s.x[mask], "y": s.y[mask]}
    # The ideal pass of this parity: pass 1 (odd) or 2 (even), finely for the line and at the
    # scan instants of that pass for the points.
    first = 1 if parity == "odd" else 2
    scan_dt = float(np.median(np.diff(s.t))) if s.t.size > 1 else 0.004
    t_pts = (first - 1) * pass_duration + np.arange(0.0, pass_duration + 0.5 * scan_dt, scan_dt)
    t_line = np.linspace((first - 1) * pass_duration, first * pass_duration, 801)
    range_m = float(np.median(s.range_m))
    data["ideal_line"] = dict(zip(("x", "y"), ideal_points(t_line, large.ideal(), small.ideal(), range_m, mirror_distance_m), strict=True))
    data["ideal_points"] = dict(zip(("x", "y"), ideal_points(t_pts, large.ideal(), small.ideal(), range_m, mirror_distance_m), strict=True))
    data["range_m"] = range_m
    return data


def _draw_scan(ax: plt.Axes, data: PlotData, parity: str, title: str) -> None:
    ax.plot(data["ideal_line"]["x"], data["ideal_line"]["y"], "-", color="0.6", lw=2.5, label=f"ideal {parity} pass")
    ax.plot(data["ideal_points"]["x"], data["ideal_points"]["y"], "o", mfc="none", mec="0.4", ms=6, label="ideal points")
    for i, (k, p) in enumerate(data["passes"].items()):
        # The first pass (the transient) in black; the cycle's colours for the rest.
        style: dict[str, Any] = {"color": "k", "lw": 1.6} if i == 0 else {"color": f"C{i % 10}", "lw": 0.9}
        ax.plot(p["x"], p["y"], "-o", ms=2.5, label=f"pass {k}" if i < 6 else None, **style)
    ax.set_xlabel("horizontal position x [m]")
    ax.set_ylabel("vertical position y [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", ncol=2)


def plot_scan_passes(
    run: Run, parity: str, path: str | Path, mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M
) -> tuple[Path, PlotData]:
    """Recorded odd or even passes in the vertical plane over the ideal pass (Figures 87-88, 95-96)."""
    data = _scan_pass_data(run, parity, mirror_distance_m)
    fig, ax = plt.subplots(figsize=(9, 5.5))
    _draw_scan(ax, data, parity, f"Scan at range {data['range_m']:g} m, {parity} passes (first drawn in black)")
    return _save(fig, Path(path)), data


def plot_scan_comparison(
    runs: list[Run], labels: list[str], parity: str, path: str | Path, mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M
) -> tuple[Path, list[PlotData]]:
    """The same parity of passes for several runs side by side (e.g. phase shift off / auto)."""
    if len(runs) != len(labels) or not runs:
        raise ValueError(f"need one label per run, got {len(runs)} runs and {len(labels)} labels")
    datas = [_scan_pass_data(r, parity, mirror_distance_m) for r in runs]
    fig, axes = plt.subplots(1, len(runs), figsize=(7.5 * len(runs), 5.5), sharex=True, sharey=True, squeeze=False)
    for ax, data, label in zip(axes[0], datas, labels, strict=True):
        _draw_scan(ax, data, parity, f"{label}: {parity} passes at {data['range_m']:g} m")
    return _save(fig, Path(path)), datas


def _windows(mirror: MirrorRun) -> list[tuple[float, float]]:
    """Two consecutive windows of 1.5 demand periods each (like Figures 90 and 92)."""
    t_end = float(mirror.t_state[-1])
    span = 1.5 / mirror.demand.frequency_hz if mirror.demand.frequency_hz > 0 else t_end / 2
    return [(0.0, min(span, t_end)), (min(span, t_end), min(2 * span, t_end))]


def plot_mirror_tracking(mirror: MirrorRun, path: str | Path) -> tuple[Path, PlotData]:
    """Angle, held demand and ideal sinusoid in degrees, two time windows (Figures 90, 92)."""
    t = mirror.t_state
    data: PlotData = {
        "t": t,
        "angle_deg": np.degrees(mirror.angle),
        "held_demand_deg": np.degrees(held_values(mirror.t_demand, mirror.demand_angle, t)),
        "ideal_deg": np.degrees(mirror.demand.ideal()(t)) if mirror.demand.is_sinusoid else None,
    }
    windows = _windows(mirror)
    fig, axes = plt.subplots(len(windows), 1, figsize=(10, 6.5), squeeze=False)
    for ax, (a, b) in zip(axes[:, 0], windows, strict=True):
        m = (t >= a) & (t <= b)
        ax.step(t[m], data["held_demand_deg"][m], where="post", color="tab:orange", lw=1.0, label="held demand")
        if data["ideal_deg"] is not None:
            ax.plot(t[m], data["ideal_deg"][m], "--", color="0.4", lw=1.2, label="ideal sinusoid")
        ax.plot(t[m], data["angle_deg"][m], color="tab:blue", lw=1.2, label="output angle")
        ax.set_xlim(a, b if b > a else a + 1e-3)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{mirror.name} mirror angle [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    d = mirror.demand
    axes[0, 0].set_title(
        f"{mirror.name} mirror: {d.waveform} {math.degrees(d.amplitude_rad):+.4g} deg, {d.frequency_hz:g} Hz, "
        f"shift {math.degrees(d.phase_shift_rad):.4g} deg"
    )
    return _save(fig, Path(path)), data


def plot_voltage_current(mirror: MirrorRun, path: str | Path) -> tuple[Path, PlotData]:
    """The voltage the plant applied and the LAT current (panels d, e of Figures 89, 91)."""
    data: PlotData = {"t": mirror.t_state, "voltage_v": mirror.voltage, "current_a": mirror.current}
    fig, (ax_u, ax_i) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax_u.step(data["t"], data["voltage_v"], where="pre", lw=0.8, color="tab:purple")
    ax_u.set_ylabel("LAT voltage u [V]")
    ax_u.set_title(f"{mirror.name} mirror: control signal and current")
    ax_i.plot(data["t"], data["current_a"], lw=0.8, color="tab:green")
    ax_i.set_ylabel("LAT current i [A]")
    ax_i.set_xlabel("time [s]")
    for ax in (ax_u, ax_i):
        ax.grid(True, alpha=0.3)
    return _save(fig, Path(path)), data


def plot_friction(mirror: MirrorRun, path: str | Path) -> tuple[Path, PlotData]:
    """Coulomb friction torque, angular velocity and the stick flag (Figure 20)."""
    data: PlotData = {
        "t": mirror.t_state,
        "friction_torque_nm": mirror.friction_torque,
        "velocity_rad_s": mirror.velocity,
        "stuck": mirror.stuck.astype(float),
    }
    fig, (ax_f, ax_s) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    ax_f.plot(data["t"], data["friction_torque_nm"], lw=0.9, color="tab:red", label="friction torque T_CF [N m]")
    ax_f.set_ylabel("friction torque T_CF [N m]")
    ax_v = ax_f.twinx()
    ax_v.plot(data["t"], data["velocity_rad_s"], lw=0.7, color="tab:blue", alpha=0.7, label="velocity [rad/s]")
    ax_v.set_ylabel("angular velocity [rad/s]")
    ax_f.set_title(f"{mirror.name} mirror: Coulomb friction and sticking")
    ax_f.legend(loc="upper left", fontsize=8)
    ax_v.legend(loc="upper right", fontsize=8)
    ax_s.step(data["t"], data["stuck"], where="post", color="k", lw=0.9)
    ax_s.set_ylim(-0.1, 1.1)
    ax_s.set_yticks([0, 1])
    ax_s.set_ylabel("stuck flag [-]")
    ax_s.set_xlabel("time [s]")
    for ax in (ax_f, ax_s):
        ax.grid(True, alpha=0.3)
    return _save(fig, Path(path)), data


def plot_run(run: Run, plots_dir: str | Path, mirror_distance_m: float = DEFAULT_MIRROR_DISTANCE_M) -> list[Path]:
    """Every figure of ``run`` into ``plots_dir``; returns the files written."""
    out = Path(plots_dir)
    paths: list[Path] = []
    for name, mirror in run.mirrors.items():
        paths.append(plot_mirror_tracking(mirror, out / f"{name}_tracking.png")[0])
        paths.append(plot_voltage_current(mirror, out / f"{name}_voltage_current.png")[0])
        paths.append(plot_friction(mirror, out / f"{name}_friction.png")[0])
    if run.scan is not None and {"large", "small"} <= set(run.mirrors) and all(
        m.demand.is_sinusoid for m in run.mirrors.values()
    ):
        for parity in ("odd", "even"):
            paths.append(plot_scan_passes(run, parity, out / f"scan_{parity}_passes.png", mirror_distance_m)[0])
    return paths

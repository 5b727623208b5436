"""Plots are written, are non-empty PNGs, and draw exactly the run's data."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from scan_nodes.analysis import plots
from scan_nodes.analysis.metrics import held_values
from scan_nodes.analysis.runs import DemandDescription, MirrorRun, Run, ScanRun
from scan_nodes.core.geometry import scan_point

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
T = np.arange(0, 2001) * 1e-4  # 0 .. 0.2 s ... extended below for the scan
LARGE = DemandDescription("cosine", math.radians(8.35), 2.5, 0.0, 0.004)
SMALL = DemandDescription("sine", math.radians(-3.57), 20.0, math.radians(10.0), 0.004)


def _mirror(name: str, demand: DemandDescription, t: np.ndarray) -> MirrorRun:
    t_d = t[::40]
    angle = demand.ideal()(t - 0.001)
    return MirrorRun(
        name=name, demand=demand, t_demand=t_d, demand_angle=demand.demand_sinusoid()(t_d), t_state=t, angle=angle,
        velocity=np.gradient(angle, t), current=0.1 * np.sin(50 * t), voltage=np.where(np.sin(300 * t) > 0, 20.0, -20.0),
        friction_torque=0.1 * np.sign(np.gradient(angle, t)), stuck=t < 0.0005, t_command=t, command_voltage=np.zeros(t.size),
        saturated=np.ones(t.size, dtype=bool),
    )


@pytest.fixture(scope="module")
def run() -> Run:
    t = np.arange(0, 8001) * 1e-4  # 0 .. 0.8 s: four passes
    large, small = _mirror("large", LARGE, t), _mirror("small", SMALL, t)
    ts = t[::40]
    la, sa = large.angle[::40], small.angle[::40]
    x, y = scan_point(la, sa, 200.0)
    return Run({"large": large, "small": small}, ScanRun(ts, x, y, np.full(ts.size, 200.0), la, sa), "synthetic", 0.8)


def _is_png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 10_000 and path.read_bytes()[:8] == PNG_MAGIC


def test_tracking_plot_draws_bag_arrays(run: Run, tmp_path: Path) -> None:
    m = run.mirrors["small"]
    path, data = plots.plot_mirror_tracking(m, tmp_path / "small.png")
    assert _is_png(path)
    np.testing.assert_array_equal(data["angle_deg"], np.degrees(m.angle))
    np.testing.assert_array_equal(data["held_demand_deg"], np.degrees(held_values(m.t_demand, m.demand_angle, m.t_state)))
    # The ideal curve has no phase shift; the held demand has it.
    np.testing.assert_allclose(data["ideal_deg"], np.degrees(SMALL.ideal()(m.t_state)))


@pytest.fixture()
def figures(monkeypatch: pytest.MonkeyPatch) -> list:
    """The matplotlib figures the plot functions save, kept for inspection."""
    saved = []
    original = plots._save

    def keep(fig, path):
        saved.append(fig)
        return original(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return saved


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the PNG's IHDR chunk (bytes 16..24)."""
    data = path.read_bytes()
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def pixels_of(path: Path, colour: str) -> int:
    """How many pixels of the PNG are within a small distance of ``colour``."""
    import matplotlib.colors
    import matplotlib.image

    image = matplotlib.image.imread(path)[..., :3]
    target = np.array(matplotlib.colors.to_rgb(colour))
    return int(np.sum(np.max(np.abs(image - target), axis=-1) < 0.05))


def test_voltage_and_friction_plots_draw_the_closed_form_signals(run: Run, tmp_path: Path, figures: list) -> None:
    """The curves on the figure are compared with the fixture's closed forms, recomputed here."""
    m = run.mirrors["large"]
    t = np.arange(0, 8001) * 1e-4
    path_u, _ = plots.plot_voltage_current(m, tmp_path / "u.png")
    path_f, _ = plots.plot_friction(m, tmp_path / "f.png")
    (ax_u, ax_i), (ax_f, ax_s, _) = figures[0].axes, figures[1].axes
    voltage, current = ax_u.get_lines()[0], ax_i.get_lines()[0]
    np.testing.assert_array_equal(voltage.get_xdata(), t)
    np.testing.assert_array_equal(voltage.get_ydata(), np.where(np.sin(300 * t) > 0, 20.0, -20.0))
    assert voltage.get_drawstyle() == "steps-pre"  # the voltage is held over each plant step
    np.testing.assert_allclose(current.get_ydata(), 0.1 * np.sin(50 * t), rtol=0, atol=1e-15)
    assert (ax_u.get_ylabel(), ax_i.get_ylabel()) == ("LAT voltage u [V]", "LAT current i [A]")
    assert set(np.unique(ax_f.get_lines()[0].get_ydata())) <= {-0.1, 0.0, 0.1}
    stuck = ax_s.get_lines()[0].get_ydata()
    # t < 0.5 ms is stuck: the samples 0, 0.1, ..., 0.4 ms, five of them.
    assert stuck[:6].tolist() == [1.0, 1.0, 1.0, 1.0, 1.0, 0.0] and stuck.sum() == 5
    assert ax_s.get_ylim() == (-0.1, 1.1)
    # 10 x 6 in at 110 dpi; the lines are in the picture in their colours.
    assert png_size(path_u) == png_size(path_f) == (1100, 660)
    # (Thresholds about half the counts drawn: 7166 purple, 1115 green, 968 red pixels.)
    assert pixels_of(path_u, "tab:purple") > 3000 and pixels_of(path_u, "tab:green") > 500
    assert pixels_of(path_f, "tab:red") > 400


def test_the_colour_check_sees_a_curve_that_is_not_drawn(run: Run, tmp_path: Path) -> None:
    """The pixel count above can fail: an all-NaN voltage draws no purple at all."""
    m = run.mirrors["large"]
    blank = dataclasses.replace(m, voltage=np.full(m.voltage.size, np.nan))
    path, _ = plots.plot_voltage_current(blank, tmp_path / "blank.png")
    assert pixels_of(path, "tab:purple") == 0 and pixels_of(path, "tab:green") > 500


def test_scan_pass_plots_split_passes(run: Run, tmp_path: Path) -> None:
    path, odd = plots.plot_scan_passes(run, "odd", tmp_path / "odd.png")
    assert _is_png(path)
    assert sorted(odd["passes"]) == [1, 3]  # t = 0.8 s opens pass 5 with one point: not drawn
    np.testing.assert_array_equal(odd["passes"][3]["x"], run.scan.x[(run.scan.t >= 0.4 - 1e-12) & (run.scan.t < 0.6 - 1e-12)])
    _, even = plots.plot_scan_passes(run, "even", tmp_path / "even.png")
    assert sorted(even["passes"]) == [2, 4]
    # The ideal even pass starts where the large mirror is at -8.35 deg: x = -60 m (Table 2, t = 0.2 s).
    assert even["ideal_line"]["x"][0] == pytest.approx(-60.0, abs=0.005)
    with pytest.raises(ValueError, match="parity"):
        plots.plot_scan_passes(run, "third", tmp_path / "x.png")


def test_plot_run_writes_all(run: Run, tmp_path: Path) -> None:
    paths = plots.plot_run(run, tmp_path / "plots")
    assert len(paths) == 8 and all(_is_png(p) for p in paths)


def test_scan_comparison_pair(run: Run, tmp_path: Path) -> None:
    path, datas = plots.plot_scan_comparison([run, run], ["a", "b"], "odd", tmp_path / "cmp.png")
    assert _is_png(path) and len(datas) == 2

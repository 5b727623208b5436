"""``analyze`` on a bag of a short real run agrees with the values computed from the core directly."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import folder_state

from scan_nodes.analysis.bagexport import write_closedloop_bag
from scan_nodes.analysis.report import analyze_bag, analyze_run, format_summary
from scan_nodes.analysis.runs import run_from_bag, run_from_closedloop
from scan_nodes.cli import analyze as analyze_cli
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand
from scan_nodes.core.geometry import scan_point

DURATION_S = 0.8  # two large-mirror periods: a steady window of one period from 0.4 s


@pytest.fixture(scope="module")
def core_result():
    cfg = ScenarioConfig(
        mirrors={
            "large": MirrorScenario(default_demand("large"), ControllerConfig("large", control_period_s=0.004), plant_period_s=0.0005),
            "small": MirrorScenario(default_demand("small"), ControllerConfig("small", control_period_s=0.001), plant_period_s=0.0005),
        },
        duration_s=DURATION_S,
    )
    return simulate(cfg, keep_decisions=True)


@pytest.fixture(scope="module")
def bag(core_result, tmp_path_factory) -> Path:
    return write_closedloop_bag(core_result, tmp_path_factory.mktemp("bags") / "run")


def test_bag_run_equals_core_arrays(core_result, bag: Path) -> None:
    run = run_from_bag(bag)
    for name, tr in core_result.mirrors.items():
        m = run.mirrors[name]
        np.testing.assert_array_equal(m.angle, tr.angle)
        np.testing.assert_array_equal(m.t_state, tr.t)
        np.testing.assert_array_equal(m.saturated, tr.saturated)
        np.testing.assert_array_equal(m.demand_angle, tr.demand_samples)
    np.testing.assert_array_equal(run.scan.x, core_result.scan.x)


def test_analyze_bag_equals_core_analysis(core_result, bag: Path) -> None:
    from_bag = analyze_bag(bag)
    from_core = analyze_run(run_from_closedloop(core_result))
    for name in ("large", "small"):
        a, b = from_bag["mirrors"][name], from_core["mirrors"][name]
        # Solve times are wall-clock, but they travel through the bag unchanged.
        assert a == b
    assert from_bag["scan"] == from_core["scan"]


def test_metrics_match_direct_core_computation(core_result, bag: Path) -> None:
    r = analyze_bag(bag)
    for name in ("large", "small"):
        tr = core_result.mirrors[name]
        cfg = tr.demand_config
        period = 1.0 / cfg.frequency_hz
        w = (tr.t >= 0.4 - 1e-12) & (tr.t <= 0.4 + math.floor(0.4 / period + 1e-9) * period + 1e-12)
        # Direct fit: angle ~ c + a cos(wt) + b sin(wt); compare with the ideal cfg.angle at phase shift 0.
        om = 2 * np.pi * cfg.frequency_hz
        basis = np.column_stack([np.ones(w.sum()), np.cos(om * tr.t[w]), np.sin(om * tr.t[w])])
        coef = np.linalg.lstsq(basis, tr.angle[w], rcond=None)[0]
        ideal = np.column_stack([np.ones(w.sum()), np.cos(om * tr.t[w]), np.sin(om * tr.t[w])])
        ideal_coef = np.linalg.lstsq(ideal, cfg.angle(tr.t[w]), rcond=None)[0]
        # a cos + b sin = R cos(wt - atan2(b, a)): lag = ideal phase - output phase.
        lag = math.degrees(math.atan2(coef[2], coef[1]) - math.atan2(ideal_coef[2], ideal_coef[1]))
        lag = (lag + 180.0) % 360.0 - 180.0
        assert r["mirrors"][name]["phase_lag_deg"] == pytest.approx(lag, abs=1e-9)
        assert r["mirrors"][name]["amplitude_error_deg"] == pytest.approx(
            math.degrees(math.hypot(coef[1], coef[2])) - abs(cfg.amplitude_deg), abs=1e-9
        )
        err = tr.angle - tr.demand
        assert r["mirrors"][name]["error_vs_demand"]["run"]["max_deg"] == pytest.approx(math.degrees(np.max(np.abs(err))))
        # Stick phases counted by a plain loop (a second implementation, not stick_phases):
        # a phase starts at a stuck sample after a sliding one and ends at the next sliding
        # sample (or at the last sample if it is still stuck).
        starts, total = [], 0.0
        for i, stuck in enumerate(tr.stuck):
            if stuck and (i == 0 or not tr.stuck[i - 1]):
                starts.append(i)
            if not stuck and i > 0 and tr.stuck[i - 1]:
                total += tr.t[i] - tr.t[starts[-1]]
        if tr.stuck[-1]:
            total += tr.t[-1] - tr.t[starts[-1]]
        sticking = r["mirrors"][name]["sticking"]
        assert sticking["count"] == len(starts) and starts[0] == 0  # both mirrors start stuck
        assert sticking["total_s"] == pytest.approx(total, rel=1e-12)
        assert sticking["phases"][0]["start_s"] == 0.0
        assert r["mirrors"][name]["saturated_share"]["run"] == pytest.approx(np.mean(tr.saturated))
    s = core_result.scan
    x_id, y_id = scan_point(default_demand("large").angle(s.t), default_demand("small").angle(s.t), 200.0, 0.30)
    d = np.hypot(s.x - x_id, s.y - y_id)
    assert r["scan"]["overall"]["max_m"] == pytest.approx(np.max(d), rel=1e-12)
    assert r["scan"]["overall"]["rms_m"] == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-12)


def test_cli_json_and_plots(bag: Path, tmp_path: Path, capsys) -> None:
    out_json, out_plots = tmp_path / "m.json", tmp_path / "plots"
    assert analyze_cli.main([str(bag), "--json", str(out_json), "--plots", str(out_plots)]) == 0
    printed = capsys.readouterr().out
    assert "[large]" in printed and "[scan]" in printed
    data = json.loads(out_json.read_text())
    assert set(data["mirrors"]) == {"large", "small"} and "definitions" in data
    assert all(d["definition"] and d["report"] for d in data["definitions"].values())
    assert len(list(out_plots.glob("*.png"))) == 8


def test_cli_analyses_a_truncated_bag_without_writing_into_it(bag: Path, tmp_path: Path,
                                                              capsys) -> None:
    from scan_nodes.bag import repair_bag

    killed = tmp_path / "killed" / bag.name
    shutil.copytree(bag, killed)
    (killed / "metadata.yaml").unlink()
    mcap = next(killed.glob("*.mcap"))
    os.truncate(mcap, int(mcap.stat().st_size * 0.8))
    before = folder_state(killed.parent)
    out_json = tmp_path / "m.json"
    assert analyze_cli.main([str(killed), "--json", str(out_json)]) == 0
    captured = capsys.readouterr()
    assert folder_state(killed.parent) == before
    assert "is incomplete" in captured.err and "the bag is not changed" in captured.err
    assert f"analysis of {killed}" in captured.out
    # The analysis is that of the bag `bag repair` makes of it.
    repair_bag(killed)
    assert json.loads(out_json.read_text())["mirrors"] == json.loads(json.dumps(
        analyze_cli._json_ready(analyze_bag(killed)["mirrors"])))


def test_cli_on_random_bytes_gives_the_diagnosis_of_bag_repair(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli import bag as bag_cli

    folder = tmp_path / "x"
    folder.mkdir()
    (folder / "x.mcap").write_bytes(np.random.default_rng(7).bytes(4096))
    assert bag_cli.main(["repair", str(folder / "x.mcap")]) == 2
    repair_says = capsys.readouterr().err.removeprefix("scanner bag repair: error: ")
    assert "is not an MCAP file" in repair_says
    assert analyze_cli.main([str(folder / "x.mcap")]) == 1
    assert capsys.readouterr().err == f"scanner analyze: {repair_says}"


def test_cli_on_invalid_metadata_is_one_line(bag: Path, tmp_path: Path, capsys) -> None:
    broken = tmp_path / bag.name
    shutil.copytree(bag, broken)
    (broken / "metadata.yaml").write_text("this: is: not [valid yaml")
    assert analyze_cli.main([str(broken)]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1
    assert err.startswith(f"scanner analyze: {broken / 'metadata.yaml'} is not valid YAML")
    assert f"`./scanner bag repair {broken}` rebuilds it" in err


def test_cli_errors_and_definitions(tmp_path: Path, capsys) -> None:
    assert analyze_cli.main([str(tmp_path / "missing")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert analyze_cli.main(["--definitions"]) == 0
    assert "| `phase_lag_deg` |" in capsys.readouterr().out


def test_format_summary_mentions_every_mirror(core_result) -> None:
    text = format_summary(analyze_run(run_from_closedloop(core_result)))
    assert "phase lag" in text and "pass   1" in text

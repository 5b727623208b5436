"""Replaying a recorded bag: states from the bag into scan_geometry give the recorded points;
``./scanner replay BAG --rate 0`` republishes every message and reports the counts."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

STEP_S = 1e-3  # section 6's engine step (the small mirror's control period)


@pytest.fixture(scope="module")
def section6_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    bag = tmp_path_factory.mktemp("replay") / "section6"
    run_in_process(scenario("section6").spec.with_overrides({}, 0.1), str(bag))
    return bag


def replay_into_geometry(bag: Path, geometry_args: list[str]) -> list:
    from rclpy.node import Node

    from scan_msgs.msg import ScanPoint
    from scan_nodes.nodes.common import GRAPH_QOS
    from scan_nodes.nodes.scan_geometry import ScanGeometryNode
    from scan_nodes.sim.engine import LockstepExecutor
    from scan_nodes.sim.inprocess import private_context
    from scan_nodes.sim.replay import BagPlayer

    sim_time = ["--ros-args", "-p", "use_sim_time:=true"]
    points: list = []
    with private_context() as context:
        executor = LockstepExecutor(context=context)
        player = BagPlayer(str(bag), ["/large/state", "/small/state"], context=context, cli_args=sim_time)
        geometry = ScanGeometryNode(context=context, cli_args=sim_time + geometry_args)
        collector = Node("collector", context=context, cli_args=sim_time)
        collector.create_subscription(ScanPoint, "/scan/point", points.append, GRAPH_QOS)
        player.drive_with_timer(STEP_S)
        try:
            for node in (player, geometry, collector):  # the player where the plants were
                executor.add_node(node)
            k = 0
            while player.next_time_ns is not None:
                executor.step(k * int(STEP_S * 1e9))
                k += 1
            executor.drain()
            assert player.published == {"/large/state": 26, "/small/state": 101}
        finally:
            player.close()
            for node in (collector, geometry, player):
                node.destroy_node()
            executor.shutdown()
    return points


def test_states_replayed_into_scan_geometry_give_the_recorded_points(section6_bag: Path) -> None:
    from scan_nodes.bag import load_bag

    recorded = load_bag(section6_bag, ["/scan/point"])["/scan/point"]
    points = replay_into_geometry(section6_bag, [])
    assert len(points) == len(recorded["x"]) == 26  # 0.1 s / 4 ms + 1
    stamps = [p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec for p in points]
    np.testing.assert_array_equal(stamps, recorded["stamp_ns"])
    for name in ("x", "y", "range", "large_angle", "small_angle"):
        # Same inputs through the same geometry: identical, not just close.
        np.testing.assert_array_equal([getattr(p, name) for p in points], recorded[name], err_msg=name)


def test_replay_into_a_differently_configured_geometry_differs(section6_bag: Path) -> None:
    """The comparison above can fail: another range gives other points from the same states."""
    from scan_nodes.bag import load_bag

    recorded = load_bag(section6_bag, ["/scan/point"])["/scan/point"]
    points = replay_into_geometry(section6_bag, ["-p", "range_m:=150.0"])
    np.testing.assert_array_equal([p.large_angle for p in points], recorded["large_angle"])
    assert not np.array_equal([p.x for p in points], recorded["x"])


def test_scanner_replay_as_fast_as_possible_reports_every_topic(section6_bag: Path, repo: Path) -> None:
    from scan_nodes.bag import load_bag

    counts = {t: load_bag(section6_bag, [t]).count(t) for t in load_bag(section6_bag).topics if t != "/clock"}
    proc = subprocess.run([str(repo / "scanner"), "replay", str(section6_bag), "--rate", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(f"replayed {sum(counts.values())} messages over 0.10")
    reported = {line.split()[0]: int(line.split()[1]) for line in lines[1:] if line.strip()}
    assert reported == counts
    assert "Traceback" not in proc.stderr


def test_scanner_replay_limits_topics_and_refuses_unknown_ones(section6_bag: Path, repo: Path) -> None:
    proc = subprocess.run([str(repo / "scanner"), "replay", str(section6_bag), "--rate", "0", "--topics", "/scan/point"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[1].split() == ["/scan/point", "26"]
    bad = subprocess.run([str(repo / "scanner"), "replay", str(section6_bag), "--topics", "/nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "/nope" in bad.stderr and "Traceback" not in bad.stderr


@pytest.fixture(scope="module")
def cut_bag(section6_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bag as a killed recorder leaves it: no metadata.yaml, the MCAP file cut at 60 %."""
    import os
    import shutil

    bag = tmp_path_factory.mktemp("cut") / "section6"
    shutil.copytree(section6_bag, bag)
    (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    os.truncate(mcap, mcap.stat().st_size * 6 // 10)
    return bag


def test_scanner_replay_of_an_incomplete_bag_says_so_and_what_it_read(cut_bag: Path, repo: Path) -> None:
    from scan_nodes.bag import load_bag

    recovered = load_bag(cut_bag, repair=True)
    expected = sum(recovered.count(t) for t in recovered.topics if t != "/clock")
    proc = subprocess.run([str(repo / "scanner"), "replay", str(cut_bag), "--rate", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"bag {cut_bag} is incomplete" in proc.stderr and "bag repair" in proc.stderr, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first.startswith(f"replayed {expected} messages") and first.endswith("from an incomplete bag (what a repair recovers)")


def test_scanner_replay_into_an_incomplete_bag_says_so(cut_bag: Path, repo: Path) -> None:
    proc = subprocess.run([str(repo / "scanner"), "replay", str(cut_bag), "--into", "scan_geometry"],
                          capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert f"bag {cut_bag} is incomplete" in proc.stderr, (proc.stdout, proc.stderr)

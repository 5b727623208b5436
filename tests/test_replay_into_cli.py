"""``./scanner replay BAG --into NODE``: exit 0 when the outputs equal the recorded ones, 1 when they
differ, 2 with one line naming what is wrong on bad input (nothing replayed then)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros



@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    path = tmp_path_factory.mktemp("replay_into_cli") / "section6"
    run_in_process(resolve_run("section6", duration_s=0.1).spec, str(path))
    return path


@pytest.fixture(scope="module")
def bag_without_large_state(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from scan_nodes.bag.typesys import SCAN_TOPICS
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    topics = [t for t in SCAN_TOPICS if t != "/large/state"]
    path = tmp_path_factory.mktemp("replay_into_cli") / "section6-without-large-state"
    from scan_nodes.sim.graph import format_value

    spec = resolve_run("section6", overrides=[f"recorder.topics={format_value(topics)}"], duration_s=0.02).spec
    run_in_process(spec, str(path))
    return path


def replay(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    from scan_nodes.cli.replay import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_unchanged_node_exits_0_through_the_command(bag: Path, repo: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run([str(repo / "scanner"), "replay", str(bag), "--into", "scan_geometry", "--bag", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith(f"replayed scan_geometry from {bag}: 101 steps")
    assert lines[2].split() == ["/scan/point", "26", "26", "26", "none"]
    assert lines[3].split() == ["/joint_states", "26", "26", "26", "none"]
    assert lines[6].startswith("identical:") and lines[7] == f"bag: {out}"
    assert (out / "metadata.yaml").is_file()


def test_changed_parameter_exits_1_through_the_command(bag: Path, repo: Path) -> None:
    proc = subprocess.run([str(repo / "scanner"), "replay", str(bag), "--into", "large_controller",
                           "-p", "large_controller.u0_v=10"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "changed parameters: large_controller.u0_v = 10" in proc.stdout
    assert "/large/command" in proc.stdout and "voltage: 25 differ from t = 0.004 s" in proc.stdout
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--into", "large_controllr"], "cannot replay into 'large_controllr'; the graph's nodes are demand_generator"),
        (["--into", "recorder"], "cannot replay into 'recorder'"),
        (["--into", "large_controller", "-p", "small_plant.friction_tc_nm=0"],
         "parameters of small_plant cannot change: only replayed nodes (large_controller) run"),
        (["--into", "large_controller", "-p", "u0_v=10"], "-p takes node.param=value"),
        (["--into", "large_controller", "-p", "large_controller.u0_v=-3"], "large_controller.u0_v must be a number in (0, 100] V, got -3"),
        (["--into", "large_controller", "-p", "large_controller.control_period_s=0.0005"],
         "large_controller.control_period_s = 0.0005 s puts its timer at t = 0.0005 s, which is not a recorded /clock instant"),
        (["--into", "large_controller", "--scenario", "nosuch"], "unknown scenario 'nosuch'"),
        (["--into", "large_controller", "--rate", "2"], "--rate: not with --into"),
        (["--into", "large_controller", "--topics", "/large/state"], "--topics: not with --into"),
        (["-p", "large_controller.u0_v=10"], "-p: only with --into"),
        (["--bag", "x"], "--bag: only with --into"),
    ],
    ids=["unknown-node", "recorder", "parameter-of-a-stand-in", "parameter-without-node", "bad-value",
         "period-off-the-clock", "unknown-scenario", "rate", "topics", "p-without-into", "bag-without-into"],
)
def test_bad_input_exits_2_naming_it(bag: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str) -> None:
    code, out, err = replay(capsys, str(bag), *args)
    assert code == 2 and out == ""
    assert err.startswith("scanner replay: ") and message in err and len(err.splitlines()) == 1, err


def test_bag_lacking_an_input_of_the_node_exits_2_naming_the_topic(bag_without_large_state: Path, capsys) -> None:
    code, _, err = replay(capsys, str(bag_without_large_state), "--into", "large_controller")
    assert code == 2
    assert "lacks a topic the replayed nodes need: /large/state (input of large_controller)" in err


def test_bag_lacking_the_recorded_output_exits_2_naming_it(bag_without_large_state: Path, capsys) -> None:
    code, _, err = replay(capsys, str(bag_without_large_state), "--into", "large_plant", "--into", "large_controller")
    assert code == 2
    assert "lacks /large/state, the recorded output of large_plant to compare with" in err


def test_bag_without_its_run_asks_for_the_scenario(tmp_path: Path, capsys) -> None:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    bare = tmp_path / "mybag"
    run_in_process(resolve_run("section6", duration_s=0.02).spec.with_overrides({}), str(bare))  # a spec made in code records none
    code, _, err = replay(capsys, str(bare), "--into", "large_plant")
    assert code == 2 and "holds no run description" in err and "give --scenario NAME" in err
    code, out, _ = replay(capsys, str(bare), "--into", "large_plant", "--scenario", "section6")
    assert code == 0 and "identical" in out


def test_existing_output_bag_is_refused_and_kept(bag: Path, tmp_path: Path, capsys) -> None:
    existing = tmp_path / "out"
    existing.mkdir()
    (existing / "keep").write_text("mine")
    code, _, err = replay(capsys, str(bag), "--into", "large_plant", "--bag", str(existing))
    assert code == 2 and "exists already" in err
    assert (existing / "keep").read_text() == "mine"


def test_missing_bag_exits_2(tmp_path: Path, capsys) -> None:
    code, _, err = replay(capsys, str(tmp_path / "nope"), "--into", "large_plant")
    assert code == 2 and "no bag at" in err

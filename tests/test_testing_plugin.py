"""The pytest plugin ``scan_nodes.testing`` as users meet it.

The first tests use only the public API (the two fixtures). The others write the README's user
test file and conftest outside the repository and run them with ``./scanner test PATH``: with
the plugin named in the conftest and registered as an entry point (once, not twice), with only
one of the two, and check that they pass without warnings.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros
pytest_plugins = ["scan_nodes.testing"]  # as a user's conftest names it (a no-op where the entry point loaded it)


def test_scanner_graph_records_the_run_with_its_parameters(scanner_graph) -> None:
    run = scanner_graph(scenario="section6", duration_s=0.1, params={"large_controller.u0_v": 10.0})
    angle = run["/large/state"]["angle"]
    assert isinstance(angle, np.ndarray) and angle.dtype == np.float64 and len(angle) == 26  # 0.1 s / 4 ms + 1
    assert run.count("/small/state") == 101 and run.path.is_dir()
    status = run["/large/controller_status"]
    assert set(status["u_max"]) == {10.0} and set(run["/small/controller_status"]["u_max"]) == {20.0}


def test_scanner_graph_runs_are_separate_and_equal(scanner_graph) -> None:
    from scan_nodes.bag.columns import compare_columns

    first = scanner_graph(scenario="section7.2", duration_s=0.02)
    second = scanner_graph(scenario="section7.2", duration_s=0.02)
    assert first.path != second.path
    assert [d for d in compare_columns(first.topics, second.topics) if ".solve_time:" not in d] == []


def test_replay_into_a_scanner_graph_run(scanner_graph, replay_into) -> None:
    run = scanner_graph(scenario="section6", duration_s=0.1, params={"large_controller.u0_v": 10.0})
    same = replay_into(run, ["large_plant", "large_controller"])
    assert same.identical and [t.equal for t in same.topics] == [26, 26, 26]
    changed = replay_into(run, "large_controller", {"large_controller.u0_v": 20.0})
    assert not changed.identical
    assert changed["/large/command"].first_difference_ns == 4_000_000  # the first period's 0 V is common


def test_replay_into_refuses_a_bag_whose_run_it_cannot_tell(replay_into, tmp_path: Path) -> None:
    from scan_nodes.sim.graph import GraphError

    with pytest.raises(GraphError, match="pass scenario=NAME"):
        replay_into(tmp_path / "mybag", "large_controller")


def readme_user_files(repo: Path) -> dict[str, str]:
    """The README's conftest and user test file, by the file name in their first line."""
    blocks = re.findall(r"```python\n(# (conftest\.py|test_\w+\.py)\n.*?)```", (repo / "README.md").read_text(), re.S)
    return {name: text for text, name in blocks}


def test_readme_shows_a_conftest_and_a_user_test_file(repo: Path) -> None:
    files = readme_user_files(repo)
    assert set(files) == {"conftest.py", "test_scanner_regression.py"}
    assert 'pytest_plugins = ["scan_nodes.testing"]' in files["conftest.py"]


@pytest.mark.parametrize(
    "conftest, autoload",
    [(True, True), (True, False), (False, True)],
    ids=["conftest-and-entry-point", "conftest-only", "entry-point-only"],
)
def test_user_tests_outside_the_repository_run_with_scanner_test(repo: Path, tmp_path: Path, conftest: bool, autoload: bool) -> None:
    files = readme_user_files(repo)
    user = tmp_path / "user_tests"
    user.mkdir()
    for name, text in files.items():
        if name != "conftest.py" or conftest:
            (user / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_DISABLE_PLUGIN_AUTOLOAD"}
    if not autoload:
        env["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"
    proc = subprocess.run([str(repo / "scanner"), "test", str(user), "-q"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"^4 passed in ", proc.stdout, re.M), proc.stdout
    assert "warning" not in proc.stdout.lower(), proc.stdout


def test_scanner_test_without_plugin_fails_the_user_tests(repo: Path, tmp_path: Path) -> None:
    """The runs above can fail: without the conftest and the entry point the fixtures are missing."""
    user = tmp_path / "user_tests"
    user.mkdir()
    (user / "test_scanner_regression.py").write_text(readme_user_files(repo)["test_scanner_regression.py"])
    env = {**os.environ, "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1"}
    proc = subprocess.run([str(repo / "scanner"), "test", str(user), "-q"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert proc.returncode == 1 and "fixture 'scanner_graph' not found" in proc.stdout, proc.stdout


def test_scanner_graph_takes_a_ros2_parameter_file(scanner_graph, tmp_path: Path) -> None:
    params = tmp_path / "u10.yaml"
    params.write_text("large_controller:\n  ros__parameters:\n    u0_v: 10.0\n")
    run = scanner_graph(scenario="section6", duration_s=0.02, params_file=params)
    assert set(run["/large/controller_status"]["u_max"]) == {10.0}


def test_scanner_graph_refuses_an_unknown_parameter_before_running(scanner_graph) -> None:
    from scan_nodes.sim.graph import GraphError

    with pytest.raises(GraphError, match="did you mean u0_v"):
        scanner_graph(scenario="section6", duration_s=0.02, params={"large_controller.u0": 10.0})

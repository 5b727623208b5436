"""``./scanner test``: which pytest command it runs for which arguments."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest


@pytest.fixture
def root(tmp_path: Path) -> Path:
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_a.py").write_text("")
    return tmp_path


def command(args: list[str], root: Path) -> list[str]:
    from scan_nodes.cli.test import pytest_command

    return pytest_command(args, root)


def test_no_path_runs_the_project_suite_from_the_checkout(root: Path) -> None:
    cmd = command(["-q"], root)
    assert cmd[:3] == [sys.executable, "-m", "pytest"]
    assert cmd[-1] == str(root / "tests") and cmd[cmd.index("--rootdir") + 1] == str(root)


def test_an_option_value_is_not_taken_for_a_path(root: Path) -> None:
    cmd = command(["-k", "replay"], root)
    assert cmd[-3:] == ["-k", "replay", str(root / "tests")]


def test_a_path_inside_the_checkout_keeps_its_root(root: Path) -> None:
    target = f"{root / 'tests' / 'test_a.py'}::test_x"
    cmd = command([target, "-q"], root)
    assert cmd[-2:] == [target, "-q"] and "--rootdir" in cmd and str(root / "tests") not in cmd[:-2]


def test_a_path_outside_the_checkout_gets_pytests_own_root(root: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
    outside = tmp_path_factory.mktemp("user_tests")
    cmd = command([str(outside)], root)
    assert "--rootdir" not in cmd and cmd[-1] == str(outside)


def test_the_project_suite_runs_on_one_worker_per_core(root: Path) -> None:
    cmd = command(["-q"], root)
    assert cmd[cmd.index("-n") + 1] == "auto" and cmd[cmd.index("--dist") + 1] == "loadgroup"
    assert "--no-loadscope-reorder" in cmd  # the suite's order (longest files first), not xdist's


@pytest.mark.parametrize("choice", [["-n", "0"], ["-n2"], ["--numprocesses=3"], ["-p", "no:xdist"]])
def test_the_users_choice_of_workers_is_kept(root: Path, choice: list[str]) -> None:
    cmd = command(choice, root)
    assert cmd.count("-n") == choice.count("-n") and "auto" not in cmd


def test_chosen_paths_run_in_one_process(root: Path) -> None:
    cmd = command([str(root / "tests" / "test_a.py")], root)
    assert "-n" not in cmd


def test_openblas_runs_one_thread_unless_the_user_chose() -> None:
    from scan_nodes.cli.test import pytest_environment

    assert pytest_environment({"PATH": "/bin"}) == {"PATH": "/bin", "OPENBLAS_NUM_THREADS": "1"}
    assert pytest_environment({"OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"

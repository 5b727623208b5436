"""Simultaneous runs cannot disturb each other, whatever ROS settings the user's shell holds.

Two ``./scanner sim`` commands (as a user starts them) are started at once, in one
process each and with ``--processes``, under ``ROS_LOCALHOST_ONLY=1``, under ``ROS_DOMAIN_ID=7``
and in a clean environment. Every bag must equal a solo run's value for value (the solver's
wall-clock ``solve_time`` aside): a plant that integrated another run's commands, or a recorder
that took another run's states, would differ at once (the loop chatters: section 7.2, 0.1 ms).
Before runs were isolated, two in-process runs under ``ROS_LOCALHOST_ONLY=1`` recorded each
other's ``/small/state`` messages, and two ``--processes`` runs under ``ROS_DOMAIN_ID=7`` shared
one domain: two runs of the same command at once are the case that shows a leak between runs
(a third or a fourth run adds pairs of the same commands, not another case, at the cost of a
whole set of node processes each).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from conftest import requires_ros
from test_graph_determinism import differences

pytestmark = requires_ros

SCENARIO, DURATION_S = "section7.2", 0.05  # 501 steps of 0.1 ms: stepping overlaps in every group
RUNS = 2
USER_SETTINGS = {
    "localhost_only": {"ROS_LOCALHOST_ONLY": "1"},
    "domain_7": {"ROS_DOMAIN_ID": "7"},
    "clean": {},
}


def user_environment(settings: dict[str, str]) -> dict[str, str]:
    """This environment without any ROS discovery setting, plus ``settings`` (a user's shell)."""
    from scan_nodes.sim.isolation import DISCOVERY_VARIABLES, SKIP_DEFAULT_PROFILES

    env = {k: v for k, v in os.environ.items() if k not in DISCOVERY_VARIABLES and k not in SKIP_DEFAULT_PROFILES}
    env.update(settings)
    return env


@pytest.fixture(scope="module")
def solo(tmp_path_factory: pytest.TempPathFactory):
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    bag = tmp_path_factory.mktemp("solo") / "bag"
    summary = run_in_process(scenario(SCENARIO).spec.with_overrides({}, DURATION_S), str(bag))
    assert summary.steps == 501 and not summary.interrupted
    return load_bag(bag)


# The two engines as two groups of the parallel suite (two workers, each with its own solo run).
@pytest.mark.parametrize("processes", [pytest.param(False, id="in_process", marks=pytest.mark.xdist_group("concurrent_in_process")),
                                       pytest.param(True, id="processes", marks=pytest.mark.xdist_group("concurrent_processes"))])
@pytest.mark.parametrize("settings", sorted(USER_SETTINGS))
def test_simultaneous_runs_each_record_the_solo_runs_values(repo: Path, tmp_path: Path, solo, processes: bool,
                                                            settings: str) -> None:
    from scan_nodes.bag import load_bag

    env = user_environment(USER_SETTINGS[settings])
    bags = [tmp_path / f"run{i}" for i in range(RUNS)]
    command = [str(repo / "scanner"), "sim", "--scenario", SCENARIO, "--duration", str(DURATION_S), "--no-analysis"]
    procs = [subprocess.Popen([*command, *(["--processes"] if processes else []), "--bag", str(bag)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for bag in bags]
    try:
        results = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, (out, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
        assert "done:" in out and "501 steps" in out, out
    for bag in bags:
        data = load_bag(bag)
        assert {t: data.count(t) for t in data.topics} == {t: solo.count(t) for t in solo.topics}, bag.name
        assert differences(solo, data) == [], bag.name

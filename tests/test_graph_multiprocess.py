"""The graph as separate processes (forked by the node launcher, or each its installed
executable, in lockstep) records the in-process run's values, value for value (except the
wall-clock ``solve_time``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import requires_ros
from test_graph_determinism import differences

pytestmark = requires_ros


@pytest.mark.parametrize(
    "name, duration_s, steps, node_start",
    [
        ("section6", 0.015, 16, "fork"),  # two control rates (4 and 1 ms): 16 steps of 1 ms
        # each node its installed executable, as ros2 run starts it
        ("section6", 0.015, 16, "exec"),
        # 0.1 ms steps: many pipelined windows, nodes stepped every step (plants, controllers)
        # and every 40th (demand, geometry), the recorder batches behind
        ("section7.2", 0.0123, 124, "fork"),
        # the sensed loop: a sensor and an estimator per mirror between plant and controller
        ("section7.2-sensed", 0.005, 51, "fork"),
    ],
)
def test_multi_process_run_equals_the_in_process_run(name: str, duration_s: float, steps: int, node_start: str,
                                                      tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.multiprocess import run_in_processes
    from scan_nodes.sim.scenarios import scenario

    spec = scenario(name).spec.with_overrides({}, duration_s)
    in_process = run_in_process(spec, str(tmp_path / "inprocess"))
    processes = run_in_processes(spec, str(tmp_path / "processes"), node_start=node_start)
    assert not processes.interrupted
    assert processes.steps == in_process.steps == steps
    assert processes.received == in_process.received
    a, b = load_bag(tmp_path / "inprocess"), load_bag(tmp_path / "processes")
    assert {t: a.count(t) for t in a.topics} == {t: b.count(t) for t in b.topics}
    assert differences(a, b) == []

"""Two in-process runs of the same scenario record the same values, message for message.

Every topic and every field is compared exactly, except ``controller_status.solve_time``,
which is the solver's wall-clock time. Section 7.2 chatters at 0.1 ms with friction, the case
the model facts call close to chaotic: any difference in the order of callbacks would show.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

WALL_CLOCK_FIELDS = {"solve_time"}


def record(tmp_path: Path, name: str, scenario_name: str, duration_s: float) -> Path:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    bag = tmp_path / name
    run_in_process(scenario(scenario_name).spec.with_overrides({}, duration_s), str(bag))
    return bag


def differences(a, b) -> list[str]:
    """Where two decoded bags differ (fields of WALL_CLOCK_FIELDS left out)."""
    out = []
    if a.msgtypes != b.msgtypes:
        return [f"topics {a.msgtypes} vs {b.msgtypes}"]
    for topic in a.topics:
        ca, cb = a[topic], b[topic]
        for name in ca:
            if name in WALL_CLOCK_FIELDS:
                continue
            x, y = ca[name], cb[name]
            if isinstance(x, np.ndarray):
                same = x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
            else:
                same = [tuple(v) if isinstance(v, (list, tuple)) else v for v in x] == [
                    tuple(v) if isinstance(v, (list, tuple)) else v for v in y
                ]
            if not same:
                out.append(f"{topic} {name}")
    return out


@pytest.mark.parametrize("scenario_name, duration_s", [("section7.2", 0.03), ("section6", 0.1)])
def test_two_in_process_runs_record_identical_values(tmp_path: Path, scenario_name: str, duration_s: float) -> None:
    from scan_nodes.bag import load_bag

    first = load_bag(record(tmp_path, "first", scenario_name, duration_s))
    second = load_bag(record(tmp_path, "second", scenario_name, duration_s))
    assert all(first.count(t) > 0 for t in first.topics)
    assert differences(first, second) == []
    first_solve = first["/small/controller_status"]["solve_time"]
    assert (first_solve > 0).all()


def test_the_comparison_sees_a_change(tmp_path: Path) -> None:
    """A run with a 1e-9 deg different demand is told apart (the check is not vacuous): demand and plans differ."""
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    spec = scenario("section7.2").spec.with_overrides({}, 0.03)
    changed = spec.with_overrides({"demand_generator": {"small.phase_shift_deg": 49.11 + 1e-9}})
    run_in_process(spec, str(tmp_path / "a"))
    run_in_process(changed, str(tmp_path / "b"))
    diff = differences(load_bag(tmp_path / "a"), load_bag(tmp_path / "b"))
    assert "/small/demand angle" in diff and "/small/controller_status total_time" in diff

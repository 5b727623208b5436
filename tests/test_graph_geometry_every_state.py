"""scan_geometry with every_state: one scan point per small-mirror state, from the recorded angles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import requires_ros

pytestmark = requires_ros


def test_every_state_gives_a_point_per_small_state_from_the_latest_large_state(tmp_path: Path) -> None:
    from scan_nodes.bag.reader import load_bag
    from scan_nodes.core.geometry import scan_point
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    # section6: large states every 4 ms, small every 1 ms; geometry ticks every 1 ms.
    spec = scenario("section6").spec.with_overrides({"scan_geometry": {"every_state": True, "period_s": 0.001}}, 0.05)
    run_in_process(spec, str(tmp_path / "bag"))
    bag = load_bag(tmp_path / "bag")
    small, large, point = bag["/small/state"], bag["/large/state"], bag["/scan/point"]
    np.testing.assert_array_equal(point["stamp_ns"], small["stamp_ns"])
    np.testing.assert_array_equal(point["small_angle"], small["angle"])
    # The large angle paired with each small state is the latest large state at or before it.
    index = np.searchsorted(large["stamp_ns"], small["stamp_ns"], side="right") - 1
    np.testing.assert_array_equal(point["large_angle"], np.asarray(large["angle"])[index])
    x, y = scan_point(np.asarray(point["large_angle"]), np.asarray(point["small_angle"]), 200.0, 0.30)
    np.testing.assert_array_equal(point["x"], x)
    np.testing.assert_array_equal(point["y"], y)

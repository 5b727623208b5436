"""The node graph records exactly what the pure core closed loop computes, value for value.

The lockstep engine's ordering (demand, plants, controllers, geometry) and the one-step links
are specified in :mod:`scan_nodes.core.closedloop`; running a scenario through ROS must not
change a single bit of the physics or the control. Exact equality is the tolerance: both paths
call the same core objects with the same inputs in the same order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros


@pytest.mark.parametrize(
    "name, duration_s",
    [("section6", 0.2), ("section7.2", 0.02), ("positioning-u10", 0.05), ("damped-positioning-u20", 0.05),
     ("square-u20", 0.05), ("section7.2-auto", 0.02)],
)
def test_recorded_values_equal_the_core_closed_loop(name: str, duration_s: float, tmp_path: Path) -> None:
    from scan_nodes.bag.reader import load_bag
    from scan_nodes.core.closedloop import simulate
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.reference import closedloop_config
    from scan_nodes.sim.scenarios import scenario

    spec = scenario(name).spec.with_overrides({}, duration_s)
    run_in_process(spec, str(tmp_path / "bag"))
    bag = load_bag(tmp_path / "bag")
    ref = simulate(closedloop_config(spec))
    for mirror in ("large", "small"):
        state, trace = bag[f"/{mirror}/state"], ref.mirrors[mirror]
        np.testing.assert_array_equal(state["stamp_ns"], np.round(trace.t * 1e9).astype(np.int64))
        for field in ("angle", "velocity", "current", "voltage", "friction_torque", "stuck"):
            np.testing.assert_array_equal(state[field], getattr(trace, field), err_msg=f"{mirror} {field}")
        command = bag[f"/{mirror}/command"]
        np.testing.assert_array_equal(command["voltage"], trace.command_voltage)
        np.testing.assert_array_equal(command["saturated"], trace.saturated)
        status = bag[f"/{mirror}/controller_status"]
        np.testing.assert_array_equal(status["first_sign"], trace.first_sign)
        np.testing.assert_array_equal(status["total_time"], trace.total_time)
        demand = bag[f"/{mirror}/demand"]
        np.testing.assert_array_equal(demand["angle"], trace.demand_samples)
    point = bag["/scan/point"]
    for field in ("x", "y", "large_angle", "small_angle"):
        np.testing.assert_array_equal(point[field], getattr(ref.scan, field), err_msg=field)


def test_automatic_phase_lead_is_the_core_one_and_near_the_reports(tmp_path: Path) -> None:
    # The demand generator's 'auto' lead for section 7.2's loop, against the report's printed
    # 9.58 / 49.11 deg: within 1.5 deg (model-facts: the linear re-computation gives 8.7 / 46.9 deg;
    # the report's systems differ in details it does not print, so the lead is not expected to
    # match to its rounding).
    from scan_nodes.analysis.report_numbers import DEMAND_HOLD_S, PHASE_LEADS_7_2
    from scan_nodes.bag.reader import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    spec = scenario("section7.2-auto").spec.with_overrides({}, DEMAND_HOLD_S)
    run_in_process(spec, str(tmp_path / "bag"))
    bag = load_bag(tmp_path / "bag")
    for mirror, printed in PHASE_LEADS_7_2.items():
        lead = float(np.degrees(bag[f"/{mirror}/demand"]["phase_shift"][0]))
        assert abs(lead - float(printed)) < 1.5, (mirror, lead)

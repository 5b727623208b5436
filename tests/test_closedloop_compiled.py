"""The compiled closed loop equals the nodes' core objects stepped in plain Python, value for value.

``simulate`` runs each mirror through one compiled kernel (``core._closedloop_kernel``) that calls
the plant's and the control law's kernels directly; the plant and controller nodes reach the same
kernels through :class:`StickSlipPlant` and :class:`TrackingController`. Here those classes are
stepped in Python on the loop's schedule (a second implementation of the schedule and of the
composition "problem, solve, decide"), and every published value must be equal to the last bit,
except the wall-clock solve time. This holds without ROS what the graph equality tests hold with it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import defaultdict

import numpy as np
import pytest

from scan_nodes.core.actuator import linear_model
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig, TrackingController
from scan_nodes.core.demand import default_demand
from scan_nodes.core.stickslip import StickSlipPlant

PLANT_FIELDS = ("angle", "velocity", "current", "voltage", "friction_torque", "stuck")

CASES = {
    # section 6's large mirror: control every 4 ms, plant every 0.5 ms, demand every 4 ms
    "large-4ms-plant-0.5ms": ("large", MirrorScenario(default_demand("large"), ControllerConfig("large", control_period_s=0.004),
                                                      plant_period_s=0.0005), 0.3),
    # section 7.2's small mirror: control and plant every 0.1 ms, chattering with stick-slip
    "small-0.1ms": ("small", MirrorScenario(default_demand("small"), ControllerConfig("small", control_period_s=1e-4)), 0.15),
    # order-2 controller on the order-3 plant, average output rule, no friction
    "small-order2-average": ("small", MirrorScenario(default_demand("small"), ControllerConfig(
        "small", order=2, control_period_s=0.001, output_rule="average"), friction_tc_nm=0.0), 0.2),
    # damped design: equilibrium target and holding voltage
    "large-damped": ("large", MirrorScenario(default_demand("large", sample_period_s=0.001), ControllerConfig(
        "large", design="damped", control_period_s=0.001), plant_design="damped"), 0.2),
    # rounded output rule without prediction and without computation delay, order-2 plant
    "large-rounded-no-delay": ("large", MirrorScenario(default_demand("large"), ControllerConfig(
        "large", control_period_s=0.002, output_rule="rounded", prediction=False, computation_delay=False),
        plant_order=2), 0.2),
}


def stepped_like_the_nodes(name: str, ms: MirrorScenario, duration_s: float) -> tuple[dict[str, list], list]:
    """The loop's schedule (core.closedloop docstring) over the Python classes the nodes use."""
    periods = [round(p * 1e9) for p in (ms.demand.sample_period_s, ms.plant_period, ms.controller.control_period_s)]
    dt = min(periods)
    demand_ticks, plant_ticks, control_ticks = (p // dt for p in periods)
    plant = StickSlipPlant(linear_model(name, ms.plant_design, ms.plant_order), friction_tc_nm=ms.friction_tc_nm)
    controller = TrackingController(ms.controller)
    rec: dict[str, list] = defaultdict(list)
    decisions = []
    demand, command = math.nan, 0.0
    for k in range(round(duration_s * 1e9) // dt + 1):
        if k % demand_ticks == 0:
            demand = ms.demand.sample(k // demand_ticks)
            rec["demand_samples"].append(demand)
        if k % plant_ticks == 0:
            if k > 0:
                plant.step(command, ms.plant_period)
            for field in PLANT_FIELDS:
                rec[field].append(getattr(plant, field))
            rec["demand"].append(demand)
        if k % control_ticks == 0:
            state = [rec["angle"][-1], rec["velocity"][-1], rec["current"][-1]][: ms.controller.order]
            decision = controller.step(state, demand)
            command = decision.voltage
            decisions.append(decision)
    return rec, decisions


def without_solve_time(decision):
    return dataclasses.replace(decision, solve_time_s=0.0)


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_loop_equals_the_node_objects(case: str) -> None:
    name, ms, duration_s = CASES[case]
    trace = simulate(ScenarioConfig({name: ms}, duration_s), keep_decisions=True).mirrors[name]
    rec, decisions = stepped_like_the_nodes(name, ms, duration_s)
    for field in (*PLANT_FIELDS, "demand", "demand_samples"):
        np.testing.assert_array_equal(getattr(trace, field), rec[field], err_msg=field, strict=True)
    expected = {
        "command_voltage": [d.voltage for d in decisions],
        "saturated": [d.saturated for d in decisions],
        "first_sign": [d.first_sign for d in decisions],
        "total_time": [d.total_time_s for d in decisions],
        "terminal_error": [d.terminal_error for d in decisions],
        "failed": [d.failed for d in decisions],
        "fallback": [d.fallback for d in decisions],
    }
    for field, values in expected.items():
        np.testing.assert_array_equal(getattr(trace, field), np.asarray(values), err_msg=field, strict=True)
    assert [without_solve_time(d) for d in trace.decisions] == [without_solve_time(d) for d in decisions]


def test_compiled_loop_records_each_solves_wall_time() -> None:
    # The kernel reads a monotonic clock around every solve: each time is > 0 (a solve takes far
    # more than the clock's 1 ns resolution) and together they fit in the run's own wall time.
    name, ms, duration_s = CASES["small-0.1ms"]
    start = time.perf_counter()
    trace = simulate(ScenarioConfig({name: ms}, duration_s)).mirrors[name]
    wall = time.perf_counter() - start
    assert np.all(trace.solve_time > 0.0)
    assert trace.solve_time.sum() <= wall

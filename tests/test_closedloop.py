"""The pure-core closed loop follows the graph's timing semantics exactly.

Each check rebuilds one link of the chain independently (a fresh plant driven by the recorded
commands, the demand's own sampling, the geometry of the recorded angles) and demands equality
to the last bit, since the engine must equal this loop value for value.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.core.actuator import linear_model
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand
from scan_nodes.core.geometry import scan_point
from scan_nodes.core.stickslip import StickSlipPlant


def scenario(duration: float = 0.2, large_ts: float = 0.004, small_ts: float = 0.001, tp: float = 0.0005) -> ScenarioConfig:
    return ScenarioConfig(
        mirrors={
            "large": MirrorScenario(default_demand("large"), ControllerConfig("large", control_period_s=large_ts), plant_period_s=tp),
            "small": MirrorScenario(default_demand("small"), ControllerConfig("small", control_period_s=small_ts), plant_period_s=tp),
        },
        duration_s=duration,
    )


@pytest.fixture(scope="module")
def result():
    return simulate(scenario(), keep_decisions=True)


def test_instants_and_counts(result) -> None:
    assert result.dt_s == pytest.approx(0.0005)
    lg, sm = result.mirrors["large"], result.mirrors["small"]
    np.testing.assert_array_equal(lg.t, np.arange(401) * 500_000 / 1e9)
    assert lg.t_control.size == 51 and sm.t_control.size == 201 and lg.t_demand.size == 51
    assert result.scan.t.size == 51


def test_demand_is_sampled_and_held(result) -> None:
    sm = result.mirrors["small"]
    cfg = default_demand("small")
    np.testing.assert_array_equal(sm.demand_samples, [cfg.sample(j) for j in range(sm.t_demand.size)])
    # At each plant instant the latest sample (published earlier in the same step or before).
    j = np.floor(sm.t / 0.004 + 1e-9).astype(int)
    np.testing.assert_array_equal(sm.demand, sm.demand_samples[j])


def test_first_period_is_zero_volt_and_delay_is_one_period(result) -> None:
    for tr in result.mirrors.values():
        assert tr.command_voltage[0] == 0.0
        # With the computation delay, the command at t_k is the plan computed at t_{k-1}.
        nxt = np.array([d.next_voltage for d in tr.decisions])
        np.testing.assert_array_equal(tr.command_voltage[1:], nxt[:-1])


def test_plant_replays_commands_exactly(result) -> None:
    """A fresh plant stepped with the recorded commands (held per control period) gives the same states."""
    for name, tr in result.mirrors.items():
        plant = StickSlipPlant(linear_model(name, "c0", 3), friction_tc_nm=0.1)
        ratio = round((tr.t_control[1] - tr.t_control[0]) / (tr.t[1] - tr.t[0]))
        angles, voltages = [plant.angle], [plant.voltage]
        for k in range(1, tr.t.size):
            plant.step(tr.command_voltage[(k - 1) // ratio], 0.0005)
            angles.append(plant.angle)
            voltages.append(plant.voltage)
        np.testing.assert_array_equal(tr.angle, angles)
        np.testing.assert_array_equal(tr.voltage, voltages)


def test_controller_measures_published_state_and_predicts(result) -> None:
    tr = result.mirrors["small"]
    phi, gamma = linear_model("small", "c0", 3).zoh(0.001)
    for k in (0, 1, 17, 100):
        d = tr.decisions[k]
        i = int(round(tr.t_control[k] / 0.0005))
        x = np.array([tr.angle[i], tr.velocity[i], tr.current[i]])
        np.testing.assert_allclose(d.solved_from, phi @ x + gamma * tr.command_voltage[k], rtol=1e-12, atol=1e-15)
        assert d.demand_angle == tr.demand[i]


def test_scan_points_from_latest_states(result) -> None:
    lg, sm, s = result.mirrors["large"], result.mirrors["small"], result.scan
    i = np.round(s.t / 0.0005).astype(int)
    np.testing.assert_array_equal(s.large_angle, lg.angle[i])
    x, y = scan_point(lg.angle[i], sm.angle[i], 200.0, 0.30)
    np.testing.assert_array_equal(s.x, x)
    np.testing.assert_array_equal(s.y, y)


def test_deterministic(result) -> None:
    again = simulate(scenario(), keep_decisions=False)
    for name in result.mirrors:
        np.testing.assert_array_equal(again.mirrors[name].angle, result.mirrors[name].angle)
        np.testing.assert_array_equal(again.mirrors[name].command_voltage, result.mirrors[name].command_voltage)


def test_starts_stuck_and_breaks_away(result) -> None:
    tr = result.mirrors["large"]
    assert tr.stuck[0] and not tr.stuck[-1]
    assert math.isclose(tr.friction_torque[0], 0.0)


def test_single_mirror_has_no_scan() -> None:
    cfg = ScenarioConfig({"small": MirrorScenario(default_demand("small"), ControllerConfig("small", control_period_s=0.001))}, 0.01)
    res = simulate(cfg)
    assert res.scan is None and res.mirrors["small"].t.size == 11


@pytest.mark.parametrize(
    "kwargs,match",
    [({"tp": 0.0003}, "whole multiple"), ({"duration": -1.0}, "duration_s"), ({"tp": 1.5e-9}, "nanoseconds")],
)
def test_bad_periods_rejected(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        simulate(scenario(**kwargs))

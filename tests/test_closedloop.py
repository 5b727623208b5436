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


ANOTHER_PROCESS = """
import sys
import numpy as np
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand

def mirror(name, ts):
    return MirrorScenario(default_demand(name), ControllerConfig(name, control_period_s=ts), plant_period_s=0.0005)

res = simulate(ScenarioConfig(mirrors={"large": mirror("large", 0.004), "small": mirror("small", 0.001)}, duration_s=0.2),
               keep_decisions=True)
arrays = {}
for m, tr in res.mirrors.items():
    for f in ("angle", "velocity", "current", "command_voltage"):
        arrays[f"{m}_{f}"] = getattr(tr, f)
    arrays[f"{m}_total_time"] = np.array([d.total_time_s for d in tr.decisions])
np.savez(sys.argv[1], **arrays)
"""


def plan_times(trace) -> np.ndarray:
    """The total time of every plan the controller solved: continuous in the state and demand."""
    return np.array([d.total_time_s for d in trace.decisions])


def test_deterministic_across_processes(result, tmp_path) -> None:
    """The same scenario computed by a fresh interpreter (another hash seed, nothing cached)
    equals this process's result bit for bit: states, commands and every plan's total time."""
    import os
    import subprocess
    import sys

    out = tmp_path / "other.npz"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    proc = subprocess.run([sys.executable, "-c", ANOTHER_PROCESS, str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    other = np.load(out)
    for name, tr in result.mirrors.items():
        for field in ("angle", "velocity", "current", "command_voltage"):
            np.testing.assert_array_equal(other[f"{name}_{field}"], getattr(tr, field), err_msg=f"{name} {field}")
        np.testing.assert_array_equal(other[f"{name}_total_time"], plan_times(tr), err_msg=name)


def test_the_determinism_check_sees_a_tiny_change(result) -> None:
    """The comparison above can fail: a demand 1e-9 deg larger in amplitude gives other plans
    (the +/- u0 commands, hence the angles, may well stay the same: the sliding mode only
    depends on the plans' signs)."""
    from dataclasses import replace

    changed = scenario()
    large = changed.mirrors["large"]
    demand = replace(large.demand, amplitude_deg=large.demand.amplitude_deg + 1e-9)
    changed = replace(changed, mirrors={**changed.mirrors, "large": replace(large, demand=demand)})
    other = simulate(changed, keep_decisions=True)
    assert not np.array_equal(plan_times(other.mirrors["large"]), plan_times(result.mirrors["large"]))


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

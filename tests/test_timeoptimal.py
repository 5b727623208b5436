"""Time-optimal solver: the report's Tables 3-8, model facts, robustness, degenerate plans, errors.

Tolerances (justified where used):
- Report tables: 1e-4 relative on every interval >= 1 ms and on the total time (the report's
  "near time optimal" solutions are accurate to that level; model-facts: all eight reproduced to
  1e-4 relative); 5e-6 s absolute on the short third interval.  Where the report prints fewer
  digits than that, the tolerance is half a unit of the last printed digit (the rounding).
- Terminal state, checked by the independent matrix-exponential simulation: 1e-9 rad, 1e-6 rad/s,
  1e-6 A (the solver's own tolerance is 1e-9 in every component; the report's own accuracies are
  1e-8..1e-5 deg, deg/s, A, so this is stricter than the report).
"""

from __future__ import annotations

import itertools
import math
from decimal import Decimal

import numpy as np
import pytest
from scipy.linalg import expm

from scan_nodes.analysis.report_numbers import POSITIONING_TABLES, TABLE_3_TEXT_INTERVALS, PositioningTable
from scan_nodes.core import _timeoptimal_kernel as kernel_module
from scan_nodes.core.actuator import linear_model
from scan_nodes.core.timeoptimal import (
    Plan,
    SolverError,
    TimeOptimalSolver,
    equilibrium_target,
    holding_voltage,
    simulate_plan,
    simulate_plans,
    time_optimal_plan,
)

TERMINAL_TOLERANCE = np.array([1e-9, 1e-6, 1e-6])  # rad, rad/s, A


def printed_tolerance(printed: str, relative: float) -> float:
    """max(relative * value, half a unit of the last printed digit)."""
    value = Decimal(printed)
    half_unit = Decimal(1).scaleb(value.as_tuple().exponent) / 2
    return max(relative * float(value), float(half_unit))


@pytest.mark.parametrize("case", POSITIONING_TABLES, ids=[c.label for c in POSITIONING_TABLES])
def test_report_tables(case: PositioningTable) -> None:
    _, _, mirror, design, order, u0, target_deg, intervals, total = case
    model = linear_model(mirror, design, order)
    target = np.zeros(order)
    target[0] = math.radians(target_deg)  # the report's LITERAL target [phi_f, 0(, 0)] (model-facts)
    plan = time_optimal_plan(model, np.zeros(order), target, -u0, u0)
    assert plan.first_sign == +1  # the report's first interval is at +u0
    assert plan.u_values == tuple(u0 * (-1) ** k for k in range(order))
    assert len(plan.intervals_s) == len(intervals)
    for k, (got, printed) in enumerate(zip(plan.intervals_s, intervals, strict=True)):
        if float(printed) >= 1e-3:
            tol = printed_tolerance(printed, 1e-4)
        else:  # the short third interval: 5e-6 s absolute, or the rounding if that is larger
            tol = max(5e-6, printed_tolerance(printed, 0.0))
        assert abs(got - float(printed)) <= tol, f"interval {k + 1}: {got} vs report {printed} (tol {tol:g})"
    assert abs(plan.total_time_s - float(total)) <= printed_tolerance(total, 1e-4)
    assert plan.terminal_error <= 1e-9


def test_report_text_digits_for_table_3() -> None:
    # Section 4.1.1 prints Table 3's 3rd-order solution with more digits: 0.006846 and 0.000417 s.
    model = linear_model("large", "damped", 3)
    plan = time_optimal_plan(model, np.zeros(3), [math.radians(8.35), 0, 0], -10, 10)
    _, second, third = TABLE_3_TEXT_INTERVALS
    assert abs(plan.intervals_s[1] - float(second)) <= printed_tolerance(second, 1e-4)
    assert abs(plan.intervals_s[2] - float(third)) <= printed_tolerance(third, 0.0)


def test_c0_third_interval_near_ln2_over_fast_mode() -> None:
    # model-facts: for c = 0 the third interval is close to ln 2 / |lambda_fast|; "close" = 1 %
    for mirror, deg in (("large", 8.35), ("small", 3.57)):
        model = linear_model(mirror, "c0", 3)
        plan = time_optimal_plan(model, np.zeros(3), [math.radians(deg), 0, 0], -20, 20)
        fast = abs(model.eigenvalues()[-1].real)
        assert plan.intervals_s[2] == pytest.approx(math.log(2) / fast, rel=1e-2)


def test_damped_equilibrium_target_with_shifted_bounds() -> None:
    """model-facts: equilibrium [phi_f, 0, c phi_f/Kt], bounds [-u0-u_e, u0-u_e] -> third 0.000959 s."""
    model = linear_model("large", "damped", 3)
    phi_f = math.radians(8.35)
    u_e = holding_voltage(model, phi_f)
    assert u_e == pytest.approx(5.948, abs=5e-4)  # printed to 4 digits
    x_e = equilibrium_target(model, phi_f)
    # deviation coordinates around the equilibrium: asymmetric bounds, target 0
    shifted = TimeOptimalSolver(model, -10 - u_e, 10 - u_e).solve(-x_e, np.zeros(3))
    assert shifted.intervals_s[2] == pytest.approx(0.000959, abs=5e-7)  # printed to 3 digits
    assert shifted.u_values[0] == pytest.approx(10 - u_e)
    # the same problem in absolute coordinates: symmetric bounds, equilibrium target
    absolute = TimeOptimalSolver(model, -10, 10).solve(np.zeros(3), x_e)
    np.testing.assert_allclose(absolute.intervals_s, shifted.intervals_s, rtol=1e-9)
    # and it differs clearly from the literal target's 0.000417 s
    literal = time_optimal_plan(model, np.zeros(3), [phi_f, 0, 0], -10, 10)
    assert literal.intervals_s[2] < 0.5 * shifted.intervals_s[2]


ROBUSTNESS_DESIGNS = [
    ("large", "c0", 3),
    ("small", "c0", 3),
    ("large", "damped", 3),
    ("large", "c0", 2),
    ("small", "c0", 2),
    ("large", "damped", 2),
]


def random_states(rng: np.random.Generator, count: int, order: int) -> np.ndarray:
    states = np.column_stack(
        [
            np.radians(rng.uniform(-20, 20, count)),
            np.radians(rng.uniform(-2000, 2000, count)),
            rng.uniform(-3, 3, count),
        ]
    )
    return states[:, :order]


@pytest.mark.parametrize("mirror,design,order", ROBUSTNESS_DESIGNS)
def test_robustness_10000_random_states(mirror: str, design: str, order: int) -> None:
    """10,000 random states per design, every plan checked by the independent expm simulation.

    Reachability: with c = 0 every [phi, 0, 0] is an equilibrium at u = 0, so any angle can be
    reached and held from any state.  The damped design is stable with a bounded reachable set, and
    only an equilibrium that |u| <= u0 can hold is a sensible target: [phi_f, 0, c phi_f/Kt] needs
    u_e = c Rm phi_f/Kt (<= 7.1 V at 10 deg, inside 20 V).  It is solved in deviation coordinates
    around it with the shifted asymmetric bounds [-u0 - u_e, u0 - u_e] (target 0), in batches of
    one target each.  (The small mirror's damped design would need u_e up to 43 V: not reachable.)
    """
    rng = np.random.default_rng(20240611 + order)
    count = 10_000
    u0 = 20.0
    model = linear_model(mirror, design, order)
    states = random_states(rng, count, order)
    if design == "c0":
        targets = np.zeros((count, order))
        targets[:, 0] = np.radians(rng.uniform(-10, 10, count))
        batches = [(np.arange(count), -u0, u0)]
        # state offsets: absolute coordinates
        initial, goal = states, targets
    else:
        batch_count = 50
        phi_f = np.radians(rng.uniform(-10, 10, batch_count))
        rows = np.array_split(np.arange(count), batch_count)
        initial = np.empty_like(states)
        goal = np.zeros_like(states)
        batches = []
        for p, idx in zip(phi_f, rows, strict=True):
            initial[idx] = states[idx] - equilibrium_target(model, p)
            u_e = holding_voltage(model, p)
            batches.append((idx, -u0 - u_e, u0 - u_e))
    for idx, u_min, u_max in batches:
        solver = TimeOptimalSolver(model, u_min, u_max)
        out = solver.solve_many(initial[idx], goal[idx])
        failed = np.flatnonzero(out[:, 6] == 0)
        assert failed.size == 0, f"{failed.size} failures, first from {initial[idx][failed[0]]}"
        lengths = out[:, 1:4]
        assert np.all(lengths >= 0.0)
        assert np.all(np.isin(out[:, 0], (-1.0, 1.0)))
        x_end = simulate_plans(model, initial[idx], out, u_min, u_max)
        error = np.abs(x_end - goal[idx])
        worst = error.max(axis=0)
        assert np.all(worst <= TERMINAL_TOLERANCE[:order]), f"worst terminal error {worst}"


def test_vectorised_check_matches_single_plan_check() -> None:
    # simulate_plans (used above) is the same expm method as simulate_plan, per row
    model = linear_model("large", "c0", 3)
    solver = TimeOptimalSolver(model, -20, 20)
    states = random_states(np.random.default_rng(5), 20, 3)
    out = solver.solve_many(states, np.array([0.1, 0.0, 0.0]))
    many = simulate_plans(model, states, out, -20, 20)
    for k in range(len(states)):
        plan = solver.solve(states[k], [0.1, 0.0, 0.0])
        np.testing.assert_allclose(simulate_plan(model, states[k], plan), many[k], atol=1e-12)


def augmented_backward(model, x_end: np.ndarray, u: float, duration: float) -> np.ndarray:
    """The state from which ``duration`` seconds at ``u`` end in ``x_end`` (exact expm)."""
    n = model.order
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = model.A
    m[:n, n] = model.B
    e = expm(-m * duration)
    return e[:n, :n] @ x_end + e[:n, n] * u


@pytest.mark.parametrize("mirror,design,order", [("large", "c0", 3), ("small", "c0", 3), ("large", "damped", 3), ("large", "c0", 2)])
def test_fewer_intervals_on_switching_sets(mirror: str, design: str, order: int) -> None:
    model = linear_model(mirror, design, order)
    u0 = 20.0
    target = np.zeros(order)
    target[0] = math.radians(3.0)
    if design == "damped":
        target = equilibrium_target(model, target[0])
    solver = TimeOptimalSolver(model, -u0, u0)
    # at the target: the empty plan
    empty = solver.solve(target, target)
    assert empty.first_sign == 0 and empty.intervals_s == () and empty.total_time_s == 0.0
    assert empty.first_voltage() == 0.0
    # On the last switching curve: one interval.  The states are built by exact backward
    # propagation (expm); short durations keep them physical (the fast electrical mode grows
    # exp(1664 t) backwards).  Relative 1e-9: the expm round trip's rounding, amplified by that mode.
    for u in (u0, -u0):
        x0 = augmented_backward(model, target, u, 0.0005)
        one = solver.solve(x0, target)
        assert one.u_values == (u,), one
        assert one.intervals_s[0] == pytest.approx(0.0005, rel=1e-9)
    # on the switching surface: two intervals (u_a for 0.4 ms, then u_b for 0.3 ms)
    if order == 3:
        for u_a in (u0, -u0):
            x_mid = augmented_backward(model, target, -u_a, 0.0003)
            x0 = augmented_backward(model, x_mid, u_a, 0.0004)
            two = solver.solve(x0, target)
            assert two.u_values == (u_a, -u_a), two
            np.testing.assert_allclose(two.intervals_s, (0.0004, 0.0003), rtol=1e-9)


def test_plan_fields_and_terminal_error_are_consistent() -> None:
    model = linear_model("small", "c0", 3)
    solver = TimeOptimalSolver(model, -20, 20)
    x0 = [math.radians(-2.0), math.radians(300.0), 0.5]
    target = [math.radians(1.0), 0.0, 0.0]
    plan = solver.solve(x0, target)
    assert plan.total_time_s == pytest.approx(sum(plan.intervals_s), rel=1e-15)
    assert all(d > 0 for d in plan.intervals_s)
    assert plan.first_voltage() == plan.u_values[0] == (20.0 if plan.first_sign > 0 else -20.0)
    assert all(a == -b for a, b in itertools.pairwise(plan.u_values))
    x_end = simulate_plan(model, x0, plan)
    assert plan.terminal_error == pytest.approx(np.max(np.abs(x_end - target)), abs=1e-15)
    sign, first, total, ok = solver.solve_first(*x0, *target)
    assert ok and sign == plan.first_sign
    assert first == pytest.approx(plan.intervals_s[0], rel=1e-9)
    assert total == pytest.approx(plan.total_time_s, rel=1e-9)
    assert solver.solve(x0, target, hint=plan) == plan


def test_asymmetric_bounds_both_signs() -> None:
    # bounds not symmetric about 0: the voltage of each interval is the bound of its sign
    model = linear_model("large", "c0", 3)
    solver = TimeOptimalSolver(model, -15.0, 5.0)
    for goal in (0.05, -0.05):
        plan = solver.solve([0, 0, 0], [goal, 0, 0])
        assert plan.first_sign == (1 if goal > 0 else -1)
        assert set(plan.u_values) == {-15.0, 5.0}
        assert plan.terminal_error <= 1e-9


def closed_loop_signs(mirror: str, warm: bool | str, steps: int, hold_s: float) -> tuple[list[int], list[float]]:
    """The report's chattering tracking loop (exact ZOH plant, one-step prediction, +-u0 output)."""
    model = linear_model(mirror, "c0", 3)
    ts, u0 = 1e-4, 20.0
    solver = TimeOptimalSolver(model, -u0, u0, warm_start=warm, shift_s=ts)
    phi, gamma = model.zoh(ts)
    amplitude, freq, fn = (8.35, 2.5, math.cos) if mirror == "large" else (-3.57, 20.0, math.sin)
    x = np.zeros(3)
    u = 0.0
    signs, firsts = [], []
    for k in range(steps):
        t = k * ts
        t_d = math.floor(t / hold_s + 1e-9) * hold_s if hold_s else t
        target = math.radians(amplitude) * fn(2 * math.pi * freq * t_d)
        x_pred = phi @ x + gamma * u
        sign, first, _, ok = solver.solve_first(*x_pred, target, 0.0, 0.0)
        assert ok, f"solve failed at step {k} from {x_pred} to {target}"
        signs.append(sign)
        firsts.append(first)
        if sign != 0 and first < 0.5e-6:
            sign = -sign
        x = x_pred
        u = u0 * sign
    return signs, firsts


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("hold_s", [4e-3, 0.0])
def test_warm_starts_give_the_cold_plans(mirror: str, hold_s: float) -> None:
    # Warm starts change only the starting point of Newton, so every plan must be the same
    # (the optimum is unique).  First intervals agree to 1e-9 s (solver tolerance level), which is
    # far below the 0.5 us tie rule, so the chattering trajectories stay identical.
    steps = 3000
    cold_signs, cold_first = closed_loop_signs(mirror, False, steps, hold_s)
    for mode in ("corrected", "previous", "shifted", "hybrid"):
        signs, first = closed_loop_signs(mirror, mode, steps, hold_s)
        assert signs == cold_signs, mode
        np.testing.assert_allclose(first, cold_first, atol=1e-9, err_msg=mode)


def test_nominal_design_is_refused() -> None:
    with pytest.raises(ValueError) as info:
        TimeOptimalSolver(linear_model("large", "nominal", 3), -20, 20)
    message = str(info.value)
    assert "design 'nominal' has complex eigenvalues" in message
    assert "needs real eigenvalues: use 'c0' or 'damped'" in message


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"u_min": 5.0, "u_max": 5.0}, "u_min"),
        ({"u_min": 10.0, "u_max": -10.0}, "u_min"),
        ({"u_min": float("nan"), "u_max": 10.0}, "u_min"),
        ({"u_min": -10.0, "u_max": float("inf")}, "u_max"),
        ({"u_min": -10.0, "u_max": 10.0, "tolerance": 0.0}, "tolerance"),
        ({"u_min": -10.0, "u_max": 10.0, "warm_start": "lukewarm"}, "warm_start"),
        ({"u_min": -10.0, "u_max": 10.0, "shift_s": -1.0}, "shift_s"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        TimeOptimalSolver(linear_model("large", "c0", 3), **kwargs)


def test_bad_states_name_the_parameter() -> None:
    solver = TimeOptimalSolver(linear_model("large", "c0", 3), -10, 10)
    with pytest.raises(ValueError, match="x0"):
        solver.solve([0.0, 0.0], [0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="target"):
        solver.solve([0.0, 0.0, 0.0], [0.1, float("nan"), 0.0])
    with pytest.raises(ValueError, match="model"):
        TimeOptimalSolver("large", -10, 10)  # type: ignore[arg-type]  # the point of the test: a wrong type refused


def test_unreachable_target_raises_solver_error_with_details() -> None:
    # bounds [1, 5] V cannot bring the c0 mirror back to rest at a smaller angle... the integrator
    # mode only moves one way: the message names the state, the target and the bounds
    solver = TimeOptimalSolver(linear_model("large", "c0", 3), 1.0, 5.0)
    with pytest.raises(SolverError) as info:
        solver.solve([0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
    message = str(info.value)
    assert "x0=[0.1, 0, 0]" in message and "target=[0, 0, 0]" in message and "[1, 5] V" in message


def test_jit_falls_back_when_no_cache_directory(monkeypatch: pytest.MonkeyPatch) -> None:
    # numba's cache raises RuntimeError when no cache locator is writable: compile uncached
    from scan_nodes.core import _jit

    def refusing(function):
        raise RuntimeError("cannot cache function: no locator available")

    monkeypatch.setattr(_jit, "_LoadingCache", refusing)
    compiled = kernel_module._jit(lambda a: a + 1.0)
    assert compiled(1.0) == 2.0


WARM_UP_PROBE = """
import json
from scan_nodes.core import _timeoptimal_kernel as k
from scan_nodes.core.actuator import linear_model
from scan_nodes.core.controller import ControllerConfig, TrackingController
from scan_nodes.core.timeoptimal import TimeOptimalSolver, warm_up

def signatures():
    return {name: [str(s) for s in getattr(k, name).signatures] for name in ("solve_kernel", "solve_batch")}

before = signatures()
warm_up()
after_warm_up = signatures()
# What production runs: the controller's hot path (a node's control tick) and the checked solve.
for mirror in ("large", "small"):
    for order in (2, 3):
        controller = TrackingController(ControllerConfig(mirror, order=order, control_period_s=1e-4))
        controller.step([0.0] * order, 0.01)
        controller.step([0.001] + [0.0] * (order - 1), 0.01)
        target = [0.01] + [0.0] * (order - 1)
        TimeOptimalSolver(linear_model(mirror, "c0", order), -20.0, 20.0).solve([0.0] * order, target)
print(json.dumps({"before": before, "after_warm_up": after_warm_up, "after_use": signatures()}))
"""


def test_warm_up_compiles_exactly_what_the_nodes_then_run() -> None:
    """In a fresh interpreter: nothing is compiled before ``warm_up``; after it, the controller's
    and the checked solver's calls (for both mirrors and orders) need no compilation of their
    own, i.e. warm_up compiled the argument types production uses (an int where production
    passes a float would compile a second signature on the first control tick)."""
    import json
    import subprocess
    import sys

    probe = subprocess.run([sys.executable, "-c", WARM_UP_PROBE], capture_output=True, text=True, timeout=300)
    assert probe.returncode == 0, probe.stderr
    found = json.loads(probe.stdout.strip().splitlines()[-1])
    assert found["before"] == {"solve_kernel": [], "solve_batch": []}
    assert all(found["after_warm_up"][name] for name in ("solve_kernel", "solve_batch")), found
    assert found["after_use"] == found["after_warm_up"], found


def test_plan_is_frozen() -> None:
    plan = Plan(1, (0.1,), 0.1, 0.0, (10.0,))
    with pytest.raises(AttributeError):
        plan.first_sign = -1  # type: ignore[misc]  # the point of the test: a frozen field

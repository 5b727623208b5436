"""Time-optimal tracking controller: positioning, sliding mode, sine tracking, options, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.core._timeoptimal_kernel import WS_TOL
from scan_nodes.core.actuator import linear_model
from scan_nodes.core.controller import ControlDecision, ControllerConfig, TrackingController
from scan_nodes.core.demand import default_demand
from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM, StickSlipPlant
from scan_nodes.core.timeoptimal import Plan, TimeOptimalSolver, simulate_plan

TC = DEFAULT_FRICTION_TC_NM


def closed_loop(config, demand_of_step, steps, tc=0.0, plant_design=None):
    """Controller + exact plant, one plant step per control period; returns arrays per instant."""
    ctrl = TrackingController(config)
    plant = StickSlipPlant(linear_model(config.mirror, plant_design or config.design, config.order), tc)
    ts = config.control_period_s
    t, states, volts, decisions = [], [], [], []
    for k in range(steps):
        state = plant.state
        decision = ctrl.step(state, demand_of_step(k))
        t.append(k * ts)
        states.append(state)
        volts.append(decision.voltage)
        decisions.append(decision)
        plant.step(decision.voltage, ts)
    return np.array(t), np.array(states), np.array(volts), decisions


def open_loop_angle(model, plan, tau):
    """Angle of the open-loop plan from rest after ``tau`` seconds (exact, expm)."""
    x = np.zeros(model.order)
    done = 0.0
    for d, u in zip(plan.intervals_s, plan.u_values, strict=True):
        take = min(d, tau - done)
        if take <= 0.0:
            break
        x = simulate_plan(model, x, Plan(1, (take,), take, 0.0, (u,)))
        done += take
    return x[0]


def angle_from_rest(model, u0, seconds):
    """Angle covered from rest in ``seconds`` at ``u0`` volts: the scale of the chattering."""
    return u0 * model.zoh(seconds)[1][0]


CASES = [("large", 8.35, 10.0), ("large", 8.35, 20.0), ("small", 3.57, 10.0), ("small", 3.57, 20.0)]


@pytest.mark.parametrize(("mirror", "target_deg", "u0"), CASES)
def test_positioning_follows_the_time_optimal_plan(mirror, target_deg, u0):
    ts = 1e-3
    phi_f = math.radians(target_deg)
    config = ControllerConfig(mirror, u0_v=u0, control_period_s=ts)
    model = linear_model(mirror, "c0", 3)
    plan = TimeOptimalSolver(model, -u0, u0).solve([0.0, 0.0, 0.0], [phi_f, 0.0, 0.0])
    t, states, volts, decisions = closed_loop(config, lambda k: phi_f, 300)
    # First period: 0 V (at rest, nothing committed yet); then the plan's first bound.
    assert volts[0] == 0.0 and volts[1] == u0
    # The plan is applied one period late (computation delay), and the bang rule holds each
    # switch to the next sample: the closed-loop first switch lies in [d1 + Ts, d1 + 2 Ts].
    first_switch = t[np.argmax(volts < 0)]
    assert plan.intervals_s[0] + ts <= first_switch <= plan.intervals_s[0] + 2 * ts + 1e-12
    # Angle over the transition vs the plan delayed by Ts.  The only differences are the late
    # switches (< Ts each, re-planned afterwards); tolerance: a quarter of the angle one whole
    # period at the wrong bound can add (2 u0 K Ts, K the c0 velocity gain in rad/(V s)).
    # Measured: 0.098, 0.089, 0.22, 0.39 deg against 0.35, 0.70, 0.27, 0.53 deg.
    gain = -model.params.Kt / (model.params.Rm * model.params.h + model.params.Kt * model.params.Kb)
    tol = abs(2 * u0 * gain * ts) / 4
    window = t <= plan.total_time_s + 2 * ts
    deviation = max(abs(states[k, 0] - open_loop_angle(model, plan, t[k] - ts)) for k in np.nonzero(window)[0])
    assert deviation <= tol
    assert deviation > 0.0
    assert not any(d.failed for d in decisions)


@pytest.mark.parametrize(("mirror", "target_deg", "u0"), CASES)
def test_positioning_settles_into_sliding_mode(mirror, target_deg, u0):
    ts = 1e-3
    phi_f = math.radians(target_deg)
    model = linear_model(mirror, "c0", 3)
    t, states, volts, decisions = closed_loop(ControllerConfig(mirror, u0_v=u0, control_period_s=ts),
                                              lambda k: phi_f, 400)
    tail = t > 0.2  # well after the 16-88 ms transitions
    error = states[tail, 0] - phi_f
    # Sliding mode: full-voltage chattering of both signs around the target ...
    assert set(np.unique(volts[tail])) == {-u0, u0}
    assert np.all(np.abs(volts[tail]) == u0) and all(d.saturated for d in np.array(decisions)[tail])
    assert error.min() < 0.0 < error.max()
    # ... with a bounded small oscillation: within the angle covered from rest in 4 control
    # periods at full voltage (measured ratios 0.50-0.67 of it: 0.013, 0.026, 0.12, 0.22 deg).
    bound = angle_from_rest(model, u0, 4 * ts)
    assert np.max(np.abs(error)) <= bound
    assert np.max(np.abs(states[tail, 1])) < 3.0  # rad/s, the velocity chatters around 0 too


@pytest.mark.parametrize(("mirror", "target_deg", "u0"), CASES)
def test_positioning_with_stick_slip_plant(mirror, target_deg, u0):
    ts = 1e-3
    phi_f = math.radians(target_deg)
    model = linear_model(mirror, "c0", 3)
    t, states, volts, decisions = closed_loop(ControllerConfig(mirror, u0_v=u0, control_period_s=ts),
                                              lambda k: phi_f, 400, tc=TC)
    error = states[t > 0.2, 0] - phi_f
    # Friction damps the chattering (section 4.2.3.1 / 5.1.2.1): the same bound as without
    # friction holds (measured: 0.0055, 0.006, 0.03, 0.03 deg).
    assert np.max(np.abs(error)) <= angle_from_rest(model, u0, 4 * ts)
    assert abs(states[-1, 0] - phi_f) <= angle_from_rest(model, u0, 4 * ts)


def phase_lag_deg(t, angle, demand):
    """Steady phase lag (deg) of ``angle`` behind the continuous demand, by least squares."""
    w = 2 * math.pi * demand.frequency_hz
    basis = np.c_[np.sin(w * t), np.cos(w * t), np.ones_like(t)]
    a, b, _ = np.linalg.lstsq(basis, angle, rcond=None)[0]
    fitted = math.atan2(b, a)  # angle ~ R sin(w t + fitted)
    reference = demand.phase_shift_rad + (math.pi / 2 if demand.waveform == "cosine" else 0.0)
    if demand.amplitude_deg < 0:
        reference += math.pi
    return math.degrees((reference - fitted + math.pi) % (2 * math.pi) - math.pi)


@pytest.mark.parametrize(("mirror", "seconds", "expected"), [("small", 0.6, 46.9), ("large", 2.0, 8.7)])
def test_sine_tracking_phase_lag(mirror, seconds, expected):
    """model-facts: lag about 46.9 deg (small) / 8.7 deg (large), 0.1 ms control, u0 = 20 V,
    demand held 4 ms, linear c0 plant with prediction.  These are re-computation figures, not
    the report's: +/-1.5 deg covers the fitting window and the rounding of "about"."""
    demand = default_demand(mirror)
    ts = 1e-4
    per = round(demand.sample_period_s / ts)
    config = ControllerConfig(mirror, u0_v=20.0, control_period_s=ts)
    t, states, volts, decisions = closed_loop(config, lambda k: demand.sample(k // per), round(seconds / ts))
    steady = t >= seconds / 2
    lag = phase_lag_deg(t[steady], states[steady, 0], demand)
    assert abs(lag - expected) <= 1.5
    assert not any(d.failed for d in decisions)


@pytest.mark.parametrize(("mirror", "target_deg"), [("large", 8.35), ("small", 3.57)])
def test_prediction_reduces_sliding_oscillation(mirror, target_deg):
    """Section 5.1.2: the one-step prediction reduces the steady oscillation in sliding mode.
    Without it the plan is solved from x(t_k) but applied from t_k + Ts, i.e. from a stale
    state: measured tail amplitudes 0.17 vs 0.026 deg (large) and 0.72 vs 0.22 deg (small)."""
    phi_f = math.radians(target_deg)
    amplitude = {}
    for prediction in (True, False):
        config = ControllerConfig(mirror, u0_v=20.0, control_period_s=1e-3, prediction=prediction)
        t, states, volts, decisions = closed_loop(config, lambda k: phi_f, 300)
        amplitude[prediction] = np.max(np.abs(states[t > 0.2, 0] - phi_f))
        assert decisions[5].predicted is prediction
        if not prediction:
            assert decisions[5].solved_from == tuple(states[5])
    assert amplitude[False] > 2.5 * amplitude[True]


def test_prediction_is_the_exact_one_step_state():
    config = ControllerConfig("small", u0_v=20.0, control_period_s=1e-4)
    model = linear_model("small", "c0", 3)
    phi, gamma = model.zoh(1e-4)
    ctrl = TrackingController(config)
    x = np.array([0.01, 0.3, -0.2])
    first = ctrl.step(x, 0.05)
    assert first.voltage == 0.0  # nothing committed before the first step
    second = ctrl.step(x, 0.05)
    assert second.voltage == first.next_voltage
    assert np.allclose(second.solved_from, phi @ x + gamma * first.next_voltage, rtol=1e-14, atol=1e-16)


def test_without_delay_the_output_is_applied_at_once():
    config = ControllerConfig("large", prediction=False, computation_delay=False)
    decision = TrackingController(config).step([0.0, 0.0, 0.0], math.radians(8.35))
    assert decision.voltage == decision.next_voltage == 20.0
    assert decision.solved_from == (0.0, 0.0, 0.0)


def test_tie_counts_as_already_switched():
    """A first interval shorter than tie_s (0.5 us) is a tie: the output takes the next sign."""
    model = linear_model("large", "c0", 3)
    phi_f = math.radians(8.35)
    plan = TimeOptimalSolver(model, -20.0, 20.0).solve([0.0, 0.0, 0.0], [phi_f, 0.0, 0.0])
    for before_switch, expected in ((0.2e-6, -20.0), (2e-6, 20.0)):
        tau = plan.intervals_s[0] - before_switch
        x = simulate_plan(model, np.zeros(3), Plan(1, (tau,), tau, 0.0, (20.0,)))
        config = ControllerConfig("large", prediction=False, computation_delay=False)
        decision = TrackingController(config).step(x, phi_f)
        assert decision.first_sign == 1
        assert decision.intervals_s[0] == pytest.approx(before_switch, abs=1e-8)
        assert decision.voltage == expected


def test_output_rules_average_and_rounded():
    model = linear_model("small", "c0", 3)
    phi_f = math.radians(0.01)  # a tiny step: the whole plan (1.5 ms) is shorter than Ts = 4 ms
    plan = TimeOptimalSolver(model, -20.0, 20.0).solve([0.0, 0.0, 0.0], [phi_f, 0.0, 0.0])
    ts = 4e-3
    assert plan.total_time_s < ts
    out = {}
    for rule in ("bang", "average", "rounded"):
        config = ControllerConfig("small", control_period_s=ts, output_rule=rule, prediction=False,
                                  computation_delay=False)
        out[rule] = TrackingController(config).step([0.0, 0.0, 0.0], phi_f)
    assert out["bang"].voltage == 20.0 and out["bang"].saturated
    mean = sum(d * u for d, u in zip(plan.intervals_s, plan.u_values, strict=True)) / ts
    assert out["average"].voltage == pytest.approx(mean, rel=1e-9)
    assert abs(out["average"].voltage) < 20.0 and not out["average"].saturated
    # Rounded: every switching instant of a plan shorter than Ts/2 rounds to 0: hold (0 V).
    assert plan.total_time_s < ts / 2 and out["rounded"].voltage == 0.0


def test_aim_next_uses_the_next_sample():
    config = ControllerConfig("small", aim="next")
    ctrl = TrackingController(config)
    decision = ctrl.step([0.0, 0.0, 0.0], 0.01, next_demand_angle=0.02)
    assert decision.target == (0.02, 0.0, 0.0) and decision.demand_angle == 0.02
    with pytest.raises(ValueError, match="next_demand_angle is required when aim is 'next'"):
        ctrl.step([0.0, 0.0, 0.0], 0.01)


def test_equilibrium_target_for_the_damped_design():
    """model-facts: the damped design needs the target [phi_f, 0, c phi_f/Kt] and u_e = 5.948 V."""
    phi_f = math.radians(8.35)
    config = ControllerConfig("large", design="damped", u0_v=20.0, control_period_s=1e-3)
    assert config.resolved_target_mode == "equilibrium"
    assert ControllerConfig("large").resolved_target_mode == "static"
    p = linear_model("large", "damped", 3).params
    t, states, volts, decisions = closed_loop(config, lambda k: phi_f, 300)
    assert decisions[0].target == pytest.approx((phi_f, 0.0, p.c * phi_f / p.Kt), rel=1e-15)
    assert decisions[0].holding_voltage == pytest.approx(5.948, abs=5e-4)  # printed 5.948 V
    assert np.max(np.abs(states[t > 0.2, 0] - phi_f)) < math.radians(0.05)
    # The static reading aims at a state that cannot be held: it ends off the demand.
    static = ControllerConfig("large", design="damped", u0_v=20.0, target_mode="static")
    t, states, volts, decisions = closed_loop(static, lambda k: phi_f, 300)
    assert decisions[0].target == (phi_f, 0.0, 0.0)


def test_order_2_controller():
    phi_f = math.radians(3.57)
    config = ControllerConfig("small", order=2, u0_v=20.0, control_period_s=1e-3)
    t, states, volts, decisions = closed_loop(config, lambda k: phi_f, 200)
    assert decisions[0].target == (phi_f, 0.0) and len(decisions[0].solved_from) == 2
    assert abs(states[-1, 0] - phi_f) < math.radians(0.5)


def test_solver_failure_falls_back_without_raising():
    ctrl = TrackingController(ControllerConfig("large", prediction=False, computation_delay=False))
    good = ctrl.step([0.0, 0.0, 0.0], 0.1)
    assert good.voltage == 20.0 and not good.failed

    # The compiled solve fails for real: no plan meets a negative tolerance.
    _kernel, solver_ws = ctrl.solver.fast_path()
    solver_ws[WS_TOL] = -1.0
    bad = ctrl.step([0.0, 0.0, 0.0], 0.1)
    assert bad.failed and bad.fallback and bad.voltage == 20.0  # keeps the previous command
    assert bad.intervals_s == () and math.isnan(bad.total_time_s)


def test_unreachable_equilibrium_does_not_crash():
    # u0 = 5 V cannot hold 8.35 deg on the damped design (u_e = 5.948 V).
    config = ControllerConfig("large", design="damped", u0_v=5.0)
    ctrl = TrackingController(config)
    for _ in range(5):
        decision = ctrl.step([0.0, 0.0, 0.0], math.radians(8.35))
        assert isinstance(decision, ControlDecision)
        assert abs(decision.voltage) <= 5.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(mirror="medium"), "mirror must be one of large, small"),
        (dict(mirror="large", design="nominal"), "design must be one of c0, damped"),
        (dict(mirror="large", order=4), "order must be one of 2, 3"),
        (dict(mirror="large", u0_v=-3), "u0_v must be a number in \\(0, 100\\] V, got -3"),
        (dict(mirror="large", control_period_s=0.0), "control_period_s must be a number in \\[1e-05, 0.1\\] s, got 0.0"),
        (dict(mirror="large", aim="previous"), "aim must be one of latest, next"),
        (dict(mirror="large", output_rule="pwm"), "output_rule must be one of bang, average, rounded"),
        (dict(mirror="large", target_mode="moving"), "target_mode must be one of auto, static, equilibrium"),
        (dict(mirror="large", prediction="yes"), "prediction must be true or false"),
        (dict(mirror="large", computation_delay=False), "prediction must be False when computation_delay is False"),
        (dict(mirror="large", tie_s=-1e-6), "tie_s must be a number in \\[0, 0.1\\) s, got -1e-06"),
    ],
)
def test_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ControllerConfig(**kwargs)


def test_step_validation():
    ctrl = TrackingController(ControllerConfig("large"))
    with pytest.raises(ValueError, match="measured_state must have 3 entries"):
        ctrl.step([0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="must be finite"):
        ctrl.step([0.0, float("nan"), 0.0], 0.1)
    with pytest.raises(ValueError, match="config must be a ControllerConfig"):
        TrackingController("large")  # type: ignore[arg-type]  # the point of the test: a wrong type refused


def test_deterministic():
    config = ControllerConfig("small", control_period_s=1e-4)
    demand = default_demand("small")
    runs = []
    for _ in range(2):
        _, states, volts, _ = closed_loop(config, lambda k: demand.sample(k // 40), 500, tc=TC)
        runs.append((states, volts))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])


def warm_slots(ctrl: TrackingController) -> np.ndarray:
    """What the solver keeps from earlier solves (warm-start corrections, last solutions, last sign)."""
    from scan_nodes.core import _timeoptimal_kernel as k

    ws = ctrl.solver.fast_path()[1]
    return np.concatenate([ws[k.WS_CORR : k.WS_CORR + 6], ws[k.WS_CORR_OK : k.WS_CORR_OK + 2],
                           ws[k.WS_PREV : k.WS_PREV + 6], ws[k.WS_PREV_OK : k.WS_PREV_OK + 2], ws[k.WS_LAST_SIGN : k.WS_LAST_SIGN + 1]])


def test_reset_makes_a_used_controller_behave_like_a_fresh_one():
    """After reset, a controller that tracked for 300 periods (warm-start state filled) takes
    the same decisions with the same solver work (Newton iterations) as a new controller, step
    for step, from 0 V committed; before the fix reset kept the warm start."""
    config = ControllerConfig("small", control_period_s=1e-4)
    demand = default_demand("small")
    _, states, _, _ = closed_loop(config, lambda k: demand.sample(k // 40), 600, tc=TC)
    used = TrackingController(config)
    for k in range(300):
        used.step(states[k], demand.sample(k // 40))
    assert used.committed_voltage != 0.0 and np.any(warm_slots(used) != 0.0)  # it has something to forget
    used.reset()
    fresh = TrackingController(config)
    assert used.committed_voltage == 0.0
    np.testing.assert_array_equal(warm_slots(used), warm_slots(fresh))
    for k in range(300, 600):  # a later stretch: its first solves would profit from a kept warm start
        a = used.step(states[k], demand.sample(k // 40))
        b = fresh.step(states[k], demand.sample(k // 40))
        assert (a.voltage, a.next_voltage, a.intervals_s) == (b.voltage, b.next_voltage, b.intervals_s), k
        assert used.solver.last_newton_iterations == fresh.solver.last_newton_iterations, k


def state_before_the_first_switch(model, u0: float, target_deg: float, remaining_s: float) -> tuple[np.ndarray, float]:
    """A state ``remaining_s`` before the first switch of the time-optimal plan from rest to
    ``target_deg`` (propagated exactly along its first arc), and that plan's first voltage."""
    plan = TimeOptimalSolver(model, -u0, u0).solve(np.zeros(model.order), [math.radians(target_deg), 0.0, 0.0])
    first = plan.intervals_s[0] - remaining_s
    x = simulate_plan(model, np.zeros(model.order), Plan(plan.first_sign, (first,), first, 0.0, (plan.u_values[0],)))
    return x, plan.u_values[0]


@pytest.mark.parametrize("remaining_us, switched", [(0.3, True), (0.8, False)])
def test_a_first_interval_under_about_half_a_microsecond_is_a_tie(remaining_us: float, switched: bool):
    """Model facts: a plan whose first interval is shorter than about 0.5 us is a numerical tie
    and counts as already switched. Hand-made case: the exact state 0.3 us (0.8 us) before the
    first switch of the 8.35 deg transfer; the default tie gives the second interval's voltage
    (the first's); without a tie both give the first's, so the tie is what decides."""
    model = linear_model("large", "c0", 3)
    x, first_voltage = state_before_the_first_switch(model, 20.0, 8.35, remaining_us * 1e-6)
    direct = dict(prediction=False, computation_delay=False)  # the output for this very state
    decision = TrackingController(ControllerConfig("large", **direct)).step(x, math.radians(8.35))
    np.testing.assert_allclose(decision.intervals_s[0], remaining_us * 1e-6, rtol=0, atol=1e-9)
    assert decision.voltage == (-first_voltage if switched else first_voltage)
    untied = TrackingController(ControllerConfig("large", tie_s=0.0, **direct)).step(x, math.radians(8.35))
    assert untied.voltage == first_voltage

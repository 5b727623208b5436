"""Exact stick-slip plant: independent event simulation, report section 3.5, linear limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scan_nodes.core.actuator import linear_model
from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM, EVENT_KINDS, StickSlipPlant

TC = DEFAULT_FRICTION_TC_NM  # N m, the friction level fixed by model-facts (section 3.5 window, section 6 run)


# --- an independent reference: scipy's adaptive integrator with event location ---------------


class ReferenceStickSlip:
    """Stick-slip by ``solve_ivp`` (DOP853, rtol 1e-12) with terminal events, same stick rule."""

    def __init__(self, model, tc):
        self.a = np.array(model.A)
        self.b = np.array(model.B)
        self.j = model.params.J
        self.tc = tc
        self.n = model.order
        self.x = np.zeros(self.n)
        self.s = 0  # starts at rest, stuck
        self.t = 0.0
        self.events = []

    def torque(self, x, u):
        return self.j * (self.a[1] @ x + self.b[1] * u)

    def hold(self, u, dt):
        t_end = self.t + dt
        opts = dict(method="DOP853", rtol=1e-12, atol=1e-15)
        while self.t < t_end - 1e-15:
            if self.s == 0:
                tq = self.torque(self.x, u)
                if abs(tq) > self.tc:
                    self.s = 1 if tq > 0 else -1
                    self.events.append((self.t, "break"))
                    continue
                if self.n == 2:
                    self.t = t_end
                    break

                def stuck_rhs(t, y):
                    return [self.a[2, 2] * y[0] + self.b[2] * u]

                phi = self.x[0]

                # This step's stuck angle, bound as a default (the events run within the step).
                def upper(t, y, phi=phi):
                    return self.j * (self.a[1, 0] * phi + self.a[1, 2] * y[0]) - self.tc

                def lower(t, y, phi=phi):
                    return self.j * (self.a[1, 0] * phi + self.a[1, 2] * y[0]) + self.tc

                upper.terminal = lower.terminal = True
                sol = solve_ivp(stuck_rhs, (self.t, t_end), [self.x[2]], events=(upper, lower), **opts)
                self.x[2] = sol.y[0, -1]
                self.t = sol.t[-1]
                hit = [k for k in range(2) if sol.t_events[k].size]
                if hit:
                    self.s = 1 if hit[0] == 0 else -1
                    self.events.append((self.t, "break"))
                continue
            s = self.s

            def rhs(t, y, s=s):  # this step's slip sign, bound as a default
                dy = self.a @ y + self.b * u
                dy[1] -= s * self.tc / self.j
                return dy

            def zero(t, y):
                return y[1]

            zero.terminal = True
            zero.direction = -s
            sol = solve_ivp(rhs, (self.t, t_end), self.x, events=zero, **opts)
            self.x = sol.y[:, -1].copy()
            self.t = sol.t[-1]
            if sol.t_events[0].size:
                self.x[1] = 0.0
                if abs(self.torque(self.x, u)) <= self.tc:
                    self.s = 0
                    self.events.append((self.t, "stick"))
                else:
                    self.s = -s
                    self.events.append((self.t, "reverse"))
        self.t = t_end


def random_voltages(rng, count):
    """Held voltages mixing large drives (sliding, reversals) and small ones (sticking)."""
    volts = []
    while len(volts) < count:
        if rng.random() < 0.35:
            value = rng.uniform(-4.0, 4.0)  # around the 2.65 V break-away level
        else:
            value = rng.choice([-1.0, 1.0]) * rng.uniform(5.0, 20.0)
        volts.extend([value] * int(rng.integers(1, 30)))
    return volts[:count]


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("design", ["c0", "nominal"])
@pytest.mark.parametrize("order", [3, 2])
def test_agrees_with_independent_event_simulation(mirror, design, order):
    model = linear_model(mirror, design, order)
    rng = np.random.default_rng(12345)
    dt = 1e-3
    volts = random_voltages(rng, 300)
    plant = StickSlipPlant(model, TC)
    ref = ReferenceStickSlip(model, TC)
    scale = np.array([0.2, 20.0, 3.0][:order])  # typical magnitudes of phi, omega, i
    for u in volts:
        plant.step(u, dt)
        ref.hold(u, dt)
        # DOP853 at rtol 1e-12 carries ~1e-10 relative error over 0.3 s of repeated restarts;
        # 1e-8 of the typical magnitude leaves a margin and still catches any wrong event.
        assert np.all(np.abs(plant.state - ref.x) <= 1e-8 * scale), (plant.time, plant.state, ref.x)
        assert plant.stuck == (ref.s == 0)
    ours = plant.pop_events()
    assert [k for _, k in ours] == [k for _, k in ref.events]
    assert {k for _, k in ours} >= {"break", "stick"}  # the sequence exercises sticking
    for (t_ours, _), (t_ref, _) in zip(ours, ref.events, strict=True):
        # Event times by root-finding on the exact solution vs. the integrator's event
        # location (tolerance-limited): 1e-9 s is far below any physical time scale here.
        assert t_ours == pytest.approx(t_ref, abs=1e-9)


# --- report section 3.5 ---------------------------------------------------------------


def run_step(model, u, seconds=3.0, dt=1e-3):
    plant = StickSlipPlant(model, TC)
    for _ in range(int(round(seconds / dt))):
        plant.step(u, dt)
    return plant


def linear_first_peak(model, u0):
    """First peak of the linear step response to u0 (reference by dense exact ZOH)."""
    dt = 1e-6
    phi, gamma = model.zoh(dt)
    x = np.zeros(model.order)
    while True:
        x_new = phi @ x + gamma * u0
        if np.sign(x_new[1]) != np.sign(u0) and x[1] != 0.0:
            return x[0]
        x = x_new


@pytest.mark.parametrize("u0", [1.0, 2.0, 3.0, 4.0, -1.0, -2.5])
def test_step_sticks_at_2_2026_u0_degrees(u0):
    """Section 3.5: u = (+/-T_C Rm/Kt + u0) 1(t) sticks at 2.2026 u0 deg (large, nominal)."""
    model = linear_model("large", "nominal", 3)
    p = model.params
    offset = TC * p.Rm / p.Kt
    plant = run_step(model, offset + u0 if u0 > 0 else -offset + u0)
    assert plant.stuck and plant.velocity == 0.0
    ratio = math.degrees(plant.angle) / u0
    # The report prints 2.2026: half a unit of its last digit is 5e-5.
    assert abs(ratio - 2.2026) <= 5e-5
    # model-facts: the 3rd-order model gives 2.20256 (re-computation figure; 5e-6 = half unit).
    assert abs(ratio - 2.20256) <= 5e-6
    # It sticks exactly at the first peak of the linear step response to u0.
    assert plant.angle == pytest.approx(linear_first_peak(model, u0), rel=1e-6)


@pytest.mark.parametrize("u0", [1.0, 4.0, -3.0])
def test_simplified_model_step_ratio(u0):
    model = linear_model("large", "nominal", 2)
    p = model.params
    offset = TC * p.Rm / p.Kt
    plant = run_step(model, offset + u0 if u0 > 0 else -offset + u0)
    assert plant.stuck
    # model-facts: the simplified model gives 2.20289 (so it would print 2.2029, not 2.2026).
    assert abs(math.degrees(plant.angle) / u0 - 2.20289) <= 5e-6


@pytest.mark.parametrize("order", [3, 2])
@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.999999, 1.0])
def test_step_inside_band_gives_zero(order, fraction):
    """Section 3.5, middle cases: u0 in [-T_C Rm/Kt, 0] (and the mirror case) give 0."""
    model = linear_model("large", "nominal", order)
    p = model.params
    offset = TC * p.Rm / p.Kt
    for u in (offset - fraction * offset, -offset + fraction * offset):
        plant = run_step(model, u, seconds=1.0)
        assert plant.stuck and plant.angle == 0.0 and plant.velocity == 0.0
        assert plant.pop_events() == []
        assert abs(plant.friction_torque) <= TC


def test_break_away_voltage_is_2_65_v():
    p = linear_model("large", "nominal", 3).params
    assert TC * p.Rm / p.Kt == pytest.approx(2.65, abs=0.005)  # model-facts prints 2.65 V


def test_sine_drive_has_exactly_three_sticking_phases():
    """Section 3.5 / Figure 20: u = 5 cos(2 pi 2.5 t) V from rest, large mirror, 5 s."""
    model = linear_model("large", "nominal", 3)
    plant = StickSlipPlant(model, TC)
    dt = 1e-5
    # The voltage is held on 10 us steps at the step's MIDPOINT value: the held signal then
    # differs from the cosine by a zero-mean ripple of <= |u'| dt/2 = 4e-4 V, which shifts
    # event times by O(dt^2 |u''|/|u'|) -- far below the 0.01 ms resolution checked here.
    omega = 2 * math.pi * 2.5
    for k in range(500_000):
        plant.step(5.0 * math.cos(omega * (k + 0.5) * dt), dt)
    events = plant.pop_events()
    sticking = [(t, kind) for t, kind in events if kind in ("stick", "break")]
    # Three sticking phases: from t = 0 (initially at rest) to the first break, then two more.
    assert [kind for _, kind in sticking] == ["break", "stick", "break", "stick", "break"]
    times_ms = [t * 1e3 for t, _ in sticking]
    # model-facts: 0-0.45 ms, 89.9-119.3 ms, 284.6-296.1 ms.  Tolerance = half a unit of the
    # printed digit (0.005 ms / 0.05 ms) plus 0.005 ms for the held-voltage discretisation.
    expected = [(0.45, 0.01), (89.9, 0.055), (119.3, 0.055), (284.6, 0.055), (296.1, 0.055)]
    for value, (target, tol) in zip(times_ms, expected, strict=True):
        assert abs(value - target) <= tol, (value, target)
    # No sticking in the steady oscillation: only reversals after the third phase.
    later = [kind for t, kind in events if t > sticking[-1][0]]
    assert later and set(later) == {"reverse"}
    assert not plant.stuck


# --- linear limit, stuck invariants, API ---------------------------------------------------


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("design", ["c0", "nominal", "damped"])
@pytest.mark.parametrize("order", [3, 2])
def test_linear_plant_equals_zoh(mirror, design, order):
    model = linear_model(mirror, design, order)
    plant = StickSlipPlant(model, 0.0)
    dt = 1e-4
    phi, gamma = model.zoh(dt)
    x = np.zeros(order)
    rng = np.random.default_rng(7)
    for u in rng.uniform(-20, 20, 500):
        plant.step(float(u), dt)
        x = phi @ x + gamma * u
    # Same matrices, same operations up to summation order: agreement to rounding.
    assert np.allclose(plant.state, x, rtol=1e-12, atol=1e-15)
    assert plant.events == [] and not plant.stuck and plant.friction_torque == 0.0


def test_stuck_velocity_is_exactly_zero_and_static_friction_balances():
    model = linear_model("small", "c0", 3)
    plant = StickSlipPlant(model, TC)
    for _ in range(100):
        plant.step(1.0, 1e-4)  # 1 V is inside the 2.65 V band
        assert plant.stuck and plant.velocity == 0.0 and plant.angle == 0.0
        assert plant.friction_torque == pytest.approx(plant.linear_torque, abs=0.0)
        assert abs(plant.friction_torque) <= TC
    assert plant.current == pytest.approx(1.0 / model.params.Rm, rel=1e-6)
    # Drive, then drop the voltage: it must come back to an exact stop.
    for _ in range(200):
        plant.step(10.0, 1e-4)
    assert not plant.stuck and plant.velocity > 0 and plant.friction_torque == TC
    stuck_seen = False
    for _ in range(5000):
        plant.step(-10.0 if plant.velocity > 0 else 0.0, 1e-4)
        if plant.stuck:
            stuck_seen = True
            assert plant.velocity == 0.0
    assert stuck_seen


def test_event_callback_and_kinds():
    seen = []
    plant = StickSlipPlant(linear_model("large", "c0", 3), TC, event_callback=lambda t, k: seen.append((t, k)))
    for _ in range(50):
        plant.step(20.0, 1e-3)
    for _ in range(50):
        plant.step(-20.0, 1e-3)
    events = plant.pop_events()
    assert events == seen and events and {k for _, k in events} <= set(EVENT_KINDS)
    assert plant.pop_events() == []
    assert plant.time == pytest.approx(0.1, abs=1e-15)


def test_initial_state_and_validation():
    model = linear_model("large", "c0", 3)
    plant = StickSlipPlant(model, TC, x0=[0.1, 2.0, 0.5])
    assert not plant.stuck and plant.state.tolist() == [0.1, 2.0, 0.5]
    state = plant.state
    state[0] = 99.0
    assert plant.angle == 0.1  # state is a copy
    with pytest.raises(ValueError, match="friction_tc_nm must be a finite number >= 0"):
        StickSlipPlant(model, -0.1)
    with pytest.raises(ValueError, match="x0 must have 3 entries"):
        StickSlipPlant(model, TC, x0=[0.0, 0.0])
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        StickSlipPlant(model, TC).step(1.0, 0.0)
    with pytest.raises(ValueError, match="voltage must be finite"):
        StickSlipPlant(model, TC).step(float("nan"), 1e-3)
    with pytest.raises(ValueError, match="model must be a LinearModel"):
        StickSlipPlant("large", TC)  # type: ignore[arg-type]  # the point of the test: a wrong type refused


def test_changing_dt_keeps_exact_time_and_results():
    model = linear_model("small", "nominal", 3)
    a = StickSlipPlant(model, TC)
    b = StickSlipPlant(model, TC)
    for _ in range(10):
        a.step(8.0, 1e-4)
    b.step(8.0, 5e-4)
    b.step(8.0, 5e-4)
    assert a.time == pytest.approx(1e-3, abs=1e-16) and b.time == pytest.approx(1e-3, abs=1e-16)
    assert np.allclose(a.state, b.state, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("mirror", ["large", "small"])
def test_closed_loop_chattering_replay_agrees_with_reference(mirror):
    """The hardest case: a time-optimal loop at 0.1 ms chattering around a constant target with
    friction sticks and breaks away hundreds of times; the recorded voltages replayed through
    the reference give the same events (kinds and times) and states."""
    from scan_nodes.core.controller import ControllerConfig, TrackingController

    model = linear_model(mirror, "c0", 3)
    ts = 1e-4
    ctrl = TrackingController(ControllerConfig(mirror, u0_v=20.0, control_period_s=ts))
    plant = StickSlipPlant(model, TC)
    ref = ReferenceStickSlip(model, TC)
    scale = np.array([0.1, 10.0, 3.0])
    for _ in range(1500):
        voltage = ctrl.step(plant.state, math.radians(3.0)).voltage
        plant.step(voltage, ts)
        ref.hold(voltage, ts)
        # Same 1e-8-of-magnitude tolerance as above (measured: below 1e-12).
        assert np.all(np.abs(plant.state - ref.x) <= 1e-8 * scale)
    ours = plant.pop_events()
    assert sum(kind == "stick" for _, kind in ours) > 100  # the case really chatters through sticking
    assert [k for _, k in ours] == [k for _, k in ref.events]
    assert max(abs(a[0] - b[0]) for a, b in zip(ours, ref.events, strict=True)) <= 1e-9


@pytest.mark.parametrize("order", [2, 3])
def test_outputs_are_the_properties(order):
    """``outputs()`` (the plant node's one read per step) is the five properties, sliding and stuck."""
    plant = StickSlipPlant(linear_model("large", "c0", order), DEFAULT_FRICTION_TC_NM)
    seen_stuck = seen_sliding = False
    for voltage in [0.5] * 3 + [20.0] * 20 + [-20.0] * 20 + [0.0] * 200:
        plant.step(voltage, 1e-4)
        expected = (plant.angle, plant.velocity, plant.current, plant.friction_torque, plant.stuck)
        assert plant.outputs() == expected
        assert all(type(a) is type(b) for a, b in zip(plant.outputs(), expected, strict=True))
        seen_stuck, seen_sliding = seen_stuck or plant.stuck, seen_sliding or not plant.stuck
    assert seen_stuck and seen_sliding

"""Exact stick-slip simulation of a mirror actuator with Coulomb friction (report section 3.5).

The linear actuator model (:mod:`scan_nodes.core.actuator`, order 3 ``[phi, omega, i]`` or the
simplified order 2 ``[phi, omega]``, any design) is extended by Coulomb's dry friction of level
``T_C`` acting on the inertia::

    J domega/dt = T_RL - T_CF,       T_RL = Kt i - c phi - h omega        (order 3)
                                      T_RL = Kt (u - Kb omega)/Rm - c phi - h omega   (order 2)
    T_CF = T_C sign(omega)  while sliding,   T_CF = T_RL (in [-T_C, T_C]) while stuck.

Stick rule (model-facts, reproduces the report's statements):

- a resting (stuck) mirror stays stuck, with ``omega`` exactly 0 and ``phi`` constant, while
  ``|T_RL| <= T_C``; it breaks away, in the direction of ``T_RL``, when ``T_RL`` leaves the band;
- a sliding mirror whose velocity reaches 0 sticks if ``|T_RL| <= T_C`` at that instant,
  otherwise it reverses (the friction sign flips) without stopping.

Between events the system is affine with constant input (the held voltage ``u`` and the
friction torque ``s T_C``), so it is integrated exactly.  Velocity zeros are located as events:
a rigorous bound on ``|d^2 omega/dt^2|`` over the interval (from the modal form of
``dx/dt = A x + b``) either proves that ``omega`` keeps its sign (the common case, a handful of
float operations on top of ``Phi x + Gamma u``) or triggers a bisection that isolates the first
zero, which is then refined by safeguarded Newton iteration on the closed-form ``omega(t)``.
Break-away from a stuck state is found in closed form (order 3: the current is a single
exponential while stuck; order 2: the torque is constant over a held voltage).

``T_C = 0`` gives the linear model: every step is then exactly ``Phi x + Gamma u``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np

from . import _stickslip_kernel as _k
from .actuator import DEFAULT_FRICTION_TC_NM, LinearModel, linear_model
from .matrixexp import expm

__all__ = ["StickSlipPlant", "EVENT_KINDS", "benchmark", "warm_up"]

# Kinds of events reported in ``StickSlipPlant.events`` (the kernel's EVENT_* codes index it).
EVENT_KINDS = ("break", "stick", "reverse")


@lru_cache(maxsize=64)
def _augmented_exponential(m_bytes: bytes, size: int, dt: float) -> np.ndarray:
    """``expm(M dt)`` of the augmented ``[[A, B, F], [0, 0, 0]]``, computed once per model and step
    length in a process (plants are built per run, and many runs repeat them)."""
    e = expm(np.frombuffer(m_bytes).reshape(size, size) * dt)
    e.setflags(write=False)
    return e


# The workspace entries StickSlipPlant.outputs reads at once, in the kernel's layout order.
_OUTPUTS = slice(_k.X, _k.OUT_FRICTION_TORQUE + 1)
if (_k.X + 3, _k.DIR + 1, _k.VOLTAGE + 1, _k.OUT_CURRENT + 1, _k.OUT_LINEAR_TORQUE + 1) != (
    _k.DIR, _k.VOLTAGE, _k.OUT_CURRENT, _k.OUT_LINEAR_TORQUE, _k.OUT_FRICTION_TORQUE
):  # pragma: no cover - a layout change must update outputs()
    raise ImportError("stickslip: the kernel's workspace layout changed; update StickSlipPlant.outputs")


class StickSlipPlant:
    """One mirror actuator with exact Coulomb stick-slip friction, driven by held voltages.

    The integration is the compiled :func:`scan_nodes.core._stickslip_kernel.plant_step`; this
    class prepares its workspaces, checks the inputs, keeps the time and reports the events.

    Parameters
    ----------
    model:
        The linear actuator model (any mirror, design and order 2 or 3).
    friction_tc_nm:
        Coulomb friction level ``T_C`` in N m (``>= 0``; 0 gives the linear model).
    x0:
        Initial state (length ``model.order``); default the zero state.  A state with
        ``omega == 0`` starts stuck (if ``T_C > 0``); it breaks away at the first step if the
        torque is outside the band.
    event_callback:
        Optional ``callback(time_s, kind)`` called at every event, in addition to ``events``.
    record_events:
        Keep events in ``events`` (default).  Long runs that never call :meth:`pop_events`
        can switch it off; the callback is called either way.
    """

    def __init__(
        self,
        model: LinearModel,
        friction_tc_nm: float = DEFAULT_FRICTION_TC_NM,
        x0: Sequence[float] | None = None,
        event_callback: Callable[[float, str], None] | None = None,
        record_events: bool = True,
    ) -> None:
        if not isinstance(model, LinearModel):
            raise ValueError(f"model must be a LinearModel, got {type(model).__name__}")
        friction_tc_nm = float(friction_tc_nm)
        if not (math.isfinite(friction_tc_nm) and friction_tc_nm >= 0.0):
            raise ValueError(f"friction_tc_nm must be a finite number >= 0 N m, got {friction_tc_nm}")
        n = model.order
        if x0 is None:
            state = [0.0] * n
        else:
            state = [float(v) for v in np.asarray(x0, dtype=float).ravel()]
            if len(state) != n:
                raise ValueError(f"x0 must have {n} entries for an order-{n} model, got {len(state)}")
            if not all(math.isfinite(v) for v in state):
                raise ValueError(f"x0 must be finite, got {state}")
        self.model = model
        self.friction_tc_nm = friction_tc_nm
        self.event_callback = event_callback
        self.record_events = bool(record_events)
        self.events: list[tuple[float, str]] = []
        self._n = n
        self._time_base = 0.0  # time = _time_base + _steps * _dt: no drift over many fixed steps
        self._steps = 0
        self._dt = 0.0
        self._ws, self._cws, self._events = _k.new_workspaces()
        ws = self._ws
        ws[_k.X : _k.X + n] = state
        # direction s: +1/-1 sliding, 0 stuck.  Friction-free plants never stick.
        if friction_tc_nm > 0.0 and state[1] == 0.0:
            ws[_k.DIR] = 0
        else:
            ws[_k.DIR] = 1 if state[1] >= 0.0 else -1
        self._setup_model()
        _k.store_outputs(ws)

    # ------------------------------------------------------------------ precomputation
    def _setup_model(self) -> None:
        m = self.model
        p = m.params
        n = self._n
        ws, cws = self._ws, self._cws
        a = np.array(m.A, dtype=float)
        b = np.array(m.B, dtype=float)
        f = np.zeros(n)
        f[1] = -1.0 / p.J  # d(omega)/dt per N m of friction torque T_CF
        self._a_np, self._b_np, self._f_np = a, b, f
        ws[_k.N] = n
        ws[_k.TC] = self.friction_tc_nm
        ws[_k.INERTIA] = p.J
        ws[_k.KB] = p.Kb
        ws[_k.RM] = p.Rm
        for r in range(n):
            ws[_k.A + 3 * r : _k.A + 3 * r + n] = a[r]
        ws[_k.B : _k.B + n] = b
        lam, v = np.linalg.eig(a.astype(complex))
        vinv = np.linalg.inv(v)
        # Python complex numbers while precomputing, stored exactly in the complex workspace.
        self._lam = [complex(x) for x in lam]
        self._v = [[complex(v[r, k]) for k in range(n)] for r in range(n)]
        self._vinv = [[complex(vinv[k, j]) for j in range(n)] for k in range(n)]
        # omega(t) = omega0 + sum_k q_k (e^{l_k t} - 1)/l_k with q_k = V[1,k] (Vinv y0)_k, where
        # y0 = dx/dt at t = 0 (so no particular solution is needed, even for c = 0).
        self._w_row = list(self._v[1])
        # |omega''(t)| <= sum_k |l_k q_k| growth_k and |omega'''| <= sum_k |l_k^2 q_k| growth_k.
        self._growth_rate = [max(0.0, x.real) for x in self._lam]
        cws[_k.C_LAM : _k.C_LAM + n] = self._lam
        for r in range(n):
            cws[_k.C_V + 3 * r : _k.C_V + 3 * r + n] = self._v[r]
            cws[_k.C_VINV + 3 * r : _k.C_VINV + 3 * r + n] = self._vinv[r]
        cws[_k.C_WROW : _k.C_WROW + n] = self._w_row
        ws[_k.GROWTH_RATE : _k.GROWTH_RATE + n] = self._growth_rate
        ws[_k.STUCK_RATE] = float(a[2, 2]) if n == 3 else 0.0  # di/dt = a22 i + b2 u while stuck
        ws[_k.STUCK_GAIN] = float(b[2]) if n == 3 else 0.0
        self._hot_dt = -1.0

    def _prepare_dt(self, dt: float) -> None:
        """Precompute ``Phi``, ``Gamma_u``, ``Gamma_f`` (and stuck decay) for a step of ``dt``."""
        n = self._n
        ws, cws = self._ws, self._cws
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = self._a_np
        m[:n, n] = self._b_np
        m[:n, n + 1] = self._f_np
        e = _augmented_exponential(m.tobytes(), n + 2, dt)
        phi, gu, gf = e[:n, :n], e[:n, n], e[:n, n + 1]
        if self.friction_tc_nm == 0.0:
            # The linear plant must equal the model's own ZOH discretisation bit for bit.
            phi, gu = self.model.zoh(dt)
        ws[_k.PHI : _k.PHI + n * n] = np.asarray(phi).ravel()
        ws[_k.GU : _k.GU + n] = gu
        ws[_k.GF : _k.GF + n] = gf
        ws[_k.STUCK_DECAY] = math.exp(float(ws[_k.STUCK_RATE]) * dt)
        # Bound on growth of the modal terms over one step (1 for the stable/zero modes).
        growth = [math.exp(r * dt) for r in self._growth_rate]
        ws[_k.GROWTH : _k.GROWTH + n] = growth
        lam = self._lam
        # Rows r2_k with |omega''| <= sum_k |r2_k . y0| growth_k.
        vinv = self._vinv
        r2 = [tuple(lam[k] * self._w_row[k] * vinv[k][j] for j in range(n)) for k in range(n)]
        for k in range(n):
            cws[_k.C_R2 + 3 * k : _k.C_R2 + 3 * k + n] = r2[k]
        # Real majorant of the same bound by the triangle inequality: sum_j crude_j |y0_j|.
        ws[_k.CRUDE : _k.CRUDE + n] = [sum(abs(r2[k][j]) * growth[k] for k in range(n)) for j in range(n)]
        self._hot_dt = dt
        if self._dt != dt:
            self._time_base += self._steps * self._dt
            self._steps = 0
            self._dt = dt

    def fast_path(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ws, cws, events)`` prepared for steps of ``dt`` s, for compiled callers of
        :func:`scan_nodes.core._stickslip_kernel.plant_step` (the closed loop's kernel).

        Steps taken that way bypass this object's clock and event list: the caller owns the
        plant from then on.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite number > 0 s, got {dt}")
        if dt != self._hot_dt:
            self._prepare_dt(float(dt))
        return self._ws, self._cws, self._events

    # ------------------------------------------------------------------ public state
    @property
    def state(self) -> np.ndarray:
        """Copy of the state ``[phi, omega(, i)]`` (rad, rad/s, A)."""
        return self._ws[_k.X : _k.X + self._n].copy()

    def outputs(self) -> tuple[float, float, float, float, bool]:
        """``(angle, velocity, current, friction_torque, stuck)`` in one read: the properties of
        those names, for a caller that publishes them all at every step (the plant node)."""
        angle, velocity, _x2, direction, _voltage, current, _linear, friction = self._ws[_OUTPUTS].tolist()
        return angle, velocity, current, friction, direction == 0.0

    @property
    def angle(self) -> float:
        return float(self._ws[_k.X])

    @property
    def velocity(self) -> float:
        return float(self._ws[_k.X + 1])

    @property
    def current(self) -> float:
        """LAT current (A); for the order-2 model the quasi-static ``(u - Kb omega)/Rm``."""
        return float(self._ws[_k.OUT_CURRENT])

    @property
    def stuck(self) -> bool:
        return bool(self._ws[_k.DIR] == 0.0)

    @property
    def time(self) -> float:
        """Plant time (s): the sum of all ``dt`` stepped so far."""
        return self._time_base + self._steps * self._dt

    @property
    def disturbance_nm(self) -> float:
        """External torque ``T_D`` (N m) on the inertia, held over every following step until changed.

        It adds to ``T_RL`` (so a stuck mirror breaks away when ``|T_RL + T_D|`` leaves the band)
        and, being constant over a step like the voltage, keeps the step's integration exact.
        """
        return float(self._ws[_k.DISTURBANCE])

    @disturbance_nm.setter
    def disturbance_nm(self, torque_nm: float) -> None:
        torque_nm = float(torque_nm)
        if not math.isfinite(torque_nm):
            raise ValueError(f"disturbance_nm must be finite, got {torque_nm}")
        self._ws[_k.DISTURBANCE] = torque_nm

    @property
    def voltage(self) -> float:
        """The voltage held during the last step (0 before the first)."""
        return float(self._ws[_k.VOLTAGE])

    @property
    def linear_torque(self) -> float:
        """``T_RL``: the non-friction torque (N m) at the current instant (last voltage held)."""
        return float(self._ws[_k.OUT_LINEAR_TORQUE])

    @property
    def friction_torque(self) -> float:
        """``T_CF`` (N m), subtracted from ``T_RL``: ``s T_C`` while sliding, ``T_RL`` while stuck."""
        return float(self._ws[_k.OUT_FRICTION_TORQUE])

    def pop_events(self) -> list[tuple[float, str]]:
        """Events ``(time_s, kind)`` since the last call, oldest first; clears the list."""
        out, self.events = self.events, []
        return out

    # ------------------------------------------------------------------ stepping
    def step(self, voltage: float, dt: float) -> None:
        """Hold ``voltage`` (V) for ``dt`` seconds and integrate exactly, events included."""
        u = self._checked_step(voltage, dt)
        count = _k.plant_step(self._ws, self._cws, self._events, u, float(dt))
        self._after_step(count)

    def step_cdr(self, voltage: float, dt: float, state: np.ndarray, state_start: int, sec: int, nanosec: int) -> int:
        """:meth:`step`, and the state reached written into the CDR bytes of a ``MirrorState``
        stamped ``sec, nanosec`` with ``voltage`` held (one compiled call for the plant node:
        :func:`scan_nodes.core._stickslip_kernel.plant_step_cdr` says what ``state`` and
        ``state_start`` are); returns the message's length in bytes. The same checks, arithmetic
        and events as :meth:`step`."""
        u = self._checked_step(voltage, dt)
        count, size = _k.plant_step_cdr(self._ws, self._cws, self._events, u, float(dt), state, state_start, sec, nanosec)
        self._after_step(count)
        return size

    def _checked_step(self, voltage: float, dt: float) -> float:
        """The voltage of a step of ``dt`` s, both checked; the step's matrices made for a new ``dt``."""
        if dt != self._hot_dt:
            if not (dt > 0.0 and math.isfinite(dt)):
                raise ValueError(f"dt must be a finite number > 0 s, got {dt}")
            self._prepare_dt(float(dt))
        u = float(voltage)
        if not math.isfinite(u):
            raise ValueError(f"voltage must be finite, got {voltage}")
        return u

    def _after_step(self, count: int) -> None:
        """The ``count`` events the kernel found in the step just taken, emitted; the step counted."""
        if count and (self.record_events or self.event_callback is not None):
            t_start = self.time
            for elapsed, kind in self._events[:count].tolist():
                self._emit(t_start + elapsed, EVENT_KINDS[int(kind)])
        self._steps += 1

    def _emit(self, t: float, kind: str) -> None:
        if self.record_events:
            self.events.append((t, kind))
        if self.event_callback is not None:
            self.event_callback(t, kind)


def benchmark(n_steps: int = 20_000, dt: float = 1e-4) -> dict[str, float]:
    """Micro-benchmark: mean microseconds per ``step`` call in typical situations."""
    results: dict[str, float] = {}

    def run(name: str, plant: StickSlipPlant, voltages: Sequence[float]) -> None:
        t0 = time.perf_counter()
        for v in voltages:
            plant.step(v, dt)
        results[name] = (time.perf_counter() - t0) / len(voltages) * 1e6

    rng = np.random.default_rng(0)
    large = linear_model("large", "c0", 3)
    small = linear_model("small", "c0", 3)
    run("linear (T_C=0), large c0 o3", StickSlipPlant(large, 0.0), [5.0] * n_steps)
    plant = StickSlipPlant(large, 0.1)
    plant.step(20.0, 0.01)
    run("sliding no event, large c0 o3", plant, [20.0] * n_steps)
    plant = StickSlipPlant(linear_model("large", "nominal", 3), 0.1)
    plant.step(5.0, 0.01)
    run("sliding no event, large nominal o3", plant, [5.0] * (n_steps // 10))
    plant = StickSlipPlant(linear_model("large", "c0", 2), 0.1)
    plant.step(20.0, 0.01)
    run("sliding no event, large c0 o2", plant, [20.0] * n_steps)
    run("stuck, large c0 o3", StickSlipPlant(large, 0.1), [0.5] * n_steps)
    # Bang-bang chattering like the closed loop at steady state: sign flips every 1-3 steps.
    signs = np.where(rng.random(n_steps) < 0.4, -1.0, 1.0).cumprod() * 20.0
    run("chattering +/-20 V random, small c0 o3", StickSlipPlant(small, 0.1), list(signs))
    t = np.arange(n_steps) * dt
    run("5 cos(2 pi 2.5 t) V, large nominal o3", StickSlipPlant(linear_model("large", "nominal", 3), 0.1),
        list(5.0 * np.cos(2 * np.pi * 2.5 * t)))
    return results


def warm_up() -> None:
    """Compile (or load from numba's cache) the plant's kernel, so a node's first step is fast."""
    for order in (2, 3):
        plant = StickSlipPlant(linear_model("large", "c0", order), DEFAULT_FRICTION_TC_NM, record_events=False)
        plant.step(20.0, 1e-3)
        plant.step_cdr(20.0, 1e-3, np.zeros(128, np.uint8), 18, 0, 0)


if __name__ == "__main__":  # pragma: no cover - manual benchmark
    for key, value in benchmark().items():
        print(f"{key:45s} {value:8.2f} us/step")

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

import cmath
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.linalg import expm

from .actuator import LinearModel, linear_model

__all__ = ["StickSlipPlant", "EVENT_KINDS", "benchmark"]

# Kinds of events reported in ``StickSlipPlant.events``.
EVENT_KINDS = ("break", "stick", "reverse")

DEFAULT_FRICTION_TC_NM = 0.1
# Sub-intervals shorter than this are not split further: a velocity that touches zero
# tangentially (measure-zero case) is then treated as reaching zero at the interval's end.
_MIN_SPLIT_S = 1e-13


def _expm1_over(lam: complex, tau: float) -> complex:
    """``(exp(lam tau) - 1) / lam`` (``tau`` for ``lam = 0``), accurate for small ``lam tau``."""
    z = lam * tau
    if abs(z) < 1e-3:
        # Taylor series of (e^z - 1)/z: the direct formula would lose digits to cancellation.
        return tau * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))))
    return (cmath.exp(z) - 1.0) / lam


class StickSlipPlant:
    """One mirror actuator with exact Coulomb stick-slip friction, driven by held voltages.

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
        self._x = state
        self._voltage = 0.0
        self._time_base = 0.0  # time = _time_base + _steps * _dt: no drift over many fixed steps
        self._steps = 0
        self._dt = 0.0
        # direction s: +1/-1 sliding, 0 stuck.  Friction-free plants never stick.
        if friction_tc_nm > 0.0 and state[1] == 0.0:
            self._dir = 0
        else:
            self._dir = 1 if state[1] >= 0.0 else -1
        self._setup_model()

    # ------------------------------------------------------------------ precomputation
    def _setup_model(self) -> None:
        m = self.model
        p = m.params
        n = self._n
        a = np.array(m.A, dtype=float)
        b = np.array(m.B, dtype=float)
        f = np.zeros(n)
        f[1] = -1.0 / p.J  # d(omega)/dt per N m of friction torque T_CF
        self._a_np, self._b_np, self._f_np = a, b, f
        self._a = tuple(tuple(float(v) for v in row) for row in a)
        self._b = tuple(float(v) for v in b)
        self._inertia = p.J
        lam, v = np.linalg.eig(a.astype(complex))
        vinv = np.linalg.inv(v)
        self._lam = [complex(x) for x in lam]
        # Plain Python complex lists: the event path does scalar math, and numpy scalars would
        # leak into the state and the event times.
        self._v = [[complex(v[r, k]) for k in range(n)] for r in range(n)]
        self._vinv = [[complex(vinv[k, j]) for j in range(n)] for k in range(n)]
        # omega(t) = omega0 + sum_k q_k (e^{l_k t} - 1)/l_k with q_k = V[1,k] (Vinv y0)_k, where
        # y0 = dx/dt at t = 0 (so no particular solution is needed, even for c = 0).
        self._w_row = list(self._v[1])
        # |omega''(t)| <= sum_k |l_k q_k| growth_k and |omega'''| <= sum_k |l_k^2 q_k| growth_k.
        self._growth_rate = [max(0.0, x.real) for x in self._lam]
        self._stuck_rate = float(a[2, 2]) if n == 3 else 0.0  # di/dt = a22 i + b2 u while stuck
        self._stuck_gain = float(b[2]) if n == 3 else 0.0
        self._hot_dt = -1.0

    def _prepare_dt(self, dt: float) -> None:
        """Precompute ``Phi``, ``Gamma_u``, ``Gamma_f`` (and stuck decay) for a step of ``dt``."""
        n = self._n
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = self._a_np
        m[:n, n] = self._b_np
        m[:n, n + 1] = self._f_np
        e = expm(m * dt)
        phi, gu, gf = e[:n, :n], e[:n, n], e[:n, n + 1]
        if self.friction_tc_nm == 0.0:
            # The linear plant must equal the model's own ZOH discretisation bit for bit.
            phi, gu = self.model.zoh(dt)
        self._phi = tuple(float(x) for x in np.asarray(phi).ravel())
        self._gu = tuple(float(x) for x in gu)
        self._gf = tuple(float(x) for x in gf)
        self._stuck_decay = math.exp(self._stuck_rate * dt)
        # Bound on growth of the modal terms over one step (1 for the stable/zero modes).
        self._growth = [math.exp(r * dt) for r in self._growth_rate]
        lam = self._lam
        # Rows r2_k, r3_k with |omega''| <= sum_k |r2_k . y0| growth_k (and r3 for omega''').
        vinv = self._vinv
        self._r2 = [tuple(lam[k] * self._w_row[k] * vinv[k][j] for j in range(n)) for k in range(n)]
        # Real majorant of the same bound by the triangle inequality: sum_j crude_j |y0_j|.
        self._crude = tuple(sum(abs(self._r2[k][j]) * self._growth[k] for k in range(n)) for j in range(n))
        self._hot_dt = dt
        if self._dt != dt:
            self._time_base += self._steps * self._dt
            self._steps = 0
            self._dt = dt

    # ------------------------------------------------------------------ public state
    @property
    def state(self) -> np.ndarray:
        """Copy of the state ``[phi, omega(, i)]`` (rad, rad/s, A)."""
        return np.array(self._x)

    @property
    def angle(self) -> float:
        return self._x[0]

    @property
    def velocity(self) -> float:
        return self._x[1]

    @property
    def current(self) -> float:
        """LAT current (A); for the order-2 model the quasi-static ``(u - Kb omega)/Rm``."""
        if self._n == 3:
            return self._x[2]
        p = self.model.params
        return (self._voltage - p.Kb * self._x[1]) / p.Rm

    @property
    def stuck(self) -> bool:
        return self._dir == 0

    @property
    def time(self) -> float:
        """Plant time (s): the sum of all ``dt`` stepped so far."""
        return self._time_base + self._steps * self._dt

    @property
    def voltage(self) -> float:
        """The voltage held during the last step (0 before the first)."""
        return self._voltage

    @property
    def linear_torque(self) -> float:
        """``T_RL``: the non-friction torque (N m) at the current instant (last voltage held)."""
        return self._linear_torque(self._x, self._voltage)

    @property
    def friction_torque(self) -> float:
        """``T_CF`` (N m), subtracted from ``T_RL``: ``s T_C`` while sliding, ``T_RL`` while stuck."""
        if self._dir == 0:
            return self._linear_torque(self._x, self._voltage)
        if self.friction_tc_nm == 0.0:
            return 0.0
        return self._dir * self.friction_tc_nm

    def pop_events(self) -> list[tuple[float, str]]:
        """Events ``(time_s, kind)`` since the last call, oldest first; clears the list."""
        out, self.events = self.events, []
        return out

    # ------------------------------------------------------------------ dynamics helpers
    def _linear_torque(self, x: Sequence[float], u: float) -> float:
        a1 = self._a[1]
        acc = sum(a1[j] * x[j] for j in range(self._n)) + self._b[1] * u
        return self._inertia * acc

    def _derivative(self, x: Sequence[float], u: float, friction: float) -> list[float]:
        a, b, n = self._a, self._b, self._n
        y = [sum(a[r][j] * x[j] for j in range(n)) + b[r] * u for r in range(n)]
        y[1] -= friction / self._inertia
        return y

    def _emit(self, t: float, kind: str) -> None:
        if self.record_events:
            self.events.append((t, kind))
        if self.event_callback is not None:
            self.event_callback(t, kind)

    # ------------------------------------------------------------------ stepping
    def step(self, voltage: float, dt: float) -> None:
        """Hold ``voltage`` (V) for ``dt`` seconds and integrate exactly, events included."""
        if dt != self._hot_dt:
            if not (dt > 0.0 and math.isfinite(dt)):
                raise ValueError(f"dt must be a finite number > 0 s, got {dt}")
            self._prepare_dt(float(dt))
        u = float(voltage)
        if not math.isfinite(u):
            raise ValueError(f"voltage must be finite, got {voltage}")
        self._voltage = u
        s = self._dir
        tc = self.friction_tc_nm
        x = self._x
        if s != 0:
            # Sliding: exact step with friction s T_C, then prove omega kept its sign.
            ph, gu, gf = self._phi, self._gu, self._gf
            fr = s * tc
            if self._n == 3:
                x0, x1, x2 = x
                n0 = ph[0] * x0 + ph[1] * x1 + ph[2] * x2 + gu[0] * u + gf[0] * fr
                n1 = ph[3] * x0 + ph[4] * x1 + ph[5] * x2 + gu[1] * u + gf[1] * fr
                n2 = ph[6] * x0 + ph[7] * x1 + ph[8] * x2 + gu[2] * u + gf[2] * fr
                new = [n0, n1, n2]
            else:
                x0, x1 = x
                n0 = ph[0] * x0 + ph[1] * x1 + gu[0] * u + gf[0] * fr
                n1 = ph[2] * x0 + ph[3] * x1 + gu[1] * u + gf[1] * fr
                new = [n0, n1]
            if tc == 0.0 or self._sign_kept(x, new, u, fr, s, dt):
                self._x = new
                self._steps += 1
                return
        elif self._n == 3:
            # Stuck, order 3: the current relaxes exponentially, phi and omega stay put.
            i_inf = -self._stuck_gain * u / self._stuck_rate
            i_end = i_inf + (x[2] - i_inf) * self._stuck_decay
            a1 = self._a[1]
            torque_end = self._inertia * (a1[0] * x[0] + a1[2] * i_end)
            if -tc <= torque_end <= tc:
                x[2] = i_end
                self._steps += 1
                return
        else:
            torque = self._linear_torque(x, u)
            if -tc <= torque <= tc:
                self._steps += 1
                return
        self._event_step(u, dt)
        self._steps += 1

    def _sign_kept(self, x: list[float], new: list[float], u: float, fr: float, s: int, dt: float) -> bool:
        """True when ``s omega > 0`` is PROVEN on (0, dt] (rigorous, conservative).

        With ``|omega''| <= M`` on the step, ``s omega(t) >= s omega(0) + s omega'(0) t - M t^2/2``
        (valid on the first half) and the mirror image from the end (second half); both lower
        envelopes are concave, so checking them at the half's endpoints suffices.  ``M`` comes
        from the modal form ``omega''(t) = sum_k r_k . y0 e^{l_k t}`` with ``y0 = dx/dt(0)``;
        a cheaper real-valued majorant is tried first.
        """
        w0 = s * x[1]
        w1 = s * new[1]
        if w0 <= 0.0 or w1 <= 0.0:
            return False
        a = self._a
        b = self._b
        acc_f = fr / self._inertia
        if self._n == 3:
            y0 = (x[1], a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2] - acc_f,
                  a[2][1] * x[1] + a[2][2] * x[2] + b[2] * u)
            d1 = s * (a[1][0] * new[0] + a[1][1] * new[1] + a[1][2] * new[2] - acc_f)
            c = self._crude
            crude = c[0] * abs(y0[0]) + c[1] * abs(y0[1]) + c[2] * abs(y0[2])
        else:
            y0 = (x[1], a[1][0] * x[0] + a[1][1] * x[1] + b[1] * u - acc_f)
            d1 = s * (a[1][0] * new[0] + a[1][1] * new[1] + b[1] * u - acc_f)
            c = self._crude
            crude = c[0] * abs(y0[0]) + c[1] * abs(y0[1])
        d0 = s * y0[1]
        half = 0.5 * dt
        left = w0 + d0 * half
        right = w1 - d1 * half
        q = dt * dt * 0.125
        margin = left if left < right else right
        if margin > crude * q:
            return True
        bound = 0.0
        for k, row in enumerate(self._r2):
            bound += abs(sum(row[j] * y0[j] for j in range(self._n))) * self._growth[k]
        return margin > bound * q

    # ------------------------------------------------------------------ exact event path
    def _modal_y(self, y0: Sequence[float]) -> list[complex]:
        vinv = self._vinv
        n = self._n
        return [sum(vinv[k][j] * y0[j] for j in range(n)) for k in range(n)]

    def _event_step(self, u: float, dt: float) -> None:
        """Integrate ``dt`` with events (stick, break-away, reversal), exactly."""
        t_start = self.time
        tc = self.friction_tc_nm
        elapsed = 0.0
        x = list(self._x)
        s = self._dir
        guard = 0
        while elapsed < dt:
            guard += 1
            if guard > 10_000:
                raise RuntimeError("stick-slip event loop did not terminate (chattering events)")
            remaining = dt - elapsed
            if s == 0:
                t_break, direction = self._break_time(x, u, remaining)
                if t_break is None:
                    if self._n == 3:
                        i_inf = -self._stuck_gain * u / self._stuck_rate
                        x[2] = i_inf + (x[2] - i_inf) * math.exp(self._stuck_rate * remaining)
                    break
                if self._n == 3 and t_break > 0.0:
                    i_inf = -self._stuck_gain * u / self._stuck_rate
                    x[2] = i_inf + (x[2] - i_inf) * math.exp(self._stuck_rate * t_break)
                elapsed += t_break
                s = direction
                x[1] = 0.0
                self._emit(t_start + elapsed, "break")
                continue
            # Sliding with direction s over at most `remaining`.
            fr = s * tc
            y0 = self._derivative(x, u, fr)
            z = self._modal_y(y0)
            tau_root = self._first_zero(x, y0, z, s, remaining)
            if tau_root is None:
                x = self._flow(x, z, remaining)
                if s * x[1] <= 0.0:
                    # Rounding at a zero sitting exactly on the step's end: keep the sign.
                    x[1] = 0.0
                break
            x = self._flow(x, z, tau_root)
            x[1] = 0.0
            elapsed += tau_root
            torque = self._linear_torque(x, u)
            if -tc <= torque <= tc:
                s = 0
                self._emit(t_start + elapsed, "stick")
            else:
                s = -s
                self._emit(t_start + elapsed, "reverse")
        self._x = x
        self._dir = s

    def _break_time(self, x: list[float], u: float, horizon: float) -> tuple[float | None, int]:
        """First instant in [0, horizon] at which a stuck mirror breaks away, and its direction."""
        tc = self.friction_tc_nm
        torque0 = self._linear_torque(x, u)
        if torque0 > tc:
            return 0.0, 1
        if torque0 < -tc:
            return 0.0, -1
        if self._n == 2:
            return None, 0  # torque constant over the held voltage
        a1 = self._a[1]
        i_inf = -self._stuck_gain * u / self._stuck_rate
        torque_inf = self._inertia * (a1[0] * x[0] + a1[2] * i_inf)
        if -tc <= torque_inf <= tc:
            return None, 0
        direction = 1 if torque_inf > tc else -1
        # Kt i(t) - c phi = direction * T_C with i(t) = i_inf + (i0 - i_inf) e^{rate t}.
        i_break = (direction * tc / self._inertia - a1[0] * x[0]) / a1[2]
        ratio = (i_break - i_inf) / (x[2] - i_inf)
        if not ratio > 0.0:
            return None, 0
        t_break = math.log(ratio) / self._stuck_rate
        if t_break < 0.0:
            t_break = 0.0
        if t_break > horizon:
            return None, 0
        return t_break, direction

    def _flow(self, x: Sequence[float], z: Sequence[complex], tau: float) -> list[float]:
        """Exact affine flow: ``x(tau) = x0 + V diag((e^{l tau}-1)/l) Vinv y0``."""
        v = self._v
        n = self._n
        coef = [_expm1_over(self._lam[k], tau) * z[k] for k in range(n)]
        return [x[r] + sum(v[r][k] * coef[k] for k in range(n)).real for r in range(n)]

    def _omega_and_rate(self, omega0: float, q: Sequence[complex], tau: float) -> tuple[float, float]:
        lam = self._lam
        w = omega0
        d = 0.0
        for k in range(self._n):
            if q[k] != 0:
                w += (q[k] * _expm1_over(lam[k], tau)).real
                d += (q[k] * cmath.exp(lam[k] * tau)).real
        return w, d

    def _first_zero(
        self, x: Sequence[float], y0: Sequence[float], z: Sequence[complex], s: int, horizon: float
    ) -> float | None:
        """First ``tau`` in (0, horizon] with ``omega(tau) = 0`` (sliding in direction ``s``)."""
        lam = self._lam
        n = self._n
        q = [self._w_row[k] * z[k] for k in range(n)]
        growth = [math.exp(r * horizon) for r in self._growth_rate]
        m2 = sum(abs(lam[k] * q[k]) * growth[k] for k in range(n))
        omega0 = x[1]

        def at(tau: float) -> tuple[float, float]:
            w, d = self._omega_and_rate(omega0, q, tau)
            return s * w, s * d

        wa, da = s * omega0, s * y0[1]
        a = 0.0
        if wa <= 0.0:
            # At a break-away the torque sits on the band edge, so s omega'(0) is 0 up to
            # rounding; a rounding-sized negative value is not a physical deceleration.
            if abs(da) <= 1e-9 * (self.friction_tc_nm + abs(self._linear_torque(x, 0.0))) / self._inertia:
                da = 0.0
            # Starting from omega = 0 (break-away or reversal): skip the initial stretch on which
            # s omega > 0 is proven, from the first non-vanishing derivative.
            start = 0.0
            if da > 0.0 and m2 > 0.0:
                start = da / m2  # s omega >= da t - m2 t^2/2 > 0 on (0, 2 da/m2)
            m3 = sum(abs(lam[k] ** 2 * q[k]) * growth[k] for k in range(n))
            ea = s * sum((lam[k] * q[k]).real for k in range(n))
            if ea > 0.0 and m3 > 0.0 and da >= 0.0:
                start = max(start, 1.5 * ea / m3)  # s omega >= ea t^2/2 - m3 t^3/6 > 0
            if m2 == 0.0 and da > 0.0:
                start = horizon
            if start <= 0.0:
                return 0.0  # cannot leave the zero: it stops at once
            if start >= horizon:
                return None
            a = start
            wa, da = at(a)
            if wa <= 0.0:
                return a
        wb, db = at(horizon)
        return self._search(a, horizon, wa, da, wb, db, m2, at)

    def _search(
        self,
        a: float,
        b: float,
        wa: float,
        da: float,
        wb: float,
        db: float,
        m2: float,
        at: Callable[[float], tuple[float, float]],
    ) -> float | None:
        """First zero of ``w`` in (a, b] given ``w(a) > 0`` and ``|w''| <= m2``."""
        stack = [(a, b, wa, da, wb, db)]
        while stack:
            a, b, wa, da, wb, db = stack.pop()
            h = b - a
            slack = m2 * h * h * 0.125
            if wb > 0.0 and wa + da * 0.5 * h > slack and wb - db * 0.5 * h > slack:
                continue  # proven positive on [a, b]
            if wb <= 0.0 and 0.5 * (da + db + m2 * h) < 0.0:
                return self._refine(a, b, wa, wb, at)  # strictly decreasing: unique root
            if h < _MIN_SPLIT_S:
                if wb <= 0.0:
                    return b
                continue
            m = 0.5 * (a + b)
            wm, dm = at(m)
            # Depth first, left half first: the first zero found is the earliest one.
            stack.append((m, b, wm, dm, wb, db))
            if wm <= 0.0:
                stack.pop()  # a zero in (a, m] exists: the right half is not needed
                stack.append((a, m, wa, da, wm, dm))
            else:
                stack.append((a, m, wa, da, wm, dm))
        return None

    @staticmethod
    def _refine(a: float, b: float, wa: float, wb: float, at: Callable[[float], tuple[float, float]]) -> float:
        """Safeguarded Newton for the unique zero of the decreasing ``w`` in (a, b]."""
        lo, hi = a, b
        t = b if wb == 0.0 else a + (b - a) * wa / (wa - wb)
        for _ in range(60):
            w, d = at(t)
            if w > 0.0:
                lo = t
            else:
                hi = t
            if w == 0.0 or hi - lo <= 4e-16 * max(1.0, abs(hi)):
                break
            t_new = t - w / d if d != 0.0 else 0.5 * (lo + hi)
            if not lo < t_new < hi:
                t_new = 0.5 * (lo + hi)
            if abs(t_new - t) <= 1e-17 + 2e-16 * abs(t):
                t = t_new
                break
            t = t_new
        return t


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


if __name__ == "__main__":  # pragma: no cover - manual benchmark
    for key, value in benchmark().items():
        print(f"{key:45s} {value:8.2f} us/step")

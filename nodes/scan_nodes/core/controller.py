"""Digital time-optimal tracking controller of one mirror (report sections 4.2.3, 5.1.2, 6, 7).

At every control instant ``t_k`` (period ``Ts``) the controller re-solves the time-optimal
transfer of the frictionless linear model (:mod:`scan_nodes.core.timeoptimal`) to a target made
of the demand and outputs one voltage for a whole period.  Defaults = the reading of the open
details that reproduces the report's runs (model-facts, "Closed-loop tracking"):

- ``computation_delay=True``: the voltage computed at ``t_k`` is applied on
  ``[t_k + Ts, t_k + 2 Ts)``; on ``[t_k, t_k + Ts)`` the plant gets the voltage committed at
  ``t_{k-1}`` (0 V during the first period: both mirrors start at rest with ``u = 0``).
  :meth:`TrackingController.step` therefore RETURNS the voltage to apply from ``t_k`` on
  (``ControlDecision.voltage``) and keeps the new one for the next call (``next_voltage``).
  ``False``: no delay, the new voltage is applied at once (then ``prediction`` must be off).
- ``prediction=True``: solve from ``x(t_k + Ts) = Phi x(t_k) + Gamma u_k`` predicted through the
  frictionless linear model with the voltage ``u_k`` already committed for ``[t_k, t_k + Ts)``;
  ``False``: solve from the measured ``x(t_k)`` (the plan then starts one period late).
- ``aim="latest"``: the target angle is the latest demand sample held at ``t_k``; ``"next"``:
  the caller passes the next demand sample (``next_demand_angle``) and the controller aims at it.
- ``output_rule="bang"``: ``+/- u0`` with the sign the plan has ``tie_s`` (0.5 us) after its
  start, held for the whole period even when the plan is shorter (the chattering "sliding
  mode"): a first interval shorter than ``tie_s`` is a numerical tie and counts as already
  switched; a plan that is over by then gives the holding voltage (0 V for ``c = 0``).
  ``"average"``: the plan's mean voltage over the period (holding voltage after its end);
  ``"rounded"``: the plan with every switching instant rounded to the nearest sample, i.e. the
  voltage of the first interval that still lasts after rounding.
- ``target_mode="static"``: ``[phi_d, 0, 0]`` (``[phi_d, 0]`` for order 2) with ``|u| <= u0``,
  an equilibrium at 0 V for the ``c0`` design; ``"equilibrium"``: the holdable state
  ``[phi_d, 0, c phi_d/Kt]`` reached with ``|u| <= u0``, which in deviation coordinates
  ``(x - x_e, u - u_e)`` is the report's shifted, asymmetric bound ``[-u0 - u_e, u0 - u_e]``
  with ``u_e = c Rm phi_d / Kt``; ``"auto"``: static for ``c0``, equilibrium for ``damped``.
- the controller's model is the frictionless linear model of ``design`` (order 3 by default);
  the nominal design has complex eigenvalues and is rejected (the method needs real ones).

Solver failures never raise: the output keeps the previous command (``fallback`` and
``failed`` set).  The control law itself is compiled (:mod:`scan_nodes.core._controller_kernel`:
the prediction and the output rule, around the solver's numba fast path) and shared with the
closed loop's kernel; this module checks the inputs and builds the :class:`ControlDecision`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ._deferred import deferred_module
from .actuator import MIRRORS, ORDERS, linear_model
from .params import ParameterError, check_declared, param

if TYPE_CHECKING:
    from . import _controller_kernel as _ck
    from . import _timeoptimal_kernel as _solver_kernel
    from . import timeoptimal
else:  # numba and the solver when a controller is built: checking a configuration needs neither
    _ck = deferred_module("scan_nodes.core._controller_kernel")
    _solver_kernel = deferred_module("scan_nodes.core._timeoptimal_kernel")
    timeoptimal = deferred_module("scan_nodes.core.timeoptimal")

__all__ = [
    "AIMS",
    "BANG_TIE_S",
    "FEEDBACKS",
    "OUTPUT_RULES",
    "TARGET_MODES",
    "CONTROLLER_DESIGNS",
    "ControllerConfig",
    "ControlDecision",
    "TrackingController",
    "benchmark",
    "warm_up",
]

AIMS = ("latest", "next")
# What the controller reads as x(t_k): the plant's true state (the report's reading) or the
# estimator's estimate of it (issue 18: sensors and a Kalman filter in the loop).
FEEDBACKS = ("state", "estimate")
OUTPUT_RULES = ("bang", "average", "rounded")  # index = the kernel's RULE_* code
TARGET_MODES = ("auto", "static", "equilibrium")
CONTROLLER_DESIGNS = ("c0", "damped")  # real eigenvalues: the time-optimal method applies
# model-facts: a plan whose first interval is shorter than about 0.5 us is a numerical tie and
# counts as already switched (the reading that reproduces the report's section-6 runs).
BANG_TIE_S = 0.5e-6


@dataclass(frozen=True)
class ControllerConfig:
    """Configuration of one mirror's tracking controller (see the module docstring).

    Each field is also the controller node's parameter of that name (:func:`~scan_nodes.core.params.param`).
    """

    mirror: str = param("large", "which mirror this controller drives", choices=MIRRORS)
    design: str = param("c0", "controller model design: c0 (zero pivot stiffness) or damped (damping x10)", choices=CONTROLLER_DESIGNS)
    order: int = param(3, "order of the controller's model", choices=ORDERS)
    u0_v: float = param(20.0, "control bound |u| <= u0 (may change while running: from the next control instant)", unit="V",
                        low=0.0, high=100.0, low_open=True, read_only=False)
    control_period_s: float = param(1e-3, "control period (e.g. 0.004, 0.001 or 0.0001)", unit="s", low=1e-5, high=0.1)
    prediction: bool = param(True, "one-step prediction: solve from the state predicted for the next instant")
    aim: str = param("latest", "which demand sample is aimed at", choices=AIMS)
    output_rule: str = param("bang", "output when the plan is shorter than a period", choices=OUTPUT_RULES)
    target_mode: str = param("auto", "target: static [phi_d,0,0], equilibrium (shifted bounds), auto by design", choices=TARGET_MODES)
    computation_delay: bool = param(True, "apply the voltage computed at t_k from t_k + Ts (one period of computation)")
    tie_s: float = param(BANG_TIE_S, "bang rule: a plan's first interval shorter than this counts as already switched", unit="s", low=0.0, high=0.1, high_open=True)
    warm_start: bool = param(True, "warm-start the solver from the previous plan (same plans as cold, faster)")
    feedback: str = param("state", "what the controller reads: state (the plant's true state, the report's) or estimate "
                          "(<mirror>/estimate, from the mirror's sensor and estimator)", choices=FEEDBACKS)

    def __post_init__(self) -> None:
        check_declared(self)  # the bounds are the parameter table's
        if self.prediction and not self.computation_delay:
            raise ParameterError("prediction must be False when computation_delay is False (nothing to predict)")
        if not self.tie_s < self.control_period_s:
            raise ParameterError(f"tie_s must be < control_period_s ({self.control_period_s:g} s), got {self.tie_s!r}")

    @property
    def resolved_target_mode(self) -> str:
        """``static`` or ``equilibrium`` (``auto`` resolved by the design)."""
        if self.target_mode != "auto":
            return self.target_mode
        return "equilibrium" if self.design == "damped" else "static"


@dataclass(frozen=True, slots=True)
class ControlDecision:
    """What one controller step decided (SI units).

    ``voltage`` is the command to apply from this instant for one period; with the computation
    delay it was computed at the previous step, and ``next_voltage`` is the output of the plan
    solved now (applied from the next step).  The plan fields (``first_sign`` ...) describe the
    plan solved now, from ``solved_from`` (the prediction or the measurement) to ``target``.
    ``u_min``/``u_max`` are the absolute voltage bounds of the plan, ``holding_voltage`` the
    voltage that holds the target (0 for ``c0``).
    """

    voltage: float
    next_voltage: float
    saturated: bool
    first_sign: int
    intervals_s: tuple[float, ...]
    total_time_s: float
    solved_from: tuple[float, ...]
    predicted: bool
    target: tuple[float, ...]
    demand_angle: float
    u_min: float
    u_max: float
    holding_voltage: float
    solve_time_s: float
    terminal_error: float
    fallback: bool
    failed: bool


class TrackingController:
    """Time-optimal tracking controller; call :meth:`step` once per control period."""

    def __init__(self, config: ControllerConfig) -> None:
        if not isinstance(config, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {type(config).__name__}")
        self.config = config
        self.model = linear_model(config.mirror, config.design, config.order)
        p = self.model.params
        self._n = config.order
        self._u0 = float(config.u0_v)
        self._ts = float(config.control_period_s)
        self._tie = float(config.tie_s)
        self._equilibrium = config.resolved_target_mode == "equilibrium"
        self._aim_next = config.aim == "next"
        self._prediction = config.prediction
        # target = [phi_d, 0, k_i phi_d], holding voltage = k_u phi_d (both 0 for c = 0).
        self._k_current = p.c / p.Kt if self._equilibrium else 0.0
        self._k_hold = p.c * p.Rm / p.Kt if self._equilibrium else 0.0
        self._static_hold = 0.0  # a static [phi_d, 0, 0] target is held by 0 V only for c = 0
        self.solver = timeoptimal.TimeOptimalSolver(self.model, -self._u0, self._u0, warm_start=config.warm_start)
        self._kernel, self._ws = self.solver.fast_path()
        self._out_d = _solver_kernel.WS_OUT_D
        self._out_nint = _solver_kernel.WS_OUT_NINT
        self._out_err = _solver_kernel.WS_OUT_ERR
        phi, gamma = self.model.zoh(self._ts)
        # The control law's constants, for the compiled steps shared with the closed loop.
        cws = _ck.new_workspace()
        cws[_ck.N] = self._n
        cws[_ck.U0] = self._u0
        cws[_ck.TS] = self._ts
        cws[_ck.TIE] = self._tie
        cws[_ck.PREDICTION] = 1.0 if config.prediction else 0.0
        cws[_ck.DELAY] = 1.0 if config.computation_delay else 0.0
        cws[_ck.RULE] = OUTPUT_RULES.index(config.output_rule)
        cws[_ck.EQUILIBRIUM] = 1.0 if self._equilibrium else 0.0
        cws[_ck.K_CURRENT] = self._k_current
        cws[_ck.K_HOLD] = self._k_hold
        cws[_ck.STATIC_HOLD] = self._static_hold
        cws[_ck.PHI : _ck.PHI + self._n * self._n] = phi.ravel()
        cws[_ck.GAMMA : _ck.GAMMA + self._n] = gamma
        self._cws = cws
        self.reset()

    def retune(self, u0_v: float) -> None:
        """A new control bound from the next :meth:`step` on (a runtime change of ``u0_v``).

        The voltage already committed for the next period stays; the solver starts afresh with
        the new bounds (a cold start: the same plans, see ``warm_start``).
        """
        self.config = replace(self.config, u0_v=u0_v)  # checked like any configuration
        self._u0 = float(u0_v)
        self._cws[_ck.U0] = self._u0  # the compiled control law's copy of the bound
        self.solver = timeoptimal.TimeOptimalSolver(self.model, -self._u0, self._u0, warm_start=self.config.warm_start)
        self._kernel, self._ws = self.solver.fast_path()

    def reset(self) -> None:
        """Back to the initial condition: 0 V committed, no previous plan, and a solver that
        knows nothing of earlier solves (so the next steps equal a fresh controller's)."""
        self._committed = 0.0
        self._last_sign = 0
        self._last_output = 0.0
        self.solver.reset_warm_start()

    @property
    def committed_voltage(self) -> float:
        """The voltage that the next :meth:`step` will return (applied from the next instant)."""
        return self._committed

    def fast_path(self) -> tuple[np.ndarray, np.ndarray, tuple[float, int, float]]:
        """``(controller_ws, solver_ws, state)`` for compiled callers of the steps in
        :mod:`scan_nodes.core._controller_kernel` (the closed loop's kernel).

        ``state`` is the controller's present ``(committed voltage, last first sign, last output)``;
        such a caller keeps the state from then on (this object's is not updated).
        """
        return self._cws, self._ws, (self._committed, self._last_sign, self._last_output)

    # ------------------------------------------------------------------ hot path
    def step(
        self, measured_state: Sequence[float], demand_angle: float, next_demand_angle: float | None = None
    ) -> ControlDecision:
        """One control period: measured ``x(t_k)`` and the held demand (rad) -> decision."""
        return ControlDecision(*self.step_fields(measured_state, demand_angle, next_demand_angle))

    def _inputs(
        self, measured_state: Sequence[float], demand_angle: float, next_demand_angle: float | None
    ) -> tuple[float, float, float, float]:
        """The checked start ``x0, x1, x2`` (``x2`` 0 for order 2) and the demand aimed at."""
        n = self._n
        if len(measured_state) != n:
            raise ValueError(f"measured_state must have {n} entries for an order-{n} controller, got {len(measured_state)}")
        x0 = float(measured_state[0])
        x1 = float(measured_state[1])
        x2 = float(measured_state[2]) if n == 3 else 0.0
        if self._aim_next:
            if next_demand_angle is None:
                raise ValueError("next_demand_angle is required when aim is 'next'")
            phi_d = float(next_demand_angle)
        else:
            phi_d = float(demand_angle)
        if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2) and math.isfinite(phi_d)):
            raise ValueError(f"measured_state and the demand must be finite, got {list(measured_state)}, {phi_d}")
        return x0, x1, x2, phi_d

    def step_cdr(
        self, measured_state: Sequence[float], demand_angle: float, next_demand_angle: float | None,
        sec: int, nanosec: int, rejected: int, command: np.ndarray, command_start: int,
        status: np.ndarray, status_start: int,
    ) -> tuple[int, int]:
        """:meth:`step_fields`, the decision written into the CDR bytes of the controller node's
        two messages, stamped ``sec, nanosec``, with ``rejected`` inputs (one compiled call:
        :func:`scan_nodes.core._controller_kernel.control_step_cdr`, which says what ``command``,
        ``status`` and the starts are); returns the two messages' lengths in bytes. The same
        arithmetic and the same state afterwards as :meth:`step_fields`."""
        x0, x1, x2, phi_d = self._inputs(measured_state, demand_angle, next_demand_angle)
        self._committed, self._last_sign, self._last_output, command_bytes, status_bytes = _ck.control_step_cdr(
            self._cws, self._ws, x0, x1, x2, phi_d, self._committed, self._last_sign, self._last_output,
            self._prediction, rejected, sec, nanosec, command, command_start, status, status_start,
        )
        return command_bytes, status_bytes

    def step_fields(
        self, measured_state: Sequence[float], demand_angle: float, next_demand_angle: float | None = None
    ) -> tuple:
        """:meth:`step`'s decision as a plain tuple of the :class:`ControlDecision` fields in their
        order (the controller node encodes them straight into its messages: building the frozen
        decision object would cost more than the compiled control law, at every control instant)."""
        x0, x1, x2, phi_d = self._inputs(measured_state, demand_angle, next_demand_angle)
        n = self._n
        # The same three compiled steps as the closed loop's kernel (problem, solve, decide), in one call.
        (voltage, new_voltage, saturated, self._committed, self._last_sign, failed, ok, sign, total, s0, s1, s2, f2,
         hold, solve_time, nint, d0, d1, d2, error) = _ck.control_step(
            self._cws, self._ws, x0, x1, x2, phi_d, self._committed, self._last_sign, self._last_output
        )
        self._last_output = new_voltage
        if ok:
            intervals = (d0, d1, d2)[:nint]
        else:
            intervals = ()
            total = math.nan
            error = math.nan
            sign = 0
        u0 = self._u0
        if n == 3:
            return (voltage, new_voltage, saturated, sign, intervals, total, (s0, s1, s2), self._prediction,
                    (phi_d, 0.0, f2), phi_d, -u0, u0, hold, solve_time, error, failed, failed)
        return (voltage, new_voltage, saturated, sign, intervals, total, (s0, s1), self._prediction,
                (phi_d, 0.0), phi_d, -u0, u0, hold, solve_time, error, failed, failed)

    def decision(
        self,
        voltage: float,
        next_voltage: float,
        saturated: bool,
        sign: int,
        intervals: tuple[float, ...],
        total_time_s: float,
        start: tuple[float, ...],
        demand_angle: float,
        f2: float,
        hold: float,
        solve_time_s: float,
        terminal_error: float,
        failed: bool,
    ) -> ControlDecision:
        """The :class:`ControlDecision` of one period's results (from :meth:`step` or a compiled loop's record).

        ``start`` is the solver's start padded to 3 entries and ``f2`` the target's third entry
        (both cut to the model order here); numbers are Python floats, ``sign`` an int.
        """
        target: tuple[float, ...]
        if self._n == 3:
            solved_from = start if len(start) == 3 else tuple(start[:3])
            target = (demand_angle, 0.0, f2)
        else:
            solved_from = tuple(start[:2])
            target = (demand_angle, 0.0)
        return ControlDecision(
            voltage, next_voltage, saturated, sign, intervals, total_time_s, solved_from, self.config.prediction,
            target, demand_angle, -self._u0, self._u0, hold, solve_time_s, terminal_error, failed, failed,
        )


def benchmark(n_steps: int = 20_000) -> dict[str, float]:
    """Micro-benchmark: mean microseconds per :meth:`TrackingController.step` (solver included)."""
    from .demand import default_demand
    from .stickslip import DEFAULT_FRICTION_TC_NM, StickSlipPlant

    results: dict[str, float] = {}
    for mirror in MIRRORS:
        config = ControllerConfig(mirror, u0_v=20.0, control_period_s=1e-4)
        ctrl = TrackingController(config)
        plant = StickSlipPlant(linear_model(mirror, "c0", 3), DEFAULT_FRICTION_TC_NM, record_events=False)
        demand = default_demand(mirror)
        states = []
        voltages = []
        for k in range(n_steps):  # record a realistic closed-loop state sequence first
            states.append(plant.state.tolist())
            voltage = ctrl.step(states[-1], demand.sample(k // 40)).voltage
            voltages.append(voltage)
            plant.step(voltage, 1e-4)
        ctrl.reset()
        t0 = time.perf_counter()
        for k, state in enumerate(states):
            ctrl.step(state, demand.sample(k // 40))
        results[f"controller step, {mirror} c0 o3, 0.1 ms sine tracking"] = (time.perf_counter() - t0) / n_steps * 1e6
    return results


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels a control period runs: the control law's
    steps and the solver's fast path (a node's first tick must not pay them). The solver's checked
    and batch solves, which no control period runs, are :func:`.timeoptimal.warm_up`'s: loading
    them too would cost every controller's start-up."""
    command, status = np.zeros(64, np.uint8), np.zeros(256, np.uint8)
    for order in (2, 3):
        controller = TrackingController(ControllerConfig("large", order=order))
        controller.step([0.0] * order, 0.01)
        controller.step([0.0] * order, 0.01)
        controller.step_cdr([0.0] * order, 0.01, None, 0, 0, 0, command, 18, status, 18)


if __name__ == "__main__":  # pragma: no cover - manual benchmark
    for key, value in benchmark().items():
        print(f"{key:50s} {value:8.2f} us/step")

"""Time-optimal positioning of a mirror actuator's linear model (report sections 1.1, 4.1.1, 4.2.2, 5.1.1).

Problem: ``dx/dt = A x + B u`` of order ``n`` (2 or 3) with real, distinct, non-positive eigenvalues
(designs ``c0`` and ``damped``), ``u_min <= u <= u_max``; reach ``target`` from ``x0`` in minimum time.
For real eigenvalues the optimum is bang-bang with at most ``n`` intervals alternating between the
bounds, and it is unique (any such control that reaches the target is the optimum), so the solver
looks for the first sign whose ``n`` modal terminal equations have a root with non-negative interval
lengths.  The numerics (modal equations in backward time, closed-form-bracketed cold guess, Newton)
are in :mod:`scan_nodes.core._timeoptimal_kernel`.

Two ways to call it:

- :meth:`TimeOptimalSolver.solve` returns a :class:`Plan` checked by an independent exact simulation
  (matrix exponential of the augmented system, :func:`simulate_plan`); raises :class:`SolverError`.
- the fast path for a controller that solves every sample: :meth:`TimeOptimalSolver.solve_first`
  (scalars in, ``(first_sign, first_interval_s, total_time_s, ok)`` out, no allocation), or, to save
  the Python method call as well, ``kernel, ws = solver.fast_path()`` and then
  ``kernel(ws, phi, omega, i, phi_f, omega_f, i_f, first_try)`` with the same result tuple.  Its
  terminal check uses the modal formula (not the independent simulation).

A solver is not thread-safe: it keeps its scratch space and warm-start state in one array.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from scan_nodes.core import _timeoptimal_kernel as _k
from scan_nodes.core.actuator import LinearModel, linear_model

DEFAULT_TOLERANCE = 1e-9
"""Accepted max ``|x(T) - target|`` component, SI units (rad, rad/s, A)."""

DEFAULT_TIE_S = 1e-9
"""A computed interval within ``(-tie, tie)`` is taken as zero when the terminal error still meets
the tolerance without it: rounding noise around a state on a switching curve or surface."""


class SolverError(RuntimeError):
    """No plan met the tolerance; the message names the state, the target and what failed."""


@dataclass(frozen=True)
class Plan:
    """A bang-bang plan: ``intervals_s[k]`` seconds at ``u_values[k]`` volts, alternating bounds.

    ``first_sign`` is +1 when the first interval is at ``u_max``, -1 at ``u_min``, 0 for the empty
    plan (already at the target).  Zero-length intervals are removed (and neighbours at the same
    bound merged), so a state on a switching curve gets fewer than ``n`` intervals.
    ``terminal_error`` is the max abs component of ``x(T) - target`` (SI) from an independent check.
    """

    first_sign: int
    intervals_s: tuple[float, ...]
    total_time_s: float
    terminal_error: float
    u_values: tuple[float, ...]

    def first_voltage(self) -> float:
        """Voltage of the first interval; 0.0 for the empty plan (the caller chooses what holds the
        target: 0 V for a ``c0`` equilibrium, ``u_e`` for a ``damped`` one)."""
        return self.u_values[0] if self.u_values else 0.0


def _format_vector(values: Iterable[float]) -> str:
    return "[" + ", ".join(f"{v:.10g}" for v in values) + "]"


def _check_real_eigenvalues(model: LinearModel) -> np.ndarray:
    ev = np.linalg.eigvals(model.A)
    if np.any(np.abs(ev.imag) > 1e-9 * np.maximum(1.0, np.abs(ev.real))):
        listed = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if abs(z.imag) > 0 else f"{z.real:.4g}" for z in model.eigenvalues())
        raise ValueError(
            f"design {model.design!r} has complex eigenvalues ({listed}); the time-optimal method "
            "needs real eigenvalues: use 'c0' or 'damped'"
        )
    return ev.real


@dataclass(frozen=True)
class _Modal:
    lam: np.ndarray  # sorted by increasing |lam|
    w: np.ndarray  # w = W x
    w_inv: np.ndarray  # x = W_inv w


def _modal(model: LinearModel) -> _Modal:
    _check_real_eigenvalues(model)
    ev, vectors = np.linalg.eig(model.A)
    lam = ev.real.copy()
    vectors = vectors.real.copy()
    order = np.argsort(np.abs(lam))
    lam, vectors = lam[order], vectors[:, order]
    scale = max(1.0, float(np.max(np.abs(lam))))
    lam[np.abs(lam) < 1e-12 * scale] = 0.0  # an exact integrator (c = 0) computed as +-1e-17
    if np.any(lam > 0.0):
        raise ValueError(f"model eigenvalues must be <= 0 (stable or integrating), got {lam}")
    if len(set(np.round(lam / scale, 12))) < lam.size:
        raise ValueError(f"model eigenvalues must be distinct, got {lam}")
    v_inv = np.linalg.inv(vectors)
    b = v_inv @ model.B
    if np.any(np.abs(b) < 1e-12 * np.max(np.abs(b))):
        raise ValueError(f"model is not controllable in every mode (modal input gains {b})")
    return _Modal(lam=lam, w=v_inv / b[:, None], w_inv=vectors * b[None, :])


WARM_MODES = ("off", "corrected", "previous", "shifted", "hybrid")  # index = the kernel's WARM_* code


def _warm_code(mode: bool | str) -> int:
    if mode is True:
        return _k.WARM_CORRECTED
    if mode is False:
        return _k.WARM_OFF
    if mode not in WARM_MODES:
        raise ValueError(f"warm_start must be True, False or one of {', '.join(WARM_MODES)}, got {mode!r}")
    return WARM_MODES.index(mode)


class TimeOptimalSolver:
    """Time-optimal bang-bang plans for one linear model and one pair of voltage bounds.

    ``warm_start`` (what the previous solve knew; measured by ``./scanner bench solver``):

    - ``"off"`` / False: every solve from the closed-form cold guess;
    - ``"corrected"`` / True: the cold guess plus the last error of that guess for the same first
      sign (solution - guess), trying the last first sign first;
    - ``"previous"``: Newton from the last solution of the same first sign;
    - ``"shifted"``: the same, with its first interval shortened by ``shift_s`` (the control
      period): a plan followed for one sample.  In the chattering closed loop this often starts
      Newton in the wrong basin;
    - ``"hybrid"``: ``"shifted"`` limited to a few Newton steps, then ``"corrected"``.

    Every warm attempt that fails falls back to the cold path, so warm modes change speed only.
    """

    def __init__(
        self,
        model: LinearModel,
        u_min: float,
        u_max: float,
        *,
        tolerance: float = DEFAULT_TOLERANCE,
        warm_start: bool | str = False,
        shift_s: float = 0.0,
        tie_s: float = DEFAULT_TIE_S,
    ) -> None:
        if not isinstance(model, LinearModel):
            raise ValueError(f"model must be a LinearModel (from actuator.linear_model), got {type(model).__name__}")
        for name, value in (("u_min", u_min), ("u_max", u_max)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number of volts, got {value!r}")
        if not u_min < u_max:
            raise ValueError(f"u_min must be < u_max, got u_min={u_min} V, u_max={u_max} V")
        if isinstance(tolerance, bool) or not (isinstance(tolerance, (int, float)) and 0.0 < tolerance < math.inf):
            raise ValueError(f"tolerance must be a finite number > 0 (SI units), got {tolerance!r}")
        if isinstance(tie_s, bool) or not (isinstance(tie_s, (int, float)) and 0.0 <= tie_s < math.inf):
            raise ValueError(f"tie_s must be a finite number >= 0 s, got {tie_s!r}")
        if isinstance(shift_s, bool) or not (isinstance(shift_s, (int, float)) and 0.0 <= shift_s < math.inf):
            raise ValueError(f"shift_s must be a finite number >= 0 s, got {shift_s!r}")
        warm_code = _warm_code(warm_start)
        self.model = model
        self.order = model.order
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.tolerance = float(tolerance)
        self._modal = _modal(model)
        ws = _k.new_workspace()
        n = self.order
        ws[_k.WS_N] = n
        ws[_k.WS_UMIN] = self.u_min
        ws[_k.WS_UMAX] = self.u_max
        ws[_k.WS_TOL] = self.tolerance
        ws[_k.WS_TIE] = float(tie_s)
        ws[_k.WS_LAM : _k.WS_LAM + n] = self._modal.lam
        w3 = np.zeros((3, 3))
        w3[:n, :n] = self._modal.w
        ws[_k.WS_W : _k.WS_W + 9] = w3.ravel()
        w3[:] = 0.0
        w3[:n, :n] = self._modal.w_inv
        ws[_k.WS_WINV : _k.WS_WINV + 9] = w3.ravel()
        ws[_k.WS_WARM] = warm_code
        ws[_k.WS_SHIFT] = float(shift_s)
        self._ws = ws
        self._kernel = _k.solve_kernel

    # ---- fast path ---------------------------------------------------------------------------
    def fast_path(self) -> tuple[Callable[..., tuple[int, float, float, bool]], np.ndarray]:
        """``(kernel, workspace)`` for ``kernel(ws, x0, x1, x2, f0, f1, f2, first_try)``.

        Scalars are the state and target in SI (``x2``, ``f2`` ignored for order 2); ``first_try``
        is the sign tried first (+1/-1, 0 = the last sign found in warm mode, else +1).  Returns
        ``(first_sign, first_interval_s, total_time_s, ok)``; ``ok`` False means no plan met the
        tolerance (the controller should then call :meth:`solve` for the error message).
        """
        return self._kernel, self._ws

    def solve_first(
        self, x0: float, x1: float, x2: float, f0: float, f1: float, f2: float, first_try: int = 0
    ) -> tuple[int, float, float, bool]:
        """Fast path as a method (see :meth:`fast_path`); no Plan, no independent check."""
        return self._kernel(self._ws, x0, x1, x2, f0, f1, f2, first_try)

    @property
    def warm_start(self) -> str:
        """The warm-start mode: one of WARM_MODES."""
        return WARM_MODES[int(self._ws[_k.WS_WARM])]

    @warm_start.setter
    def warm_start(self, mode: bool | str) -> None:
        self._ws[_k.WS_WARM] = _warm_code(mode)

    def reset_warm_start(self) -> None:
        """Forget what earlier solves knew (e.g. after a jump of the target)."""
        ws = self._ws
        ws[_k.WS_CORR : _k.WS_CORR + 6] = 0.0
        ws[_k.WS_CORR_OK : _k.WS_CORR_OK + 2] = 0.0
        ws[_k.WS_PREV : _k.WS_PREV + 6] = 0.0
        ws[_k.WS_PREV_OK : _k.WS_PREV_OK + 2] = 0.0
        ws[_k.WS_LAST_SIGN] = 0.0

    @property
    def last_newton_iterations(self) -> int:
        """Newton iterations the last solve used, over all its attempts (0: the guess was exact)."""
        return int(self._ws[_k.WS_OUT_ITER])

    # ---- checked path ------------------------------------------------------------------------
    def _vector(self, name: str, value: npt.ArrayLike) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be {self.order} numbers (SI units), got {value!r}") from None
        if arr.size != self.order or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be {self.order} finite numbers (SI units), got {value!r}")
        return arr

    def _describe(self) -> str:
        m = self.model
        return f"{m.mirror}/{m.design}, order {m.order}, u in [{self.u_min:g}, {self.u_max:g}] V"

    def solve(self, x0: npt.ArrayLike, target: npt.ArrayLike, *, hint: Plan | None = None) -> Plan:
        """The time-optimal plan from ``x0`` to ``target`` (SI), verified by :func:`simulate_plan`.

        ``hint``: a plan whose first sign is tried first (e.g. the previous one); only a speed-up.
        Raises SolverError if no plan is found or the independent check misses the tolerance.
        """
        x = self._vector("x0", x0)
        f = self._vector("target", target)
        first_try = 0
        if hint is not None:
            if not isinstance(hint, Plan):
                raise ValueError(f"hint must be a Plan or None, got {type(hint).__name__}")
            first_try = hint.first_sign
        x3 = np.zeros(3)
        f3 = np.zeros(3)
        x3[: self.order] = x
        f3[: self.order] = f
        sign, _, _, ok = self._kernel(self._ws, x3[0], x3[1], x3[2], f3[0], f3[1], f3[2], first_try)
        if not ok:
            raise SolverError(
                f"no time-optimal plan from x0={_format_vector(x)} to target={_format_vector(f)} "
                f"({self._describe()}): neither first sign gave non-negative intervals within "
                f"tolerance {self.tolerance:g} (is the target reachable and holdable with these bounds?)"
            )
        ws = self._ws
        lengths = [float(ws[_k.WS_OUT_D + k]) for k in range(3)]
        plan = _make_plan(int(sign), lengths, self.u_min, self.u_max, 0.0)
        x_end = simulate_plan(self.model, x, plan)
        error = float(np.max(np.abs(x_end - f)))
        if not error <= self.tolerance:
            raise SolverError(
                f"time-optimal plan from x0={_format_vector(x)} to target={_format_vector(f)} "
                f"({self._describe()}) misses the target by {error:.3g} > tolerance {self.tolerance:g} "
                f"in the independent simulation (intervals {_format_vector(plan.intervals_s)} s)"
            )
        return Plan(plan.first_sign, plan.intervals_s, plan.total_time_s, error, plan.u_values)

    def solve_many(self, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Vectorised fast path: rows ``(sign, d1, d2, d3, total, modal_error, ok)`` per state."""
        s = np.ascontiguousarray(states, dtype=float)
        t = np.ascontiguousarray(np.broadcast_to(targets, s.shape), dtype=float)
        if s.ndim != 2 or s.shape[1] != self.order:
            raise ValueError(f"states must have shape (k, {self.order}), got {s.shape}")
        out = np.zeros((s.shape[0], 7))
        _k.solve_batch(self._ws, s, t, out)
        return out


def _make_plan(sign: int, lengths: Sequence[float], u_min: float, u_max: float, error: float) -> Plan:
    """Drop zero-length intervals and merge neighbours left at the same bound."""
    if sign == 0:
        return Plan(0, (), 0.0, error, ())
    intervals: list[float] = []
    signs: list[int] = []
    s = sign
    for d in lengths:
        if d > 0.0:
            if signs and signs[-1] == s:
                intervals[-1] += d
            else:
                intervals.append(float(d))
                signs.append(s)
        s = -s
    if not intervals:
        return Plan(0, (), 0.0, error, ())
    u_values = tuple(u_max if k > 0 else u_min for k in signs)
    return Plan(signs[0], tuple(intervals), float(sum(intervals)), error, u_values)


def simulate_plan(model: LinearModel, x0: npt.ArrayLike, plan: Plan) -> np.ndarray:
    """Exact state after ``plan`` from ``x0``: matrix exponential of the augmented ``[[A, B], [0, 0]]``.

    Independent of the solver's modal formulas (used to check them), and of the project's own
    exponential (:mod:`scan_nodes.core.matrixexp`): scipy's, imported here, where a plan is checked
    (no control period checks one; importing scipy.linalg costs ~0.2 s of CPU per process).
    """
    from scipy.linalg import expm

    n = model.order
    x = np.asarray(x0, dtype=float).reshape(n).copy()
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = model.A
    m[:n, n] = model.B
    for duration, u in zip(plan.intervals_s, plan.u_values, strict=True):
        e = expm(m * duration)
        x = e[:n, :n] @ x + e[:n, n] * u
    return x


def simulate_plans(model: LinearModel, states: np.ndarray, rows: np.ndarray, u_min: float, u_max: float) -> np.ndarray:
    """Vectorised :func:`simulate_plan` for :meth:`TimeOptimalSolver.solve_many` rows (same expm method).

    scipy's stacked expm scales the whole stack by its largest norm, so the intervals are sorted by
    length and exponentiated in chunks of similar ones (accuracy and speed).
    """
    from scipy.linalg import expm

    n = model.order
    x = np.array(states, dtype=float, copy=True)
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = model.A
    m[:n, n] = model.B
    sign = rows[:, 0].copy()
    chunk = 256
    for k in range(3):
        d = rows[:, 1 + k]
        u = np.where(sign > 0, u_max, u_min)
        order = np.argsort(d)
        for start in range(0, d.size, chunk):
            idx = order[start : start + chunk]
            stack = expm(m[None, :, :] * d[idx, None, None])
            x[idx] = np.einsum("kij,kj->ki", stack[:, :n, :n], x[idx]) + stack[:, :n, n] * u[idx, None]
        sign = -sign
    return x


def time_optimal_plan(
    model: LinearModel, x0: npt.ArrayLike, target: npt.ArrayLike, u_min: float, u_max: float
) -> Plan:
    """Convenience: one checked solve with a fresh cold solver."""
    return TimeOptimalSolver(model, u_min, u_max).solve(x0, target)


def holding_voltage(model: LinearModel, phi_f: float) -> float:
    """``u_e = c Rm phi_f / Kt``: the voltage that holds ``phi_f`` at rest (0 for ``c = 0``)."""
    p = model.params
    return p.c * p.Rm * phi_f / p.Kt


def equilibrium_target(model: LinearModel, phi_f: float) -> np.ndarray:
    """The state that can be held at ``phi_f``: ``[phi_f, 0, c phi_f / Kt]`` (``[phi_f, 0]`` for order 2)."""
    p = model.params
    if model.order == 2:
        return np.array([phi_f, 0.0])
    return np.array([phi_f, 0.0, p.c * phi_f / p.Kt])


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, so a node's first solve is fast.

    :meth:`TimeOptimalSolver.solve` runs the kernel :meth:`~TimeOptimalSolver.solve_first` runs,
    then :func:`simulate_plan`'s check (scipy: not loaded here, see its docstring)."""
    states = np.zeros((1, 3))
    for order in (2, 3):
        solver = TimeOptimalSolver(linear_model("large", "c0", order), -10.0, 10.0)
        target = np.zeros(order)
        target[0] = 0.01
        solver.solve_first(0.0, 0.0, 0.0, 0.01, 0.0, 0.0)
        solver.solve_many(states[:, :order], target[None, :])

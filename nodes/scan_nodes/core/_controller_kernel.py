"""Numba kernels of the tracking controller (private; the API is :mod:`scan_nodes.core.controller`).

One control period is three steps, each written once for every caller:

1. :func:`problem`: the solver's start (the one-step prediction or the measurement), the target's
   current component and the holding voltage;
2. the time-optimal solve (:func:`scan_nodes.core._timeoptimal_kernel.solve_kernel`);
3. :func:`decide`: the period's voltage by the output rule, the fallback on a failed solve, the
   computation delay.

:func:`control_step` is the three in one call, for
:class:`~scan_nodes.core.controller.TrackingController` (and through it the controller node, at
every control instant: one call from Python instead of three); the closed loop's kernel
(:mod:`scan_nodes.core._closedloop_kernel`) calls the three steps from compiled code.  The controller's configuration lives in a float64 workspace (layout below); its
state (the committed voltage, the last plan's first sign, the last output) is passed in and
returned, so that callers keep it where they like.
"""

from __future__ import annotations

import numpy as np

from ._cdr_kernel import PAYLOAD, put_f64, put_f64_sequence3, put_i32, put_u8, put_u32
from ._clock import monotonic_ns
from ._timeoptimal_kernel import WS_OUT_D, WS_OUT_ERR, WS_OUT_NINT, _jit, solve_kernel

# ---- float64 workspace layout ------------------------------------------------------------------
N = 0  # model order n (2 or 3)
U0 = 1  # bound |u| <= u0 (V)
TS = 2  # control period (s)
TIE = 3  # tie_s (s)
PREDICTION = 4  # 1.0: solve from the one-step prediction
DELAY = 5  # 1.0: computation delay (the new voltage is applied from the next instant)
RULE = 6  # output rule: index into controller.OUTPUT_RULES
EQUILIBRIUM = 7  # 1.0: equilibrium target [phi_d, 0, k_i phi_d] held by k_u phi_d
K_CURRENT = 8  # k_i (0 for a static target)
K_HOLD = 9  # k_u
STATIC_HOLD = 10  # the voltage holding a static target (0 V for c = 0)
PHI = 11  # 9: Phi over one control period, n x n row-major (flattened with stride n)
GAMMA = 20  # 3
WS_SIZE = 23

RULE_BANG = 0
RULE_AVERAGE = 1
RULE_ROUNDED = 2


def new_workspace() -> np.ndarray:
    """A zeroed workspace array."""
    return np.zeros(WS_SIZE)


@_jit
def problem(ws, x0, x1, x2, phi_d, committed):
    """``(s0, s1, s2, f2, hold)``: the solver's start, the target's third component, the holding voltage.

    ``x`` is the measured state (``x2`` ignored for order 2), ``committed`` the voltage applied
    over the coming period.
    """
    if ws[PREDICTION] != 0.0:
        if int(ws[N]) == 3:
            s0 = ws[PHI] * x0 + ws[PHI + 1] * x1 + ws[PHI + 2] * x2 + ws[GAMMA] * committed
            s1 = ws[PHI + 3] * x0 + ws[PHI + 4] * x1 + ws[PHI + 5] * x2 + ws[GAMMA + 1] * committed
            s2 = ws[PHI + 6] * x0 + ws[PHI + 7] * x1 + ws[PHI + 8] * x2 + ws[GAMMA + 2] * committed
        else:
            s0 = ws[PHI] * x0 + ws[PHI + 1] * x1 + ws[GAMMA] * committed
            s1 = ws[PHI + 2] * x0 + ws[PHI + 3] * x1 + ws[GAMMA + 1] * committed
            s2 = 0.0
    else:
        s0 = x0
        s1 = x1
        s2 = x2 if int(ws[N]) == 3 else 0.0
    f2 = ws[K_CURRENT] * phi_d
    hold = ws[K_HOLD] * phi_d if ws[EQUILIBRIUM] != 0.0 else ws[STATIC_HOLD]
    return s0, s1, s2, f2, hold


@_jit
def _output(ws, solver_ws, sign, hold):
    """The period's voltage from the plan in ``solver_ws`` (``sign`` of its first interval)."""
    u0 = ws[U0]
    if sign == 0:
        return hold
    nint = int(solver_ws[WS_OUT_NINT])
    rule = int(ws[RULE])
    if rule == RULE_BANG:
        # Voltage of the plan tie_s after its start: a shorter first interval is a tie.
        elapsed = 0.0
        s = sign
        for k in range(nint):
            elapsed += solver_ws[WS_OUT_D + k]
            if elapsed > ws[TIE]:
                return u0 if s > 0 else -u0
            s = -s
        return hold
    ts = ws[TS]
    if rule == RULE_AVERAGE:
        acc = 0.0
        elapsed = 0.0
        s = sign
        for k in range(nint):
            take = min(solver_ws[WS_OUT_D + k], ts - elapsed)
            if take > 0.0:
                acc += take * (u0 if s > 0 else -u0)
                elapsed += take
            s = -s
        acc += (ts - elapsed) * hold
        return acc / ts
    # rounded: switching instants to the nearest sample; the first interval still lasting after
    # rounding is the one active during [0, Ts).  round(r) >= 1 (half to even) is r > 0.5.
    end = 0.0
    s = sign
    for k in range(nint):
        end += solver_ws[WS_OUT_D + k]
        if end / ts > 0.5:
            return u0 if s > 0 else -u0
        s = -s
    return hold


@_jit
def decide(ws, solver_ws, sign, ok, hold, committed, last_sign, last_output):
    """``(voltage, new_voltage, saturated, committed, last_sign, failed)`` after a solve.

    ``voltage`` is applied from this instant, ``new_voltage`` is the output of the plan solved now
    (also the new last output); ``committed`` and ``last_sign`` are the new state.  A failed solve
    keeps the previous output.
    """
    if ok:
        new_voltage = _output(ws, solver_ws, sign, hold)
        failed = False
        if sign != 0:
            last_sign = sign
    else:
        new_voltage = last_output
        failed = True
    if ws[DELAY] != 0.0:
        voltage = committed
        committed = new_voltage
    else:
        voltage = new_voltage
    return voltage, new_voltage, abs(voltage) >= ws[U0], committed, last_sign, failed


@_jit
def control_step(ws, solver_ws, x0, x1, x2, phi_d, committed, last_sign, last_output):
    """One control period: :func:`problem`, the solve and :func:`decide`, the same arithmetic in one call.

    Returns ``(voltage, new_voltage, saturated, committed, last_sign, failed, ok, sign, total,
    s0, s1, s2, f2, hold, solve_time_s, nint, d0, d1, d2, error)``: :func:`decide`'s results, then
    the solve's (``sign``, ``total``: as the solver returned them; ``nint`` intervals ``d0..d2``
    and the terminal ``error`` of the plan, read from ``solver_ws``), the problem's start, target
    component and holding voltage, and the solve's wall time (``monotonic_ns``, as the closed
    loop measures it).
    """
    s0, s1, s2, f2, hold = problem(ws, x0, x1, x2, phi_d, committed)
    t0 = monotonic_ns()
    sign, _first, total, ok = solve_kernel(solver_ws, s0, s1, s2, phi_d, 0.0, f2, last_sign)
    solve_time = (monotonic_ns() - t0) * 1e-9
    voltage, new_voltage, saturated, committed, last_sign, failed = decide(
        ws, solver_ws, sign, ok, hold, committed, last_sign, last_output
    )
    return (voltage, new_voltage, saturated, committed, last_sign, failed, ok, sign, total, s0, s1, s2, f2, hold,
            solve_time, int(solver_ws[WS_OUT_NINT]), solver_ws[WS_OUT_D], solver_ws[WS_OUT_D + 1],
            solver_ws[WS_OUT_D + 2], solver_ws[WS_OUT_ERR])


@_jit
def control_step_cdr(ws, solver_ws, x0, x1, x2, phi_d, committed, last_sign, last_output, predicted, rejected,
                     sec, nanosec, command, command_start, status, status_start):
    """:func:`control_step`, its decision written straight into the CDR bytes of the controller
    node's two messages (``MirrorCommand``, ``ControllerStatus``; layout: :mod:`._cdr_kernel`).

    ``command`` and ``status`` hold each message's bytes up to its header's frame id (written by
    the caller once); the stamp ``sec, nanosec`` and every field after the frame id, from payload
    offset ``command_start`` / ``status_start`` on, are written here with the values
    ``TrackingController.step_fields`` gives the node (a failed solve: no intervals, ``total_time``
    and ``terminal_error`` NaN, ``first_sign`` 0; ``fallback`` and ``failed`` both the failure).
    Returns ``(committed, last_sign, last_output, command_bytes, status_bytes)``: the controller's
    new state and each message's length.
    """
    (voltage, new_voltage, saturated, committed, last_sign, failed, ok, sign, total, s0, s1, s2, f2, hold,
     solve_time, nint, d0, d1, d2, error) = control_step(
        ws, solver_ws, x0, x1, x2, phi_d, committed, last_sign, last_output)
    if not ok:
        nint = 0
        total = np.nan
        error = np.nan
        sign = 0
    n = int(ws[N])
    u0 = ws[U0]
    put_i32(command, 0, sec)
    put_u32(command, 4, nanosec)
    off = put_f64(command, command_start, voltage)
    off = put_u8(command, off, 1 if saturated else 0)
    command_bytes = PAYLOAD + off
    put_i32(status, 0, sec)
    put_u32(status, 4, nanosec)
    off = put_u8(status, status_start, sign)  # first_sign
    off = put_f64_sequence3(status, off, nint, d0, d1, d2)  # intervals
    off = put_f64(status, off, total)
    off = put_f64_sequence3(status, off, n, s0, s1, s2)  # solved_from
    off = put_u8(status, off, 1 if predicted else 0)
    off = put_f64_sequence3(status, off, n, phi_d, 0.0, f2)  # target
    off = put_f64(status, off, phi_d)  # demand_angle
    off = put_f64(status, off, -u0)  # u_min
    off = put_f64(status, off, u0)  # u_max
    off = put_f64(status, off, solve_time)
    off = put_f64(status, off, error)  # terminal_error
    off = put_u8(status, off, 1 if failed else 0)  # fallback
    off = put_u8(status, off, 1 if failed else 0)  # failed
    off = put_u32(status, off, rejected)  # rejected_inputs
    return committed, last_sign, new_voltage, command_bytes, PAYLOAD + off

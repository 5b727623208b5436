"""Numba kernel of the closed loop (private; the API is :func:`scan_nodes.core.closedloop.simulate`).

:func:`run_mirror` steps one mirror's demand samples, plant and controller through the engine's
steps, in the order and with the periods that :mod:`scan_nodes.core.closedloop` specifies, calling
the same compiled plant step and control law as the nodes do (:mod:`._stickslip_kernel`,
:mod:`._controller_kernel`, :mod:`._timeoptimal_kernel`). The mirrors of a scenario do not
interact (the scan geometry only reads their published angles), so each runs on its own.

Everything published is written into preallocated arrays, one row per quantity (layouts below).
"""

from __future__ import annotations

import math

from . import _controller_kernel as _ck
from . import _stickslip_kernel as _sk
from ._clock import monotonic_ns
from ._timeoptimal_kernel import WS_OUT_D, WS_OUT_ERR, WS_OUT_NINT, _jit, solve_kernel

# ---- rows of the plant record (one column per plant instant) ---------------------------------
P_ANGLE = 0
P_VELOCITY = 1
P_CURRENT = 2
P_VOLTAGE = 3  # held over the plant step that ended at this instant (0 at t = 0)
P_FRICTION_TORQUE = 4
P_STUCK = 5  # 1.0 stuck
P_DEMAND = 6  # the latest demand sample
PLANT_ROWS = 7

# ---- rows of the controller record (one column per control instant) --------------------------
C_VOLTAGE = 0  # the command applied from this instant
C_NEXT_VOLTAGE = 1  # the output of the plan solved now
C_SATURATED = 2
C_FIRST_SIGN = 3  # 0 for a failed solve
C_TOTAL_TIME = 4  # nan for a failed solve
C_SOLVE_TIME = 5  # wall-clock seconds of the solve
C_FAILED = 6
C_TERMINAL_ERROR = 7  # nan for a failed solve
C_INTERVALS = 8  # number of plan intervals (0 for a failed solve)
C_INTERVAL = 9  # 3: their lengths
C_START = 12  # 3: the solver's start (prediction or measurement), padded with 0
C_DEMAND = 15  # the demand angle aimed at
C_TARGET_CURRENT = 16  # the target's third entry
C_HOLD = 17  # the voltage that holds the target
CONTROL_ROWS = 18


@_jit
def run_mirror(  # type: ignore[no-untyped-def]
    plant_ws,
    plant_cws,
    plant_events,
    control_ws,
    solver_ws,
    demand_samples,
    n_steps,
    demand_ticks,
    plant_ticks,
    control_ticks,
    plant_period_s,
    committed,
    last_sign,
    last_output,
    plant_record,
    control_record,
):
    """Steps ``k = 0 .. n_steps``: demand every ``demand_ticks``, plant every ``plant_ticks``
    (``plant_period_s`` each, prepared in ``plant_ws``), controller every ``control_ticks``.

    ``demand_samples[j]`` is sample ``j`` of the demand; ``committed``, ``last_sign`` and
    ``last_output`` the controller's initial state. The records must have a column per instant.
    """
    demand = math.nan
    command = 0.0
    ip = 0
    ic = 0
    for k in range(n_steps + 1):
        if k % demand_ticks == 0:
            demand = demand_samples[k // demand_ticks]
        if k % plant_ticks == 0:
            if k > 0:
                if not math.isfinite(command):
                    raise ValueError("voltage must be finite")
                _sk.plant_step(plant_ws, plant_cws, plant_events, command, plant_period_s)
            plant_record[P_ANGLE, ip] = plant_ws[_sk.X]
            plant_record[P_VELOCITY, ip] = plant_ws[_sk.X + 1]
            plant_record[P_CURRENT, ip] = plant_ws[_sk.OUT_CURRENT]
            plant_record[P_VOLTAGE, ip] = plant_ws[_sk.VOLTAGE]
            plant_record[P_FRICTION_TORQUE, ip] = plant_ws[_sk.OUT_FRICTION_TORQUE]
            plant_record[P_STUCK, ip] = 1.0 if plant_ws[_sk.DIR] == 0.0 else 0.0
            plant_record[P_DEMAND, ip] = demand
            ip += 1
        if k % control_ticks == 0:
            # The controller measures the latest PUBLISHED state, as the engine's node does.
            x0 = plant_record[P_ANGLE, ip - 1]
            x1 = plant_record[P_VELOCITY, ip - 1]
            x2 = plant_record[P_CURRENT, ip - 1] if int(control_ws[_ck.N]) == 3 else 0.0
            if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2) and math.isfinite(demand)):
                raise ValueError("measured_state and the demand must be finite")
            s0, s1, s2, f2, hold = _ck.problem(control_ws, x0, x1, x2, demand, committed)
            t0 = monotonic_ns()
            sign, _first, total, ok = solve_kernel(solver_ws, s0, s1, s2, demand, 0.0, f2, last_sign)
            solve_time = (monotonic_ns() - t0) * 1e-9
            voltage, new_voltage, saturated, committed, last_sign, failed = _ck.decide(
                control_ws, solver_ws, sign, ok, hold, committed, last_sign, last_output
            )
            last_output = new_voltage
            command = voltage
            control_record[C_VOLTAGE, ic] = voltage
            control_record[C_NEXT_VOLTAGE, ic] = new_voltage
            control_record[C_SATURATED, ic] = 1.0 if saturated else 0.0
            control_record[C_FAILED, ic] = 1.0 if failed else 0.0
            control_record[C_SOLVE_TIME, ic] = solve_time
            if ok:
                nint = int(solver_ws[WS_OUT_NINT])
                control_record[C_FIRST_SIGN, ic] = sign
                control_record[C_TOTAL_TIME, ic] = total
                control_record[C_TERMINAL_ERROR, ic] = solver_ws[WS_OUT_ERR]
                control_record[C_INTERVALS, ic] = nint
                for j in range(3):
                    control_record[C_INTERVAL + j, ic] = solver_ws[WS_OUT_D + j] if j < nint else 0.0
            else:
                control_record[C_FIRST_SIGN, ic] = 0.0
                control_record[C_TOTAL_TIME, ic] = math.nan
                control_record[C_TERMINAL_ERROR, ic] = math.nan
                control_record[C_INTERVALS, ic] = 0.0
                for j in range(3):
                    control_record[C_INTERVAL + j, ic] = 0.0
            control_record[C_START, ic] = s0
            control_record[C_START + 1, ic] = s1
            control_record[C_START + 2, ic] = s2
            control_record[C_DEMAND, ic] = demand
            control_record[C_TARGET_CURRENT, ic] = f2
            control_record[C_HOLD, ic] = hold
            ic += 1

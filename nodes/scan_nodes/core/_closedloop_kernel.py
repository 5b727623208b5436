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
from . import _sensing_kernel as _ek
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

# ---- rows of the measurement record (one column per sensor instant) --------------------------
M_ANGLE = 0
M_CURRENT = 1
M_ANGLE_VALID = 2  # 1.0 valid
M_CURRENT_VALID = 3
MEASUREMENT_ROWS = 4

# ---- rows of the estimate record (one column per control instant) ----------------------------
E_ANGLE = 0
E_VELOCITY = 1
E_CURRENT = 2  # the state's (order 3) or 0 (order 2: the caller forms the quasi-static one)
E_TORQUE = 3  # 0 without the torque state
E_USED = 4  # 1.0: the measurement corrected the prediction
ESTIMATE_ROWS = 5

# ---- the sensor's settings (``sensor`` argument) ----------------------------------------------
S_ANGLE_SIGMA = 0  # rad
S_ANGLE_LSB = 1  # rad, 0: not quantized
S_ANGLE_FULL_SCALE = 2  # rad
S_CURRENT_SIGMA = 3  # A
S_CURRENT_LSB = 4  # A
S_MEASURE_CURRENT = 5  # 1.0: fitted
S_LATENCY = 6  # whole samples
SENSOR_SIZE = 7


@_jit
def run_mirror(
    plant_ws, plant_cws, plant_events, control_ws, solver_ws, demand_samples, n_steps, demand_ticks,
    plant_ticks, control_ticks, plant_period_s, committed, last_sign, last_output, plant_record,
    control_record, disturbance, sensor_ticks, sensor, angle_noise, current_noise, estimator_ws, taken,
    measurement_record, estimate_record
):
    """Steps ``k = 0 .. n_steps``: demand every ``demand_ticks``, plant every ``plant_ticks``
    (``plant_period_s`` each, prepared in ``plant_ws``), controller every ``control_ticks``.

    ``demand_samples[j]`` is sample ``j`` of the demand; ``committed``, ``last_sign`` and
    ``last_output`` the controller's initial state. The records must have a column per instant.

    Sensing (``sensor_ticks > 0``: the controller reads the estimate): ``disturbance[j]`` is the
    torque held over plant step ``j + 1`` (an empty array: none); the sensor samples the latest
    published state every ``sensor_ticks`` with the standard normals ``angle_noise[j]``,
    ``current_noise[j]`` of sample ``j``, publishing the one ``taken`` (a scratch record)
    ``latency`` samples earlier; the estimator (``estimator_ws``) runs at control instants,
    before the controller, with the latest command and measurement.
    """
    demand = math.nan
    command = 0.0
    ip = 0
    ic = 0
    im = 0
    sensing = sensor_ticks > 0
    disturbed = disturbance.size > 0
    latency = int(sensor[S_LATENCY]) if sensing else 0
    m_angle = 0.0
    m_current = 0.0
    m_angle_ok = False
    m_current_ok = False
    for k in range(n_steps + 1):
        if k % demand_ticks == 0:
            demand = demand_samples[k // demand_ticks]
        if k % plant_ticks == 0:
            if k > 0:
                if not math.isfinite(command):
                    raise ValueError("voltage must be finite")
                if disturbed:
                    plant_ws[_sk.DISTURBANCE] = disturbance[ip - 1]
                _sk.plant_step(plant_ws, plant_cws, plant_events, command, plant_period_s)
            _record_plant(plant_record, ip, plant_ws, demand)
            ip += 1
        if sensing and k % sensor_ticks == 0:
            # The sensor samples the latest published state (the plant runs before it in a step).
            _sample_sensor(plant_record, ip, sensor, angle_noise, current_noise, taken, measurement_record, im, latency)
            m_angle = measurement_record[M_ANGLE, im]
            m_current = measurement_record[M_CURRENT, im]
            m_angle_ok = measurement_record[M_ANGLE_VALID, im] != 0.0
            m_current_ok = measurement_record[M_CURRENT_VALID, im] != 0.0
            im += 1
        if k % control_ticks == 0:
            if sensing:
                # The estimator runs before the controller: the command held over the last
                # period and the latest measurement.
                used = _ek.estimator_step(estimator_ws, command, m_angle, m_current, m_angle_ok, m_current_ok)
                x0, x1, x2 = _record_estimate(estimate_record, ic, estimator_ws, control_ws, used)
            else:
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
            _record_control(control_record, ic, solver_ws, voltage, new_voltage, saturated, failed, solve_time, ok, sign,
                            total, s0, s1, s2, demand, f2, hold)
            ic += 1


@_jit
def _record_plant(plant_record, ip, plant_ws, demand):
    """Column ``ip`` of the plant's record: the state the plant publishes, with the demand held then."""
    plant_record[P_ANGLE, ip] = plant_ws[_sk.X]
    plant_record[P_VELOCITY, ip] = plant_ws[_sk.X + 1]
    plant_record[P_CURRENT, ip] = plant_ws[_sk.OUT_CURRENT]
    plant_record[P_VOLTAGE, ip] = plant_ws[_sk.VOLTAGE]
    plant_record[P_FRICTION_TORQUE, ip] = plant_ws[_sk.OUT_FRICTION_TORQUE]
    plant_record[P_STUCK, ip] = 1.0 if plant_ws[_sk.DIR] == 0.0 else 0.0
    plant_record[P_DEMAND, ip] = demand


@_jit
def _sample_sensor(plant_record, ip, sensor, angle_noise, current_noise, taken, measurement_record, im, latency):
    """Sample ``im`` of the sensor: the latest published state (column ``ip - 1``) measured into
    ``taken``, and the sample of ``latency`` samples earlier published into ``measurement_record``."""
    a, a_ok = _ek.channel(plant_record[P_ANGLE, ip - 1], sensor[S_ANGLE_SIGMA], angle_noise[im],
                          sensor[S_ANGLE_LSB], sensor[S_ANGLE_FULL_SCALE])
    taken[M_ANGLE, im] = a
    taken[M_ANGLE_VALID, im] = 1.0 if a_ok else 0.0
    if sensor[S_MEASURE_CURRENT] != 0.0:
        c, c_ok = _ek.channel(plant_record[P_CURRENT, ip - 1], sensor[S_CURRENT_SIGMA], current_noise[im],
                              sensor[S_CURRENT_LSB], math.inf)
        taken[M_CURRENT, im] = c
        taken[M_CURRENT_VALID, im] = 1.0 if c_ok else 0.0
    else:
        taken[M_CURRENT, im] = 0.0
        taken[M_CURRENT_VALID, im] = 0.0
    if im >= latency:
        for row in range(MEASUREMENT_ROWS):
            measurement_record[row, im] = taken[row, im - latency]
    else:
        measurement_record[M_ANGLE, im] = 0.0
        measurement_record[M_CURRENT, im] = 0.0
        measurement_record[M_ANGLE_VALID, im] = 0.0
        measurement_record[M_CURRENT_VALID, im] = 0.0


@_jit
def _record_estimate(estimate_record, ic, estimator_ws, control_ws, used):
    """Column ``ic`` of the estimator's record; the estimated state the controller reads."""
    ns = int(estimator_ws[_ek.E_N])
    x0 = estimator_ws[_ek.E_X]
    x1 = estimator_ws[_ek.E_X + 1]
    x2 = estimator_ws[_ek.E_X + 2] if int(control_ws[_ck.N]) == 3 else 0.0
    estimate_record[E_ANGLE, ic] = x0
    estimate_record[E_VELOCITY, ic] = x1
    estimate_record[E_CURRENT, ic] = x2
    estimate_record[E_TORQUE, ic] = estimator_ws[_ek.E_X + ns - 1] if ns > int(control_ws[_ck.N]) else 0.0
    estimate_record[E_USED, ic] = 1.0 if used else 0.0
    return x0, x1, x2


@_jit
def _record_control(control_record, ic, solver_ws, voltage, new_voltage, saturated, failed, solve_time, ok, sign,
                    total, s0, s1, s2, demand, f2, hold):
    """Column ``ic`` of the controller's record: what it commanded and the plan it solved."""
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

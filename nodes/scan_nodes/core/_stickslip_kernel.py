"""Numba kernels of the stick-slip plant (private; the API is :mod:`scan_nodes.core.stickslip`).

One step of the exact stick-slip integration, events included, written once for every caller:
:class:`~scan_nodes.core.stickslip.StickSlipPlant` (and through it the plant node) calls
:func:`plant_step` from Python, the closed loop's kernel (:mod:`scan_nodes.core._closedloop_kernel`)
calls it from compiled code. The mathematics is described in :mod:`scan_nodes.core.stickslip`.

What a step needs lives in two arrays prepared by the Python class: a float64 workspace ``ws``
(model, the matrices of the prepared step length, the state and its outputs) and a complex128
workspace ``cws`` (the modal form). Events of one step go to ``events`` (rows ``(time since the
step's start, kind)``, kind = index into ``stickslip.EVENT_KINDS``).

Every expression repeats, operation for operation, what the former pure-Python implementation
computed (Python's ``sum`` starts from 0 and adds left to right; complex times real promotes the
real to a complex, as CPython 3.11 does; ``z ** 2`` is CPython's ``(1 + 0j) * (z * z)``), so the
results are the same to the last bit.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from ._cdr_kernel import PAYLOAD, put_f64, put_i32, put_u8, put_u32
from ._jit import jit as _jit

# ---- float64 workspace layout ----------------------------------------------------------------
N = 0  # model order n (2 or 3)
TC = 1  # Coulomb friction level T_C (N m)
INERTIA = 2  # J (kg m^2)
A = 3  # 9: the model's A, 3x3 row-major (entries beyond n unused)
B = 12  # 3: the model's B
PHI = 15  # 9: Phi of the prepared step, n x n row-major (flattened with stride n)
GU = 24  # 3: Gamma for the voltage
GF = 27  # 3: Gamma for the friction torque
STUCK_RATE = 30  # a_22: di/dt = a_22 i + b_2 u while stuck (order 3)
STUCK_GAIN = 31  # b_2
STUCK_DECAY = 32  # exp(a_22 dt) of the prepared step
GROWTH_RATE = 33  # 3: max(0, Re lam_k)
GROWTH = 36  # 3: exp(growth rate dt) of the prepared step
CRUDE = 39  # 3: real majorant of the omega'' bound, per |y0_j|
KB = 42  # back-EMF constant (order-2 current)
RM = 43  # winding resistance (order-2 current)
X = 44  # 3: the state [phi, omega(, i)]
DIR = 47  # +1/-1 sliding, 0 stuck
VOLTAGE = 48  # the voltage held over the last step (0 before the first)
OUT_CURRENT = 49  # outputs of the current instant, refreshed by every step
OUT_LINEAR_TORQUE = 50
OUT_FRICTION_TORQUE = 51
DISTURBANCE = 52  # external torque T_D (N m) on the inertia, held constant over the step (0: none)
WS_SIZE = 53

# ---- complex128 workspace layout -------------------------------------------------------------
C_LAM = 0  # 3: eigenvalues of A
C_V = 3  # 9: eigenvectors V[r][k], row-major stride 3
C_VINV = 12  # 9: V^-1[k][j], row-major stride 3
C_WROW = 21  # 3: V[1][k] (omega's row)
C_R2 = 24  # 9: r2[k][j] = lam_k V[1][k] V^-1[k][j] (omega'' from dx/dt(0))
CWS_SIZE = 33

EVENT_BREAK = 0  # index into stickslip.EVENT_KINDS
EVENT_STICK = 1
EVENT_REVERSE = 2
MAX_EVENT_ITERATIONS = 10_000  # more events than this in one step: chattering, an error
# Sub-intervals shorter than this are not split further: a velocity that touches zero
# tangentially (measure-zero case) is then treated as reaching zero at the interval's end.
MIN_SPLIT_S = 1e-13
# The bisection stack grows by at most one entry per halving; halving any finite step down to
# MIN_SPLIT_S takes fewer than 1100 levels.
_STACK_SIZE = 1100


def new_workspaces() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed ``(ws, cws)`` and an event buffer (``events``: written before it is read)."""
    return np.zeros(WS_SIZE), np.zeros(CWS_SIZE, dtype=np.complex128), np.empty((MAX_EVENT_ITERATIONS, 2))


# ---- dynamics helpers --------------------------------------------------------------------------
@_jit
def _linear_torque(ws, x0, x1, x2, u):
    # T_RL = J (a_1 . x + b_1 u) + T_D: every torque but friction's
    acc = 0.0
    acc += ws[A + 3] * x0
    acc += ws[A + 4] * x1
    if int(ws[N]) == 3:
        acc += ws[A + 5] * x2
    torque = ws[INERTIA] * (acc + ws[B + 1] * u)
    if ws[DISTURBANCE] != 0.0:
        torque += ws[DISTURBANCE]
    return torque


@_jit
def _derivative(ws, x0, x1, x2, u, friction):
    # dx/dt = A x + B u - e_1 (friction - T_D) / J
    n = int(ws[N])
    y0 = 0.0
    y1 = 0.0
    y2 = 0.0
    for r in range(n):
        acc = 0.0
        acc += ws[A + 3 * r] * x0
        acc += ws[A + 3 * r + 1] * x1
        if n == 3:
            acc += ws[A + 3 * r + 2] * x2
        acc = acc + ws[B + r] * u
        if r == 0:
            y0 = acc
        elif r == 1:
            y1 = acc
        else:
            y2 = acc
    y1 -= (friction - ws[DISTURBANCE]) / ws[INERTIA]
    return y0, y1, y2


@_jit
def _cdot(cws, base, y0, y1, y2, n):
    # sum_j c[base + j] y_j (y real or complex), formed as Python's sum() forms it
    acc = 0j
    acc = acc + cws[base] * y0
    acc = acc + cws[base + 1] * y1
    if n == 3:
        acc = acc + cws[base + 2] * y2
    return acc


@_jit
def _expm1_over(lam, tau):
    """``(exp(lam tau) - 1) / lam`` (``tau`` for ``lam = 0``), accurate for small ``lam tau``."""
    z = lam * tau
    if abs(z) < 1e-3:
        # Taylor series of (e^z - 1)/z: the direct formula would lose digits to cancellation.
        return tau * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))))
    return (cmath.exp(z) - 1.0) / lam


@_jit
def store_outputs(ws):
    """Refresh the outputs (current, ``T_RL``, ``T_CF``) from the state: after every step, and
    after the Python class set the initial state."""
    n = int(ws[N])
    x0 = ws[X]
    x1 = ws[X + 1]
    x2 = ws[X + 2]
    u = ws[VOLTAGE]
    if n == 3:
        ws[OUT_CURRENT] = x2
    else:
        ws[OUT_CURRENT] = (u - ws[KB] * x1) / ws[RM]  # quasi-static current of the simplified model
    torque = _linear_torque(ws, x0, x1, x2, u)
    ws[OUT_LINEAR_TORQUE] = torque
    s = int(ws[DIR])
    if s == 0:
        ws[OUT_FRICTION_TORQUE] = torque  # static friction balances T_RL
    elif ws[TC] == 0.0:
        ws[OUT_FRICTION_TORQUE] = 0.0
    else:
        ws[OUT_FRICTION_TORQUE] = s * ws[TC]


# ---- the fast paths ----------------------------------------------------------------------------
@_jit
def _sign_kept(ws, cws, n, x0, x1, x2, n0, n1, n2, u, fr, s, dt):
    """True when ``s omega > 0`` is PROVEN on (0, dt] (rigorous, conservative).

    With ``|omega''| <= M`` on the step, ``s omega(t) >= s omega(0) + s omega'(0) t - M t^2/2``
    (valid on the first half) and the mirror image from the end (second half); both lower
    envelopes are concave, so checking them at the half's endpoints suffices.  ``M`` comes
    from the modal form ``omega''(t) = sum_k r_k . y0 e^{l_k t}`` with ``y0 = dx/dt(0)``;
    a cheaper real-valued majorant is tried first.
    """
    w0 = s * x1
    w1 = s * n1
    if w0 <= 0.0 or w1 <= 0.0:
        return False
    acc_f = fr / ws[INERTIA]
    a10 = ws[A + 3]
    a11 = ws[A + 4]
    if n == 3:
        a12 = ws[A + 5]
        y00 = x1
        y01 = a10 * x0 + a11 * x1 + a12 * x2 - acc_f
        y02 = ws[A + 7] * x1 + ws[A + 8] * x2 + ws[B + 2] * u
        d1 = s * (a10 * n0 + a11 * n1 + a12 * n2 - acc_f)
        crude = ws[CRUDE] * abs(y00) + ws[CRUDE + 1] * abs(y01) + ws[CRUDE + 2] * abs(y02)
    else:
        y00 = x1
        y01 = a10 * x0 + a11 * x1 + ws[B + 1] * u - acc_f
        y02 = 0.0
        d1 = s * (a10 * n0 + a11 * n1 + ws[B + 1] * u - acc_f)
        crude = ws[CRUDE] * abs(y00) + ws[CRUDE + 1] * abs(y01)
    d0 = s * y01
    half = 0.5 * dt
    left = w0 + d0 * half
    right = w1 - d1 * half
    q = dt * dt * 0.125
    margin = left if left < right else right
    if margin > crude * q:
        return True
    bound = 0.0
    for k in range(n):
        bound += abs(_cdot(cws, C_R2 + 3 * k, y00, y01, y02, n)) * ws[GROWTH + k]
    return margin > bound * q


@_jit
def plant_step(ws, cws, events, u, dt):
    """Hold ``u`` (V) for ``dt`` (s, the prepared step length) and integrate exactly.

    Returns the number of events written to ``events``.  The caller checks ``u`` and ``dt``.
    """
    ws[VOLTAGE] = u
    n = int(ws[N])
    s = int(ws[DIR])
    tc = ws[TC]
    x0 = ws[X]
    x1 = ws[X + 1]
    x2 = ws[X + 2]
    if s != 0:
        # Sliding: exact step with friction s T_C (the disturbance enters through friction's
        # column with the opposite sign), then prove omega kept its sign.
        fr = s * tc - ws[DISTURBANCE]
        if n == 3:
            n0 = ws[PHI] * x0 + ws[PHI + 1] * x1 + ws[PHI + 2] * x2 + ws[GU] * u + ws[GF] * fr
            n1 = ws[PHI + 3] * x0 + ws[PHI + 4] * x1 + ws[PHI + 5] * x2 + ws[GU + 1] * u + ws[GF + 1] * fr
            n2 = ws[PHI + 6] * x0 + ws[PHI + 7] * x1 + ws[PHI + 8] * x2 + ws[GU + 2] * u + ws[GF + 2] * fr
        else:
            n0 = ws[PHI] * x0 + ws[PHI + 1] * x1 + ws[GU] * u + ws[GF] * fr
            n1 = ws[PHI + 2] * x0 + ws[PHI + 3] * x1 + ws[GU + 1] * u + ws[GF + 1] * fr
            n2 = 0.0
        if tc == 0.0 or _sign_kept(ws, cws, n, x0, x1, x2, n0, n1, n2, u, fr, s, dt):
            ws[X] = n0
            ws[X + 1] = n1
            ws[X + 2] = n2
            store_outputs(ws)
            return 0
    elif n == 3:
        # Stuck, order 3: the current relaxes exponentially, phi and omega stay put.
        i_inf = -ws[STUCK_GAIN] * u / ws[STUCK_RATE]
        i_end = i_inf + (x2 - i_inf) * ws[STUCK_DECAY]
        torque_end = ws[INERTIA] * (ws[A + 3] * x0 + ws[A + 5] * i_end)
        if ws[DISTURBANCE] != 0.0:
            torque_end += ws[DISTURBANCE]
        if -tc <= torque_end <= tc:
            ws[X + 2] = i_end
            store_outputs(ws)
            return 0
    else:
        torque = _linear_torque(ws, x0, x1, x2, u)
        if -tc <= torque <= tc:
            store_outputs(ws)
            return 0
    count = _event_step(ws, cws, events, u, dt)
    store_outputs(ws)
    return count


# ---- the exact event path ----------------------------------------------------------------------
@_jit
def _event_step(ws, cws, events, u, dt):
    """Integrate ``dt`` with events (stick, break-away, reversal), exactly; returns the event count."""
    n = int(ws[N])
    tc = ws[TC]
    rate = ws[STUCK_RATE]
    elapsed = 0.0
    x0 = ws[X]
    x1 = ws[X + 1]
    x2 = ws[X + 2]
    s = int(ws[DIR])
    count = 0
    guard = 0
    while elapsed < dt:
        guard += 1
        if guard > MAX_EVENT_ITERATIONS:
            raise RuntimeError("stick-slip event loop did not terminate (chattering events)")
        remaining = dt - elapsed
        if s == 0:
            found, t_break, direction = _break_time(ws, x0, x1, x2, u, remaining)
            if not found:
                if n == 3:
                    i_inf = -ws[STUCK_GAIN] * u / rate
                    x2 = i_inf + (x2 - i_inf) * math.exp(rate * remaining)
                break
            if n == 3 and t_break > 0.0:
                i_inf = -ws[STUCK_GAIN] * u / rate
                x2 = i_inf + (x2 - i_inf) * math.exp(rate * t_break)
            elapsed += t_break
            s = direction
            x1 = 0.0
            events[count, 0] = elapsed
            events[count, 1] = EVENT_BREAK
            count += 1
            continue
        # Sliding with direction s over at most `remaining`.
        fr = s * tc
        y0, y1, y2 = _derivative(ws, x0, x1, x2, u, fr)
        z0 = _cdot(cws, C_VINV, y0, y1, y2, n)
        z1 = _cdot(cws, C_VINV + 3, y0, y1, y2, n)
        z2 = _cdot(cws, C_VINV + 6, y0, y1, y2, n) if n == 3 else 0j
        found, tau_root = _first_zero(ws, cws, n, x0, x1, x2, y1, z0, z1, z2, s, remaining)
        if not found:
            x0, x1, x2 = _flow(cws, n, x0, x1, x2, z0, z1, z2, remaining)
            if s * x1 <= 0.0:
                # Rounding at a zero sitting exactly on the step's end: keep the sign.
                x1 = 0.0
            break
        x0, x1, x2 = _flow(cws, n, x0, x1, x2, z0, z1, z2, tau_root)
        x1 = 0.0
        elapsed += tau_root
        torque = _linear_torque(ws, x0, x1, x2, u)
        if -tc <= torque <= tc:
            s = 0
            events[count, 1] = EVENT_STICK
        else:
            s = -s
            events[count, 1] = EVENT_REVERSE
        events[count, 0] = elapsed
        count += 1
    ws[X] = x0
    ws[X + 1] = x1
    ws[X + 2] = x2
    ws[DIR] = s
    return count


@_jit
def _break_time(ws, x0, x1, x2, u, horizon):
    """``(found, t, direction)``: the first instant in [0, horizon] at which a stuck mirror breaks away."""
    tc = ws[TC]
    torque0 = _linear_torque(ws, x0, x1, x2, u)
    if torque0 > tc:
        return True, 0.0, 1
    if torque0 < -tc:
        return True, 0.0, -1
    if int(ws[N]) == 2:
        return False, 0.0, 0  # torque constant over the held voltage
    a10 = ws[A + 3]
    a12 = ws[A + 5]
    inertia = ws[INERTIA]
    rate = ws[STUCK_RATE]
    i_inf = -ws[STUCK_GAIN] * u / rate
    td = ws[DISTURBANCE]
    torque_inf = inertia * (a10 * x0 + a12 * i_inf)
    if td != 0.0:
        torque_inf += td
    if -tc <= torque_inf <= tc:
        return False, 0.0, 0
    direction = 1 if torque_inf > tc else -1
    # Kt i(t) - c phi + T_D = direction * T_C with i(t) = i_inf + (i0 - i_inf) e^{rate t}.
    i_break = ((direction * tc - td) / inertia - a10 * x0) / a12
    ratio = (i_break - i_inf) / (x2 - i_inf)
    if not ratio > 0.0:
        return False, 0.0, 0
    t_break = math.log(ratio) / rate
    if t_break < 0.0:
        t_break = 0.0
    if t_break > horizon:
        return False, 0.0, 0
    return True, t_break, direction


@_jit
def _flow(cws, n, x0, x1, x2, z0, z1, z2, tau):
    """Exact affine flow: ``x(tau) = x0 + V diag((e^{l tau}-1)/l) Vinv y0``."""
    c0 = _expm1_over(cws[C_LAM], tau) * z0
    c1 = _expm1_over(cws[C_LAM + 1], tau) * z1
    c2 = _expm1_over(cws[C_LAM + 2], tau) * z2 if n == 3 else 0j
    r0 = x0 + _cdot(cws, C_V, c0, c1, c2, n).real
    r1 = x1 + _cdot(cws, C_V + 3, c0, c1, c2, n).real
    r2 = x2 + _cdot(cws, C_V + 6, c0, c1, c2, n).real if n == 3 else x2
    return r0, r1, r2


@_jit
def _omega_term(lam, q, tau, w, d):
    # one mode's contribution to omega(tau) and omega'(tau)
    if q != 0j:
        w += (q * _expm1_over(lam, tau)).real
        d += (q * cmath.exp(lam * tau)).real
    return w, d


@_jit
def _at(cws, n, omega0, q0, q1, q2, s, tau):
    # (s omega(tau), s omega'(tau)) on the closed-form solution
    w = omega0
    d = 0.0
    w, d = _omega_term(cws[C_LAM], q0, tau, w, d)
    w, d = _omega_term(cws[C_LAM + 1], q1, tau, w, d)
    if n == 3:
        w, d = _omega_term(cws[C_LAM + 2], q2, tau, w, d)
    return s * w, s * d


@_jit
def _square(z):
    # CPython's z ** 2 (binary powering from 1 + 0j)
    return complex(1.0, 0.0) * (z * z)


@_jit
def _first_zero(ws, cws, n, x0, x1, x2, y1, z0, z1, z2, s, horizon):
    """``(found, tau)``: the first ``tau`` in (0, horizon] with ``omega(tau) = 0`` (sliding in direction ``s``)."""
    lam0 = cws[C_LAM]
    lam1 = cws[C_LAM + 1]
    lam2 = cws[C_LAM + 2]
    q0 = cws[C_WROW] * z0
    q1 = cws[C_WROW + 1] * z1
    q2 = cws[C_WROW + 2] * z2 if n == 3 else 0j
    g0 = math.exp(ws[GROWTH_RATE] * horizon)
    g1 = math.exp(ws[GROWTH_RATE + 1] * horizon)
    g2 = math.exp(ws[GROWTH_RATE + 2] * horizon) if n == 3 else 0.0
    m2 = 0.0
    m2 += abs(lam0 * q0) * g0
    m2 += abs(lam1 * q1) * g1
    if n == 3:
        m2 += abs(lam2 * q2) * g2
    omega0 = x1
    wa = s * omega0
    da = s * y1
    a = 0.0
    if wa <= 0.0:
        # At a break-away the torque sits on the band edge, so s omega'(0) is 0 up to
        # rounding; a rounding-sized negative value is not a physical deceleration.
        if abs(da) <= 1e-9 * (ws[TC] + abs(_linear_torque(ws, x0, x1, x2, 0.0))) / ws[INERTIA]:
            da = 0.0
        # Starting from omega = 0 (break-away or reversal): skip the initial stretch on which
        # s omega > 0 is proven, from the first non-vanishing derivative.
        start = 0.0
        if da > 0.0 and m2 > 0.0:
            start = da / m2  # s omega >= da t - m2 t^2/2 > 0 on (0, 2 da/m2)
        m3 = 0.0
        m3 += abs(_square(lam0) * q0) * g0
        m3 += abs(_square(lam1) * q1) * g1
        ea = 0.0
        ea += (lam0 * q0).real
        ea += (lam1 * q1).real
        if n == 3:
            m3 += abs(_square(lam2) * q2) * g2
            ea += (lam2 * q2).real
        ea = s * ea
        if ea > 0.0 and m3 > 0.0 and da >= 0.0:
            start = max(start, 1.5 * ea / m3)  # s omega >= ea t^2/2 - m3 t^3/6 > 0
        if m2 == 0.0 and da > 0.0:
            start = horizon
        if start <= 0.0:
            return True, 0.0  # cannot leave the zero: it stops at once
        if start >= horizon:
            return False, 0.0
        a = start
        wa, da = _at(cws, n, omega0, q0, q1, q2, s, a)
        if wa <= 0.0:
            return True, a
    wb, db = _at(cws, n, omega0, q0, q1, q2, s, horizon)
    return _search(cws, n, omega0, q0, q1, q2, s, a, horizon, wa, da, wb, db, m2)


@_jit
def _search(cws, n, omega0, q0, q1, q2, s, a, b, wa, da, wb, db, m2):
    """``(found, tau)``: the first zero of ``w`` in (a, b] given ``w(a) > 0`` and ``|w''| <= m2``."""
    stack = np.empty((_STACK_SIZE, 6))  # rows (a, b, w(a), w'(a), w(b), w'(b)), depth first
    stack[0, 0] = a
    stack[0, 1] = b
    stack[0, 2] = wa
    stack[0, 3] = da
    stack[0, 4] = wb
    stack[0, 5] = db
    top = 1
    while top > 0:
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        wa = stack[top, 2]
        da = stack[top, 3]
        wb = stack[top, 4]
        db = stack[top, 5]
        h = b - a
        slack = m2 * h * h * 0.125
        if wb > 0.0 and wa + da * 0.5 * h > slack and wb - db * 0.5 * h > slack:
            continue  # proven positive on [a, b]
        if wb <= 0.0 and 0.5 * (da + db + m2 * h) < 0.0:
            return True, _refine(cws, n, omega0, q0, q1, q2, s, a, b, wa, wb)  # strictly decreasing: unique root
        if h < MIN_SPLIT_S:
            if wb <= 0.0:
                return True, b
            continue
        m = 0.5 * (a + b)
        wm, dm = _at(cws, n, omega0, q0, q1, q2, s, m)
        # Depth first, left half first: the first zero found is the earliest one.  A zero in
        # (a, m] makes the right half unnecessary.
        if wm > 0.0:
            stack[top, 0] = m
            stack[top, 1] = b
            stack[top, 2] = wm
            stack[top, 3] = dm
            stack[top, 4] = wb
            stack[top, 5] = db
            top += 1
        stack[top, 0] = a
        stack[top, 1] = m
        stack[top, 2] = wa
        stack[top, 3] = da
        stack[top, 4] = wm
        stack[top, 5] = dm
        top += 1
    return False, 0.0


@_jit
def _refine(cws, n, omega0, q0, q1, q2, s, a, b, wa, wb):
    """Safeguarded Newton for the unique zero of the decreasing ``w`` in (a, b]."""
    lo = a
    hi = b
    t = b if wb == 0.0 else a + (b - a) * wa / (wa - wb)
    for _ in range(60):
        w, d = _at(cws, n, omega0, q0, q1, q2, s, t)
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


@_jit
def plant_step_cdr(ws, cws, events, u, dt, state, state_start, sec, nanosec):
    """:func:`plant_step`, then the state it reached written into the CDR bytes of the plant
    node's ``MirrorState`` (layout: :mod:`._cdr_kernel`): ``state`` holds the message up to its
    header's frame id (written by the caller once); the stamp ``sec, nanosec`` and the fields
    after the frame id (from payload offset ``state_start``: angle, velocity, current, the voltage
    ``u`` held over the step, the friction torque, stuck) are written here, the values
    ``StickSlipPlant.outputs`` gives. Returns ``(events, message bytes)``."""
    count = plant_step(ws, cws, events, u, dt)
    put_i32(state, 0, sec)
    put_u32(state, 4, nanosec)
    off = put_f64(state, state_start, ws[X])
    off = put_f64(state, off, ws[X + 1])
    off = put_f64(state, off, ws[OUT_CURRENT])
    off = put_f64(state, off, u)
    off = put_f64(state, off, ws[OUT_FRICTION_TORQUE])
    off = put_u8(state, off, 1 if ws[DIR] == 0.0 else 0)
    return count, PAYLOAD + off

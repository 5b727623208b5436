"""Numba kernels of the time-optimal solver (private; the API is :mod:`scan_nodes.core.timeoptimal`).

Everything the kernels need lives in one float64 *workspace* array (layout below), so that the
controller's per-sample call passes one array and a few scalars: no numpy allocation, and only one
array type check in numba's dispatcher.

Modal formulation.  With ``A = V diag(lam) V^-1`` and ``b = V^-1 B``, the scaled modal coordinates
``w = diag(1/b) V^-1 x`` obey ``dw_j/dt = lam_j w_j + u``.  Counting time *backwards* from the end,
let ``s_0 = T > s_1 > ... > s_{n-1} > s_n = 0`` be the time remaining at the start of each of the
``n`` bang-bang intervals (interval ``k`` has length ``d_k = s_{k-1} - s_k`` and voltage ``u_k``).
With ``phi_j(s) = (exp(lam_j s) - 1) / lam_j`` (``= s`` for ``lam_j = 0``) the terminal state is
exactly::

    w_j(T) - wf_j = K_j phi_j(s_0) + w0_j - wf_j + sum_{k=1}^{n-1} (u_{k+1} - u_k) phi_j(s_k),
    K_j = u_1 + lam_j w0_j,

``n`` scalar equations in ``s_0 .. s_{n-1}``.  Backward times keep every exponential ``<= 1`` for the
stable and zero eigenvalues this solver accepts (forward times would need ``exp(+1664 T)``).

Cold guess (per first sign): the two slowest modes are solved *exactly* for ``(s_0, s_1)`` at a fixed
``s_2`` (one scalar root in a closed-form feasible bracket, mode 0 eliminates ``s_0``), and the fast
mode gives ``s_2`` in closed form at fixed ``(s_0, s_1)``; two such block sweeps, then Newton on all
``n`` equations.  For ``n = 2`` the first block is already the exact solution.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit as _jit  # njit(cache=True), lean to load

# ---- workspace layout (float64 array of WS_SIZE) -------------------------------------------------
WS_N = 0  # model order n (2 or 3)
WS_UMIN = 1
WS_UMAX = 2
WS_TOL = 3  # accepted max |x(T) - target| component (SI units)
WS_LAM = 4  # 3 eigenvalues, sorted by increasing |lam| (mode 0 slowest)
WS_W = 7  # 3x3 row-major: w = W x
WS_WINV = 16  # 3x3 row-major: x = WINV w
WS_W0 = 25  # 3: modal initial state (scratch)
WS_WF = 28  # 3: modal target (scratch)
WS_OUT_SIGN = 31  # result: first sign (+1, -1; 0 empty plan)
WS_OUT_D = 32  # 3: interval lengths (0 for unused)
WS_OUT_T = 35  # total time
WS_OUT_ERR = 36  # max |x(T) - target| by the modal formula
WS_OUT_NINT = 37  # number of intervals
WS_OUT_STATUS = 38  # STATUS_* code
WS_OUT_ITER = 39  # Newton iterations used by the last solve (all attempts)
WS_CORR = 40  # 2 x 3: warm correction (solution - cold guess) in s, for sign + (40..42) and - (43..45)
WS_CORR_OK = 46  # 2: 1.0 when the correction for sign + (46) / - (47) is valid
WS_WARM = 48  # 1.0: use the warm correction in the next solve
WS_TIE = 49  # intervals whose computed length lies in (-tie, 0) are taken as 0 (if the error allows)
WS_SCR = 50  # scratch: F (3), J (9) at 50..61
WS_PREV = 62  # 2 x 3: last solution (s_0, s_1, s_2) for sign + (62..64) and - (65..67)
WS_PREV_OK = 68  # 2: 1.0 when WS_PREV of sign + (68) / - (69) is valid
WS_LAST_SIGN = 70  # last first sign found (warm modes try it first)
WS_SHIFT = 71  # warm mode WARM_SHIFTED: time the state moved on since the last solve (s)
WS_JOLD = 72  # 9: the Jacobian of the current Newton iterate while a trial point is evaluated
WS_ROOT = 81  # 2 x 3: a converged root with a negative interval, for sign + (81..83) / - (84..86)
WS_ROOT_OK = 87  # 2
WS_SIZE = 90

WARM_OFF = 0  # cold guess only
WARM_CORRECTED = 1  # cold guess (one block sweep, seeded) + last (solution - guess) of the same sign
WARM_PREVIOUS = 2  # last solution of the same sign as the Newton start
WARM_SHIFTED = 3  # last solution of the same sign, first interval shortened by WS_SHIFT
WARM_HYBRID = 4  # WARM_SHIFTED capped at HYBRID_ITERATIONS Newton steps, then WARM_CORRECTED
HYBRID_ITERATIONS = 3

STATUS_OK = 0
STATUS_NO_SOLUTION = 1  # neither first sign converged to a plan with non-negative intervals
STATUS_TOLERANCE = 2  # converged, but the terminal error is above the tolerance

MAX_NEWTON = 40
FIRST_PASS_NEWTON = 8  # Newton budget per attempt in the first pass (a wrong sign must fail cheaply)
MAX_ROOT = 200


@_jit
def _phi(lam, s):
    # integral_0^s exp(lam r) dr, accurate for small lam*s through expm1
    if lam == 0.0:
        return s
    return math.expm1(lam * s) / lam


@_jit
def _phi_inv(lam, p):
    # s with phi(s) = p; inf when p is beyond the mode's reach (p >= 1/|lam| for lam < 0)
    if lam == 0.0:
        return p
    a = lam * p
    if a <= -1.0:
        return math.inf
    return math.log1p(a) / lam


@_jit
def _bounds(ws, sign):
    # (u_1, u_2): the first interval's voltage and the other bound
    if sign > 0:
        return ws[WS_UMAX], ws[WS_UMIN]
    return ws[WS_UMIN], ws[WS_UMAX]


@_jit
def _to_modal(ws, x0, x1, x2, base):
    n = int(ws[WS_N])
    for j in range(n):
        r = WS_W + 3 * j
        v = ws[r] * x0 + ws[r + 1] * x1
        if n == 3:
            v += ws[r + 2] * x2
        ws[base + j] = v


@_jit
def _pair_g(ws, sign, s1, s2):
    """Residual of mode 1 with s_0 eliminated through mode 0, at (s_1, fixed s_2).

    Returns (g, dg/ds1, s0); s0 = inf where mode 0 cannot be satisfied.
    """
    n = int(ws[WS_N])
    u1, u2 = _bounds(ws, sign)
    d = u2 - u1
    lam0 = ws[WS_LAM]
    lam1 = ws[WS_LAM + 1]
    k0 = u1 + lam0 * ws[WS_W0]
    k1 = u1 + lam1 * ws[WS_W0 + 1]
    c0 = ws[WS_WF] - ws[WS_W0]
    c1 = ws[WS_WF + 1] - ws[WS_W0 + 1]
    if n == 3:
        c0 += d * _phi(lam0, s2)  # (u3 - u2) = -d
        c1 += d * _phi(lam1, s2)
    p = (c0 - d * _phi(lam0, s1)) / k0
    s0 = _phi_inv(lam0, p)
    if not math.isfinite(s0):
        return math.nan, math.nan, math.inf
    g = k1 * _phi(lam1, s0) + d * _phi(lam1, s1) - c1
    ds0 = -d * math.exp(lam0 * s1) / k0 * math.exp(-lam0 * s0)
    dg = k1 * math.exp(lam1 * s0) * ds0 + d * math.exp(lam1 * s1)
    return g, dg, s0


@_jit
def _pair_bracket(lam0, d, k0, c0, s2):
    """The interval [lo, hi] of feasible s_1 (every constraint is monotone in s_1): (ok, lo, hi)."""
    lo = s2
    hi = math.inf
    # d_1 >= 0  <=>  c0/k0 - q phi0(s1) >= 0 with q = (k0 + d)/k0
    q = (k0 + d) / k0
    if q != 0.0:
        pb = c0 / (k0 + d)
        s1b = _phi_inv(lam0, pb)
        if q > 0.0:  # feasible where phi0(s1) <= pb
            if pb < _phi(lam0, lo):
                return False, 0.0, 0.0
            if math.isfinite(s1b):
                hi = s1b
        elif math.isfinite(s1b):  # feasible where phi0(s1) >= pb
            lo = max(lo, s1b)
        elif pb > 0.0:
            return False, 0.0, 0.0
    elif c0 / k0 < 0.0:
        return False, 0.0, 0.0
    if lam0 < 0.0:
        # s_0 finite: p(s1) = (c0 - d phi0(s1))/k0 < 1/|lam0|; p is monotone in s1
        pv = (c0 + k0 / lam0) / d  # phi0(s1) where p reaches the limit
        s1v = _phi_inv(lam0, pv)
        if pv >= 0.0 and math.isfinite(s1v):
            if -d / k0 > 0.0:
                hi = min(hi, s1v * (1.0 - 1e-15))
            else:
                lo = max(lo, s1v * (1.0 + 1e-15))
    return hi >= lo, lo, hi


@_jit
def _pair_newton(ws, sign, s2, lam1, lo, hi, y_lo, y_hi, g_lo, g_hi, s1_start):
    """The root of g in y = phi_1(s_1) on [y_lo, y_hi] (g changes sign there): (ok, s0, s1)."""
    # safeguarded Newton in y on [y_lo, y_hi]
    a, b = y_lo, y_hi
    ga = g_lo
    if s1_start >= lo and s1_start <= hi:
        y = _phi(lam1, s1_start)
    else:
        y = a + (b - a) * g_lo / (g_lo - g_hi)  # regula falsi point
        if not (y > a and y < b):
            y = 0.5 * (a + b)
    for _ in range(MAX_ROOT):
        s1 = _phi_inv(lam1, y)
        g, dg, s0 = _pair_g(ws, sign, s1, s2)
        if not math.isfinite(g):  # beyond mode 0's reach: that is the hi side
            b = y
            y = 0.5 * (a + b)
            continue
        if g == 0.0:
            return True, s0, s1
        if (g > 0.0) == (ga > 0.0):
            a = y
            ga = g
        else:
            b = y
        dgy = dg / (1.0 + lam1 * y)  # ds1/dy = 1/exp(lam1 s1)
        yn = y - g / dgy if dgy != 0.0 else 0.5 * (a + b)
        if not (yn > a and yn < b):
            yn = 0.5 * (a + b)
        if abs(yn - y) <= 1e-13 * abs(y) or b - a <= 1e-13 * abs(b):
            s1 = _phi_inv(lam1, yn)
            g, dg, s0 = _pair_g(ws, sign, s1, s2)
            return math.isfinite(s0), s0, s1
        y = yn
    return False, 0.0, 0.0


@_jit
def _pair_solve(ws, sign, s2, s1_start):
    """Exact (s_0, s_1) of the two slowest modes at fixed s_2, with s_0 >= s_1 >= s_2.

    The feasible s_1 form one interval (every constraint is monotone in s_1) whose ends are found
    in closed form.  The root is searched in y = phi_1(s_1), which maps an unbounded s_1 range onto a
    bounded one (mode 1 is never the integrator), by Newton safeguarded with bisection.
    s1_start (if inside) seeds it.  Returns (ok, s0, s1).
    """
    u1, u2 = _bounds(ws, sign)
    d = u2 - u1
    lam0 = ws[WS_LAM]
    lam1 = ws[WS_LAM + 1]
    n = int(ws[WS_N])
    k0 = u1 + lam0 * ws[WS_W0]
    if k0 == 0.0:
        return False, 0.0, 0.0
    c0 = ws[WS_WF] - ws[WS_W0]
    if n == 3:
        c0 += d * _phi(lam0, s2)
    ok, lo, hi = _pair_bracket(lam0, d, k0, c0, s2)
    if not ok:
        return False, 0.0, 0.0
    g_lo, dg_lo, s0_lo = _pair_g(ws, sign, lo, s2)
    if not math.isfinite(g_lo):
        return False, 0.0, 0.0
    if g_lo == 0.0:
        return True, s0_lo, lo
    y_lo = _phi(lam1, lo)
    if math.isfinite(hi):
        g_hi, dg_hi, s0_hi = _pair_g(ws, sign, hi, s2)
        if not math.isfinite(g_hi):
            # hi is where s_0 -> inf (mode 0 at its reach): the limit has phi_1(s_0) = 1/|lam1|
            k1 = u1 + lam1 * ws[WS_W0 + 1]
            c1 = ws[WS_WF + 1] - ws[WS_W0 + 1]
            if n == 3:
                c1 += d * _phi(lam1, s2)
            g_hi = k1 / (-lam1) + d * _phi(lam1, hi) - c1
        if g_hi == 0.0:
            return True, s0_hi, hi
        y_hi = _phi(lam1, hi)
    else:
        # limit s_1 -> inf (then s_0 -> inf too): both phi_1 -> 1/|lam1|
        k1 = u1 + lam1 * ws[WS_W0 + 1]
        c1 = ws[WS_WF + 1] - ws[WS_W0 + 1]
        if n == 3:
            c1 += d * _phi(lam1, s2)
        g_hi = (k1 + d) / (-lam1) - c1
        y_hi = -1.0 / lam1
    if (g_hi > 0.0) == (g_lo > 0.0):
        return False, 0.0, 0.0
    return _pair_newton(ws, sign, s2, lam1, lo, hi, y_lo, y_hi, g_lo, g_hi, s1_start)


@_jit
def _fast_s2(ws, sign, s0, s1):
    # s_2 from the fastest mode's equation at fixed (s_0, s_1); clamped to [0, s_1]
    u1, u2 = _bounds(ws, sign)
    d = u2 - u1
    lam = ws[WS_LAM + 2]
    w0 = ws[WS_W0 + 2]
    k = u1 + lam * w0
    rest = k * _phi(lam, s0) + w0 - ws[WS_WF + 2] + d * _phi(lam, s1)
    p = rest / d  # (u3 - u2) phi(s2) = -d phi(s2) = -rest
    if p <= 0.0:
        return 0.0
    s2 = _phi_inv(lam, p)
    if not s2 < s1:
        return s1
    return s2


@_jit
def _residual(ws, sign, s0, s1, s2, jac):
    """F_j = w_j(T) - wf_j into ws[WS_SCR + j]; Jacobian dF_j/ds_k into ws[WS_SCR + 3 + 3j + k]."""
    n = int(ws[WS_N])
    u1, u2 = _bounds(ws, sign)
    d = u2 - u1
    for j in range(n):
        lam = ws[WS_LAM + j]
        w0 = ws[WS_W0 + j]
        k = u1 + lam * w0
        r = WS_SCR + 3 + 3 * j
        if lam == 0.0:
            f = k * s0 + w0 - ws[WS_WF + j] + d * s1
            if n == 3:
                f -= d * s2
            if jac:
                ws[r] = k
                ws[r + 1] = d
                ws[r + 2] = -d
        else:
            # one expm1 per time gives phi = em/lam and exp = 1 + em
            e0 = math.expm1(lam * s0)
            e1 = math.expm1(lam * s1)
            f = (k * e0 + d * e1) / lam + w0 - ws[WS_WF + j]
            e2 = 0.0
            if n == 3:
                e2 = math.expm1(lam * s2)
                f -= d * e2 / lam
            if jac:
                ws[r] = k * (1.0 + e0)
                ws[r + 1] = d * (1.0 + e1)
                ws[r + 2] = -d * (1.0 + e2)
        ws[WS_SCR + j] = f


@_jit
def _terminal_error(ws):
    # max |x(T) - target| = max |WINV F| from the last _residual call
    n = int(ws[WS_N])
    err = 0.0
    for i in range(n):
        v = 0.0
        for j in range(n):
            v += ws[WS_WINV + 3 * i + j] * ws[WS_SCR + j]
        err = max(err, abs(v))
    return err


@_jit
def _solve_linear(ws, n, jac):
    """Newton step J delta = -F by Gaussian elimination with partial pivoting (n <= 3).

    F at ws[WS_SCR:], J (row-major 3x3) at ws[jac:].  Returns (ok, d0, d1, d2).
    """
    m00 = ws[jac]
    m01 = ws[jac + 1]
    m02 = ws[jac + 2]
    m10 = ws[jac + 3]
    m11 = ws[jac + 4]
    m12 = ws[jac + 5]
    m20 = ws[jac + 6]
    m21 = ws[jac + 7]
    m22 = ws[jac + 8]
    r0 = -ws[WS_SCR]
    r1 = -ws[WS_SCR + 1]
    r2 = -ws[WS_SCR + 2]
    if n == 2:
        det = m00 * m11 - m01 * m10
        if det == 0.0 or not math.isfinite(det):
            return False, 0.0, 0.0, 0.0
        return True, (r0 * m11 - m01 * r1) / det, (m00 * r1 - m10 * r0) / det, 0.0
    # 3x3: column-pivoted elimination written out to stay allocation free
    # pivot for column 0
    if abs(m10) > abs(m00) and abs(m10) >= abs(m20):
        m00, m01, m02, r0, m10, m11, m12, r1 = m10, m11, m12, r1, m00, m01, m02, r0
    elif abs(m20) > abs(m00):
        m00, m01, m02, r0, m20, m21, m22, r2 = m20, m21, m22, r2, m00, m01, m02, r0
    if m00 == 0.0:
        return False, 0.0, 0.0, 0.0
    f1 = m10 / m00
    f2 = m20 / m00
    m11 -= f1 * m01
    m12 -= f1 * m02
    r1 -= f1 * r0
    m21 -= f2 * m01
    m22 -= f2 * m02
    r2 -= f2 * r0
    if abs(m21) > abs(m11):
        m11, m12, r1, m21, m22, r2 = m21, m22, r2, m11, m12, r1
    if m11 == 0.0:
        return False, 0.0, 0.0, 0.0
    f = m21 / m11
    m22 -= f * m12
    r2 -= f * r1
    if m22 == 0.0 or not math.isfinite(m22):
        return False, 0.0, 0.0, 0.0
    x2 = r2 / m22
    x1 = (r1 - m12 * x2) / m11
    x0 = (r0 - m01 * x1 - m02 * x2) / m00
    return True, x0, x1, x2


@_jit
def _newton(ws, sign, s0, s1, s2, max_iterations):
    """Damped Newton on all n equations from (s0, s1, s2).

    Damping by the natural monotonicity test (Deuflhard): a step is accepted when the simplified
    Newton correction at the trial point, J(current)^-1 F(trial), is shorter than the Newton step.
    The test is invariant to the scaling of the equations, which matters here: for short plans the
    two slow modes' equations are nearly parallel.  Backward times may go negative during the
    iteration (the caller judges the signs); steps are limited so exponentials stay finite.
    Returns (converged, s0, s1, s2, iterations); converged: the terminal error (x coordinates) is
    below 1e-3 of the tolerance, or the step is at rounding level.
    """
    n = int(ws[WS_N])
    lam_fast = abs(ws[WS_LAM + n - 1])
    stop = 1e-3 * ws[WS_TOL]
    jac = WS_SCR + 3
    if n == 2:
        s2 = 0.0
    _residual(ws, sign, s0, s1, s2, True)
    if _terminal_error(ws) <= stop:
        return True, s0, s1, s2, 0
    for it in range(max_iterations):
        ok, d0, d1, d2 = _solve_linear(ws, n, jac)
        if not ok:
            return False, s0, s1, s2, it
        big = max(abs(d0), abs(d1), abs(d2))
        if big <= 1e-13 * max(abs(s0), 1e-6):
            return True, s0 + d0, s1 + d1, s2 + d2, it + 1
        for k in range(9):
            ws[WS_JOLD + k] = ws[jac + k]
        # keep every exp(lam s) far from overflow and the step within the problem's time scale
        limit = max(abs(s0), 1e-3) + 2.0 / lam_fast
        alpha = 1.0
        if big > limit:
            alpha = limit / big
        accepted = False
        t0 = s0
        t1 = s1
        t2 = s2
        for _ in range(30):
            t0 = s0 + alpha * d0
            t1 = s1 + alpha * d1
            t2 = s2 + alpha * d2
            if lam_fast * min(t0, t1, t2) > -600.0:
                _residual(ws, sign, t0, t1, t2, True)
                if _terminal_error(ws) <= stop:
                    return True, t0, t1, t2, it + 1
                ok, e0, e1, e2 = _solve_linear(ws, n, WS_JOLD)
                if ok and max(abs(e0), abs(e1), abs(e2)) < (1.0 - 0.25 * alpha) * big:
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            # no progress: at the rounding floor (then the error check decides) or stuck
            _residual(ws, sign, s0, s1, s2, True)
            return _terminal_error(ws) <= ws[WS_TOL], s0, s1, s2, it + 1
        s0, s1, s2 = t0, t1, t2
    return False, s0, s1, s2, max_iterations


@_jit
def _cold_guess(ws, sign, sweeps, s1_seed):
    """Block solve: exact slow pair at fixed s_2, fast s_2 at fixed (s_0, s_1); ``sweeps`` times.

    Returns (ok, s0, s1, s2).  ok False: the slow pair has no root with non-negative intervals
    for this sign (usually: the other sign is the right one).
    """
    n = int(ws[WS_N])
    if n == 2:
        ok, s0, s1 = _pair_solve(ws, sign, 0.0, s1_seed)
        return ok, s0, s1, 0.0
    u1, u2 = _bounds(ws, sign)
    lam = ws[WS_LAM + 2]
    # fast mode alone, assuming the earlier intervals are long against 1/|lam|:
    # exp(lam s2) = (u3 - u_f) / (u3 - u2), u_f the voltage that holds the fast mode's target
    uf = -lam * ws[WS_WF + 2]
    ratio = (u1 - u2) / (u1 - uf) if u1 != uf else 0.0
    s2 = math.log(ratio) / (-lam) if ratio > 1.0 else 0.5 / (-lam)
    s0 = 0.0
    s1 = s1_seed
    ok = False
    for _ in range(sweeps):
        ok, s0, s1 = _pair_solve(ws, sign, s2, s1)
        if not ok:
            # the fast interval guessed too long (short plans): retry with none
            if s2 > 0.0:
                s2 = 0.0
                ok, s0, s1 = _pair_solve(ws, sign, s2, -1.0)
            if not ok:
                return False, 0.0, 0.0, 0.0
        s2 = _fast_s2(ws, sign, s0, s1)
    return ok, s0, s1, s2


@_jit
def _one_interval(ws, sign):
    # (ok, length, error) of one interval at the bound of ``sign`` to the target
    u1, _ = _bounds(ws, sign)
    lam0 = ws[WS_LAM]
    k0 = u1 + lam0 * ws[WS_W0]
    if k0 == 0.0:
        return False, 0.0, math.inf
    s0 = _phi_inv(lam0, (ws[WS_WF] - ws[WS_W0]) / k0)
    if not (s0 > 0.0 and math.isfinite(s0)):
        return False, 0.0, math.inf
    _residual(ws, sign, s0, 0.0, 0.0, False)
    return True, s0, _terminal_error(ws)


@_jit
def _prune(ws, sign, d1, d2, d3, err):
    """Re-solve without a tie-short interval; keep the shorter plan if it meets the tolerance."""
    n = int(ws[WS_N])
    tie = ws[WS_TIE]
    tol = ws[WS_TOL]
    if n == 3 and (d1 < tie or d3 < tie) and d2 >= tie:
        # two intervals: the slow pair solved exactly with s_2 = 0, the fast mode checked
        sg = sign if d3 < tie else -sign
        ok, s0, s1 = _pair_solve(ws, sg, 0.0, -1.0)
        if ok:
            _residual(ws, sg, s0, s1, 0.0, False)
            e = _terminal_error(ws)
            if e <= tol:
                return sg, s0 - s1, s1, 0.0, e
    one_sign = 0
    if n == 3 and d2 < tie:
        one_sign = sign
    elif n == 2 and (d1 < tie) != (d2 < tie):
        one_sign = sign if d2 < tie else -sign
    if one_sign != 0:
        ok, length, e = _one_interval(ws, one_sign)
        if ok and e <= tol:
            return one_sign, length, 0.0, 0.0, e
    return sign, d1, d2, d3, err


@_jit
def _accept(ws, sign, s0, s1, s2):
    """Check a converged (s0, s1, s2) for sign: non-negative intervals, error within tolerance.

    Lengths within (-tie, tie) are rounding noise: negative ones are set to 0, and the plan without
    such an interval is re-solved and kept if it meets the tolerance (see :func:`_prune`).
    Writes the result on success.  Returns True on success.
    """
    n = int(ws[WS_N])
    tie = ws[WS_TIE]
    if n == 2:
        s2 = 0.0
    d1 = s0 - s1
    d2 = s1 - s2
    d3 = s2 if n == 3 else 0.0
    if min(d1, d2, d3) < -tie:
        return False
    if d1 < 0.0 or d2 < 0.0 or d3 < 0.0:
        d1 = max(d1, 0.0)
        d2 = max(d2, 0.0)
        d3 = max(d3, 0.0)
    _residual(ws, sign, d1 + d2 + d3, d2 + d3, d3, False)
    err = _terminal_error(ws)
    # an interval shorter than the tie is rounding noise if the plan without it (re-solved) is
    # as good: the state lies on a switching curve or surface
    if d1 < tie or d2 < tie or (n == 3 and d3 < tie):
        sign, d1, d2, d3, err = _prune(ws, sign, d1, d2, d3, err)
    if not err <= ws[WS_TOL]:
        return False
    ws[WS_OUT_SIGN] = sign
    ws[WS_OUT_D] = d1
    ws[WS_OUT_D + 1] = d2
    ws[WS_OUT_D + 2] = d3
    ws[WS_OUT_T] = d1 + d2 + d3
    ws[WS_OUT_ERR] = err
    ws[WS_OUT_NINT] = n
    ws[WS_OUT_STATUS] = STATUS_OK
    return True


@_jit
def _remember(ws, slot, s0, s1, s2, g0, g1, g2):
    ws[WS_CORR + 3 * slot] = s0 - g0
    ws[WS_CORR + 3 * slot + 1] = s1 - g1
    ws[WS_CORR + 3 * slot + 2] = s2 - g2
    ws[WS_CORR_OK + slot] = 1.0
    ws[WS_PREV + 3 * slot] = s0
    ws[WS_PREV + 3 * slot + 1] = s1
    ws[WS_PREV + 3 * slot + 2] = s2
    ws[WS_PREV_OK + slot] = 1.0


@_jit
def _run(ws, sign, s0, s1, s2, budget, g0, g1, g2):
    """Newton from (s0, s1, s2) for ``sign``; (g0, g1, g2) is the cold guess it came from.

    Returns 0: plan found (result written, warm data kept); 1: converged to a root with a negative
    interval (kept in WS_ROOT for the flip guesses); 2: no convergence.
    """
    slot = 0 if sign > 0 else 1
    conv, s0, s1, s2, it = _newton(ws, sign, s0, s1, s2, budget)
    ws[WS_OUT_ITER] += it
    if not conv:
        return 2
    if _accept(ws, sign, s0, s1, s2):
        _remember(ws, slot, s0, s1, s2, g0, g1, g2)
        return 0
    _residual(ws, sign, s0, s1, s2, False)
    if _terminal_error(ws) <= ws[WS_TOL]:
        ws[WS_ROOT + 3 * slot] = s0
        ws[WS_ROOT + 3 * slot + 1] = s1
        ws[WS_ROOT + 3 * slot + 2] = s2
        ws[WS_ROOT_OK + slot] = 1.0
        return 1
    return 2


@_jit
def _try_sign(ws, sign, warm, budget):
    """Find the plan starting with ``sign`` (status as :func:`_run`; 2 also for no cold guess)."""
    slot = 0 if sign > 0 else 1
    status = 2
    if warm >= WARM_PREVIOUS and ws[WS_PREV_OK + slot] > 0.0:
        s0 = ws[WS_PREV + 3 * slot]
        s1 = ws[WS_PREV + 3 * slot + 1]
        s2 = ws[WS_PREV + 3 * slot + 2]
        if warm >= WARM_SHIFTED:
            s0 = max(s0 - ws[WS_SHIFT], s1)
        cap = min(HYBRID_ITERATIONS, budget) if warm == WARM_HYBRID else budget
        status = _run(ws, sign, s0, s1, s2, cap, s0, s1, s2)
        if status == 0:
            return 0
    corrected = warm == WARM_CORRECTED or warm == WARM_HYBRID
    if corrected and ws[WS_CORR_OK + slot] > 0.0:
        # one sweep, seeded with the last solution's s_1, then the last correction of this sign
        ok, g0, g1, g2 = _cold_guess(ws, sign, 1, ws[WS_PREV + 3 * slot + 1])
        if ok:
            status = _run(
                ws,
                sign,
                g0 + ws[WS_CORR + 3 * slot],
                g1 + ws[WS_CORR + 3 * slot + 1],
                g2 + ws[WS_CORR + 3 * slot + 2],
                budget,
                g0,
                g1,
                g2,
            )
            if status == 0:
                return 0
        elif warm == WARM_CORRECTED:
            return 2  # no slow-pair root for this sign: the other sign is the one
    ok, g0, g1, g2 = _cold_guess(ws, sign, 2, -1.0)
    if not ok:
        return status
    if corrected:
        # the correction belongs to the one-sweep guess that the warm path uses
        ok1, c0, c1, c2 = _cold_guess(ws, sign, 1, g1)
        if not ok1:
            c0, c1, c2 = g0, g1, g2
    else:
        c0, c1, c2 = g0, g1, g2
    new = _run(ws, sign, g0, g1, g2, budget, c0, c1, c2)
    return min(status, new) if new != 0 else 0


@_jit
def _flip_guess(ws, sign):
    """A start for ``-sign`` from the root of ``sign`` that has a negative interval.

    A root with a small negative interval means the state lies just across a switching surface
    from where that plan would be valid; the valid plan (of the other first sign) then has a short
    interval at the other end.  Returns (ok, s0, s1, s2) for -sign.
    """
    n = int(ws[WS_N])
    slot = 0 if sign > 0 else 1
    if ws[WS_ROOT_OK + slot] <= 0.0:
        return False, 0.0, 0.0, 0.0
    r0 = ws[WS_ROOT + 3 * slot]
    r1 = ws[WS_ROOT + 3 * slot + 1]
    r2 = ws[WS_ROOT + 3 * slot + 2] if n == 3 else 0.0
    d1 = r0 - r1
    d2 = r1 - r2
    d3 = r2
    if n == 2:
        if d2 < 0.0:  # (sign d1, -sign d2<0): -sign briefly, then sign
            return True, d1 + abs(d2), d1, 0.0
        # d1 < 0: (-sign d2, sign briefly)
        return True, abs(d1) + max(d2 + d1, abs(d1)), abs(d1), 0.0
    if d3 < 0.0 and d1 >= 0.0 and d2 >= 0.0:
        t2 = max(d2 + d3, abs(d3))
        t1 = t2 + d1
        return True, t1 + abs(d3), t1, t2
    if d1 < 0.0 and d2 >= 0.0 and d3 >= 0.0:
        t2 = abs(d1)
        t1 = t2 + d3
        return True, t1 + max(d2 + d1, abs(d1)), t1, t2
    # middle (or several) negative: about one interval of ``sign``, bracketed by short ones
    total = abs(d1 + d2 + d3)
    eps = max(0.5 * abs(d2), 1e-9)
    return True, total + 2.0 * eps, total + eps, eps


@_jit
def _multistart(ws, sign, budget):
    """Last resort for short plans near the target: starts on the fast mode's time scale."""
    n = int(ws[WS_N])
    tau = 1.0 / abs(ws[WS_LAM + n - 1])
    for a in (0.01, 0.3, 3.0):
        for b in (0.3, 1.0, 3.0):
            for c in (0.3, 1.0):
                s2 = c * tau if n == 3 else 0.0
                s1 = s2 + b * tau
                s0 = s1 + a * tau
                if _run(ws, sign, s0, s1, s2, budget, s0, s1, s2) == 0:
                    return True
    return False


@_jit
def _try_one_interval(ws, sign):
    # x0 on the last switching curve: one interval at the bound of ``sign`` reaches the target
    ok, length, err = _one_interval(ws, sign)
    if not (ok and err <= ws[WS_TOL]):
        return False
    ws[WS_OUT_SIGN] = sign
    ws[WS_OUT_D] = length
    ws[WS_OUT_D + 1] = 0.0
    ws[WS_OUT_D + 2] = 0.0
    ws[WS_OUT_T] = length
    ws[WS_OUT_ERR] = err
    ws[WS_OUT_NINT] = 1
    ws[WS_OUT_STATUS] = STATUS_OK
    return True


@_jit
def solve_kernel(ws, x0, x1, x2, f0, f1, f2, first_try):
    """Time-optimal plan from x = (x0, x1, x2) to target (f0, f1, f2) (x2, f2 ignored for n = 2).

    first_try: the sign tried first (+1/-1; 0 = the last sign found in a warm mode, else +1).
    ws[WS_WARM] selects the warm start (WARM_*).
    Result in ws[WS_OUT_*]; returns (first_sign, first_interval_s, total_time_s, ok).
    """
    n = int(ws[WS_N])
    ws[WS_OUT_STATUS] = STATUS_NO_SOLUTION
    ws[WS_OUT_ITER] = 0
    e = max(abs(x0 - f0), abs(x1 - f1))
    if n == 3:
        e = max(e, abs(x2 - f2))
    if e <= ws[WS_TOL]:
        ws[WS_OUT_SIGN] = 0.0
        ws[WS_OUT_D] = 0.0
        ws[WS_OUT_D + 1] = 0.0
        ws[WS_OUT_D + 2] = 0.0
        ws[WS_OUT_T] = 0.0
        ws[WS_OUT_ERR] = e
        ws[WS_OUT_NINT] = 0
        ws[WS_OUT_STATUS] = STATUS_OK
        return 0, 0.0, 0.0, True
    _to_modal(ws, x0, x1, x2, WS_W0)
    _to_modal(ws, f0, f1, f2, WS_WF)
    warm = int(ws[WS_WARM])
    if first_try != 0:
        sign = 1 if first_try > 0 else -1
    elif warm != WARM_OFF and ws[WS_LAST_SIGN] != 0.0:
        sign = int(ws[WS_LAST_SIGN])
    else:
        sign = 1
    ws[WS_ROOT_OK] = 0.0
    ws[WS_ROOT_OK + 1] = 0.0
    found = False
    # first pass: small Newton budgets, so that a wrong first sign costs little
    a = _try_sign(ws, sign, warm, FIRST_PASS_NEWTON)
    if a == 0:
        found = True
    else:
        b = _try_sign(ws, -sign, warm, FIRST_PASS_NEWTON)
        found = b == 0
        if not found and a == 1:
            ok, g0, g1, g2 = _flip_guess(ws, sign)
            found = ok and _run(ws, -sign, g0, g1, g2, MAX_NEWTON, g0, g1, g2) == 0
        if not found and b == 1:
            ok, g0, g1, g2 = _flip_guess(ws, -sign)
            found = ok and _run(ws, sign, g0, g1, g2, MAX_NEWTON, g0, g1, g2) == 0
    if not found:
        # degenerate starts: on the last switching curve the n-interval Jacobian is singular
        found = _try_one_interval(ws, 1) or _try_one_interval(ws, -1)
    if not found:
        # second pass: cold guesses with the full budget, then flips, then starts on the fast scale
        for sg in (sign, -sign):
            if _try_sign(ws, sg, WARM_OFF, MAX_NEWTON) == 0:
                found = True
                break
        for sg in (sign, -sign):
            if found:
                break
            ok, g0, g1, g2 = _flip_guess(ws, sg)
            found = ok and _run(ws, -sg, g0, g1, g2, MAX_NEWTON, g0, g1, g2) == 0
        for sg in (sign, -sign):
            if found:
                break
            found = _multistart(ws, sg, MAX_NEWTON)
    if found:
        ws[WS_LAST_SIGN] = ws[WS_OUT_SIGN]
        return int(ws[WS_OUT_SIGN]), ws[WS_OUT_D], ws[WS_OUT_T], True
    return 0, 0.0, 0.0, False


@_jit
def solve_batch(ws, states, targets, out):
    """Solve many problems in one call (tests, benchmarks): out[k] = (sign, d1, d2, d3, T, err, ok)."""
    for k in range(states.shape[0]):
        x2 = states[k, 2] if states.shape[1] > 2 else 0.0
        f2 = targets[k, 2] if targets.shape[1] > 2 else 0.0
        sign, t1, total, ok = solve_kernel(ws, states[k, 0], states[k, 1], x2, targets[k, 0], targets[k, 1], f2, 1)
        out[k, 0] = sign
        out[k, 1] = ws[WS_OUT_D]
        out[k, 2] = ws[WS_OUT_D + 1]
        out[k, 3] = ws[WS_OUT_D + 2]
        out[k, 4] = total
        out[k, 5] = ws[WS_OUT_ERR]
        out[k, 6] = 1.0 if ok else 0.0


def new_workspace() -> np.ndarray:
    """A zeroed workspace array."""
    return np.zeros(WS_SIZE)

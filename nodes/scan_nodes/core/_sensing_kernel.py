"""Numba kernels of the sensor and the estimator (private; the APIs are :mod:`scan_nodes.core.sensor`
and :mod:`scan_nodes.core.estimator`).

Written once for every caller: the sensor and estimator nodes call them from Python through
their core classes, the closed loop's kernel (:mod:`scan_nodes.core._closedloop_kernel`) from
compiled code, so the graph and the core loop compute the same values operation for operation.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit as _jit

# ---- estimator workspace layout (float64) -----------------------------------------------------
E_N = 0  # estimator state size: model order (2 or 3) plus 1 with the torque state
E_CURRENT_ROW = 1  # index of the current in the state (-1 for an order-2 model: not measured)
E_PHI = 2  # 16: Phi, n x n row-major (stride 4)
E_GAMMA = 18  # 4: Gamma (voltage)
E_GAIN_BOTH = 22  # 8: K for [angle, current], row-major n x 2 (stride 2)
E_GAIN_ANGLE = 30  # 4: K for the angle alone
E_X = 34  # 4: the estimate
E_STARTED = 38  # 1.0 once the first instant is behind
EWS_SIZE = 39


def new_estimator_workspace() -> np.ndarray:
    return np.zeros(EWS_SIZE)


@_jit
def channel(x, sigma, noise, lsb, full_scale):
    """``(value, valid)`` of one sensor channel: ``x + sigma noise``, saturated at ``+/- full_scale``
    (then not valid), rounded to the nearest multiple of ``lsb`` (``lsb = 0``: not quantized)."""
    y = x + sigma * noise
    valid = True
    if y > full_scale:
        y = full_scale
        valid = False
    elif y < -full_scale:
        y = -full_scale
        valid = False
    if lsb > 0.0:
        y = math.floor(y / lsb + 0.5) * lsb
    return y, valid


@_jit
def estimator_step(ews, voltage, angle, current, angle_valid, current_valid):
    """One estimator instant: predict over the last period with ``voltage`` (the command held over
    it; not at the first instant), then correct with the measurement's valid entries.

    Returns True when the measurement was used (an invalid angle: prediction only).
    """
    n = int(ews[E_N])
    if ews[E_STARTED] != 0.0:
        x0 = ews[E_X]
        x1 = ews[E_X + 1]
        x2 = ews[E_X + 2]
        x3 = ews[E_X + 3]
        for r in range(n):
            base = E_PHI + 4 * r
            acc = ews[base] * x0 + ews[base + 1] * x1
            if n > 2:
                acc += ews[base + 2] * x2
            if n > 3:
                acc += ews[base + 3] * x3
            ews[E_X + r] = acc + ews[E_GAMMA + r] * voltage
    ews[E_STARTED] = 1.0
    if not angle_valid:
        return False
    ci = int(ews[E_CURRENT_ROW])
    r0 = angle - ews[E_X]
    if ci >= 0 and current_valid:
        r1 = current - ews[E_X + ci]
        for r in range(n):
            ews[E_X + r] += ews[E_GAIN_BOTH + 2 * r] * r0 + ews[E_GAIN_BOTH + 2 * r + 1] * r1
    else:
        for r in range(n):
            ews[E_X + r] += ews[E_GAIN_ANGLE + r] * r0
    return True

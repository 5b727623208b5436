"""The matrix exponential of a small real matrix, in numpy: scaling and squaring with Pade approximants.

Why it exists: the plant discretises its augmented model (``expm`` of a matrix of at most 5 x 5)
when it starts, the controller and the estimator their model's zero-order hold; with
``scipy.linalg.expm`` each of those processes imported ``scipy.linalg``, about 0.2 s of CPU per
process (it drags in ``scipy._lib.array_api_compat``, ``numpy.f2py``, ``numpy.ma``,
``numpy.testing`` and scipy's docstring parser: ``python -X importtime``), paid again by every
node, command, study process and worker that starts. This module costs numpy only.

The algorithm is Al-Mohy and Higham's (2009, "A new scaling and squaring algorithm for the matrix
exponential", SIAM J. Matrix Anal. Appl. 31(3), Algorithm 5.1; the Pade approximants of Higham
2005), which is also what scipy implements: the lowest degree ``m`` in 3, 5, 7, 9, 13 whose
backward error bound ``theta_m`` covers ``||A^k||^(1/k)`` (exact 1-norms: the matrices are small),
with the correction ``ell`` that keeps the bound from over-scaling a non-normal matrix; degree 13
scales ``A`` by ``2^-s`` and squares ``s`` times. A diagonal matrix gets ``exp`` of its diagonal;
a triangular one, while squaring, gets its diagonal and first off-diagonal recomputed exactly
(Code Fragment 2.1 of the paper). ``theta_13 = 4.25`` as in scipy (the paper's is 5.37), so both
pick the same degree and scaling. Agreement with scipy on the project's models is a test
(``tests/test_matrixexp.py``: relative 1e-13).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["expm"]

_U = 2.0**-53  # unit roundoff of float64

# Backward error bounds theta_m of the degree-m approximants (Al-Mohy & Higham 2009, Table 3.1).
_THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1, 9: 2.097847961257068e0, 13: 4.25}

# Numerator coefficients b_0 .. b_m of the degree-m diagonal Pade approximant of exp (Higham 2005).
_PADE: dict[int, tuple[float, ...]] = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
         10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0),
}


def _norm1(a: np.ndarray) -> float:
    return float(np.abs(a).sum(axis=0).max())


def _ell(abs_a: np.ndarray, norm_a: float, m: int) -> int:
    """The extra scaling that the degree-``m`` approximant needs for ``A`` (``abs_a = |A|``)."""
    if norm_a == 0.0:
        return 0
    # |c_{2m+1}|, the leading coefficient of the approximant's backward error series.
    c = math.factorial(m) ** 2 / (math.factorial(2 * m) * math.factorial(2 * m + 1))
    alpha = c * _norm1(np.linalg.matrix_power(abs_a, 2 * m + 1)) / norm_a
    if alpha == 0.0:
        return 0
    return max(math.ceil(math.log2(alpha / _U) / (2 * m)), 0)


def _pade(a: np.ndarray, powers: dict[int, np.ndarray], m: int) -> np.ndarray:
    """``r_m(A) = (V - U)^-1 (V + U)``, ``powers`` holding ``A^2, A^4, ...`` as far as ``m`` needs."""
    b = _PADE[m]
    eye = np.eye(a.shape[0])
    if m == 13:
        a2, a4, a6 = powers[2], powers[4], powers[6]
        u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * eye)
        v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * eye
    else:
        odd = b[1] * eye
        even = b[0] * eye
        for k in range(2, m + 1, 2):
            odd = odd + b[k + 1] * powers[k]
            even = even + b[k] * powers[k]
        u = a @ odd
        v = even
    result: np.ndarray = np.linalg.solve(v - u, v + u)
    return result


def _degree_and_scaling(a: np.ndarray, powers: dict[int, np.ndarray]) -> tuple[int, int]:
    """Algorithm 5.1's choice of degree ``m`` and scaling ``s`` (fills ``powers`` with what it computed)."""
    abs_a = np.abs(a)
    norm_a = _norm1(a)
    powers[2] = a @ a
    powers[4] = powers[2] @ powers[2]
    powers[6] = powers[4] @ powers[2]
    d4 = _norm1(powers[4]) ** 0.25
    d6 = _norm1(powers[6]) ** (1.0 / 6.0)
    eta1 = max(d4, d6)
    for m in (3, 5):
        if eta1 < _THETA[m] and _ell(abs_a, norm_a, m) == 0:
            return m, 0
    powers[8] = powers[4] @ powers[4]
    d8 = _norm1(powers[8]) ** 0.125
    eta3 = max(d6, d8)
    for m in (7, 9):
        if eta3 < _THETA[m] and _ell(abs_a, norm_a, m) == 0:
            return m, 0
    d10 = _norm1(powers[6] @ powers[4]) ** 0.1
    eta5 = min(eta3, max(d8, d10))
    s = max(math.ceil(math.log2(eta5 / _THETA[13])), 0) if eta5 > 0.0 else 0
    s += _ell(abs_a * 2.0**-s, norm_a * 2.0**-s, 13)
    return 13, s


def _exp_divided_difference(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(e^y - e^x) / (y - x)`` elementwise, accurate when ``x`` and ``y`` are close (``e^x`` when equal)."""
    half = 0.5 * (y - x)
    sinch = np.ones_like(half)
    nonzero = half != 0.0
    sinch[nonzero] = np.sinh(half[nonzero]) / half[nonzero]
    result: np.ndarray = np.exp(0.5 * (x + y)) * sinch
    return result


def expm(matrix: npt.ArrayLike) -> np.ndarray:
    """``e^A`` of a real square matrix ``A`` (a new float64 array)."""
    a = np.array(matrix, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ValueError(f"matrix must be a non-empty square matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("matrix must be finite")
    n = a.shape[0]
    upper = not np.any(np.tril(a, -1))
    lower = not np.any(np.triu(a, 1))
    if upper and lower:  # diagonal
        return np.diag(np.exp(np.diag(a)))
    powers: dict[int, np.ndarray] = {}
    m, s = _degree_and_scaling(a, powers)
    if s:
        a = a * 2.0**-s
        for k in powers:
            powers[k] = powers[k] * 2.0 ** (-s * k)
    e = _pade(a, powers, m)
    if not (upper or lower):
        for _ in range(s):
            e = e @ e
        return e
    if s:
        # Triangular: each squaring's diagonal and first off-diagonal recomputed in closed form.
        diag = np.diag(a) * 2.0**s  # the unscaled diagonal
        off = np.diag(a, 1 if upper else -1) * 2.0**s
        rows, cols = (np.arange(n - 1), np.arange(1, n)) if upper else (np.arange(1, n), np.arange(n - 1))
        for i in range(s - 1, -1, -1):
            e = e @ e
            scale = 2.0**-i
            e[np.arange(n), np.arange(n)] = np.exp(diag * scale)
            e[rows, cols] = off * scale * _exp_divided_difference(diag[:-1] * scale, diag[1:] * scale)
    return np.triu(e) if upper else np.tril(e)

"""The numpy matrix exponential (:mod:`scan_nodes.core.matrixexp`): closed forms, then scipy on the models.

Closed forms are held to 1e-14 relative to the result's norm (a few roundoffs of float64 over the
approximant's handful of products and one solve). Against ``scipy.linalg.expm`` (the same
algorithm, other roundings: BLAS products, LAPACK's solve) on the project's actual matrices (every
mirror, design and order, the plant's augmented ``[A, B, F]`` and the zero-order hold's ``[A, B]``,
over the step lengths the graph uses, 10 us to 10 ms): 2e-15 relative to the norm, a few
roundoffs (measured: at most 6.7e-16). At 0.1 s (``||A dt||`` up to ~170: 6 squarings, each
doubling the roundoff of the last; scipy's own result then has 7e-15 where the exact one has 0):
1e-12 (measured: 1.1e-13).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm as scipy_expm

from scan_nodes.core.actuator import DESIGNS, MIRRORS, ORDERS, linear_model
from scan_nodes.core.matrixexp import expm

CLOSED_FORM_RTOL = 1e-14
SCIPY_RTOL = 2e-15  # steps of the graph (<= 10 ms)
SCIPY_RTOL_SCALED = 1e-12  # 0.1 s: scaled and squared 6 times


def _relative(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


@pytest.mark.parametrize("diagonal", [[0.0, 0.0], [-3.0, 2.5, 0.0], [-1667.0, -0.1, 1e-9, 40.0]])
def test_diagonal_is_exp_of_the_diagonal(diagonal: list[float]) -> None:
    assert _relative(expm(np.diag(diagonal)), np.diag(np.exp(diagonal))) <= CLOSED_FORM_RTOL


@pytest.mark.parametrize("t", [1e-6, 0.3, 7.0, 250.0])
def test_nilpotent_is_its_finite_series(t: float) -> None:
    # N^3 = 0: e^{tN} = I + tN + t^2 N^2 / 2 exactly.
    n = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 3.0], [0.0, 0.0, 0.0]])
    want = np.eye(3) + t * n + t**2 * (n @ n) / 2.0
    assert _relative(expm(t * n), want) <= CLOSED_FORM_RTOL


@pytest.mark.parametrize("theta", [1e-8, 0.5, math.pi, 20.0, 300.0])
def test_rotation_generator_gives_the_rotation(theta: float) -> None:
    got = expm(np.array([[0.0, -theta], [theta, 0.0]]))
    want = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    # the angle's own rounding (theta ulp) bounds what any method can reach for large theta
    assert _relative(got, want) <= CLOSED_FORM_RTOL * max(1.0, theta)


@pytest.mark.parametrize("t", [1e-4, 0.1, 1.0, 10.0])
def test_two_by_two_with_distinct_real_eigenvalues(t: float) -> None:
    # A = V diag(-1, -3) V^-1 with V = [[1, 1], [1, -1]]: e^{tA} = V diag(e^-t, e^-3t) V^-1.
    a = np.array([[-2.0, 1.0], [1.0, -2.0]])
    e1, e3 = math.exp(-t), math.exp(-3.0 * t)
    want = 0.5 * np.array([[e1 + e3, e1 - e3], [e1 - e3, e1 + e3]])
    assert _relative(expm(t * a), want) <= CLOSED_FORM_RTOL


@pytest.mark.parametrize("t", [1e-3, 1.0, 40.0])
def test_upper_triangular_jordan_block(t: float) -> None:
    # [[l, 1], [0, l]]: e^{tA} = e^{lt} [[1, t], [0, 1]] (the triangular branch, with squarings for large t).
    lam = -0.7
    got = expm(t * np.array([[lam, 1.0], [0.0, lam]]))
    want = math.exp(lam * t) * np.array([[1.0, t], [0.0, 1.0]])
    assert _relative(got, want) <= CLOSED_FORM_RTOL
    assert got[1, 0] == 0.0


def _model_matrices() -> list[tuple[str, np.ndarray, float]]:
    cases = []
    for mirror in MIRRORS:
        for design in DESIGNS:
            for order in ORDERS:
                model = linear_model(mirror, design, order)
                n = order
                augmented = np.zeros((n + 2, n + 2))  # the plant's [A, B, F] (stickslip)
                augmented[:n, :n] = model.A
                augmented[:n, n] = model.B
                augmented[1, n + 1] = -1.0 / model.params.J
                for dt in (1e-5, 1e-4, 1e-3, 4e-3, 1e-2, 0.1):
                    rtol = SCIPY_RTOL if dt <= 1e-2 else SCIPY_RTOL_SCALED
                    cases.append((f"{mirror}-{design}-o{order}-plant-{dt:g}", augmented * dt, rtol))
                    cases.append((f"{mirror}-{design}-o{order}-zoh-{dt:g}", augmented[: n + 1, : n + 1] * dt, rtol))
    return cases


@pytest.mark.parametrize("name, matrix, rtol", _model_matrices(), ids=[case[0] for case in _model_matrices()])
def test_equals_scipy_on_the_project_models(name: str, matrix: np.ndarray, rtol: float) -> None:
    assert _relative(expm(matrix), scipy_expm(matrix)) <= rtol, name


@pytest.mark.parametrize("bad, why", [(np.zeros((2, 3)), "square"), (np.zeros(3), "square"),
                                      (np.array([[0.0, math.nan], [0.0, 0.0]]), "finite")])
def test_refuses_what_is_not_a_finite_square_matrix(bad: np.ndarray, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        expm(bad)

"""Actuator model figures against the report (sections 3.1-3.4, 4.1, 4.2.1, 5.1).

Tolerance convention: a printed number is matched to half a unit of its last printed digit
(``half_unit``), i.e. exactly the rounding the report applied; a test therefore fails as soon
as our value would print differently.
"""

from __future__ import annotations

import math
from decimal import Decimal

import numpy as np
import pytest

from scan_nodes.core.actuator import (
    frequency_response,
    linear_model,
    second_order_figures,
    steady_amplitude,
    transfer_function,
)


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of ``printed`` (e.g. '0.0205' -> 5e-5)."""
    exponent = Decimal(printed).as_tuple().exponent
    return 0.5 * 10.0 ** exponent


def assert_printed(value: float, printed: str) -> None:
    """``value`` rounds to the report's ``printed`` figure (half a unit of its last digit)."""
    tol = half_unit(printed)
    # 1e-12 relative slack: the representation error of the decimal literal itself.
    assert abs(value - float(printed)) <= tol * (1 + 1e-9) + 1e-12 * abs(float(printed)), (
        f"{value!r} does not round to {printed}"
    )


# --- eigenvalues, as printed ---------------------------------------------------------------

EIGENVALUES = [
    # (mirror, design, order, printed real parts, printed |imag| parts) -- report section
    ("large", "nominal", 3, ["-3.1345", "-3.1345", "-1664.5"], ["17.46", "17.46", "0"]),  # 3.4.4
    ("large", "nominal", 2, ["-3.1305", "-3.1305"], ["17.45", "17.45"]),  # 3.4.4, 4
    ("small", "nominal", 3, ["-29.282", "-29.282", "-1651"], ["129.93", "129.93", "0"]),  # 3.3.2
    ("small", "nominal", 2, ["-29.056", "-29.056"], ["129.33", "129.33"]),  # 3.3.2
    ("large", "damped", 3, ["-9.3329", "-33.72", "-1664.4"], ["0", "0", "0"]),  # 4.1.1
    ("large", "damped", 2, ["-9.3376", "-33.658"], ["0", "0"]),  # 4.1
    ("large", "c0", 3, ["0", "-6.2692", "-1664.5"], ["0", "0", "0"]),  # 4.2.1
    ("small", "c0", 3, ["0", "-58.669", "-1650.9"], ["0", "0", "0"]),  # 5.1
]


@pytest.mark.parametrize(("mirror", "design", "order", "re", "im"), EIGENVALUES)
def test_eigenvalues_as_printed(mirror, design, order, re, im):
    ev = linear_model(mirror, design, order).eigenvalues()
    assert len(ev) == len(re)
    for value, printed_re, printed_im in zip(ev, re, im, strict=True):
        assert_printed(value.real, printed_re)
        if printed_im == "0":
            assert value.imag == 0.0
        else:
            assert_printed(abs(value.imag), printed_im)


# --- state matrices, as printed -------------------------------------------------------------

A_ENTRIES = [
    # (mirror, design, order, {(row, col): printed}, {row: printed B}) -- report section
    ("small", "nominal", 3, {(1, 0): "-17571", (1, 1): "-42.857", (1, 2): "404.29", (2, 1): "-62.889",
                             (2, 2): "-1666.7"}, {2: "222.22"}),  # 3.3
    ("small", "nominal", 2, {(1, 0): "-17571", (1, 1): "-58.11"}, {1: "53.90"}),  # 3.3.1
    ("large", "nominal", 3, {(1, 0): "-314.29", (1, 1): "-4.0816", (1, 2): "57.755", (2, 1): "-62.889",
                             (2, 2): "-1666.7"}, {2: "222.22"}),  # 3.4.1
    ("large", "nominal", 2, {(1, 0): "-314.29", (1, 1): "-6.261"}, {1: "7.7"}),  # 3.4.3
    ("large", "damped", 2, {(1, 0): "-314.29", (1, 1): "-42.996"}, {}),  # 4.1
    ("large", "damped", 3, {(1, 0): "-314.29", (1, 1): "-40.816", (1, 2): "57.755"}, {}),  # 4.1.1
    ("large", "c0", 3, {(1, 0): "0", (1, 1): "-4.0816", (1, 2): "57.755", (2, 1): "-62.889",
                        (2, 2): "-1666.7"}, {}),  # 4.2.1
    ("small", "c0", 3, {(1, 0): "0", (1, 1): "-42.857", (1, 2): "404.29", (2, 1): "-62.889",
                        (2, 2): "-1666.7"}, {}),  # 5.1
]


@pytest.mark.parametrize(("mirror", "design", "order", "a_entries", "b_entries"), A_ENTRIES)
def test_state_matrices_as_printed(mirror, design, order, a_entries, b_entries):
    model = linear_model(mirror, design, order)
    assert model.A[0].tolist() == [0.0, 1.0] + [0.0] * (order - 2)
    for (row, col), printed in a_entries.items():
        assert_printed(model.A[row, col], printed)
    for row, printed in b_entries.items():
        assert_printed(model.B[row], printed)


# --- transfer-function coefficients, as printed -----------------------------------------------

TRANSFER_FUNCTIONS = [
    # (mirror, design, order, printed K, printed denominator a0..an) -- report section
    ("small", "nominal", 3, "0.0030678", ["3.4146e-8", "5.8374e-5", "0.0039072", "1"]),  # 3.3
    ("small", "nominal", 2, "0.0030678", ["5.6911e-5", "0.0033072", "1"]),  # 3.3.1
    ("large", "nominal", 3, "0.0245", ["1.9091e-6", "0.00319", "0.0205", "1"]),  # 3.4.2
    ("large", "nominal", 2, "0.0245", ["0.003182", "0.01992", "1"]),  # 3.4.3
    ("large", "damped", 2, "0.0245", None),  # 4.1: "doesn't affect K"
    ("large", "c0", 3, "1.23", ["9.5832e-5", "0.16011", "1", "0"]),  # 4.2.1, rad/(V s)
]


@pytest.mark.parametrize(("mirror", "design", "order", "gain", "den"), TRANSFER_FUNCTIONS)
def test_transfer_function_as_printed(mirror, design, order, gain, den):
    k, coefficients = transfer_function(linear_model(mirror, design, order))
    assert_printed(k, gain)
    if den is not None:
        assert len(coefficients) == len(den)
        for value, printed in zip(coefficients, den, strict=True):
            if printed in ("0", "1"):
                assert value == float(printed)  # exact by the normalisation
            else:
                assert_printed(value, printed)


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("design", ["nominal", "c0", "damped"])
@pytest.mark.parametrize("order", [2, 3])
def test_frequency_response_equals_state_space(mirror, design, order):
    model = linear_model(mirror, design, order)
    c = np.zeros(order)
    c[0] = 1.0
    for omega in (0.5, 15.708, 125.66, 2000.0):
        direct = c @ np.linalg.solve(1j * omega * np.eye(order) - model.A, model.B)
        assert frequency_response(model, omega) == pytest.approx(direct, rel=1e-12)
    omegas = np.array([1.0, 10.0])
    assert np.allclose(frequency_response(model, omegas), [frequency_response(model, w) for w in omegas])


def test_frequency_response_large_mirror_at_2_5_hz():
    omega = 2 * math.pi * 2.5
    assert_printed(omega, "15.708")  # section 3.4.4
    assert_printed(abs(frequency_response(linear_model("large", "nominal", 3), omega)), "0.064444")
    assert_printed(abs(frequency_response(linear_model("large", "nominal", 2), omega)), "0.064544")
    # 5 V drive: (5 A)*180/pi = 18.5 deg.
    amplitude_deg = math.degrees(steady_amplitude(linear_model("large", "nominal", 3), omega, 5.0))
    assert_printed(amplitude_deg, "18.5")


def test_frequency_response_small_mirror_at_20_hz():
    omega = 2 * math.pi * 20
    assert_printed(omega, "125.66")
    # The report's 0.00717 is the SIMPLIFIED model's figure; the 3rd-order model gives 0.00713
    # (checked here so that the distinction is recorded and cannot drift silently).
    simplified = linear_model("small", "nominal", 2)
    assert_printed(abs(frequency_response(simplified, omega)), "0.00717")
    assert_printed(abs(frequency_response(linear_model("small", "nominal", 3), omega)), "0.00713")
    assert_printed(math.degrees(steady_amplitude(simplified, omega, 5.0)), "2.05")


def test_steady_amplitude_rejects_unstable_model():
    with pytest.raises(ValueError, match="stable"):
        steady_amplitude(linear_model("large", "c0", 3), 10.0, 5.0)


@pytest.mark.parametrize(
    ("mirror", "t", "xi", "wn", "wr", "fr"),
    [
        ("large", "0.056408", "0.17658", "17.728", "17.166", "2.7321"),  # 3.4.3
        ("small", "0.0075439", "0.2192", "132.56", "126.03", "20.058"),  # 3.3.2
    ],
)
def test_second_order_figures(mirror, t, xi, wn, wr, fr):
    figures = second_order_figures(linear_model(mirror, "nominal", 2))
    assert_printed(figures.time_constant_s, t)
    assert_printed(figures.damping_ratio, xi)
    assert_printed(figures.natural_frequency_rad_s, wn)
    assert_printed(figures.resonance_frequency_rad_s, wr)
    assert_printed(figures.resonance_frequency_hz, fr)


def test_second_order_figures_rejects_other_models():
    with pytest.raises(ValueError, match="order-2 model with c > 0"):
        second_order_figures(linear_model("large", "nominal", 3))
    with pytest.raises(ValueError, match="order-2 model with c > 0"):
        second_order_figures(linear_model("large", "c0", 2))


def test_time_constants_section_3_3_1():
    p = linear_model("small", "nominal", 3).params
    assert_printed(p.Lm / p.Rm, "0.0006")
    assert_printed(math.sqrt(p.J / p.c), "0.0075")
    large = linear_model("large", "nominal", 3).params
    assert_printed(math.sqrt(large.J / large.c), "0.056408")
    assert_printed(math.sqrt(large.J / large.c) / (large.Lm / large.Rm), "94")


# --- exact ZOH against modal closed forms (as python-control's discrete_test does) -----------


def modal_zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = V e^{L dt} V^-1, Gamma = V diag((e^{l dt}-1)/l, dt for l = 0) V^-1 B (no expm)."""
    lam, v = np.linalg.eig(a)
    vinv = np.linalg.inv(v)
    phi = (v * np.exp(lam * dt)) @ vinv
    weights = np.array([dt if abs(x) < 1e-12 else (np.exp(x * dt) - 1.0) / x for x in lam])
    gamma = (v * weights) @ (vinv @ b)
    return phi.real, gamma.real


@pytest.mark.parametrize("mirror", ["large", "small"])
@pytest.mark.parametrize("design", ["c0", "nominal", "damped"])
@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 4e-3, 0.05])
def test_zoh_matches_modal_closed_form(mirror, design, order, dt):
    model = linear_model(mirror, design, order)
    phi, gamma = model.zoh(dt)
    phi_ref, gamma_ref = modal_zoh(np.asarray(model.A), np.asarray(model.B), dt)
    # The eigenvector basis has condition number < 1e4 here, so 1e-9 relative is ample.
    assert np.allclose(phi, phi_ref, rtol=1e-9, atol=1e-12)
    assert np.allclose(gamma, gamma_ref, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("mirror", ["large", "small"])
def test_zoh_c0_zero_eigenvalue_column(mirror):
    """With c = 0 the angle is a pure integrator: A e1 = 0, so Phi e1 = e1 exactly."""
    model = linear_model(mirror, "c0", 3)
    phi, gamma = model.zoh(1e-3)
    assert phi[0, 0] == pytest.approx(1.0, abs=1e-15)
    assert phi[1, 0] == 0.0 and phi[2, 0] == 0.0
    # Angle row of Gamma: integral of the velocity response, closed form through the two
    # non-zero modes l2, l3 of the (omega, i) block.
    p = model.params
    sub = np.array([[-p.h / p.J, p.Kt / p.J], [-p.Kb / p.Lm, -p.Rm / p.Lm]])
    lam, v = np.linalg.eig(sub)
    coeff = np.linalg.solve(v, np.array([0.0, 1.0 / p.Lm]))  # B in modal coordinates
    dt = 1e-3
    # omega(t) under u = 1 from 0: sum_k v[0,k] coeff_k (e^{l t} - 1)/l ; integrate over [0, dt].
    angle = sum(v[0, k] * coeff[k] * ((np.exp(lam[k] * dt) - 1) / lam[k] - dt) / lam[k] for k in range(2))
    velocity = sum(v[0, k] * coeff[k] * (np.exp(lam[k] * dt) - 1) / lam[k] for k in range(2))
    assert gamma[0] == pytest.approx(angle.real, rel=1e-10)
    assert gamma[1] == pytest.approx(velocity.real, rel=1e-10)


def test_zoh_rejects_bad_dt():
    with pytest.raises(ValueError, match="dt must be > 0"):
        linear_model("large").zoh(0.0)

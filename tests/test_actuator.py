"""Actuator model figures against the report (sections 3.1-3.4, 4.1, 4.2.1, 5.1).

Tolerance convention: a printed number is matched to half a unit of its last printed digit
(``half_unit``), i.e. exactly the rounding the report applied; a test therefore fails as soon
as our value would print differently.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from scan_nodes.analysis.report_numbers import (
    EIGENVALUES,
    SECOND_ORDER_FIGURES,
    STATE_MATRICES,
    TRANSFER_FUNCTIONS,
)
from scan_nodes.analysis.reproduce import half_unit
from scan_nodes.core.actuator import (
    frequency_response,
    linear_model,
    second_order_figures,
    steady_amplitude,
    transfer_function,
)


def assert_printed(value: float, printed: str) -> None:
    """``value`` rounds to the report's ``printed`` figure (half a unit of its last digit)."""
    tol = half_unit(printed)
    # 1e-12 relative slack: the representation error of the decimal literal itself.
    assert abs(value - float(printed)) <= tol * (1 + 1e-9) + 1e-12 * abs(float(printed)), (
        f"{value!r} does not round to {printed}"
    )


# --- eigenvalues, as printed ---------------------------------------------------------------

@pytest.mark.parametrize(("section", "mirror", "design", "order", "re", "im"), EIGENVALUES)
def test_eigenvalues_as_printed(section, mirror, design, order, re, im):
    ev = linear_model(mirror, design, order).eigenvalues()
    assert len(ev) == len(re)
    for value, printed_re, printed_im in zip(ev, re, im, strict=True):
        assert_printed(value.real, printed_re)
        if printed_im is None:  # a real eigenvalue
            assert value.imag == 0.0
        else:
            assert_printed(abs(value.imag), printed_im)


# --- state matrices, as printed -------------------------------------------------------------

@pytest.mark.parametrize("matrices", STATE_MATRICES, ids=[f"{m.section}-{m.mirror}-{m.design}-{m.order}" for m in STATE_MATRICES])
def test_state_matrices_as_printed(matrices):
    model = linear_model(matrices.mirror, matrices.design, matrices.order)
    assert model.A[0].tolist() == [0.0, 1.0] + [0.0] * (matrices.order - 2)
    for (row, col), printed in matrices.a.items():
        assert_printed(model.A[row, col], printed)
    for row, printed in matrices.b.items():
        assert_printed(model.B[row], printed)


# --- transfer-function coefficients, as printed -----------------------------------------------

@pytest.mark.parametrize(("section", "mirror", "design", "order", "gain", "den"), TRANSFER_FUNCTIONS)
def test_transfer_function_as_printed(section, mirror, design, order, gain, den):
    k, coefficients = transfer_function(linear_model(mirror, design, order))
    assert_printed(k, gain)
    if den:  # 4.1 prints only K ("doesn't affect K")
        # The unprinted normalised coefficient 1 (and, for c = 0, the constant term 0) are exact.
        normalised = (1.0, 0.0) if design == "c0" else (1.0,)
        assert len(coefficients) == len(den) + len(normalised)
        for value, printed in zip(coefficients, den, strict=False):
            assert_printed(value, printed)
        assert tuple(coefficients[len(den):]) == normalised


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


@pytest.mark.parametrize(("mirror", "t", "xi", "wn", "wr", "fr"),
                         [(m, f["T"], f["xi"], f["omega"], f["wR"], f["fR"]) for m, (_, f) in SECOND_ORDER_FIGURES.items()])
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

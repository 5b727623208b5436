"""Linear models of the two limited-angle-torquer mirror actuators (report section 3).

The state of the 3rd-order model is ``[phi, omega, i]`` (rad, rad/s, A) and its input the
LAT voltage ``u`` (V).  The simplified 2nd-order model neglects the winding inductance
(``Lm -> 0``), leaving ``[phi, omega]``.

Designs:

- ``nominal``: the report's data (complex eigenvalues: resonant at 2.73 / 20.06 Hz);
- ``c0``: zero pivot stiffness (sections 4.2 and 5.1), eigenvalues ``0, -6.27, -1664.5``
  (large) and ``0, -58.67, -1650.9`` (small);
- ``damped``: damping x10 (section 4.1, ``h = 0.2`` for the large mirror; for the small
  mirror the same factor gives ``h = 0.3``, a design the report does not study).

Everything here is SI and free of ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import overload

import numpy as np

from .matrixexp import expm

MIRRORS = ("large", "small")
DESIGNS = ("nominal", "c0", "damped")
ORDERS = (2, 3)
DAMPING_FACTOR = 10.0
# Coulomb friction level T_C (N m) of the stick-slip plant (:mod:`scan_nodes.core.stickslip`; model-facts,
# section 3.5): here, with the other model constants, so the plant's parameter table needs no kernel.
DEFAULT_FRICTION_TC_NM = 0.1


@dataclass(frozen=True)
class ActuatorParams:
    """Physical parameters of one actuator, SI units."""

    c: float  # pivot stiffness [N m/rad]
    h: float  # damping [N m s/rad]
    J: float  # inertia [kg m^2]
    Rm: float = 7.5  # LAT resistance [Ohm]
    Kt: float = 283e-3  # torque sensitivity [N m/A]
    Kb: float = 0.283  # back-EMF constant [V s/rad]
    Lm: float = 4.5e-3  # LAT inductance [H]

    def __post_init__(self) -> None:
        for name in ("c", "h", "J", "Rm", "Kt", "Kb", "Lm"):
            value = getattr(self, name)
            positive = name in ("J", "Rm", "Kt", "Lm")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (
                value <= 0.0 if positive else value < 0.0
            ):
                raise ValueError(f"{name} must be a finite number {'>' if positive else '>='} 0, got {value!r}")


# Report sections 3.3 (small) and 3.4.1 (large).
LARGE_MIRROR = ActuatorParams(c=1.54, h=0.02, J=4.9e-3)
SMALL_MIRROR = ActuatorParams(c=12.3, h=0.03, J=0.7e-3)
NOMINAL_PARAMS = {"large": LARGE_MIRROR, "small": SMALL_MIRROR}


def check_choice(name: str, value: object, allowed: tuple) -> None:
    """Raise a ValueError naming ``name`` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(str, allowed))}, got {value!r}")


def design_params(mirror: str, design: str, physics: ActuatorParams | None = None) -> ActuatorParams:
    """Parameters of ``mirror`` (``large``/``small``) in ``design`` (``nominal``/``c0``/``damped``).

    ``physics``: the actuator's physical parameters before the design's correction (default: the
    report's, :data:`NOMINAL_PARAMS`); ``c0`` then sets the stiffness to 0, ``damped`` multiplies
    the damping by :data:`DAMPING_FACTOR`.
    """
    check_choice("mirror", mirror, MIRRORS)
    check_choice("design", design, DESIGNS)
    params = NOMINAL_PARAMS[mirror] if physics is None else physics
    if design == "c0":
        return replace(params, c=0.0)
    if design == "damped":
        return replace(params, h=params.h * DAMPING_FACTOR)
    return params


def state_matrices(params: ActuatorParams, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the 3rd-order model or of the simplified 2nd-order one."""
    check_choice("order", order, ORDERS)
    p = params
    if order == 3:
        a = np.array(
            [
                [0.0, 1.0, 0.0],
                [-p.c / p.J, -p.h / p.J, p.Kt / p.J],
                [0.0, -p.Kb / p.Lm, -p.Rm / p.Lm],
            ]
        )
        b = np.array([0.0, 0.0, 1.0 / p.Lm])
    else:
        a = np.array(
            [
                [0.0, 1.0],
                [-p.c / p.J, -(p.Kb * p.Kt) / (p.Rm * p.J) - p.h / p.J],
            ]
        )
        b = np.array([0.0, p.Kt / (p.Rm * p.J)])
    return a, b


@dataclass(frozen=True)
class LinearModel:
    """``dx/dt = A x + B u`` for one actuator design and model order."""

    mirror: str
    design: str
    order: int
    params: ActuatorParams
    A: np.ndarray
    B: np.ndarray

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A``, sorted by decreasing real part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((-ev.imag, -ev.real))]

    def has_real_eigenvalues(self) -> bool:
        """True when the time-optimal method of the report applies (real, distinct eigenvalues)."""
        ev = self.eigenvalues()
        return bool(np.all(np.abs(ev.imag) < 1e-9 * np.maximum(1.0, np.abs(ev.real))))

    def zoh(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation ``(Phi, Gamma)`` over ``dt`` seconds."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        return _zoh(self.A.tobytes(), self.B.tobytes(), self.order, float(dt))


@lru_cache(maxsize=64)
def _zoh(a_bytes: bytes, b_bytes: bytes, n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.frombuffer(a_bytes).reshape(n, n)
    b = np.frombuffer(b_bytes)
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a
    m[:n, n] = b
    e = expm(m * dt)
    phi, gamma = e[:n, :n].copy(), e[:n, n].copy()
    phi.setflags(write=False)
    gamma.setflags(write=False)
    return phi, gamma


def linear_model(mirror: str, design: str = "c0", order: int = 3, physics: ActuatorParams | None = None) -> LinearModel:
    """The linear model of ``mirror`` in ``design`` and ``order`` (``physics``: see :func:`design_params`)."""
    params = design_params(mirror, design, physics)
    a, b = state_matrices(params, order)
    a.setflags(write=False)
    b.setflags(write=False)
    return LinearModel(mirror=mirror, design=design, order=order, params=params, A=a, B=b)


# --- Transfer-function figures (report sections 3.2-3.4 and 4.2.1) -------------------------


def transfer_function(model: LinearModel) -> tuple[float, tuple[float, ...]]:
    """``(K, (a0, ..., an))`` of ``phi(p)/u(p) = K / (a0 p^n + ... + an)`` in the report's form.

    The denominator is ``det(pI - A)`` scaled so that its lowest-order NON-ZERO coefficient is 1:
    for a stiff pivot (``c > 0``) that is ``an = 1`` and ``K = Kt/(Rm c)`` rad/V (sections 3.2,
    3.3.1); for ``c = 0`` the constant term vanishes (``an = 0``, a free integrator) and the
    report normalises the ``p`` coefficient instead, giving ``K`` in rad/(V s) (section 4.2.1).
    """
    p = model.params
    if model.order == 3:
        # (Lm p + Rm)(J p^2 + h p + c) + Kt Kb p, numerator Kt.
        den = [p.Lm * p.J, p.Lm * p.h + p.Rm * p.J, p.Lm * p.c + p.Rm * p.h + p.Kt * p.Kb, p.Rm * p.c]
    else:
        # Rm J p^2 + (Rm h + Kt Kb) p + Rm c, numerator Kt.
        den = [p.Rm * p.J, p.Rm * p.h + p.Kt * p.Kb, p.Rm * p.c]
    scale = next(coef for coef in reversed(den) if coef != 0.0)
    return p.Kt / scale, tuple(coef / scale for coef in den)


@overload
def frequency_response(model: LinearModel, omega_rad_s: float) -> complex: ...
@overload
def frequency_response(model: LinearModel, omega_rad_s: np.ndarray) -> np.ndarray: ...
def frequency_response(model: LinearModel, omega_rad_s: float | np.ndarray) -> complex | np.ndarray:
    """``W(j omega)`` of the angle output ``phi`` (rad per V), for scalar or array ``omega``."""
    k, den = transfer_function(model)
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    value = k / np.polyval(den, s)
    return complex(value) if value.ndim == 0 else value


def steady_amplitude(model: LinearModel, omega_rad_s: float, voltage_amplitude_v: float) -> float:
    """Amplitude (rad) of the steady angle oscillation under ``U sin(omega t)`` (stable models)."""
    if not np.all(model.eigenvalues().real < 0.0):
        raise ValueError(f"steady_amplitude needs a stable model, {model.design} has a non-negative eigenvalue")
    return float(abs(voltage_amplitude_v) * abs(frequency_response(model, omega_rad_s)))


@dataclass(frozen=True)
class SecondOrderFigures:
    """``K / (T^2 p^2 + 2 T xi p + 1)`` form of a simplified model (sections 3.3.2, 3.4.3)."""

    gain: float  # K [rad/V]
    time_constant_s: float  # T = sqrt(a0)
    damping_ratio: float  # xi = a1 / (2 T)
    natural_frequency_rad_s: float  # omega_n = 1/T
    resonance_frequency_rad_s: float  # omega_n sqrt(1 - 2 xi^2), nan when xi >= 1/sqrt(2)
    resonance_frequency_hz: float


def second_order_figures(model: LinearModel) -> SecondOrderFigures:
    """The report's ``T``, ``xi``, ``omega`` and resonance of a simplified model with ``c > 0``."""
    if model.order != 2 or model.params.c <= 0.0:
        raise ValueError(
            f"second_order_figures needs an order-2 model with c > 0, got order {model.order}, c={model.params.c}"
        )
    k, (a0, a1, _a2) = transfer_function(model)
    t = float(np.sqrt(a0))
    xi = a1 / (2.0 * t)
    wn = 1.0 / t
    wr = wn * np.sqrt(1.0 - 2.0 * xi * xi) if xi < 1.0 / np.sqrt(2.0) else float("nan")
    return SecondOrderFigures(k, t, xi, wn, float(wr), float(wr / (2.0 * np.pi)))

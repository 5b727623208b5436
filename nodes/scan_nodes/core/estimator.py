"""State estimator of one mirror: a steady-state discrete Kalman filter on the controller's model (issue 18).

The model is the controller's: the frictionless linear model of its ``design`` and ``order``
(:func:`scan_nodes.core.actuator.linear_model`), discretised exactly (zero-order hold) at the
controller's period ``Ts``, the same ``(Phi, Gamma)`` as the controller's prediction
(:meth:`~scan_nodes.core.actuator.LinearModel.zoh`). With ``disturbance: torque`` the state gets
a constant torque ``d`` on the inertia (``domega/dt += d / J``), a random walk, which absorbs the
Coulomb friction the model lacks and slow disturbances::

    x_{k+1} = Phi x_k + Gamma u_k + w_k,   w ~ N(0, Q),   Q = diag(0, (q_T Ts / J)^2, q_i^2, q_d^2)
    z_k     = H x_k + v_k,                 v ~ N(0, R),   R = diag(sigma_phi^2, sigma_i^2)

``q_T`` (``process_torque_nm``): the unmodelled torque per period, entering the velocity; ``q_i``
(``process_current_a``): per period on the current (order 3); ``q_d`` (``torque_walk_nm``): the
torque state's step. ``H`` picks the angle and (order 3, when the measurement holds one) the
current. ``R`` defaults to the sensor's noise plus its quantization (``LSB^2 / 12``); a zero
standard deviation (an exact channel) is floored at :data:`MIN_ANGLE_STD_RAD` /
:data:`MIN_CURRENT_STD_A` so the Riccati equation stays regular.

The gain is the steady-state one: ``P`` (the prior covariance) from the discrete algebraic Riccati
equation ``scipy.linalg.solve_discrete_are(Phi^T, H^T, Q, R)``, ``K = P H^T (H P H^T + R)^-1``.
At each instant ``t_k``: predict ``x^-_k = Phi x_{k-1} + Gamma u_{k-1}`` with the command held
over the last period (not at ``t_0``: the prior is the rest state 0), then correct
``x_k = x^-_k + K (z_k - H x^-_k)`` (the angle-only gain when the current is not valid; no
correction when the angle is not). A measurement delayed by the sensor's latency is taken as the
present one: the filter has no delay states. The step is the compiled
:func:`scan_nodes.core._sensing_kernel.estimator_step`, shared with the closed loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ._deferred import deferred_module
from .actuator import MIRRORS, ORDERS, LinearModel, check_choice, linear_model
from .matrixexp import expm
from .params import declared, param

if TYPE_CHECKING:
    from . import _sensing_kernel as _sk
else:  # numba when a filter is built: checking a configuration needs none
    _sk = deferred_module("scan_nodes.core._sensing_kernel")

__all__ = ["ESTIMATOR_DISTURBANCES", "Estimate", "EstimatorConfig", "KalmanEstimator", "steady_state_gain", "warm_up"]

ESTIMATOR_DISTURBANCES = ("none", "torque")
CONTROLLER_DESIGNS = ("c0", "damped")  # the controller's (real eigenvalues)
MIN_ANGLE_STD_RAD = 1e-9
MIN_CURRENT_STD_A = 1e-9


@dataclass(frozen=True)
class EstimatorConfig:
    """One mirror's estimator; each field is also the estimator node's parameter of that name.

    ``design``, ``order`` and ``period_s`` are the controller's (the run sets them from
    ``<mirror>_controller``); ``angle_std_deg`` and ``current_std_a`` 0 mean the sensor's
    (the run resolves them from ``<mirror>_sensor``).
    """

    mirror: str = param("large", "which mirror's state this estimator estimates", choices=MIRRORS)
    design: str = param("c0", "the controller's model design (set from the controller)", choices=CONTROLLER_DESIGNS, set_by_runner=True)
    order: int = param(3, "the controller's model order (set from the controller)", choices=ORDERS, set_by_runner=True)
    period_s: float = param(1e-3, "the controller's period (set from the controller)", unit="s", low=1e-5, high=0.1, set_by_runner=True)
    disturbance: str = param("none", "torque: add a constant-torque state (random walk) to the model", choices=ESTIMATOR_DISTURBANCES)
    process_torque_nm: float = param(0.01, "unmodelled torque on the inertia, standard deviation per period", unit="N m",
                                     low=0.0, high=10.0)
    process_current_a: float = param(1e-6, "unmodelled current change, standard deviation per period (order 3)", unit="A",
                                     low=0.0, high=10.0)
    torque_walk_nm: float = param(0.01, "torque state's random walk, standard deviation per period", unit="N m", low=0.0, high=10.0)
    angle_std_deg: float = param(0.0, "angle measurement noise standard deviation (0: the sensor's noise and LSB)", unit="deg",
                                 low=0.0, high=10.0)
    current_std_a: float = param(0.0, "current measurement noise standard deviation (0: the sensor's)", unit="A", low=0.0, high=10.0)

    def __post_init__(self) -> None:
        check_choice("mirror", self.mirror, MIRRORS)
        for p in declared(EstimatorConfig):
            p.check(getattr(self, p.name))
        if self.disturbance == "torque" and self.torque_walk_nm == 0.0:
            raise ValueError("torque_walk_nm must be > 0 N m with disturbance torque (a torque state that never moves is no state)")

    @property
    def with_torque(self) -> bool:
        return self.disturbance == "torque"

    def model(self) -> LinearModel:
        """The controller's model."""
        return linear_model(self.mirror, self.design, self.order)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Phi, Gamma, H, Q, R)`` of the filter (``H``, ``R`` for the angle and, order 3, the current)."""
        model = self.model()
        phi, gamma = model.zoh(self.period_s)
        n = self.order
        J = model.params.J
        if self.with_torque:
            m = np.zeros((n + 1, n + 1))
            m[:n, :n] = model.A
            m[1, n] = 1.0 / J
            g = expm(m * self.period_s)[:n, n]
            big = np.zeros((n + 1, n + 1))
            big[:n, :n] = phi
            big[:n, n] = g
            big[n, n] = 1.0
            phi = big
            gamma = np.append(gamma, 0.0)
        size = phi.shape[0]
        q = np.zeros(size)
        q[1] = (self.process_torque_nm * self.period_s / J) ** 2
        if n == 3:
            q[2] = self.process_current_a**2
        if self.with_torque:
            q[n] = self.torque_walk_nm**2
        rows = [0] if n == 2 else [0, 2]
        h = np.zeros((len(rows), size))
        for k, r in enumerate(rows):
            h[k, r] = 1.0
        r_diag = [max(math.radians(self.angle_std_deg), MIN_ANGLE_STD_RAD) ** 2]
        if n == 3:
            r_diag.append(max(self.current_std_a, MIN_CURRENT_STD_A) ** 2)
        return np.asarray(phi, dtype=float), np.asarray(gamma, dtype=float), h, np.diag(q), np.diag(r_diag)


def steady_state_gain(phi: np.ndarray, h: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K, P_prior, P_posterior)`` of the steady-state Kalman filter (see the module docstring)."""
    from scipy.linalg import solve_discrete_are

    prior = solve_discrete_are(phi.T, h.T, q, r)
    prior = 0.5 * (prior + prior.T)
    gain = prior @ h.T @ np.linalg.inv(h @ prior @ h.T + r)
    posterior = (np.eye(phi.shape[0]) - gain @ h) @ prior
    return gain, prior, posterior


class Estimate(NamedTuple):
    """One estimate (SI units) and the diagonal of its error covariance."""

    angle: float
    velocity: float
    current: float
    disturbance_torque: float
    variance: tuple[float, float, float, float]  # angle, velocity, current, torque (0 for absent states)
    measurement_used: bool


class KalmanEstimator:
    """The steady-state Kalman filter of one mirror: call :meth:`step` once per controller period."""

    def __init__(self, config: EstimatorConfig) -> None:
        if not isinstance(config, EstimatorConfig):
            raise ValueError(f"config must be a EstimatorConfig, got {type(config).__name__}")
        self.config = config
        phi, gamma, h, q, r = config.matrices()
        self.phi, self.gamma, self.h, self.q, self.r = phi, gamma, h, q, r
        self.gain, self.prior_covariance, self.posterior_covariance = steady_state_gain(phi, h, q, r)
        size = phi.shape[0]
        self._size = size
        self._n = config.order
        params = config.model().params
        self._kb, self._rm = params.Kb, params.Rm
        ews = _sk.new_estimator_workspace()
        ews[_sk.E_N] = size
        ews[_sk.E_CURRENT_ROW] = 2 if config.order == 3 else -1
        for row in range(size):
            ews[_sk.E_PHI + 4 * row : _sk.E_PHI + 4 * row + size] = phi[row]
        ews[_sk.E_GAMMA : _sk.E_GAMMA + size] = gamma
        if config.order == 3:
            ews[_sk.E_GAIN_BOTH : _sk.E_GAIN_BOTH + 2 * size] = self.gain.ravel()
        angle_gain, _prior, angle_posterior = steady_state_gain(phi, h[:1], q, r[:1, :1])
        ews[_sk.E_GAIN_ANGLE : _sk.E_GAIN_ANGLE + size] = angle_gain[:, 0]
        self._ews = ews
        self._variance_both = self._variances(self.posterior_covariance)
        self._variance_angle = self._variances(angle_posterior)
        self._variance_none = self._variances(self.prior_covariance)
        self._voltage = 0.0

    def _variances(self, p: np.ndarray) -> tuple[float, float, float, float]:
        d = [float(v) for v in np.diag(p)]
        current = d[2] if self._n == 3 else 0.0
        torque = d[self._n] if self.config.with_torque else 0.0
        return (d[0], d[1], current, torque)

    def fast_path(self) -> np.ndarray:
        """The workspace of :func:`scan_nodes.core._sensing_kernel.estimator_step`, for compiled callers."""
        return self._ews

    def step(self, voltage: float, angle: float, current: float, angle_valid: bool, current_valid: bool) -> Estimate:
        """One instant: ``voltage`` held over the last period (V), the latest measurement."""
        used = bool(_sk.estimator_step(self._ews, float(voltage), float(angle), float(current), bool(angle_valid), bool(current_valid)))
        return self.estimate(used, current_valid, voltage)

    def estimate(self, used: bool, current_valid: bool, voltage: float) -> Estimate:
        """The present estimate (after :meth:`step` or a compiled caller's step)."""
        x = self._ews[_sk.E_X : _sk.E_X + 4]
        n = self._n
        if n == 3:
            current = float(x[2])
        else:  # the simplified model's quasi-static current with the last command
            current = (float(voltage) - self._kb * float(x[1])) / self._rm
        torque = float(x[n]) if self.config.with_torque else 0.0
        if not used:
            variance = self._variance_none
        elif n == 3 and current_valid:
            variance = self._variance_both
        else:
            variance = self._variance_angle
        return Estimate(float(x[0]), float(x[1]), current, torque, variance, used)


def warm_up() -> None:
    """Compile (or load from numba's cache) the estimator's kernel, so a node's first instant is fast."""
    _sk.estimator_step(_sk.new_estimator_workspace(), 0.0, 0.0, 0.0, False, False)

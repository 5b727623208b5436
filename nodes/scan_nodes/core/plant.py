"""Configuration of one simulated mirror actuator: the plant node's parameters and the closed loop's.

The plant may differ from the model its controller uses: besides the design (``nominal``,
``c0``, ``damped``), the model order and the Coulomb friction ``T_C``, each physical constant
of report section 3 can be given (SI units, names carry the unit):

=========================== ============ ==========================================
parameter                   report name  unit
=========================== ============ ==========================================
``stiffness_nm_per_rad``    c            N m/rad (pivot stiffness)
``damping_nms_per_rad``     h            N m s/rad
``inertia_kg_m2``           J            kg m^2
``resistance_ohm``          Rm           Ohm (LAT winding)
``torque_constant_nm_per_a`` Kt          N m/A
``back_emf_vs_per_rad``     Kb           V s/rad
``inductance_h``            Lm           H
=========================== ============ ==========================================

Each defaults to the report's value for the plant's mirror (:data:`~scan_nodes.core.actuator.NOMINAL_PARAMS`;
``None`` here means that). The design's correction is applied on top, as for the controller's
model: ``c0`` sets the stiffness to 0 (so a stiffness other than the report's is refused with
``c0``: it would have no effect), ``damped`` multiplies the damping by 10.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ._deferred import deferred_module
from .actuator import (
    DEFAULT_FRICTION_TC_NM,
    DESIGNS,
    MIRRORS,
    NOMINAL_PARAMS,
    ORDERS,
    ActuatorParams,
    LinearModel,
    check_choice,
    linear_model,
)
from .disturbance import TorqueDisturbance
from .params import FLOAT, check_declared, param

if TYPE_CHECKING:
    from . import stickslip
    from .stickslip import StickSlipPlant
else:  # numba when a plant is made: checking a configuration needs none
    stickslip = deferred_module("scan_nodes.core.stickslip")

__all__ = ["PHYSICS_FIELDS", "PlantConfig"]

# Plant parameter -> ActuatorParams field (report section 3 symbol).
PHYSICS_FIELDS: dict[str, str] = {
    "stiffness_nm_per_rad": "c",
    "damping_nms_per_rad": "h",
    "inertia_kg_m2": "J",
    "resistance_ohm": "Rm",
    "torque_constant_nm_per_a": "Kt",
    "back_emf_vs_per_rad": "Kb",
    "inductance_h": "Lm",
}


@dataclass(frozen=True)
class PlantConfig:
    """One mirror actuator as the plant node (and the closed loop) simulates it."""

    mirror: str = param("large", "which mirror this plant simulates", choices=MIRRORS)
    design: str = param("c0", "actuator design: nominal (report data), c0 (zero pivot stiffness), damped (damping x10)", choices=DESIGNS)
    order: int = param(3, "model order: 3 [phi, omega, i] or 2 (simplified, no inductance)", choices=ORDERS)
    friction_tc_nm: float = param(DEFAULT_FRICTION_TC_NM, "Coulomb friction level T_C", unit="N m", low=0.0, high=10.0)
    period_s: float = param(1e-3, "integration and publishing period", unit="s", low=1e-5, high=0.1)
    initial_angle_deg: float = param(0.0, "initial mirror angle (at rest)", unit="deg", low=-30.0, high=30.0)
    stiffness_nm_per_rad: float | None = param(None, "pivot stiffness c before the design's correction (default: the report's for the mirror)", type=FLOAT, unit="N m/rad", low=0.0, high=1000.0)
    damping_nms_per_rad: float | None = param(None, "damping h before the design's correction (default: the report's for the mirror)", type=FLOAT, unit="N m s/rad", low=0.0, high=100.0)
    inertia_kg_m2: float | None = param(None, "moment of inertia J (default: the report's for the mirror)", type=FLOAT, unit="kg m^2", low=0.0, high=1.0, low_open=True)
    resistance_ohm: float | None = param(None, "LAT winding resistance Rm (default: the report's)", type=FLOAT, unit="Ohm", low=0.0, high=1000.0, low_open=True)
    torque_constant_nm_per_a: float | None = param(None, "LAT torque sensitivity Kt (default: the report's)", type=FLOAT, unit="N m/A", low=0.0, high=100.0, low_open=True)
    back_emf_vs_per_rad: float | None = param(None, "LAT back-EMF constant Kb (default: the report's)", type=FLOAT, unit="V s/rad", low=0.0, high=100.0)
    inductance_h: float | None = param(None, "LAT winding inductance Lm (default: the report's)", type=FLOAT, unit="H", low=0.0, high=10.0, low_open=True)
    disturbance_sine_nm: float = param(0.0, "disturbance torque on the mirror: amplitude of its sine (held over each plant step)",
                                       unit="N m", low=-10.0, high=10.0)
    disturbance_sine_hz: float = param(0.0, "disturbance torque: frequency of its sine", unit="Hz", low=0.0, high=100_000.0)
    disturbance_noise_nm: float = param(0.0, "disturbance torque: Gaussian noise standard deviation, one draw per plant step",
                                        unit="N m", low=0.0, high=10.0)
    seed: int = param(0, "disturbance noise seed: default_rng([seed, mirror index, 2])", low=0, high=2**31 - 1)

    def __post_init__(self) -> None:
        check_declared(self, optional=PHYSICS_FIELDS)  # the bounds are the parameter table's
        nominal_c = NOMINAL_PARAMS[self.mirror].c
        if self.design == "c0" and self.stiffness_nm_per_rad is not None and self.stiffness_nm_per_rad != nominal_c:
            raise ValueError(
                f"stiffness_nm_per_rad has no effect with design c0 (its stiffness is 0); use design nominal or damped, "
                f"or leave it at the report's {nominal_c:g} N m/rad, got {self.stiffness_nm_per_rad!r}"
            )
        self.physics  # noqa: B018 - the combined parameters must make an actuator

    @staticmethod
    def report_defaults(mirror: str) -> dict[str, float]:
        """The physical parameters' defaults for ``mirror``: the report's section-3 values."""
        check_choice("mirror", mirror, MIRRORS)
        nominal = NOMINAL_PARAMS[mirror]
        return {name: float(getattr(nominal, field)) for name, field in PHYSICS_FIELDS.items()}

    @property
    def physics(self) -> ActuatorParams:
        """The physical parameters before the design's correction (the report's unless given)."""
        given = {field: float(getattr(self, name)) for name, field in PHYSICS_FIELDS.items() if getattr(self, name) is not None}
        return dataclasses.replace(NOMINAL_PARAMS[self.mirror], **given)

    def model(self) -> LinearModel:
        """The linear model this plant integrates (design correction applied)."""
        return linear_model(self.mirror, self.design, self.order, self.physics)

    def make_disturbance(self) -> TorqueDisturbance:
        """The disturbance torque of this plant (:mod:`scan_nodes.core.disturbance`)."""
        return TorqueDisturbance(self.mirror, self.disturbance_sine_nm, self.disturbance_sine_hz, self.disturbance_noise_nm, self.seed)

    def make_plant(self) -> StickSlipPlant:
        """A :class:`StickSlipPlant` at rest at ``initial_angle_deg``."""
        x0 = [math.radians(self.initial_angle_deg)] + [0.0] * (self.order - 1)
        return stickslip.StickSlipPlant(self.model(), friction_tc_nm=self.friction_tc_nm, x0=x0, record_events=False)

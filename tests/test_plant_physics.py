"""The plant may differ from the controller's model: its section-3 constants are parameters.

Independent value: the closed-form step response of the linear ``c = 0`` model (partial
fractions of ``phi(s)/u(s) = Kt / (s (J Lm s^2 + (Lm h + Rm J) s + Rm h + Kt Kb))``) with the
inertia 10 % above the report's. The plant (friction off) must follow it to 1e-9 relative
(exact piecewise integration against the same closed form: only rounding differs), and must be
told apart from the nominal inertia's response by far more than that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

from scan_nodes.core.actuator import NOMINAL_PARAMS
from scan_nodes.core.plant import PlantConfig

U_V = 5.0
TIMES_S = np.arange(1, 41) * 1e-3  # 40 ms


def closed_form_angle(t: np.ndarray, J: float, mirror: str = "large", u: float = U_V) -> np.ndarray:
    """Angle (rad) of the c = 0, 3rd-order model from rest under a constant ``u`` (V)."""
    p = NOMINAL_PARAMS[mirror]
    a2, a1, a0 = J * p.Lm, p.Lm * p.h + p.Rm * J, p.Rm * p.h + p.Kt * p.Kb
    s1, s2 = np.roots([a2, a1, a0])  # two distinct negative real roots for these constants
    # phi(s) = K / (s^2 (s - s1)(s - s2)) with K = Kt u / a2: residues of the double pole at 0 and the two simple poles.
    k = p.Kt * u / a2
    r0_2 = k / (s1 * s2)  # coefficient of 1/s^2 -> t
    r0_1 = k * (s1 + s2) / (s1 * s2) ** 2  # coefficient of 1/s -> 1
    r1 = k / (s1**2 * (s1 - s2))
    r2 = k / (s2**2 * (s2 - s1))
    return np.real(r0_2 * t + r0_1 + r1 * np.exp(s1 * t) + r2 * np.exp(s2 * t))


def stepped_angle(config: PlantConfig) -> np.ndarray:
    plant = config.make_plant()
    out = []
    for _ in TIMES_S:
        plant.step(U_V, 1e-3)
        out.append(plant.angle)
    return np.asarray(out)


def test_a_heavier_plant_follows_its_own_closed_form_not_the_nominal_one() -> None:
    nominal_j = NOMINAL_PARAMS["large"].J
    heavy = PlantConfig(mirror="large", friction_tc_nm=0.0, inertia_kg_m2=1.1 * nominal_j)
    angle = stepped_angle(heavy)
    expected = closed_form_angle(TIMES_S, 1.1 * nominal_j)
    np.testing.assert_allclose(angle, expected, rtol=1e-9, atol=1e-15)
    # The nominal inertia's response differs by far more than the tolerance: the parameter acts.
    nominal = closed_form_angle(TIMES_S, nominal_j)
    assert np.max(np.abs(angle - nominal)) > 1e3 * 1e-9 * np.max(np.abs(angle))
    np.testing.assert_allclose(stepped_angle(PlantConfig(mirror="large", friction_tc_nm=0.0)), nominal, rtol=1e-9, atol=1e-15)


def test_physical_parameters_default_to_the_report_and_refuse_a_stiffness_without_effect() -> None:
    assert PlantConfig(mirror="small").physics == NOMINAL_PARAMS["small"]
    assert PlantConfig(mirror="large", design="nominal", stiffness_nm_per_rad=2.0).model().params.c == 2.0
    assert PlantConfig(mirror="large", design="damped", damping_nms_per_rad=0.05).model().params.h == pytest.approx(0.5)
    with pytest.raises(ValueError, match="stiffness_nm_per_rad has no effect with design c0"):
        PlantConfig(mirror="large", stiffness_nm_per_rad=2.0)
    with pytest.raises(ValueError, match=r"inertia_kg_m2 must be a number in \(0, 1\] kg m\^2"):
        PlantConfig(mirror="large", inertia_kg_m2=0.0)


@requires_ros
def test_graph_with_a_heavier_plant_equals_the_closed_loop(tmp_path: Path) -> None:
    from scan_nodes.bag.reader import load_bag
    from scan_nodes.core.closedloop import simulate
    from scan_nodes.sim import closedloop_config, resolve_run, run_in_process

    heavy = [f"large_plant.inertia_kg_m2={1.1 * NOMINAL_PARAMS['large'].J!r}", f"small_plant.inertia_kg_m2={1.1 * NOMINAL_PARAMS['small'].J!r}"]
    run = resolve_run("section6", overrides=heavy, duration_s=0.1)
    run_in_process(run.spec, str(tmp_path / "bag"))
    bag = load_bag(tmp_path / "bag")
    ref = simulate(closedloop_config(run.spec))
    nominal = simulate(closedloop_config(resolve_run("section6", duration_s=0.1).spec))
    for mirror in ("large", "small"):
        np.testing.assert_array_equal(bag[f"/{mirror}/state"]["angle"], ref.mirrors[mirror].angle)
        np.testing.assert_array_equal(bag[f"/{mirror}/command"]["voltage"], ref.mirrors[mirror].command_voltage)
        assert not np.array_equal(ref.mirrors[mirror].angle, nominal.mirrors[mirror].angle)

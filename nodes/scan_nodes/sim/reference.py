"""The pure-Python closed loop that a graph description stands for.

:func:`closedloop_config` turns a :class:`~scan_nodes.sim.graph.GraphSpec` (the nodes'
parameters) into the :class:`~scan_nodes.core.closedloop.ScenarioConfig` of
:mod:`scan_nodes.core.closedloop`, which steps the same core objects in the same order without
ROS. The graph's recorded values must equal that loop's, value for value: the tests hold the
engine to it, and ``reproduce`` uses the loop as the fast way to run the report's experiments.
Both are built from the same configurations (:func:`scan_nodes.core.nodeparams.build_config`
of every node's parameters), so they cannot read a parameter differently.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

from scan_nodes.core.actuator import MIRRORS, NOMINAL_PARAMS
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig
from scan_nodes.core.nodeparams import build_config
from scan_nodes.sim.errors import GraphError
from scan_nodes.sim.memo import memoized, values_key


class GraphDescription(Protocol):
    """What the closed loop reads of a graph description (:class:`~scan_nodes.sim.graph.GraphSpec`
    has it). A protocol, not the class: the graph description resolves its ``auto`` leads through
    this module, so this module must not import it back."""

    @property
    def changes(self) -> tuple[str, ...]: ...

    @property
    def duration_s(self) -> float: ...

    def resolved(self) -> GraphDescription: ...

    def node_parameters(self, name: str) -> dict[str, Any]: ...

    def sensed_mirrors(self) -> tuple[str, ...]: ...

    def runner_values(self, name: str, values: Mapping[str, Any] | None = None,
                      everything: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]: ...


# Configurations by (node kind, checked values): building one checks every field against its
# declaration, and a study's points share most of their nodes' values, so each distinct node
# configuration is built once per process (they are frozen, so one object serves every loop).
_BUILT: dict[tuple[str, tuple[tuple[str, type, str], ...]], Any] = {}


def _build(kind: str, values: Mapping[str, Any]) -> Any:
    return memoized(_BUILT, values_key(kind, values), lambda: build_config(kind, values))


def closedloop_config(spec: GraphDescription) -> ScenarioConfig:
    """The core closed loop equivalent to running ``spec``'s graph (``auto`` leads resolved first)."""
    if spec.changes:
        raise GraphError(f"the core closed loop runs without scheduled changes (the nodes apply them), got {', '.join(spec.changes)}")
    spec = spec.resolved()
    demands = _build("demand_generator", spec.node_parameters("demand_generator"))
    mirrors = {}
    for mirror in MIRRORS:
        controller = _build("controller", spec.node_parameters(f"{mirror}_controller"))
        plant = _build("plant", spec.node_parameters(f"{mirror}_plant"))
        if plant.initial_angle_deg != 0.0:
            raise GraphError(
                f"{mirror}_plant.initial_angle_deg must be 0 for the core closed loop (it starts both mirrors at rest at 0), "
                f"got {plant.initial_angle_deg!r}"
            )
        physics = plant.physics
        sensing = {}
        if mirror in spec.sensed_mirrors():
            sensing = {
                "sensor": _build("sensor", spec.node_parameters(f"{mirror}_sensor")),
                "estimator": _build("estimator", spec.runner_values(f"{mirror}_estimator")),
            }
        mirrors[mirror] = MirrorScenario(
            demand=demands[mirror],
            controller=controller,
            plant_design=plant.design,
            plant_order=plant.order,
            friction_tc_nm=plant.friction_tc_nm,
            plant_period_s=plant.period_s,
            plant_physics=None if physics == NOMINAL_PARAMS[mirror] else physics,
            disturbance_sine_nm=plant.disturbance_sine_nm,
            disturbance_sine_hz=plant.disturbance_sine_hz,
            disturbance_noise_nm=plant.disturbance_noise_nm,
            plant_seed=plant.seed,
            **sensing,
        )
    geometry = _build("scan_geometry", spec.node_parameters("scan_geometry"))
    return ScenarioConfig(
        mirrors=mirrors,
        duration_s=spec.duration_s,
        scan_period_s=geometry.period_s,
        range_m=geometry.range_m,
        mirror_distance_m=geometry.mirror_distance_m,
    )

"""The pure-Python closed loop that a graph description stands for.

:func:`closedloop_config` turns a :class:`~scan_nodes.sim.graph.GraphSpec` (the nodes'
parameters) into the :class:`~scan_nodes.core.closedloop.ScenarioConfig` of
:mod:`scan_nodes.core.closedloop`, which steps the same core objects in the same order without
ROS. The graph's recorded values must equal that loop's, value for value: the tests hold the
engine to it, and ``reproduce`` uses the loop as the fast way to run the report's experiments.
Node parameter names are the core configurations' field names, so the mapping is direct.
"""

from __future__ import annotations

import dataclasses

from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import default_demand
from scan_nodes.sim.graph import GraphSpec

CONTROLLER_FIELDS = {f.name for f in dataclasses.fields(ControllerConfig)}
DEMAND_FIELDS = ("waveform", "amplitude_deg", "frequency_hz", "phase_shift_deg")
PLANT_DEFAULTS = {"design": "c0", "order": 3, "friction_tc_nm": 0.1, "period_s": 1e-3}
GEOMETRY_DEFAULTS = {"range_m": 200.0, "mirror_distance_m": 0.30, "period_s": 0.004}


def closedloop_config(spec: GraphSpec) -> ScenarioConfig:
    """The core closed loop equivalent to running ``spec``'s graph."""
    demand_params = spec.node_parameters("demand_generator")
    sample_period = float(demand_params.get("sample_period_s", 0.004))
    mirrors = {}
    for mirror in ("large", "small"):
        overrides = {f: demand_params[f"{mirror}.{f}"] for f in DEMAND_FIELDS if f"{mirror}.{f}" in demand_params}
        auto = overrides.get("phase_shift_deg") == "auto"
        if auto:
            overrides["phase_shift_deg"] = 0.0
        demand = default_demand(mirror, sample_period_s=sample_period, **overrides)
        ctl = {k: v for k, v in spec.node_parameters(f"{mirror}_controller").items() if k in CONTROLLER_FIELDS}
        plant = {**PLANT_DEFAULTS, **spec.node_parameters(f"{mirror}_plant")}
        mirrors[mirror] = MirrorScenario(
            demand=demand,
            controller=ControllerConfig(**ctl),
            plant_design=plant["design"],
            plant_order=int(plant["order"]),
            friction_tc_nm=float(plant["friction_tc_nm"]),
            plant_period_s=float(plant["period_s"]),
            auto_phase_shift=auto,
        )
    geometry = {**GEOMETRY_DEFAULTS, **spec.node_parameters("scan_geometry")}
    return ScenarioConfig(
        mirrors=mirrors,
        duration_s=spec.duration_s,
        scan_period_s=float(geometry["period_s"]),
        range_m=float(geometry["range_m"]),
        mirror_distance_m=float(geometry["mirror_distance_m"]),
    )

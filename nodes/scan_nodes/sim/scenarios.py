"""The shipped scenarios: the report's experiments (sections 4-7) as ROS 2 parameter files.

Each is ``share/scan_nodes/scenarios/<name>.yaml`` of the installed package (found through the
ament index, as ROS finds shipped configuration; see :func:`scan_nodes.sim.run.scenario_dir`).
Every scenario runs the full graph (both mirrors); a scenario about one mirror gives the other
its report demand with the same controller settings. What a file does not set keeps the nodes'
defaults, the report's reading (model-facts): ``c0`` design, 3rd-order models, one-step
prediction, ``+/- u0`` output, stick-slip plant with ``T_C = 0.1 N m``, demand sampled every
4 ms. The file format is described in :mod:`scan_nodes.sim.run`; :func:`scan_nodes.sim.run.resolve_run`
resolves a whole run (scenario, files, overrides). This module gives a scenario as it is shipped.
"""

from __future__ import annotations

from dataclasses import dataclass

from scan_nodes.sim.graph import GraphError, GraphSpec
from scan_nodes.sim.run import DEFAULT_SCENARIO, layer_files, scenario_names, scenario_path

__all__ = ["DEFAULT_SCENARIO", "Scenario", "scenario", "scenario_names"]


@dataclass(frozen=True)
class Scenario:
    """A shipped scenario: its name, description and graph (``auto`` leads not computed yet)."""

    name: str
    description: str
    spec: GraphSpec


def scenario(name: str) -> Scenario:
    """Shipped scenario ``name``, checked (GraphError if unknown or invalid)."""
    nodes, run = layer_files([(f"scenario {name}", scenario_path(name))])
    if run.get("duration_s") is None:
        raise GraphError(f"scenario {name}: no scanner_run.duration_s")
    return Scenario(name, run.get("description", ""), GraphSpec(nodes, run["duration_s"]))

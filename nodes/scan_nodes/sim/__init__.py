"""Running the node graph in simulated time: the run description, the engines, the reference loop.

``resolve_run`` (:mod:`scan_nodes.sim.run`) is the entry point: a scenario, parameter files and
``-p`` overrides resolved into one checked :class:`~scan_nodes.sim.run.RunDescription`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GraphError", "GraphSpec", "RunDescription", "closedloop_config", "resolve_run", "run_in_process"]

_LAZY = {
    "GraphError": "scan_nodes.sim.graph",
    "GraphSpec": "scan_nodes.sim.graph",
    "RunDescription": "scan_nodes.sim.run",
    "resolve_run": "scan_nodes.sim.run",
    "closedloop_config": "scan_nodes.sim.reference",
    "run_in_process": "scan_nodes.sim.inprocess",
}


def __getattr__(name: str) -> Any:
    # Imported on first use: a node executable importing scan_nodes.sim.executables need not load the rest.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'scan_nodes.sim' has no attribute {name!r}")

"""Which processes a run of the graph starts: one description for ``--processes`` and the launch file.

:func:`launch_plan` lists, in graph order, each node a multi-process run starts: its executable
of ``scan_nodes``, its name, its namespace and the ``--ros-args`` it gets, exactly as ``ros2 run
scan_nodes <exe> --ros-args ...`` would pass them. ``./scanner sim --processes``
(:mod:`scan_nodes.sim.multiprocess`) starts these, and ``ros2 launch scan_nodes
scanner.launch.py`` (``launch/scanner.launch.py``) turns each into a ``launch_ros`` ``Node``
through :func:`plan_for_launch`, so both start the same nodes with the same names, namespaces
and parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from scan_nodes.sim.graph import GraphSpec

__all__ = ["NodeLaunch", "launch_plan", "plan_for_launch"]


@dataclass(frozen=True)
class NodeLaunch:
    """One node process: ``<prefix>/lib/scan_nodes/<executable> *arguments``."""

    executable: str
    name: str
    namespace: str  # "" for the root
    arguments: tuple[str, ...]  # "--ros-args", "-r", "__node:=<name>", ...: as ros2 run passes them


def launch_plan(spec: GraphSpec, bag_path: str | None = None, *, use_sim_time: bool = True) -> list[NodeLaunch]:
    """The nodes of ``spec``'s graph to start, in graph order (the recorder only with ``bag_path``).

    ``use_sim_time=False`` (launch files only) runs the nodes on the wall clock: a multi-process
    run gives them its simulated clock.
    """
    plan = []
    for name, executable in spec.node_order():
        if executable == "recorder" and bag_path is None:
            continue
        extra: dict[str, object] = {"bag_path": str(bag_path)} if executable == "recorder" else {}
        if not use_sim_time:
            extra["use_sim_time"] = False
        plan.append(NodeLaunch(executable, name, spec.namespace, tuple(spec.ros_args(name, extra=extra or None))))
    return plan


def plan_for_launch(
    scenario: str, params_file: str = "", namespace: str = "", bag: str = "", use_sim_time: bool = True
) -> list[NodeLaunch]:
    """The plan of ``ros2 launch scan_nodes scanner.launch.py scenario:=NAME [params_file:=F]
    [namespace:=NS] [bag:=DIR] [use_sim_time:=false]``: the run resolved as ``./scanner sim`` resolves it.

    Raises :class:`~scan_nodes.sim.errors.GraphError` naming what is wrong (a scenario, file or value).
    """
    from scan_nodes.sim.run import resolve_run

    files: Sequence[str | Path] = (params_file,) if params_file else ()
    run = resolve_run(scenario or None, files, namespace=namespace or None)
    return launch_plan(run.spec, bag or None, use_sim_time=use_sim_time)

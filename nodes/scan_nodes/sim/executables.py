"""The node executables' entry points: a node spins on its own, or in the simulation's lockstep.

``ros2 run scan_nodes <exe>`` runs these (``setup.py`` console scripts). Started by
``./scanner sim --processes`` (the environment variable
:data:`~scan_nodes.sim.lockstep.LOCKSTEP_ENV` names the coordinator's socket), the node is
handed to :class:`~scan_nodes.sim.lockstep.LockstepWorker` instead of ``rclpy.spin``. The entry
points live here, above the nodes, so that no node imports the simulation (layers: core < bag
< nodes < sim); each node module's own ``main`` spins plainly. Only the node's own module is
imported, so a recorder does not load the solver.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from rclpy.node import Node

from scan_nodes.sim.lockstep import LockstepWorker, lockstep_channel_from_env


def _spin_for_environment() -> Callable[[Node], None] | None:
    channel = lockstep_channel_from_env()
    if channel is None:
        return None
    return lambda node: LockstepWorker(node, channel).run()


def run_executable(executable: str, args: list[str] | None = None) -> int:
    """Run node executable ``executable`` of scan_nodes (``scan_nodes.nodes.<executable>.main``),
    in lockstep when the simulation started it."""
    return importlib.import_module(f"scan_nodes.nodes.{executable}").main(args, spin=_spin_for_environment())


def demand_generator(args: list[str] | None = None) -> int:
    return run_executable("demand_generator", args)


def controller(args: list[str] | None = None) -> int:
    return run_executable("controller", args)


def plant(args: list[str] | None = None) -> int:
    return run_executable("plant", args)


def scan_geometry(args: list[str] | None = None) -> int:
    return run_executable("scan_geometry", args)


def recorder(args: list[str] | None = None) -> int:
    return run_executable("recorder", args)


def sensor(args: list[str] | None = None) -> int:
    return run_executable("sensor", args)


def estimator(args: list[str] | None = None) -> int:
    return run_executable("estimator", args)

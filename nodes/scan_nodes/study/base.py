"""A study's base run: the scenario or parameter file under ``base:``, with a point's overrides.

Every run of this package is resolved by :func:`scan_nodes.sim.run.resolve_run`, exactly as
``./scanner sim`` resolves it (the same files, the same ``-p`` texts, the same checks).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from scan_nodes.core.plant import PlantConfig
from scan_nodes.sim.run import RunDescription, resolve_run


def resolve_base(base: str, overrides: Sequence[str] = (), duration_s: float | None = None, *,
                 describe: bool = True) -> RunDescription:
    """The run of ``base`` (a scenario name or a parameter file) with ``overrides`` (``node.param=value``
    texts) and ``duration_s``; raises ``GraphError`` (a ValueError) with a one-line message.
    ``describe=False``: without the parameter file a bag stores (see :func:`resolve_run`)."""
    return resolve_run(scenario=base, overrides=tuple(overrides), duration_s=duration_s, describe=describe)


def nominal_value(node: str, param: str, declared: Any) -> float | None:
    """The nominal value of ``node.param`` for a relative distribution: the value the node holds
    (the base's, or its default), or, for a plant's physical constant left unset, the report's
    section-3 value for that mirror."""
    if isinstance(declared, (int, float)) and not isinstance(declared, bool):
        return float(declared)
    if declared is None and node.endswith("_plant"):
        value = PlantConfig.report_defaults(node.split("_", 1)[0]).get(param)
        return None if value is None else float(value)
    return None

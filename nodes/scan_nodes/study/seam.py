"""The seam to the validated run description (issue 8): base run + overrides + duration -> a graph.

``scan_nodes.sim.resolve_run(scenario=None, params_files=(), overrides=(), duration_s=None)``
(issue 8) resolves a scenario or parameter files, ``node.param=value`` overrides and a duration
into one validated run description with ``.spec``. Until it exists, :func:`_resolve_run` does
the same with today's API, for scenario names only. Everything in this package resolves runs
through :func:`resolve_run` here, so replacing the fallback is a one-place change.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from scan_nodes.sim.graph import GraphSpec


@dataclass(frozen=True)
class _RunDescription:
    """The part of issue 8's run description this package uses."""

    name: str
    spec: GraphSpec

    @property
    def duration_s(self) -> float:
        return self.spec.duration_s


# TODO(issue 8): delete when scan_nodes.sim.resolve_run lands (it also takes parameter files as base).
def _resolve_run(scenario: str | None = None, params_files: Sequence[str] = (), overrides: Sequence[str] = (),
                 duration_s: float | None = None) -> Any:
    """Scenario ``scenario`` with ``overrides`` (``node.param=value`` texts) and ``duration_s``."""
    from scan_nodes.sim.graph import GraphError, parse_override
    from scan_nodes.sim.scenarios import scenario as named_scenario

    if params_files:
        raise GraphError("a parameter file as base needs the run description of issue 8; give a scenario name")
    base = named_scenario(scenario or "")
    merged: dict[str, dict[str, Any]] = defaultdict(dict)
    for text in overrides:
        node, param, value = parse_override(text)
        merged[node][param] = value
    return _RunDescription(base.name, base.spec.with_overrides(merged, duration_s))


def resolve_run(base: str, overrides: Sequence[str] = (), duration_s: float | None = None) -> Any:
    """The run description of scenario ``base`` with ``overrides``; raises ``GraphError`` (a ValueError)."""
    try:
        from scan_nodes.sim import resolve_run as resolve  # issue 8's, once it exists
    except ImportError:
        resolve = _resolve_run
    return resolve(scenario=base, overrides=tuple(overrides), duration_s=duration_s)


def nominal_value(node: str, param: str, declared: Any) -> float | None:
    """The nominal value of ``node.param`` for a relative distribution: the value the node holds
    (the base's, or its default), or, for a plant's physical constant left at its default, the
    report's section-3 value for that mirror (issue 10, item 5: declared as 'unset' there)."""
    if isinstance(declared, (int, float)) and not isinstance(declared, bool):
        return float(declared)
    if declared is None and node.endswith("_plant"):
        try:  # issue 10, item 5's table of the plant's physical constants, once it exists
            from scan_nodes.core.plant import PlantConfig
        except ImportError:
            return None
        value = PlantConfig.report_defaults(node.split("_", 1)[0]).get(param)
        return None if value is None else float(value)
    return None

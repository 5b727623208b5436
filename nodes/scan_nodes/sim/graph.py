"""The scanner's node graph: which nodes, in which order, with which arguments.

A graph is described once, as the ``--ros-args`` each node gets, exactly as ``ros2 run`` (or
a launch file) would pass them; the in-process engine builds the nodes from the same
arguments, so in-process and multi-process runs parse the same parameters the same way.

The order of :data:`NODE_ORDER` is the order of the lockstep: in a step, a node sees what the
nodes before it published in that step (see :mod:`scan_nodes.sim.engine`). Demand and plants
come before the controllers, so a controller at ``t_k`` measures ``x(t_k)`` and the latest
demand sample; the plants take the controllers' commands of ``t_k`` into effect from ``t_k``
in the next step; geometry and the recorder come last and see everything.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import reduce
from typing import Any

# (node name, executable in scan_nodes)
NODE_ORDER: tuple[tuple[str, str], ...] = (
    ("demand_generator", "demand_generator"),
    ("large_plant", "plant"),
    ("small_plant", "plant"),
    ("large_controller", "controller"),
    ("small_controller", "controller"),
    ("scan_geometry", "scan_geometry"),
    ("recorder", "recorder"),
)
NODE_NAMES = tuple(name for name, _ in NODE_ORDER)
EXECUTABLES = dict(NODE_ORDER)

# Parameters that set a node's timer period, and their defaults in the nodes.
PERIOD_PARAMETERS: dict[str, tuple[str, float]] = {
    "demand_generator": ("sample_period_s", 0.004),
    "large_plant": ("period_s", 1e-3),
    "small_plant": ("period_s", 1e-3),
    "large_controller": ("control_period_s", 1e-3),
    "small_controller": ("control_period_s", 1e-3),
    "scan_geometry": ("period_s", 0.004),
}


class GraphError(ValueError):
    """A graph description that cannot run (unknown node, inconsistent periods)."""


def format_value(value: Any) -> str:
    """A parameter value as ``-p name:=value`` text (YAML, as ros2 parses it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        return text if any(c in text for c in ".eEn") else text + ".0"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, str):
        # Quote strings that YAML would read as another type.
        plain = value and all(c.isalnum() or c in "._/-" for c in value)
        if plain and value.lower() not in ("true", "false", "yes", "no", "on", "off", "null", "~"):
            try:
                float(value)
            except ValueError:
                return value
        return "'" + value.replace("'", "''") + "'"
    return str(value)


@dataclass(frozen=True)
class GraphSpec:
    """Parameters of every node of the graph, and how long to run it."""

    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    duration_s: float = 1.0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.parameters) - set(NODE_NAMES))
        if unknown:
            raise GraphError(f"unknown node(s) {', '.join(unknown)}; the graph's nodes are {', '.join(NODE_NAMES)}")
        if not (isinstance(self.duration_s, (int, float)) and math.isfinite(self.duration_s) and self.duration_s > 0):
            raise GraphError(f"duration must be > 0 s, got {self.duration_s!r}")

    def node_parameters(self, name: str) -> dict[str, Any]:
        params = dict(self.parameters.get(name, {}))
        if name.startswith(("large_", "small_")):
            params.setdefault("mirror", name.split("_", 1)[0])
        if name == "demand_generator":
            # An automatic phase lead is computed for the loop this graph actually runs.
            for mirror in ("large", "small"):
                if params.get(f"{mirror}.phase_shift_deg") == "auto":
                    controller = self.parameters.get(f"{mirror}_controller", {})
                    plant = self.parameters.get(f"{mirror}_plant", {})
                    for key, value in (
                        ("auto_control_period_s", controller.get("control_period_s", PERIOD_PARAMETERS[f"{mirror}_controller"][1])),
                        ("auto_u0_v", controller.get("u0_v")),
                        ("auto_design", controller.get("design")),
                        ("auto_friction_tc_nm", plant.get("friction_tc_nm")),
                    ):
                        if value is not None:
                            params.setdefault(f"{mirror}.{key}", value)
        return params

    def ros_args(self, name: str, *, extra: Mapping[str, Any] | None = None) -> list[str]:
        """The ``--ros-args`` of node ``name``, as ``ros2 run scan_nodes <exe>`` would get them."""
        args = ["--ros-args", "-r", f"__node:={name}", "-p", "use_sim_time:=true"]
        for key, value in {**self.node_parameters(name), **(extra or {})}.items():
            args += ["-p", f"{key}:={format_value(value)}"]
        return args

    def periods_ns(self) -> dict[str, int]:
        """Timer period of every timed node, in integer nanoseconds."""
        periods = {}
        for name, (param, default) in PERIOD_PARAMETERS.items():
            value = self.node_parameters(name).get(param, default)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
                raise GraphError(f"{name}.{param} must be a number > 0 s, got {value!r}")
            periods[name] = int(round(float(value) * 1e9))
        return periods

    def step_ns(self) -> int:
        """The engine's step: the greatest common divisor of every period (usually the smallest)."""
        periods = self.periods_ns()
        step = reduce(math.gcd, periods.values())
        if step < min(periods.values()):
            detail = ", ".join(f"{n}: {p * 1e-9:g} s" for n, p in periods.items())
            raise GraphError(f"every period must be a multiple of the smallest one ({detail})")
        return step

    def n_steps(self) -> int:
        """Steps from t = 0 to the duration, both ends included."""
        return int(round(self.duration_s * 1e9)) // self.step_ns() + 1

    def with_overrides(self, overrides: Mapping[str, Mapping[str, Any]], duration_s: float | None = None) -> GraphSpec:
        merged = {name: dict(self.parameters.get(name, {})) for name in NODE_NAMES}
        for name, params in overrides.items():
            if name not in merged:
                raise GraphError(f"unknown node {name!r} in an override; the graph's nodes are {', '.join(NODE_NAMES)}")
            merged[name].update(params)
        return GraphSpec({k: v for k, v in merged.items() if v}, self.duration_s if duration_s is None else duration_s)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``node.param=value`` (``value`` as YAML) -> ``(node, param, value)``."""
    import yaml

    key, sep, raw = text.partition("=")
    node, dot, param = key.partition(".")
    if not sep or not dot or not param:
        raise GraphError(f"-p takes node.param=value (e.g. large_controller.u0_v=10), got {text!r}")
    if node not in NODE_NAMES:
        raise GraphError(f"-p {text!r}: unknown node {node!r}; the graph's nodes are {', '.join(NODE_NAMES)}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise GraphError(f"-p {text!r}: value is not valid YAML ({exc})") from None
    return node, param, value

"""The parameter table of every node kind of the scanner graph, and the configurations built from it.

Each node kind's parameters are the fields of a core configuration (:func:`node_params`):

- ``controller``: :class:`~scan_nodes.core.controller.ControllerConfig`;
- ``plant``: :class:`~scan_nodes.core.plant.PlantConfig` (physical defaults: the report's for the
  plant's mirror);
- ``demand_generator``: ``sample_period_s`` and, per mirror, ``<mirror>.<field>`` of
  :class:`~scan_nodes.core.demand.DemandConfig` (defaults: the report's demands);
- ``scan_geometry``: :class:`~scan_nodes.core.geometry.GeometryConfig`;
- ``recorder``: :class:`RecorderConfig`;
- ``sensor``: :class:`~scan_nodes.core.sensor.SensorConfig`;
- ``estimator``: :class:`~scan_nodes.core.estimator.EstimatorConfig`.

:func:`build_config` turns checked values into that configuration, so the nodes, the run
description and the pure closed loop all read one table. No ROS import here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from .actuator import MIRRORS
from .params import STRING_LIST, Param, ParameterError, check_declared, declared, param, parse_scalar
from .topics import CLOCK_TOPIC, GRAPH_RELATIVE_TOPICS, SENSING_TOPICS, mirror_topic, sensing_topic

# Each kind's configuration module is imported when that kind is asked for: a node loads only
# its own (and none of them imports numba before its first step: scan_nodes.core._deferred).

__all__ = [
    "DEMAND_FIELDS", "GRAPH_TOPICS", "RECORDABLE_TOPICS", "ROS_TOPICS", "SENSING_TOPICS", "RUN_CUSTOM_DATA_KEY", "RUN_NAMESPACE_KEY",
    "NODE_KINDS", "TIMER_PERIOD", "RecorderConfig", "SCHEDULED_CHANGES",
    "build_config", "mirror_topic", "node_params", "parse_change", "recorded_topic_name", "runtime_params", "sensing_topic",
]

NODE_KINDS = ("demand_generator", "plant", "controller", "scan_geometry", "recorder", "sensor", "estimator")
# The parameter that sets each timed node kind's timer period (the recorder has no timer).
TIMER_PERIOD = {"demand_generator": "sample_period_s", "plant": "period_s", "controller": "control_period_s", "scan_geometry": "period_s",
                "sensor": "period_s", "estimator": "period_s"}
DEMAND_FIELDS = ("waveform", "amplitude_deg", "frequency_hz", "phase_shift_deg")  # per mirror


# Where a bag keeps the parameter file of the run that recorded it (rosbag2 metadata.yaml custom_data).
RUN_CUSTOM_DATA_KEY = "scanner.run"
# ... and the namespace its graph ran under ("/" for none), so that readers find the topics under it.
RUN_NAMESPACE_KEY = "scanner.namespace"
# Chunk compressions of the recorded MCAP files (names as rosbag2 gives them); none is rosbag2's default.
BAG_COMPRESSIONS = ("none", "zstd", "lz4")
DEFAULT_BAG_COMPRESSION = "none"

# Every topic of the graph as the nodes name it (relative to the run's namespace), and /clock.
GRAPH_TOPICS: tuple[str, ...] = (CLOCK_TOPIC, *GRAPH_RELATIVE_TOPICS)
# The graph's topics with a leading '/', as files written before namespaces name them: the
# recorder takes each as the graph topic it names (under the run's namespace).
_LEGACY_TOPICS = tuple(f"/{t}" for t in GRAPH_RELATIVE_TOPICS)


def recorded_topic_name(name: str) -> str:
    """A ``recorder.topics`` entry as the recorder subscribes to it: ``/large/state`` -> ``large/state``."""
    return name[1:] if name in _LEGACY_TOPICS else name
# The standard topics of every ROS 2 graph: the nodes' log messages and their parameter changes.
# Recordable (recorder.topics), not recorded by default.
ROS_TOPICS: tuple[str, ...] = ("/rosout", "/parameter_events")
# The measurement and estimate of a mirror are recorded when the run has its sensing nodes.
RECORDABLE_TOPICS: tuple[str, ...] = (*GRAPH_TOPICS, *SENSING_TOPICS, *ROS_TOPICS)


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder node's parameters."""

    bag_path: str = param("", "directory of the bag to create (must not exist)", set_by_runner=True)
    topics: tuple[str, ...] = param(GRAPH_TOPICS, "topics to record, relative to the run's namespace (default: every topic "
                                    "of the graph and /clock; a run adds the measurement and estimate of a mirror whose "
                                    "controller reads the estimate; /rosout and /parameter_events too when named)",
                                    type=STRING_LIST, choices=(*RECORDABLE_TOPICS, *_LEGACY_TOPICS))
    compression: str = param(DEFAULT_BAG_COMPRESSION, "chunk compression of the bag (none as rosbag2, zstd, lz4)", choices=BAG_COMPRESSIONS)
    run_description: str = param("", f"the resolved run (a parameter file's text), stored in the bag: an MCAP metadata record "
                                     f"and metadata.yaml custom_data, both {RUN_CUSTOM_DATA_KEY!r}", set_by_runner=True)

    def __post_init__(self) -> None:
        check_declared(self)  # the bounds are the parameter table's


# Scheduled changes of a node's runtime parameters, each "T_S name=value" (from the run
# description's scanner_run.changes): applied at the node's first instant at or after T_S.
SCHEDULED_CHANGES = Param(
    "scheduled_changes", STRING_LIST, (),
    "changes of this node's runtime parameters at simulated instants, each 'T_S name=value'", set_by_runner=True,
)
_CHANGE = re.compile(r"\s*(\S+)\s+([^=\s]+)\s*=\s*(.*?)\s*")


def parse_change(text: str) -> tuple[float, str, Any]:
    """``"0.5 u0_v=10.0"`` -> ``(0.5, "u0_v", 10.0)`` (the value typed as rcl types it)."""
    match = _CHANGE.fullmatch(text)
    t = parse_scalar(match.group(1)) if match else None
    if match is None or isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0.0:
        raise ParameterError(f"a scheduled change is 'T_S name=value' with T_S >= 0 s (e.g. '0.5 u0_v=10.0'), got {text!r}")
    return float(t), match.group(2), parse_scalar(match.group(3))


def runtime_params(kind: str) -> dict[str, Param]:
    """The parameters of node kind ``kind`` that may change while it runs."""
    return {p.name: p for p in node_params(kind) if not p.read_only}


def node_params(kind: str, mirror: str | None = None) -> tuple[Param, ...]:
    """The parameters of node kind ``kind`` in declaration order.

    ``mirror``: the plant's mirror, for the defaults of its physical parameters (without it they
    are ``None``: declare ``mirror`` first, then ask again).
    """
    if kind == "controller":
        from .controller import ControllerConfig

        return (*declared(ControllerConfig), SCHEDULED_CHANGES)
    if kind == "plant":
        from .plant import PHYSICS_FIELDS, PlantConfig

        params = declared(PlantConfig)
        if mirror is None:
            return params
        defaults = PlantConfig.report_defaults(mirror)
        return tuple(p.with_default(defaults[p.name]) if p.name in PHYSICS_FIELDS else p for p in params)
    if kind == "demand_generator":
        from .demand import REPORT_DEMANDS, DemandConfig

        fields = {p.name: p for p in declared(DemandConfig)}
        out = [fields["sample_period_s"]]
        for m in MIRRORS:
            for name in DEMAND_FIELDS:
                p = fields[name]
                out.append(replace(p, name=f"{m}.{name}", default=REPORT_DEMANDS[m].get(name, p.default),
                                   description=f"{m} mirror: {p.description}"))
        return (*out, SCHEDULED_CHANGES)
    if kind == "scan_geometry":
        from .geometry import GeometryConfig

        return declared(GeometryConfig)
    if kind == "recorder":
        return declared(RecorderConfig)
    if kind == "sensor":
        from .sensor import SensorConfig

        return declared(SensorConfig)
    if kind == "estimator":
        from .estimator import EstimatorConfig

        return declared(EstimatorConfig)
    raise ValueError(f"unknown node kind {kind!r}; the kinds are {', '.join(NODE_KINDS)}")


def build_config(kind: str, values: Mapping[str, Any]) -> Any:
    """The configuration of a ``kind`` node from its checked ``values`` (every parameter of the kind).

    Returns a ControllerConfig, a PlantConfig, ``{mirror: DemandConfig}``, a GeometryConfig or a
    RecorderConfig; a rule between parameters that does not hold raises :class:`ParameterError`.
    """
    values = {k: v for k, v in values.items() if k != SCHEDULED_CHANGES.name}  # the node applies those itself
    try:
        if kind == "controller":
            from .controller import ControllerConfig

            return ControllerConfig(**values)
        if kind == "plant":
            from .plant import PlantConfig

            return PlantConfig(**values)
        if kind == "demand_generator":
            from .demand import DemandConfig

            demands = {}
            for m in MIRRORS:
                try:
                    demands[m] = DemandConfig(**{f: values[f"{m}.{f}"] for f in DEMAND_FIELDS}, sample_period_s=values["sample_period_s"])
                except ValueError as exc:
                    raise ParameterError(f"{m}.{exc}") from None
            return demands
        if kind == "scan_geometry":
            from .geometry import GeometryConfig

            return GeometryConfig(**values)
        if kind == "recorder":
            return RecorderConfig(**{**values, "topics": tuple(values["topics"])})
        if kind == "sensor":
            from .sensor import SensorConfig

            return SensorConfig(**values)
        if kind == "estimator":
            from .estimator import EstimatorConfig

            return EstimatorConfig(**values)
    except ParameterError:
        raise
    except (TypeError, ValueError) as exc:
        raise ParameterError(str(exc)) from None
    raise ValueError(f"unknown node kind {kind!r}; the kinds are {', '.join(NODE_KINDS)}")

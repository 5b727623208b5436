"""One validated description of a run: scenario, parameter files and ``-p`` overrides, resolved.

:func:`resolve_run` layers, later winning: the scenario's shipped file (or any parameter file
given as the scenario), then each ``params_files`` entry, then each ``overrides`` text
(``node.param=value``, as ``-p`` takes them), then ``duration_s``. Every name and value is
checked against the core's parameter table before anything runs (:class:`~scan_nodes.sim.graph.GraphSpec`),
and automatic phase leads are computed; the result, a :class:`RunDescription`, carries the
:class:`~scan_nodes.sim.graph.GraphSpec` the engines and :func:`~scan_nodes.sim.reference.closedloop_config`
take, and :meth:`RunDescription.to_yaml` writes it back as one parameter file holding every
parameter of every node: running that file gives the same run, value for value.

The run's own settings live in the same file under the node name ``scanner_run``, which no
node has (rcl keeps parameters of every node name, so the file still serves ``ros2 run``)::

    scanner_run:
      ros__parameters:
        description: "my experiment"
        duration_s: 2.0

A block ``/**`` applies to every node that has the parameter (a parameter no node has is refused).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from scan_nodes.core.nodeparams import RUN_CUSTOM_DATA_KEY
from scan_nodes.core.params import FLOAT, STRING, STRING_LIST, Param, ParameterError, did_you_mean
from scan_nodes.sim.graph import (
    MAX_DURATION_S,
    NODE_NAMES,
    RUN_NODE,
    GraphError,
    GraphSpec,
    check_namespace,
    graph_params,
    parse_override,
)
from scan_nodes.sim.paramfile import (
    WILDCARD,
    ParamFileError,
    dump_param_yaml,
    load_param_file,
    parse_param_yaml,
)

__all__ = [
    "DEFAULT_SCENARIO", "RUN_PARAMS", "RunDescription", "layer_files", "recorded_run", "resolve_run", "stored_run", "scenario_dir", "scenario_names", "scenario_path",
]

DEFAULT_SCENARIO = "section7.2"
PACKAGE = "scan_nodes"
SCENARIO_SUFFIX = ".yaml"

# The parameters of the run itself (block ``scanner_run``).
RUN_PARAMS: tuple[Param, ...] = (
    Param("name", STRING, "", "the run's name (default: the scenario's, or the first file's stem)"),
    Param("description", STRING, "", "what the run is, in one line"),
    Param("duration_s", FLOAT, None, "simulated time", unit="s", low=0.0, high=MAX_DURATION_S, low_open=True),
    Param("sources", STRING_LIST, None, "what the run was resolved from (scenario, files, -p overrides), for the record"),
    Param("changes", STRING_LIST, None, "runtime parameters changed at simulated instants, each 'T_S node.param=value'"),
    Param("namespace", STRING, "", "the ROS namespace of every node and topic of the run (e.g. /sc1; default: none)"),
)
_RUN_BY_NAME = {p.name: p for p in RUN_PARAMS}


def scenario_dir() -> Path:
    """The folder of the shipped scenario files: ``share/scan_nodes/scenarios`` of the installed package."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # no ROS environment
        installed = None
    else:
        try:
            installed = Path(get_package_share_directory(PACKAGE)) / "scenarios"
        except (PackageNotFoundError, OSError, ValueError):
            installed = None
    if installed is not None and installed.is_dir():
        return installed
    # A source checkout without an install: sim/run.py -> sim -> scan_nodes -> nodes (the package's folder).
    return Path(__file__).resolve().parents[2] / "scenarios"


def scenario_names() -> list[str]:
    """Names of the shipped scenarios, sorted."""
    return sorted(p.name.removesuffix(SCENARIO_SUFFIX) for p in scenario_dir().glob(f"*{SCENARIO_SUFFIX}"))


def scenario_path(name: str) -> Path:
    """The shipped file of scenario ``name``; GraphError naming the closest ones if there is none."""
    path = scenario_dir() / f"{name}{SCENARIO_SUFFIX}"
    if not path.is_file():
        raise GraphError(f"unknown scenario {name!r}{did_you_mean(name, scenario_names())} ('./scanner sim --list' lists them)")
    return path


@dataclass(frozen=True)
class RunDescription:
    """A run, fully resolved and checked: its graph spec (every parameter, leads as numbers) and its record."""

    name: str
    description: str
    spec: GraphSpec
    sources: tuple[str, ...] = ()
    auto_leads_deg: Mapping[str, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.spec.duration_s

    def to_yaml(self) -> str:
        """The run as one ROS 2 parameter file: every parameter of every node, defaults included."""
        run: dict[str, Any] = {"name": self.name, "description": self.description, "duration_s": self.duration_s}
        if self.sources:
            run["sources"] = list(self.sources)
        if self.spec.changes:
            run["changes"] = list(self.spec.changes)
        if self.spec.namespace:
            run["namespace"] = self.spec.namespace
        nodes: dict[str, Mapping[str, Any]] = {RUN_NODE: run}
        for name in self.spec.active_nodes():  # a sensing node only in a run that has it
            nodes[name] = {p.name: self.spec.parameters[name][p.name] for p in graph_params(name)}
        comments = {
            "demand_generator": {f"{m}.phase_shift_deg": "auto: the lead this loop needs, computed for this run"
                                 for m in self.auto_leads_deg},
        }
        header = (
            f"Run {self.name}: every parameter of every node, resolved by ./scanner sim.\n"
            "'./scanner sim --params-file FILE' runs it again, value for value."
        )
        return dump_param_yaml(nodes, header, comments)


def _is_file(text: str) -> bool:
    return text.endswith((".yaml", ".yml")) or "/" in text or Path(text).is_file()


def _layer(
    blocks: Mapping[str, Mapping[str, Any]], source: str, node_values: dict[str, dict[str, Any]], run: dict[str, Any]
) -> None:
    """Apply one file's blocks to ``node_values`` and ``run`` (names checked here, values by GraphSpec)."""
    for node, params in blocks.items():
        if node == RUN_NODE:
            for key, value in params.items():
                p = _RUN_BY_NAME.get(key)
                if p is None:
                    raise GraphError(f"{source}: unknown parameter {RUN_NODE}.{key}{did_you_mean(key, _RUN_BY_NAME)}")
                try:
                    run[key] = p.check(value, label=f"{source}: {RUN_NODE}.{key}")
                except ParameterError as exc:
                    raise GraphError(str(exc)) from None
        elif node == WILDCARD:
            for key, value in params.items():
                takers = [n for n in NODE_NAMES if any(p.name == key for p in graph_params(n))]
                if not takers:
                    raise GraphError(f"{source}: {WILDCARD}.{key}: no node of the graph has a parameter {key}")
                for n in takers:
                    node_values[n][key] = value
        elif node not in NODE_NAMES:
            known = (*NODE_NAMES, RUN_NODE, WILDCARD)
            hint = did_you_mean(node, known) or f"; the graph's nodes are {', '.join(NODE_NAMES)}"
            raise GraphError(f"{source}: unknown node {node}{hint}")
    for node, params in blocks.items():
        if node in NODE_NAMES:
            node_values[node].update(params)


def layer_files(
    layers: Sequence[tuple[str, Path | Mapping[str, Mapping[str, Any]]]], overrides: Sequence[str] = ()
) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """``({node: {param: value}}, {run setting: value})`` of parameter files ``(label, path)`` (or
    ``(label, blocks)`` already parsed) and ``-p`` texts, later ones winning; names are checked here,
    values when a GraphSpec is built."""
    node_values: dict[str, dict[str, Any]] = {n: {} for n in NODE_NAMES}
    run: dict[str, Any] = {}
    for label, source in layers:
        try:
            blocks = source if isinstance(source, Mapping) else load_param_file(source)
        except ParamFileError as exc:
            raise GraphError(str(exc)) from None
        _layer(blocks, label, node_values, run)
    for text in overrides:
        node, param, value = parse_override(text)
        _layer({node: {param: value}}, f"-p {text}", node_values, run)
    return node_values, run


def resolve_run(
    scenario: str | None = None,
    params_files: Sequence[str | Path] = (),
    overrides: Sequence[str] = (),
    duration_s: float | None = None,
    namespace: str | None = None,
    *,
    describe: bool = True,
) -> RunDescription:
    """The run described by ``scenario`` (a shipped scenario's name, or a parameter file), then
    ``params_files``, then ``overrides``, ``duration_s`` and ``namespace``, checked and resolved (see
    the module docstring).

    ``describe=False`` leaves the spec's ``run_description`` (the parameter file the recorder
    stores in a bag) empty: a caller that records nothing (a study's check of its points, a
    point of the pure loop) saves writing it, the larger part of resolving a run once the
    nodes' checks are cached. Every check is made either way.

    Without a scenario and files, the default scenario. Raises :class:`GraphError` (a ValueError)
    with a one-line message naming what is wrong and what is allowed.
    """
    if scenario is None and not params_files:
        scenario = DEFAULT_SCENARIO
    layers: list[tuple[str, Path]] = []
    sources: list[str] = []
    name = ""
    if scenario is not None:
        if _is_file(str(scenario)):
            layers.append((str(scenario), Path(scenario)))
            sources.append(f"file {scenario}")
            name = Path(scenario).stem
        else:
            layers.append((f"scenario {scenario}", scenario_path(str(scenario))))
            sources.append(f"scenario {scenario}")
            name = str(scenario)
    for path in params_files:
        layers.append((str(path), Path(path)))
        sources.append(f"file {path}")
        name = name or Path(path).stem
    return _resolve(layers, sources, name, overrides, duration_s, namespace, describe=describe)


def recorded_run(bag_path: str | Path, overrides: Sequence[str] = (), duration_s: float | None = None) -> RunDescription:
    """The run that recorded the bag at ``bag_path`` (its stored parameter file, :func:`stored_run`),
    with ``overrides`` and ``duration_s`` layered over it as :func:`resolve_run` does."""
    label = f"the run stored in {bag_path}"
    try:
        blocks = parse_param_yaml(stored_run(bag_path), label)
    except ParamFileError as exc:
        raise GraphError(str(exc)) from None
    run = blocks.get(RUN_NODE, {})
    # The stored file is already resolved: its own record of sources is replaced by this one.
    run.pop("sources", None)
    return _resolve([(label, blocks)], [f"bag {bag_path}"], str(run.get("name") or Path(bag_path).name), overrides, duration_s)


def _resolve(
    layers: Sequence[tuple[str, Path | Mapping[str, Mapping[str, Any]]]],
    sources: list[str],
    name: str,
    overrides: Sequence[str],
    duration_s: float | None,
    namespace: str | None = None,
    *,
    describe: bool = True,
) -> RunDescription:
    node_values, run = layer_files(layers, overrides)
    sources = [*sources, *(f"-p {text}" for text in overrides)]
    if duration_s is not None:
        try:
            run["duration_s"] = _RUN_BY_NAME["duration_s"].check(duration_s, label="duration")
        except ParameterError as exc:
            raise GraphError(str(exc)) from None
    if run.get("duration_s") is None:
        raise GraphError(f"the run has no duration: give --duration S or {RUN_NODE}.duration_s in a parameter file")
    if namespace is not None:
        run["namespace"] = check_namespace(namespace, "--namespace")
    spec = GraphSpec(node_values, run["duration_s"], tuple(run.get("changes") or ()),
                     namespace=check_namespace(run.get("namespace", ""), f"{RUN_NODE}.namespace"))
    description = RunDescription(
        name=run.get("name") or name,
        description=run.get("description", ""),
        spec=spec.resolved(),
        sources=tuple(sources),
        auto_leads_deg=spec.auto_leads_deg(),
    )
    if not describe:
        return description
    # The recorder stores the resolved file in the bag, so the bag says how to run it again.
    return dataclasses.replace(description, spec=dataclasses.replace(description.spec, run_description=description.to_yaml()))


def stored_run(bag_path: str | Path) -> str:
    """The parameter file of the run that recorded the bag at ``bag_path``.

    Read from the bag's MCAP metadata record (written when the recording starts, so a bag whose
    recorder was killed keeps it), else from ``custom_data`` of its ``metadata.yaml``.
    """
    from scan_nodes.bag.errors import BagError
    from scan_nodes.bag.metadata import bag_run_metadata

    try:
        text = bag_run_metadata(bag_path).get(RUN_CUSTOM_DATA_KEY)
    except BagError as exc:
        raise GraphError(f"cannot read the run of bag {str(bag_path)!r}: {exc}") from None
    if text is None:
        metadata = Path(bag_path) / "metadata.yaml"
        try:
            info = yaml.safe_load(metadata.read_text(encoding="utf-8"))
            text = (((info or {}).get("rosbag2_bagfile_information") or {}).get("custom_data") or {}).get(RUN_CUSTOM_DATA_KEY)
        except (OSError, yaml.YAMLError, AttributeError):
            text = None
    if not isinstance(text, str):
        raise GraphError(f"bag {str(bag_path)!r} holds no run description (no {RUN_CUSTOM_DATA_KEY!r} metadata)")
    return text

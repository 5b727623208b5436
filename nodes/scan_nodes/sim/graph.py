"""The scanner's node graph: which nodes, in which order, with which arguments.

A graph is described once, as the ``--ros-args`` each node gets, exactly as ``ros2 run`` (or
a launch file) would pass them; the in-process engine builds the nodes from the same
arguments, so in-process and multi-process runs parse the same parameters the same way.

The order of :data:`NODE_ORDER` is the order of the lockstep: in a step, a node sees what the
nodes before it published in that step (see :mod:`scan_nodes.sim.engine`). Demand and plants
come before the controllers, so a controller at ``t_k`` measures ``x(t_k)`` and the latest
demand sample; the plants take the controllers' commands of ``t_k`` into effect from ``t_k``
in the next step; geometry and the recorder come last and see everything.

A mirror whose controller has ``feedback: estimate`` also runs its sensor and estimator (issue
18); in any other run they do not exist (:meth:`GraphSpec.active_nodes`), so earlier runs keep
their nodes, topics, step and values. They sit between the plants and the controllers: the
sensor after its plant samples ``x(t_k)`` in the step it is published (no extra delay); the
estimator after the sensor corrects with that measurement and, before the controller, still
holds the controller's command of ``t_{k-1}``: the voltage held over ``[t_{k-1}, t_k)``, which
its prediction needs; the controller then reads the estimate of ``t_k`` at ``t_k``, as it read
the state. The estimator's model (``design``, ``order``, ``period_s``) is its controller's, and
its measurement noise, when 0, the sensor's: the run sets them (:meth:`GraphSpec.runner_values`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache, cached_property, reduce
from typing import Any

from scan_nodes.core.actuator import MIRRORS
from scan_nodes.core.nodeparams import (
    GRAPH_TOPICS,
    TIMER_PERIOD,
    build_config,
    node_params,
    parse_change,
    runtime_params,
    sensing_topic,
)
from scan_nodes.core.params import Param, ParameterError, did_you_mean, echo, format_value, shorten
from scan_nodes.sim.errors import GraphError
from scan_nodes.sim.memo import memoized, values_key
from scan_nodes.sim.paramfile import WILDCARD, ParamFileError, parse_value

# (node name, executable in scan_nodes)
NODE_ORDER: tuple[tuple[str, str], ...] = (
    ("demand_generator", "demand_generator"),
    ("large_plant", "plant"),
    ("small_plant", "plant"),
    ("large_sensor", "sensor"),
    ("small_sensor", "sensor"),
    ("large_estimator", "estimator"),
    ("small_estimator", "estimator"),
    ("large_controller", "controller"),
    ("small_controller", "controller"),
    ("scan_geometry", "scan_geometry"),
    ("recorder", "recorder"),
)
NODE_NAMES = tuple(name for name, _ in NODE_ORDER)
EXECUTABLES = dict(NODE_ORDER)
# The run's own settings (duration, description) in a parameter file: a node name no node has,
# so the same file still serves 'ros2 run ... --params-file' (rcl keeps parameters of every name).
RUN_NODE = "scanner_run"

MAX_DURATION_S = 3600.0  # one simulated hour: 36 million steps at 0.1 ms, far beyond any experiment here


def node_kind(name: str) -> str:
    """The node kind (executable) of graph node ``name``."""
    try:
        return EXECUTABLES[name]
    except KeyError:
        hint = did_you_mean(name, NODE_NAMES) or f"; the graph's nodes are {', '.join(NODE_NAMES)}"
        raise GraphError(f"unknown node {name}{hint}") from None


MIRROR_NODE_SUFFIXES = ("_controller", "_plant", "_sensor", "_estimator")
# The nodes that run only in a run that uses them (a mirror whose controller reads the estimate).
SENSING_NODES = tuple(f"{m}_{kind}" for kind in ("sensor", "estimator") for m in MIRRORS)


def node_mirror(name: str) -> str | None:
    """The mirror a ``<mirror>_controller`` / ``_plant`` / ``_sensor`` / ``_estimator`` node serves (its name says it)."""
    prefix = name.split("_", 1)[0]
    return prefix if prefix in MIRRORS and name.endswith(MIRROR_NODE_SUFFIXES) else None


@cache
def _table(name: str) -> tuple[Param, ...]:
    """Every parameter of graph node ``name``; a mirror's node defaults to the mirror its name says.

    Built once per node (the declared table does not change while a program runs): a study checks
    thousands of runs, each of which would otherwise rebuild every node's table."""
    mirror = node_mirror(name)
    params = node_params(node_kind(name), mirror)
    return tuple(p.with_default(mirror) if mirror is not None and p.name == "mirror" else p for p in params)


def graph_params(name: str) -> tuple[Param, ...]:
    """Parameters of graph node ``name`` a run description holds (those its runner sets left out)."""
    return tuple(p for p in _table(name) if not p.set_by_runner)


# Checked nodes by (name, given values): the check is a pure function of them, and a study's
# points share most of their nodes' values, so each distinct node configuration is checked once
# per process (:mod:`scan_nodes.sim.memo`).
_CHECKED_NODES: dict[tuple[str, tuple[tuple[str, type, str], ...]], dict[str, Any]] = {}


def _check_node(name: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """Every parameter of node ``name`` (given or default), checked; ``auto`` leads kept.

    A copy of the checked values: each distinct ``(name, given)`` is checked once (see above)."""
    checked: dict[str, Any] = memoized(_CHECKED_NODES, values_key(name, given), lambda: _check_node_uncached(name, given))
    return dict(checked)


def _check_node_uncached(name: str, given: Mapping[str, Any]) -> dict[str, Any]:
    table = {p.name: p for p in _table(name)}
    values: dict[str, Any] = {}
    for key, value in given.items():
        p = table.get(key)
        if p is None:
            raise GraphError(f"unknown parameter {name}.{key}{did_you_mean(key, table)}")
        if p.set_by_runner:
            hint = {"bag_path": " ('./scanner sim --bag' names the bag)", "scheduled_changes": " (a run schedules them in scanner_run.changes)"}
            raise GraphError(f"{name}.{key} is set by the runner, not by a run description{hint.get(key, '')}")
        try:
            values[key] = p.check(value, words=True, label=f"{name}.{key}")
        except ParameterError as exc:
            raise GraphError(str(exc)) from None
    full = {p.name: values[p.name] if p.name in values else p.check(p.default) for p in table.values() if not p.set_by_runner}
    mirror = node_mirror(name)
    if mirror is not None and full["mirror"] != mirror:
        raise GraphError(f"{name}.mirror must be {mirror} (the node's name says which mirror it serves), got {full['mirror']!r}")
    # An 'auto' lead is resolved later (GraphSpec.resolved); the rest is checked as the node will build it.
    probe = {k: (0.0 if k.endswith("phase_shift_deg") and v == "auto" else v) for k, v in full.items()}
    extra = {p.name: p.default for p in table.values() if p.set_by_runner}
    try:
        build_config(node_kind(name), {**probe, **extra})
    except ParameterError as exc:
        raise GraphError(f"{name}: {exc}") from None
    return full


def check_namespace(namespace: object, label: str = "namespace") -> str:
    """``namespace`` as rcl takes it (``sc1`` -> ``/sc1``; ``""`` or ``"/"``: the root, ``""``),
    or GraphError with rcl's reason."""
    if not isinstance(namespace, str):
        raise GraphError(f"{label} must be a ROS namespace such as /sc1, got {namespace!r}")
    if namespace in ("", "/"):
        return ""
    full = namespace if namespace.startswith("/") else f"/{namespace}"  # relative: under the root, as rcl makes it
    from scan_nodes.sim.rclpy_internals import namespace_validation_error

    problem = namespace_validation_error(full)
    if problem is not None:
        raise GraphError(f"{label} must be a ROS namespace such as /sc1: {problem}, got {namespace!r}")
    return full


def _check_change(text: str, duration_s: float) -> str:
    """A scheduled change ``T_S node.param=value`` checked (a runtime parameter, T_S in the run), canonical."""
    try:
        t_s, key, value = parse_change(text)
    except ParameterError as exc:
        raise GraphError(str(exc)) from None
    node, dot, param = key.partition(".")
    runtime = runtime_params(node_kind(node))
    if not dot or param not in runtime:
        allowed = ", ".join(f"{n}.{p}" for n in NODE_NAMES for p in runtime_params(node_kind(n)))
        raise GraphError(f"scheduled change {text!r}: {key} cannot change while the node runs (these can: {allowed})")
    if t_s > duration_s:
        raise GraphError(f"scheduled change {text!r}: {t_s:g} s is after the end of the run ({duration_s:g} s)")
    try:
        value = runtime[param].check(value, label=f"scheduled change {key}")
    except ParameterError as exc:
        raise GraphError(str(exc)) from None
    return f"{format_value(t_s)} {key}={format_value(value)}"


@dataclass(frozen=True)
class GraphSpec:
    """Every parameter of every node of the graph (defaults filled in), and how long to run it.

    ``parameters`` may be given in part: it is checked against the core's parameter table and
    completed with the defaults, so a spec that exists is one that can run (unknown names are
    refused with the closest valid ones, values must be of the declared type and range, every
    period a whole multiple of the step, the duration finite and at most :data:`MAX_DURATION_S`).
    A demand's ``phase_shift_deg`` may be ``auto``: :meth:`resolved` computes it (once).
    ``changes`` schedule runtime parameters (``"0.5 large_controller.u0_v=10.0"``): each node
    applies its own at its first instant at or after the time, so every run is the same.
    """

    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    duration_s: float = 1.0
    # Changes of runtime parameters at simulated instants, each "T_S node.param=value".
    changes: tuple[str, ...] = ()
    # The run's parameter file, for the recorder to store in the bag (not part of what runs).
    run_description: str = field(default="", compare=False)
    # Every node and topic of the run under it ("": the root); the values do not depend on it.
    namespace: str = ""

    def __post_init__(self) -> None:
        for name in self.parameters:
            node_kind(name)
        full = {name: _check_node(name, self.parameters.get(name, {})) for name in NODE_NAMES}
        object.__setattr__(self, "parameters", full)
        object.__setattr__(self, "namespace", check_namespace(self.namespace))
        d = self.duration_s
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and 0.0 < d <= MAX_DURATION_S):
            raise GraphError(f"duration must be a number in (0, {MAX_DURATION_S:g}] s, got {d!r}")
        object.__setattr__(self, "duration_s", float(d))
        object.__setattr__(self, "changes", tuple(_check_change(text, self.duration_s) for text in self.changes))
        self.step_ns()  # every period whole ns and a multiple of the step
        for mirror in self.sensed_mirrors():
            control = full[f"{mirror}_controller"]["control_period_s"]
            if full[f"{mirror}_sensor"]["period_s"] != control:
                raise GraphError(
                    f"{mirror}_sensor.period_s must be {mirror}_controller.control_period_s ({control:g} s): the estimator "
                    f"corrects at every control instant with a new measurement, got {full[f'{mirror}_sensor']['period_s']:g} s"
                )
            try:
                build_config("estimator", self.runner_values(f"{mirror}_estimator", full[f"{mirror}_estimator"], full))
            except ParameterError as exc:
                raise GraphError(f"{mirror}_estimator: {exc}") from None
        for mirror in MIRRORS:
            if full["demand_generator"][f"{mirror}.phase_shift_deg"] == "auto":
                waveform = full["demand_generator"][f"{mirror}.waveform"]
                if waveform not in ("sine", "cosine"):
                    raise GraphError(
                        f"demand_generator.{mirror}.phase_shift_deg is 'auto', which needs a sine or cosine demand; "
                        f"{mirror}.waveform is {waveform!r}"
                    )

    def sensed_mirrors(self) -> tuple[str, ...]:
        """Mirrors whose controller reads the estimate: their sensor and estimator run."""
        return tuple(m for m in MIRRORS if self.parameters[f"{m}_controller"]["feedback"] == "estimate")

    def active_nodes(self) -> tuple[str, ...]:
        """The nodes this run has, in graph order (a sensing node only for a sensed mirror)."""
        sensed = self.sensed_mirrors()
        return tuple(n for n in NODE_NAMES if n not in SENSING_NODES or node_mirror(n) in sensed)

    def node_order(self) -> tuple[tuple[str, str], ...]:
        """``(name, executable)`` of :meth:`active_nodes`, in graph order."""
        active = self.active_nodes()
        return tuple(item for item in NODE_ORDER if item[0] in active)

    def runner_values(self, name: str, values: Mapping[str, Any] | None = None,
                      everything: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
        """Node ``name``'s parameters as the runner gives them: an estimator gets its controller's
        model and period and, for a 0 measurement noise, its sensor's (noise and LSB); a recorder
        left at the default topics also records the sensed mirrors' measurement and estimate."""
        everything = self.parameters if everything is None else everything
        out = dict(everything[name] if values is None else values)
        kind = node_kind(name)
        if kind == "estimator":
            from scan_nodes.core.sensor import SensorConfig

            mirror = out["mirror"]
            controller = everything[f"{mirror}_controller"]
            out.update(design=controller["design"], order=controller["order"], period_s=controller["control_period_s"])
            sensor = build_config("sensor", everything[f"{mirror}_sensor"])
            if not isinstance(sensor, SensorConfig):
                raise GraphError(f"{name}: the sensor of a sensed mirror has no sensor configuration")
            if out["angle_std_deg"] == 0.0:
                out["angle_std_deg"] = math.degrees(sensor.angle_std_rad)
            if out["current_std_a"] == 0.0:
                out["current_std_a"] = sensor.current_std_a
        elif kind == "recorder" and tuple(out["topics"]) == GRAPH_TOPICS and values is None:
            sensed = self.sensed_mirrors()
            out["topics"] = (*GRAPH_TOPICS, *(sensing_topic(m, k) for k in ("measurement", "estimate") for m in sensed))
        return out

    def scheduled_changes(self, name: str) -> tuple[str, ...]:
        """Node ``name``'s scheduled changes, as its ``scheduled_changes`` parameter takes them (``T_S param=value``)."""
        out = []
        for text in self.changes:
            t_s, key, value = parse_change(text)
            node, _, param = key.partition(".")
            if node == name:
                out.append(f"{format_value(t_s)} {param}={format_value(value)}")
        return tuple(out)

    def node_parameters(self, name: str) -> dict[str, Any]:
        """Every parameter of node ``name`` (a copy)."""
        node_kind(name)
        return dict(self.parameters[name])

    def auto_mirrors(self) -> tuple[str, ...]:
        """Mirrors whose demand phase lead is ``auto`` (not resolved yet)."""
        demand = self.parameters["demand_generator"]
        return tuple(m for m in MIRRORS if demand[f"{m}.phase_shift_deg"] == "auto")

    @cached_property
    def _resolution(self) -> tuple[GraphSpec, dict[str, float]]:
        autos = self.auto_mirrors()
        if not autos:
            return self, {}
        # Imported here: the closed loop (and its compiled kernel) is needed only for automatic
        # leads, and ./scanner sim imports this module before every run.
        from scan_nodes.core.phaselead import auto_phase_shift_deg
        from scan_nodes.sim.reference import closedloop_config

        # The lead of each mirror's loop as it runs here (the iteration starts from no lead).
        zero = self.with_overrides({"demand_generator": {f"{m}.phase_shift_deg": 0.0 for m in autos}})
        # The loop before any scheduled change: the lead is the one for the configured loop.
        loops = closedloop_config(GraphSpec(zero.parameters, zero.duration_s)).mirrors
        leads = {m: float(auto_phase_shift_deg(loops[m])) for m in autos}
        resolved = zero.with_overrides({"demand_generator": {f"{m}.phase_shift_deg": leads[m] for m in autos}})
        return resolved, leads

    def resolved(self) -> GraphSpec:
        """This spec with every ``auto`` phase lead computed (deterministic; once per spec)."""
        return self._resolution[0]

    def auto_leads_deg(self) -> dict[str, float]:
        """The automatic leads :meth:`resolved` computed, per mirror (deg)."""
        return dict(self._resolution[1])

    def ros_args(self, name: str, *, extra: Mapping[str, Any] | None = None) -> list[str]:
        """The ``--ros-args`` of node ``name``, as ``ros2 run scan_nodes <exe>`` would get them."""
        args = ["--ros-args", "-r", f"__node:={name}", *(["-r", f"__ns:={self.namespace}"] if self.namespace else []),
                "-p", "use_sim_time:=true"]
        stored: dict[str, Any] = {"run_description": self.run_description} if node_kind(name) == "recorder" and self.run_description else {}
        if self.scheduled_changes(name):
            stored["scheduled_changes"] = list(self.scheduled_changes(name))
        if node_kind(name) == "scan_geometry":  # each joint's effort with its plant's Kt
            for m in MIRRORS:
                stored[f"{m}_torque_constant_nm_per_a"] = self.parameters[f"{m}_plant"]["torque_constant_nm_per_a"]
        resolved = self.resolved()
        for key, value in {**resolved.runner_values(name), **stored, **(extra or {})}.items():
            args += ["-p", f"{key}:={format_value(value)}"]
        return args

    def periods_ns(self) -> dict[str, int]:
        """Timer period of every timed node, in integer nanoseconds."""
        periods = {}
        for name in self.active_nodes():
            param = TIMER_PERIOD.get(node_kind(name))
            if param is None:
                continue
            source = self.runner_values(name) if node_kind(name) == "estimator" else self.parameters[name]
            value = float(source[param])
            ns = round(value * 1e9)
            if ns < 1 or abs(ns - value * 1e9) > 1e-6 * ns:
                raise GraphError(f"{name}.{param} must be a whole number of nanoseconds, got {value!r} s")
            periods[name] = int(ns)
        return periods

    def step_ns(self) -> int:
        """The engine's step: the greatest common divisor of every period, which must be the smallest."""
        periods = self.periods_ns()
        step = reduce(math.gcd, periods.values())
        if step < min(periods.values()):
            detail = ", ".join(f"{n}: {p * 1e-9:g} s" for n, p in periods.items())
            raise GraphError(f"every period must be a whole multiple of the smallest one ({detail})")
        return step

    def n_steps(self) -> int:
        """Steps from t = 0 to the duration, both ends included."""
        return int(round(self.duration_s * 1e9)) // self.step_ns() + 1

    def with_overrides(self, overrides: Mapping[str, Mapping[str, Any]], duration_s: float | None = None) -> GraphSpec:
        """A new spec with ``overrides`` (``{node: {param: value}}``) applied, checked as a whole."""
        merged = {name: dict(self.parameters.get(name, {})) for name in NODE_NAMES}
        for name, params in overrides.items():
            node_kind(name)
            merged[name].update(params)
        return GraphSpec(merged, self.duration_s if duration_s is None else duration_s, self.changes, namespace=self.namespace)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``node.param=value`` (``value`` typed as rcl types it: ``1e1`` is 10.0) -> ``(node, param, value)``."""
    key, sep, raw = text.partition("=")
    if key.strip().startswith(WILDCARD + "."):  # every node that has the parameter, as in a parameter file
        node, dot, param = WILDCARD, ".", key.strip()[len(WILDCARD) + 1:]
    else:
        node, dot, param = key.strip().removeprefix("/").partition(".")
    if not sep or not dot or not param:
        raise GraphError(f"-p takes node.param=value (e.g. large_controller.u0_v=10, or /**.u0_v=10), got {echo(text)}")
    if node not in (RUN_NODE, WILDCARD):
        node_kind(node)
    try:
        value = parse_value(raw.strip(), f"-p {shorten(key.strip())}")
    except ParamFileError as exc:
        raise GraphError(str(exc)) from None
    return node, param, value

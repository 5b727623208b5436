"""Replaying a recorded bag into nodes of the graph, deterministically, and comparing their outputs.

The ROS way to regression-test a node is to play a bag into it and compare what it publishes
with what was recorded. Played on rclpy's stock executor against ``/clock`` that comparison
cannot tell a changed node from a timing accident (when an input arrives relative to the node's
timer is not fixed). Here the recorded run is re-enacted in the lockstep engine
(:mod:`scan_nodes.sim.engine`), slot for slot:

- every node of :data:`~scan_nodes.sim.graph.NODE_ORDER` that is replayed is built from the
  run's ``--ros-args`` (with the changed parameters), as the in-process run builds it;
- every other node is replaced, in its slot, by a stand-in (:class:`~scan_nodes.sim.replay.BagPlayer`)
  that publishes at each step exactly the messages that node published in that step, in the
  recorded order (each topic has one publishing node in this graph, and the recorder logs every
  message at the simulated time of the step it was published in);
- the engine steps through the bag's recorded ``/clock`` instants.

So each replayed node receives its inputs exactly as in the recorded run: unchanged nodes
reproduce their recorded outputs bit for bit. The replayed nodes' outputs, with everything the
stand-ins published, are recorded to a normal bag by the normal recorder and compared field by
field with the recorded ones (:class:`ReplayComparison`).
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from scan_nodes.bag.columns import Column
from scan_nodes.bag.compare import WALL_CLOCK_FIELDS, FieldDifference, TopicComparison, compare_topic
from scan_nodes.bag.reader import BagReader, RawMessageFeed, load_bag
from scan_nodes.bag.typesys import GRAPH_TOPIC_TYPES
from scan_nodes.core.actuator import MIRRORS
from scan_nodes.core.nodeparams import TIMER_PERIOD
from scan_nodes.core.topics import CLOCK_TOPIC, relative_name, resolve_topic
from scan_nodes.sim.graph import EXECUTABLES, NODE_NAMES, NODE_ORDER, GraphError, GraphSpec, node_kind

if TYPE_CHECKING:
    from rclpy.node import Node

RECORDER = "recorder"
REPLAYABLE: tuple[str, ...] = tuple(name for name in NODE_NAMES if name != RECORDER)
# Topics every rclpy node has that are not the graph's data.
_ROS_INTERNAL_TOPICS = frozenset({"/clock", "/parameter_events", "/rosout"})


# --------------------------------------------------------------------------- the graph's topics
def node_outputs(name: str, spec: GraphSpec) -> tuple[str, ...]:
    """The topics node ``name`` of ``spec``'s graph publishes, full names under ``spec.namespace`` (each has one publisher).

    Stand-ins publish these from the bag; :func:`replay_into` checks the table against the
    real publishers of the nodes it replays, and a test checks it for every node.
    """
    executable = EXECUTABLES.get(name)
    mirror = spec.node_parameters(name).get("mirror")
    if executable == "demand_generator":
        relative: tuple[str, ...] = tuple(f"{m}/demand" for m in MIRRORS)
    elif executable == "plant":
        relative = (f"{mirror}/state",)
    elif executable == "controller":
        relative = (f"{mirror}/command", f"{mirror}/controller_status")
    elif executable == "scan_geometry":
        relative = ("scan/point", "joint_states", "scan/trail", "scan/ideal")
    elif executable == "sensor":
        relative = (f"{mirror}/measurement",)
    elif executable == "estimator":
        relative = (f"{mirror}/estimate",)
    elif executable == RECORDER:
        relative = ()
    else:
        raise GraphError(f"unknown node {name!r}; the graph's nodes are {', '.join(NODE_NAMES)}")
    return tuple(resolve_topic(spec.namespace, t) for t in relative)


def graph_topics(node: Node) -> tuple[set[str], set[str]]:
    """``(published, subscribed)`` data topics of a built rclpy node (ROS-internal ones left out)."""
    published = {p.topic_name for p in node.publishers} - _ROS_INTERNAL_TOPICS
    subscribed = {s.topic_name for s in node.subscriptions} - _ROS_INTERNAL_TOPICS
    return published, subscribed


def nested_overrides(params: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
    """``{"large_controller.u0_v": 10.0}`` -> ``{"large_controller": {"u0_v": 10.0}}`` (node names checked)."""
    nested: dict[str, dict[str, Any]] = {}
    for key, value in (params or {}).items():
        node, dot, param = str(key).partition(".")
        if not dot or not param:
            raise GraphError(f"parameter {key!r} must be named node.param (e.g. large_controller.u0_v)")
        if node not in NODE_NAMES:
            raise GraphError(f"parameter {key!r}: unknown node {node!r}; the graph's nodes are {', '.join(NODE_NAMES)}")
        nested.setdefault(node, {})[param] = value
    return nested


# --------------------------------------------------------------------------- the comparison
@dataclass(frozen=True)
class ReplayComparison:
    """What replaying a bag into nodes gave, topic by topic (``identical``: every output reproduced)."""

    bag: Path
    nodes: tuple[str, ...]
    params: dict[str, dict[str, Any]]
    steps: int
    first_ns: int
    last_ns: int
    out_bag: Path | None
    topics: tuple[TopicComparison, ...]
    ignored_fields: tuple[str, ...] = tuple(sorted(WALL_CLOCK_FIELDS))

    @property
    def identical(self) -> bool:
        return all(t.identical for t in self.topics)

    def __getitem__(self, topic: str) -> TopicComparison:
        for t in self.topics:
            if t.topic == topic:
                return t
        raise KeyError(f"{topic} is not an output of the replayed nodes; they publish {', '.join(t.topic for t in self.topics)}")

    @property
    def first_difference_ns(self) -> int | None:
        """The earliest instant at which any output differs (None: all identical)."""
        instants = [t.first_difference_ns for t in self.topics if t.first_difference_ns is not None]
        return min(instants, default=None)


def format_comparison(comparison: ReplayComparison) -> str:
    """The comparison as the command prints it."""
    c = comparison
    changed = ", ".join(f"{n}.{k} = {v!r}" for n, ps in c.params.items() for k, v in ps.items()) or "none"
    lines = [
        f"replayed {', '.join(c.nodes)} from {c.bag}: {c.steps} steps at the recorded /clock instants "
        f"({c.first_ns * 1e-9:g}-{c.last_ns * 1e-9:g} s); changed parameters: {changed}",
    ]
    width = max([len(t.topic) for t in c.topics] + [5])
    lines.append(f"  {'topic':<{width}}  {'messages':>8}  {'recorded':>8}  {'equal':>8}  first difference")
    for t in c.topics:
        first = "none" if t.first_difference_ns is None else f"t = {t.first_difference_ns * 1e-9:.6g} s"
        lines.append(f"  {t.topic:<{width}}  {t.replayed:>8}  {t.recorded:>8}  {t.equal:>8}  {first}")
        for f in t.fields:
            size = "" if f.largest is None or f.largest_at_ns is None else f", largest |difference| {f.largest:.6g} at t = {f.largest_at_ns * 1e-9:.6g} s"
            lines.append(f"      {f.field}: {f.differing} differ from t = {f.first_at_ns * 1e-9:.6g} s{size}")
    not_compared = f"not compared: {', '.join(c.ignored_fields)}, wall-clock time"
    first_difference_ns = c.first_difference_ns  # None exactly when c.identical
    if first_difference_ns is None:
        lines.append(f"identical: every output equals the recorded one ({not_compared})")
    else:
        lines.append(f"DIFFERENT: first at t = {first_difference_ns * 1e-9:.6g} s "
                     f"(differences in the messages' SI units; {not_compared})")
    if c.out_bag is not None:
        lines.append(f"bag: {c.out_bag}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the replay
@dataclass(frozen=True)
class _Recording:
    reader: BagReader  # open: the one reader of the recorded bag
    msgtypes: dict[str, str]
    clock_ns: np.ndarray
    outputs: dict[str, dict[str, Column]]  # the recorded outputs to compare with


def _read_recording(bag_path: Path, reader: BagReader, compared: Iterable[str]) -> _Recording:
    """The bag's /clock and the recorded topics ``compared`` (those of them it has), in one pass."""
    msgtypes = reader.msgtypes
    if "/clock" not in msgtypes:
        raise GraphError(f"bag {bag_path} has no /clock: the replay steps through the recorded /clock instants")
    data = reader.load(["/clock", *(t for t in compared if t in msgtypes)])
    clock = np.asarray(data["/clock"]["stamp_ns"])
    if len(clock) == 0:
        raise GraphError(f"bag {bag_path} has no /clock message: nothing to replay")
    if np.any(np.diff(clock) <= 0):
        k = int(np.flatnonzero(np.diff(clock) <= 0)[0])
        raise GraphError(f"bag {bag_path}: /clock does not increase at message {k + 1} ({clock[k]} ns then {clock[k + 1]} ns)")
    return _Recording(reader, msgtypes, clock, {t: data[t] for t in data.topics if t != "/clock"})


def _check_timers_on_clock(spec: GraphSpec, nodes: Sequence[str], clock_ns: np.ndarray) -> None:
    """Every instant a replayed node's timer is due must be a recorded /clock instant."""
    periods = spec.periods_ns()
    last = int(clock_ns[-1])
    for name in nodes:
        period = periods[name]
        due = np.arange(0, last + 1, period, dtype=np.int64)
        due = due[due >= clock_ns[0]]
        missing = due[~np.isin(due, clock_ns)]
        if len(missing):
            param = TIMER_PERIOD[node_kind(name)]
            step = int(np.min(np.diff(clock_ns))) if len(clock_ns) > 1 else 0
            raise GraphError(
                f"{name}.{param} = {period * 1e-9:g} s puts its timer at t = {missing[0] * 1e-9:g} s, "
                f"which is not a recorded /clock instant (the bag's clock ticks every {step * 1e-9:g} s); "
                "choose a multiple of that"
            )


def _check_nodes(nodes: Iterable[str]) -> tuple[str, ...]:
    names = tuple(dict.fromkeys([nodes] if isinstance(nodes, str) else nodes))
    if not names:
        raise GraphError(f"name at least one node to replay into; one of {', '.join(REPLAYABLE)}")
    unknown = [n for n in names if n not in REPLAYABLE]
    if unknown:
        raise GraphError(f"cannot replay into {', '.join(map(repr, unknown))}; the graph's nodes are {', '.join(REPLAYABLE)}")
    return tuple(n for n in REPLAYABLE if n in names)  # graph order


@contextmanager
def _output_dir(out_bag: Path | str | None) -> Iterator[tuple[Path, bool]]:
    """The bag directory to record to, and whether it is kept (a temporary one is removed)."""
    if out_bag is not None:
        path = Path(out_bag)
        if path.exists():
            raise GraphError(f"output bag {path} exists already; give a new directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        yield path, True
        return
    tmp = Path(tempfile.mkdtemp(prefix="scanner-replay-"))
    try:
        yield tmp / "replay", False
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def replay_into(
    bag_path: Path | str,
    nodes: str | Iterable[str],
    spec: GraphSpec,
    out_bag: Path | str | None = None,
    *,
    params: Mapping[str, Any] | None = None,
) -> ReplayComparison:
    """Replay the bag at ``bag_path`` into ``nodes`` of ``spec``'s graph and compare their outputs.

    ``spec`` is the run the bag was recorded from (its parameters build the replayed nodes);
    ``params`` (``{"large_controller.u0_v": 10.0}``) changes parameters of replayed nodes only.
    The replay is recorded to ``out_bag`` (kept) or to a temporary bag (removed).

    Raises:
        GraphError: unknown node, a parameter of a node not replayed, a bag that lacks a topic
            a replayed node needs (its inputs, and its recorded outputs to compare with), a
            timer period off the bag's clock, an existing ``out_bag``.
        BagError: the bag cannot be read.
        ParameterError: a parameter value a node refuses.
    """
    bag_path = Path(bag_path)
    replayed = _check_nodes(nodes)
    changes = nested_overrides(params)
    foreign = sorted(set(changes) - set(replayed))
    if foreign:
        raise GraphError(
            f"parameters of {', '.join(foreign)} cannot change: only replayed nodes ({', '.join(replayed)}) run; "
            "the others' messages come from the bag"
        )
    with BagReader(bag_path) as reader:  # the recorded bag is opened once, for all that follows
        # The nodes run under the namespace the bag's topics are under, whatever ``spec`` says.
        spec = dataclasses.replace(spec.with_overrides(changes), namespace=reader.namespace)
        outputs = {name: node_outputs(name, spec) for name in NODE_NAMES}
        replayed_outputs = {t: n for n in replayed for t in outputs[n]}
        recording = _read_recording(bag_path, reader, replayed_outputs)
        _check_timers_on_clock(spec, replayed, recording.clock_ns)
        clock_ns = recording.clock_ns
        missing_outputs = [t for t in replayed_outputs if t not in recording.msgtypes]
        if missing_outputs:
            raise GraphError(
                f"bag {bag_path} lacks {', '.join(missing_outputs)}, the recorded output of "
                f"{', '.join(sorted({replayed_outputs[t] for t in missing_outputs}))} to compare with"
            )
        with _output_dir(out_bag) as (out_path, keep):
            _record_replay(bag_path, spec, replayed, outputs, recording, out_path, quiet=not keep)
            topics = list(replayed_outputs)
            recorded = recording.outputs
            reproduced = load_bag(out_path, topics)
            return ReplayComparison(
                bag=bag_path,
                nodes=replayed,
                params=changes,
                steps=len(clock_ns),
                first_ns=int(clock_ns[0]),
                last_ns=int(clock_ns[-1]),
                out_bag=out_path if keep else None,
                topics=tuple(compare_topic(t, replayed_outputs[t], recorded[t], reproduced[t]) for t in topics),
            )


def _record_replay(
    bag_path: Path,
    spec: GraphSpec,
    replayed: tuple[str, ...],
    outputs: Mapping[str, tuple[str, ...]],
    recording: _Recording,
    out_path: Path,
    *,
    quiet: bool,
) -> None:
    """Build the replayed nodes, the stand-ins and the recorder in graph order and step them."""
    from rclpy.logging import LoggingSeverity
    from rclpy.node import Node

    from scan_nodes.sim.engine import EngineError, LockstepExecutor
    from scan_nodes.sim.inprocess import build_nodes, close_nodes, private_context
    from scan_nodes.sim.replay import BagPlayer

    clock_ns = recording.clock_ns
    shortest_step_ns = int(np.min(np.diff(clock_ns))) if len(clock_ns) > 1 else 1_000_000
    replayed_outputs = {t for n in replayed for t in outputs[n]}
    sim_time = ["--ros-args", "-p", "use_sim_time:=true"]
    feed = RawMessageFeed(recording.reader)  # one pass over the bag for every stand-in
    with private_context() as context:
        built: dict[str, Node] = {}
        players: list[BagPlayer] = []
        executor = LockstepExecutor(context=context)
        clock_node = Node("sim_clock", context=context, cli_args=sim_time)
        try:
            needed: dict[str, list[str]] = {}
            for name in replayed:
                built.update(build_nodes(spec, context, nodes=(name,)))
                published, subscribed = graph_topics(built[name])
                if published != set(outputs[name]):
                    raise EngineError(f"{name} publishes {sorted(published)}, node_outputs says {sorted(outputs[name])}")
                for topic in sorted(subscribed - replayed_outputs - set(recording.msgtypes)):
                    needed.setdefault(topic, []).append(name)
            if needed:
                detail = "; ".join(f"{t} (input of {', '.join(n)})" for t, n in needed.items())
                raise GraphError(f"bag {bag_path} lacks a topic the replayed nodes need: {detail}")

            executor.enable_clock(clock_node)
            executor.add_node(clock_node)
            for name, _executable in NODE_ORDER:
                if name == RECORDER:
                    # The recorder's topics are relative to the namespace (as the nodes name them).
                    relative = {t: relative_name(spec.namespace, t) for t in recording.msgtypes}
                    recorded = [CLOCK_TOPIC if t == CLOCK_TOPIC else rel for t, rel in relative.items()
                                if t == CLOCK_TOPIC or (rel is not None and f"/{rel}" in GRAPH_TOPIC_TYPES)]
                    recorder_spec = spec.with_overrides({RECORDER: {"topics": recorded}})
                    built.update(build_nodes(recorder_spec, context, bag_path=str(out_path), nodes=(RECORDER,)))
                    if quiet:  # its closing line would name a temporary folder about to go
                        built[RECORDER].get_logger().set_level(LoggingSeverity.WARN)
                if name in built:
                    executor.add_node(built[name])
                    continue
                topics = [t for t in outputs[name] if t in recording.msgtypes]
                if topics:
                    player = BagPlayer(str(bag_path), topics, name=f"{name}_from_bag", feed=feed, context=context,
                                       cli_args=sim_time)
                    players.append(player)
                    # A timer no longer than the shortest clock step is due at every step: the
                    # stand-in then publishes each step's recorded messages in its slot.
                    player.drive_with_timer(shortest_step_ns * 1e-9)
                    executor.add_node(player)
            for t_ns in clock_ns.tolist():
                executor.step(int(t_ns))
            executor.drain()
        finally:
            close_nodes(built)  # the recorder closes the bag: nothing recorded is lost
            for player in players:
                player.close()
                player.destroy_node()
            executor.shutdown()
            clock_node.destroy_node()


__all__ = [
    "WALL_CLOCK_FIELDS",
    "FieldDifference",
    "ReplayComparison",
    "TopicComparison",
    "compare_topic",
    "format_comparison",
    "graph_topics",
    "nested_overrides",
    "node_outputs",
    "replay_into",
]

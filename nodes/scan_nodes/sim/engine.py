"""Deterministic simulated-time execution of a node graph inside one process.

``LockstepExecutor`` is an rclpy executor that owns simulated time. Each ``step(t_ns)``:

1. sets every node's ROS clock to ``t_ns`` (``set_ros_time_override``, the public API for
   driving a ``use_sim_time`` clock without ``/clock`` round trips) and publishes ``/clock``;
2. visits the nodes in the order they were added; for each node it first delivers the messages
   waiting on its subscriptions (in creation order; what a subscription's callback publishes to
   a later subscription of the same node is waiting by then), then runs its timers that are due.

So a node sees everything published earlier in the same step by nodes added before it, and
the rest one step later: every link is a fixed, documented delay, independent of DDS arrival
order and of Python's set ordering (which makes rclpy's stock executors visit nodes in an
order that changes from run to run).

Delivery is lazy for nodes with timers: their subscriptions are drained only in a step where
one of their timers is due. Subscription callbacks in this graph only store the latest
message, so this gives the same values while skipping work; a subscriber that needs only the
latest value uses a depth-1 queue. Nodes without timers (the recorder) are drained every step.

Timers are rclpy timers on the nodes' ROS clocks, called through rcl, whose next call time the
engine reads back after each call, so a timer fires exactly when rclpy would fire it, once per
due step (a call before rcl had the timer ready would show there, and stops the run).

Work skipped, because it would not change anything (the simulation runs 10,000 steps per
simulated second at 0.1 ms): the engine counts what the nodes it steps publish, per topic, and
drains a subscription only when its topic got a message since (a subscription that may also
hear publishers outside the engine is drained at every visit); it remembers each timer's next
call time and sets a node's clock only in steps where the node has something to do.

Nothing from outside gets in unnoticed (a run is isolated by its discovery settings, see
:mod:`scan_nodes.sim.isolation`; this is the second line of defence). Because the engine counts
every publication of its nodes, a message it did not publish shows: on a topic with one
publisher the DDS publication sequence numbers taken by a subscription must increase (another
publisher's numbers interleave with them), and no subscription may ever take more messages than
its topic got. Every ``graph_check_every`` steps, and at :meth:`LockstepExecutor.drain`, the ROS
graph is asked how many publishers each subscribed topic has (``count_publishers``): more than
the engine's nodes have is a foreign publisher. Either ends the run with an
:class:`EngineError` naming the topic and the counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.clock import ClockType, ROSClock
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock

from scan_nodes.nodes.common import GRAPH_QOS, TIME_GIVEN_ATTRIBUTE
from scan_nodes.nodes.fastcdr import codec
from scan_nodes.sim.errors import GraphError, SimError
from scan_nodes.sim.rclpy_internals import (
    ROS_TIME,
    Inbox,
    TimePoint,
    counting_publish,
    deliver,
    drop_clock_subscription,
    out_of_sequence,
    too_many_taken,
)

CLOCK = codec(Clock)


class EngineError(SimError, RuntimeError):
    """The simulation engine cannot go on (a callback raised, or the graph is inconsistent)."""


GRAPH_CHECK_EVERY = 256  # steps between two looks at the ROS graph (about 10 us per topic)
# Topics whose publishers rcl makes itself, out of the engine's sight (each node's /rosout logger):
# their messages cannot be counted, so they are taken as they come and left out of the checks.
UNCOUNTED_TOPICS = frozenset({"/rosout"})


# The entries are read at every step: slots, and rclpy's properties (each a call) read once.
@dataclass(slots=True)
class _SubEntry:
    box: Inbox  # the subscription, and what was taken from it
    topic: str = ""
    seen: int = -1  # publications on the topic when last drained (-1: never)
    tracked: bool = False  # every publisher of the topic is counted by the engine
    single: bool = False  # the topic has exactly one publisher of the engine's: sequence numbers increase
    counted: bool = True  # the engine sees every publication of the topic (not so for UNCOUNTED_TOPICS)
    fast: bool = False  # tracked, single, counted and message-only: delivered by the step's own loop
    take: Any = None  # the rcl handle's take_message
    at_time: Any = None  # the callback with the receive time given (nodes.common.with_time_given), or None

    def __post_init__(self) -> None:
        self.topic = self.box.topic
        self.counted = self.topic not in UNCOUNTED_TOPICS
        self.take = self.box.handle.take_message


@dataclass(slots=True)
class _TimerEntry:
    timer: Timer
    next_ns: int = 0  # next call time on the simulated clock
    handle: Any = None  # the timer's rcl handle
    at_time: Any = None  # the callback with the call time given (nodes.common.with_time_given), or None
    period_ns: int = 0  # the timer's period (a call before it was due leaves more than this to the next)

    def __post_init__(self) -> None:
        self.handle = self.timer.handle
        self.period_ns = self.timer.timer_period_ns


@dataclass(slots=True)
class _NodeEntry:
    node: Node
    subscriptions: list[_SubEntry] = field(default_factory=list)
    timers: list[_TimerEntry] = field(default_factory=list)
    next_ns: int = 0  # earliest next call of its timers
    clock: Any = None  # the rcl handle of the node's ROS clock

    def __post_init__(self) -> None:
        self.clock = self.node.get_clock().handle


@dataclass(frozen=True)
class Traffic:
    """The rclpy traffic of the engine's nodes over ``steps`` steps: messages published per
    topic, every publisher ``(topic, type, QoS)`` and every subscription ``(topic, type, QoS,
    messages taken)``: what :mod:`scan_nodes.sim.floor` replays to measure rclpy's own cost."""

    steps: int
    published: dict[str, int]
    publishers: tuple[tuple[str, Any, Any], ...]  # (topic, message type, QoS profile)
    takes: tuple[tuple[str, Any, Any, int], ...]  # (topic, message type, QoS profile, taken)


def _deliver(se: _SubEntry, published: int, limit: int = -1) -> int:
    """Take the waiting messages of ``se`` (at most ``limit`` if >= 0), run its callback on each;
    ``published`` is how many messages the engine's nodes have published on the topic.

    Raises EngineError, before the callback sees it, for a message the engine's nodes cannot
    have published (see the module docstring)."""
    return deliver(se.box, EngineError, limit=limit, published=published if se.counted else None, single=se.single)


def count_publications(pub, counts: dict[str, int]) -> None:
    """Make ``pub.publish`` count every message it publishes in ``counts[topic]``."""
    pub.publish = counting_publish(pub, counts)


class LockstepExecutor(Executor):
    """Steps a fixed, ordered set of nodes through simulated time, deterministically."""

    def __init__(
        self,
        *,
        context: rclpy.context.Context | None = None,
        publish_clock: bool = True,
        graph_check_every: int = GRAPH_CHECK_EVERY,
    ) -> None:
        """``graph_check_every``: steps between two checks of the ROS graph for foreign
        publishers (0: only at :meth:`drain`)."""
        super().__init__(context=context)
        if isinstance(graph_check_every, bool) or not isinstance(graph_check_every, int) or graph_check_every < 0:
            raise GraphError(f"graph_check_every must be an integer >= 0 (steps), got {graph_check_every!r}")
        self.graph_check_every = graph_check_every
        self._entries: list[_NodeEntry] = []
        self._clock_node: Node | None = None
        self._clock_pub: Publisher | None = None
        self._publish_clock = publish_clock
        self._published: dict[str, int] = {}
        self._tracked_publishers: dict[str, set[int]] = {}
        self.now_ns: int | None = None
        self.steps = 0

    # --- Executor interface -------------------------------------------------------------
    def add_node(self, node: Node) -> bool:
        """Add ``node``; nodes are visited in the order they were added."""
        added = super().add_node(node)
        if added:
            for entry in self._entries:
                if entry.node is node:
                    break
            else:
                self._entries.append(_NodeEntry(node))
            self._refresh(self._entries[-1] if self._entries[-1].node is node else None)
        return added

    def remove_node(self, node: Node) -> None:
        super().remove_node(node)
        self._entries = [e for e in self._entries if e.node is not node]

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Not meaningful here: time only moves through :meth:`step`."""
        raise EngineError("LockstepExecutor advances simulated time only through step(t_ns)")

    # --- stepping -------------------------------------------------------------------------
    def _refresh(self, entry: _NodeEntry | None = None) -> None:
        """Re-read subscriptions and timers (nodes may create them after being added)."""
        for e in [entry] if entry is not None else self._entries:
            for pub in e.node.publishers:
                self._track(pub)
            # The engine sets every clock itself, so the TimeSource's own /clock subscription
            # would only repeat that; undrained, it would still cost DDS a delivery per node and
            # step: it goes.
            drop_clock_subscription(e.node)
            old = {id(se.box.sub): se for se in e.subscriptions}
            e.subscriptions = [old.get(id(s)) or _SubEntry(Inbox(s)) for s in e.node.subscriptions]
            # A callback that reads the node's clock on reception gets the step's time instead,
            # when that clock is the one the engine sets (ROS time active: use_sim_time).
            clock = e.node.get_clock()
            sim_time = isinstance(clock, ROSClock) and clock.ros_time_is_active
            for se in e.subscriptions:
                se.at_time = getattr(se.box.callback, TIME_GIVEN_ATTRIBUTE, None) if sim_time else None
            old_timers = {id(te.timer): te for te in e.timers}
            e.timers = [
                old_timers.get(id(t)) or _TimerEntry(t, self._next_call_ns(t))
                for t in e.node.timers
                if t.clock.clock_type == ClockType.ROS_TIME
            ]
            for te in e.timers:
                te.at_time = getattr(te.timer.callback, TIME_GIVEN_ATTRIBUTE, None) if sim_time else None
            e.next_ns = min((te.next_ns for te in e.timers), default=0)
        for e in self._entries:
            for se in e.subscriptions:
                tracked = len(self._tracked_publishers.get(se.topic, ()))
                se.tracked = tracked > 0 and se.box.sub.get_publisher_count() == tracked
                if not se.single and tracked == 1:  # from now on its sequence numbers increase
                    se.box.last_sequence = 0
                se.single = tracked == 1
                se.fast = se.tracked and se.single and se.counted and se.box.message_only

    def _next_call_ns(self, timer: Timer) -> int:
        if self.now_ns is None:
            return 0  # created before the run: fires at the first step (see step())
        return self.now_ns + max(int(timer.time_until_next_call() or 0), 0)

    def _track(self, pub) -> None:
        """Count the publications of ``pub`` (wrapping its ``publish``), once."""
        topic = pub.topic_name
        tracked = self._tracked_publishers.setdefault(topic, set())
        if id(pub) in tracked:
            return
        tracked.add(id(pub))
        count_publications(pub, self._published)

    def refresh(self) -> None:
        """Call after nodes created or destroyed subscriptions or timers."""
        self._refresh()

    def check_graph(self) -> None:
        """Raise EngineError if the ROS graph shows a publisher on a subscribed topic that is
        not one of the engine's nodes' (ROS graph API: ``count_publishers``)."""
        if not self._entries:
            return
        node = self._entries[0].node
        topics = {se.topic for e in self._entries for se in e.subscriptions} - UNCOUNTED_TOPICS
        for topic in sorted(topics):
            ours = len(self._tracked_publishers.get(topic, ()))
            found = node.count_publishers(topic)
            if found > ours:
                raise EngineError(
                    f"foreign publisher on {topic}: the ROS graph shows {found} publisher(s), "
                    f"the engine's nodes have {ours}"
                )

    def enable_clock(self, node: Node) -> None:
        """Publish ``/clock`` from ``node`` at every step (for bags and external tools)."""
        self._clock_node = node
        self._clock_pub = node.create_publisher(Clock, "/clock", GRAPH_QOS)
        self._track(self._clock_pub)
        self._refresh()

    def step(self, t_ns: int) -> None:
        """Advance simulated time to ``t_ns`` and run everything due at that instant."""
        previous = self.now_ns
        if previous is not None and t_ns <= previous:
            raise EngineError(f"simulated time must increase: step to {t_ns} ns after {previous} ns")
        first = previous is None
        if self.graph_check_every and self.steps % self.graph_check_every == 0:
            self.check_graph()
        self.now_ns = t_ns
        now = TimePoint(t_ns, ROS_TIME)  # rclpy_internals.ros_time_point, without its frame
        if self._publish_clock and self._clock_pub is not None:
            self._clock_pub.publish(CLOCK.encode(divmod(t_ns, 1_000_000_000)))
        published = self._published
        for entry in self._entries:
            timers = entry.timers
            if timers and entry.next_ns > t_ns:
                continue  # lazy delivery: nothing of this node runs in this step
            # The node's clock is set at its first delivery, or before its timers: only in steps
            # where it has something to do. The rcl handles are used without rclpy's ``with
            # handle`` (a use count against destruction by another thread, about 2 us per use
            # on a busy machine): the engine runs every callback in this one thread, and rcl
            # refuses a destroyed handle itself.
            clock_set = False
            for se in entry.subscriptions:
                if se.tracked:
                    count = published[se.topic]
                    seen = se.seen
                    if count == seen:
                        continue  # nothing new on the topic since the last drain
                else:
                    count = published.get(se.topic, 0)
                    seen = se.seen
                if not clock_set:
                    entry.clock.set_ros_time_override(now)
                    clock_set = True
                if not se.fast or seen < 0:
                    # A tracked topic got exactly count - seen messages: take no more than that
                    # (saves the empty take that would end the loop).
                    deliver(se.box, EngineError, limit=count - seen if se.tracked and seen >= 0 else -1,
                            published=count if se.counted else None, single=se.single)
                else:
                    _deliver_counted(se, seen, count, t_ns)
                se.seen = count
            if not timers:
                continue
            if not clock_set:
                entry.clock.set_ros_time_override(now)
            entry.next_ns = _run_due_timers(entry, t_ns, first)
        self.steps += 1

    def traffic(self) -> Traffic:
        """What the engine's nodes published and took so far (see :class:`Traffic`)."""
        publishers = []
        for entry in self._entries:
            for pub in entry.node.publishers:
                if id(pub) in self._tracked_publishers.get(pub.topic_name, ()):
                    publishers.append((pub.topic_name, pub.msg_type, pub.qos_profile))
        return Traffic(
            steps=self.steps,
            published=dict(self._published),
            publishers=tuple(publishers),
            takes=tuple(
                (se.topic, se.box.msg_type, se.box.sub.qos_profile, se.box.taken)
                for entry in self._entries for se in entry.subscriptions
            ),
        )

    def drain(self) -> None:
        """Deliver every waiting message without running timers (at the end of a run), after a
        last check of the ROS graph; a message the engine's nodes did not publish raises."""
        self.check_graph()
        for entry in self._entries:
            for se in entry.subscriptions:
                se.seen = self._published.get(se.topic, 0)
                _deliver(se, se.seen)


def _deliver_counted(se: _SubEntry, seen: int, count: int, t_ns: int) -> None:
    """Take and hand on the ``count - seen`` new messages of a subscription to one counted
    publisher whose callback takes the message alone: :func:`rclpy_internals.deliver` for the
    common case, written out (it runs for every message of the graph, 11 per step at 0.1 ms).
    The checks and their order are ``deliver``'s; the node's clock was set to ``t_ns``."""
    box = se.box
    take, msg_type, raw = se.take, box.msg_type, box.raw
    at_time = se.at_time
    taken = box.taken
    last = box.last_sequence
    try:
        for _ in range(count - seen):
            item = take(msg_type, raw)
            if item is None:
                break
            taken += 1
            if taken > count:
                raise EngineError(too_many_taken(se.topic, taken, count))
            sequence = item[1]["publication_sequence_number"]
            if sequence:
                if sequence <= last:
                    raise EngineError(out_of_sequence(se.topic, sequence, last))
                last = sequence
            else:
                last += 1
            if at_time is not None:
                at_time(t_ns, item[0])
            else:
                box.callback(item[0])
    finally:
        # What was taken is recorded whatever a check or a callback raised.
        box.taken = taken
        box.last_sequence = last


def _run_due_timers(entry: _NodeEntry, t_ns: int, first: bool) -> int:
    """Call the node's timers due at ``t_ns`` (its clock set to ``t_ns``); the node's next due
    time (0: no timer). The rcl handles are used without rclpy's ``with handle``, as in
    :meth:`LockstepExecutor.step`."""
    next_ns = None
    for te in entry.timers:
        if te.next_ns <= t_ns:
            handle = te.handle
            # By convention a timer also fires at the instant the run starts (its creation
            # instant on the simulated clock), so that t = 0 is a control instant like any other.
            if not first:
                handle.call_timer()
            if te.at_time is not None:
                te.at_time(t_ns)
            else:
                te.timer.callback()
            until = handle.time_until_next_call()
            # rcl moves a called timer's next call one period on from the call that was
            # due (and past the present, if it missed some): a timer that was not ready
            # is left more than a period away. This checks what is_timer_ready would
            # have said before the call, without the call.
            if until > te.period_ns and not first:
                te.period_ns = te.timer.timer_period_ns  # (changed by a callback?)
                if until > te.period_ns:
                    raise EngineError(f"timer of {entry.node.get_name()} expected at {t_ns} ns is not ready in rcl")
            te.next_ns = t_ns + (until if until > 1 else 1)
        if next_ns is None or te.next_ns < next_ns:
            next_ns = te.next_ns
    return 0 if next_ns is None else next_ns

"""Replaying a recorded bag: its messages republished as they were, with ``/clock``.

:class:`BagPlayer` is a node that publishes the bag's raw CDR messages (never deserialised)
on their topics. In the lockstep engine it takes the place of the nodes that produced them: at
each step it publishes the messages recorded at that instant, so nodes after it see them in
the same step, as in the original run. :func:`replay_realtime` paces the same publishing by
the wall clock for outside tools (``./scanner replay``), publishing ``/clock`` too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING

from rclpy.node import Node
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock

from scan_nodes.bag.reader import BagReader, RawMessage, RawMessageFeed
from scan_nodes.nodes.common import GRAPH_QOS, now_ns
from scan_nodes.nodes.recorder import message_class
from scan_nodes.sim.errors import GraphError


class _NotRead:
    """A player's next message before its lane was first read."""


_NOT_READ = _NotRead()

if TYPE_CHECKING:
    from scan_nodes.nodes.recorder import MessageSink


class BagPlayer(Node):
    """Publishes a bag's recorded messages at their recorded times."""

    def __init__(self, bag_path: str, topics: Iterable[str] | None = None, *, name: str = "bag_player",
                 feed: RawMessageFeed | None = None, serve_clock: bool = False, **kwargs) -> None:
        """``feed``: take the messages from that one pass over the bag (shared with other
        players, see :class:`~scan_nodes.bag.reader.RawMessageFeed`) instead of opening it.
        ``serve_clock``: also read the bag's ``/clock``, for the :attr:`sink` only (ROS gets the
        replay's own clock)."""
        super().__init__(name, **kwargs)
        self._reader: BagReader | None = None
        if feed is None:
            self._reader = feed_reader = BagReader(bag_path, repair=True).open()
            feed = RawMessageFeed(feed_reader)
        msgtypes = feed.msgtypes
        wanted = [t for t in (topics if topics is not None else msgtypes) if t != "/clock"]
        unknown = [t for t in wanted if t not in msgtypes]
        if unknown:
            self.close()
            raise GraphError(f"topics {unknown} are not in bag {bag_path}; it has {', '.join(msgtypes)}")
        self.topics = wanted
        self._pubs = {t: self.create_publisher(message_class(msgtypes[t]), t, GRAPH_QOS) for t in wanted}
        self._feed = feed
        self._served = [*wanted, "/clock"] if serve_clock and "/clock" in msgtypes else wanted
        self._messages: Iterator[RawMessage] = feed.lane(self._served)
        # Read on first use: the players sharing a feed all take their lanes before it is read.
        self._next: RawMessage | None | _NotRead = _NOT_READ
        self.published = dict.fromkeys(wanted, 0)
        # Sees every message published, beside ROS (./scanner replay --foxglove): a MessageSink.
        self.sink: MessageSink | None = None
        # In the lockstep engine a timer at the graph's step drives publish_due().
        self._timer: Timer | None = None

    def _peek(self) -> RawMessage | None:
        if isinstance(self._next, _NotRead):
            self._next = next(self._messages, None)
        return self._next

    @property
    def schemas(self) -> dict[str, tuple[str, str]]:
        """Topic given to the sink -> (message type, the ``ros2msg`` text the bag embeds)."""
        schemas = self._feed.schemas
        return {t: schemas[t] for t in self._served}

    @property
    def next_time_ns(self) -> int | None:
        message = self._peek()
        return None if message is None else message.timestamp_ns

    def drive_with_timer(self, period_s: float) -> None:
        """Publish what is due at every tick of a timer on the node's (simulated) clock."""
        self._timer = self.create_timer(period_s, lambda: self.publish_due(now_ns(self)))

    def publish_due(self, t_ns: int) -> int:
        """Publish every message recorded at or before ``t_ns`` not yet published."""
        n = 0
        while (msg := self._peek()) is not None and msg.timestamp_ns <= t_ns:
            if msg.topic in self._pubs:  # not the bag's /clock, read for the sink only
                self._pubs[msg.topic].publish(msg.cdr)
                self.published[msg.topic] += 1
            if self.sink is not None:
                self.sink.write(msg.topic, msg.timestamp_ns, msg.cdr)
            n += 1
            self._next = next(self._messages, None)
        return n

    def close(self) -> None:
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None:
            reader.close()


def replay_realtime(
    player: BagPlayer,
    *,
    rate: float = 1.0,
    clock_period_s: float = 1e-3,
    should_stop: Callable[[], bool] = lambda: False,
) -> float:
    """Publish the bag paced at ``rate`` x real time, with ``/clock``; return the simulated span (s).

    ``rate <= 0`` publishes as fast as possible.
    """
    clock_pub = player.create_publisher(Clock, "/clock", GRAPH_QOS)
    clock = Clock()
    first = player.next_time_ns
    if first is None:
        return 0.0
    start_wall = time.perf_counter()
    t_ns = first
    step = max(int(clock_period_s * 1e9), 1)
    while player.next_time_ns is not None and not should_stop():
        if rate > 0:
            delay = start_wall + (t_ns - first) * 1e-9 / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
        clock_pub.publish(clock)
        player.publish_due(t_ns)
        t_ns += step
    return (t_ns - first) * 1e-9

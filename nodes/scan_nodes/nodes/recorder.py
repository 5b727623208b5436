"""``recorder``: writes every topic of the graph, and ``/clock``, to a rosbag2 bag with MCAP storage.

Each topic is stored as rosbag2 stores it: the QoS its publishers offer (``offered_qos_profiles``,
:data:`PUBLISHER_QOS`), the installed ``.msg`` text and rosidl's type hash. ``recorder.topics``
names the topics (default: the graph's and ``/clock``; ``/rosout`` and ``/parameter_events``
when named); a :class:`MessageSink` given to the node sees every recorded message too.
Topics are named relative to the node's namespace (the run's: ``/sc1/large/state`` under
``/sc1``); the bag stores the full names and the namespace (metadata ``scanner.namespace``).

Subscribes with ``raw=True`` (the CDR bytes are written as received, never deserialised),
reliable and deep enough that nothing is dropped in lockstep, and stamps each record with the
simulated time of its reception. On shutdown (SIGINT, SIGTERM, end of the run) the bag is
closed completely with ``metadata.yaml``; if the process is killed outright, every completed
chunk is already on disk and ``./scanner bag repair`` recovers it (:mod:`scan_nodes.bag`).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_parameter_events,
)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from scan_nodes.bag.errors import BagError
from scan_nodes.bag.typesys import RECORDABLE_TOPICS
from scan_nodes.bag.writer import BagWriter
from scan_nodes.core.nodeparams import (
    RUN_CUSTOM_DATA_KEY,
    RUN_NAMESPACE_KEY,
    RecorderConfig,
    recorded_topic_name,
)
from scan_nodes.core.topics import resolve_topic
from scan_nodes.nodes.common import GRAPH_QOS, ParameterError, Parameters, run_node, with_time_given

RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# rcl's rcl_qos_profile_rosout_default, which every node's /rosout publisher offers (rclpy has no
# constant for it): keep last 1000, reliable, transient local, a lifespan of 10 s.
ROSOUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    lifespan=Duration(seconds=10),
)
# What the publishers of a recordable topic offer; every other topic's publisher (the graph's, and
# the engine's /clock) offers GRAPH_QOS.
PUBLISHER_QOS: dict[str, QoSProfile] = {"/rosout": ROSOUT_QOS, "/parameter_events": qos_profile_parameter_events}
# How rmw (and so rosbag2) writes a duration left at its default (0): infinite, LLONG_MAX ns.
_INFINITE = QosTime(9223372036, 854775807)


def offered_qos(topic: str) -> QoSProfile:
    """The QoS profile the publishers of ``topic`` offer."""
    return PUBLISHER_QOS.get(topic, GRAPH_QOS)


def bag_qos(profile: QoSProfile) -> Qos:
    """``profile`` as rosbag2 stores it, with the defaults resolved as Fast DDS reports them.

    History and depth are the publisher's own (discovery cannot see them); a default liveliness
    is automatic and a default duration infinite, as ``get_publishers_info_by_topic`` shows.
    """

    def duration(value: Duration) -> QosTime:
        return _INFINITE if value.nanoseconds == 0 else QosTime(*divmod(value.nanoseconds, 1_000_000_000))

    liveliness = LivelinessPolicy.AUTOMATIC if profile.liveliness == LivelinessPolicy.SYSTEM_DEFAULT else profile.liveliness
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness(int(liveliness)),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


class MessageSink(Protocol):
    """Sees every message the recorder records, beside the bag: the same topic, time and bytes.

    ``open`` is called once with every recorded topic's type and ``ros2msg`` schema text (as the
    bag embeds it) before the first message; ``write`` from the recorder's thread for each
    message; ``close`` when the bag closes.
    """

    def open(self, topics: dict[str, tuple[str, str]]) -> None: ...

    def write(self, topic: str, timestamp_ns: int, cdr: bytes) -> None: ...

    def close(self) -> None: ...


def message_class(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecorderNode(Node):
    """Records the graph's topics to ``bag_path``."""

    def __init__(self, *, sink: MessageSink | None = None, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        config: RecorderConfig = Parameters(self).config("recorder")
        bag_path, topics = config.bag_path, config.topics
        if not bag_path:
            raise ParameterError("recorder: parameter bag_path must name a directory to create, got ''")
        if Path(bag_path).exists():
            raise ParameterError(f"recorder: parameter bag_path must not exist yet, got {bag_path!r}")
        # Relative names resolve under the node's namespace (the run's): the bag holds the full names.
        relative = [recorded_topic_name(t) for t in topics]
        self.topics = {self.resolve_topic_name(t): RECORDABLE_TOPICS[resolve_topic("", t)] for t in relative}
        # In an MCAP metadata record written on open (it survives a killed recorder) and in custom_data;
        # the namespace lets a reader find the graph's topics under it.
        run_metadata = {RUN_NAMESPACE_KEY: self.get_namespace()}
        if config.run_description:
            run_metadata[RUN_CUSTOM_DATA_KEY] = config.run_description
        try:
            qos = {t: [bag_qos(offered_qos(t))] for t in self.topics}
            writer = BagWriter(
                bag_path, self.topics, compression=config.compression, run_metadata=run_metadata, offered_qos_profiles=qos
            ).open()
        except BagError as exc:
            raise ParameterError(f"recorder: cannot create the bag at {bag_path!r}: {exc}") from None
        self.writer: BagWriter | None = writer  # None once closed
        self.bag_path = bag_path
        self.counts = dict.fromkeys(self.topics, 0)
        self.sink = sink
        try:
            if sink is not None:
                sink.open({t: (msgtype, writer.schema_text(t)) for t, msgtype in self.topics.items()})
            for topic, msgtype in self.topics.items():
                self.create_subscription(message_class(msgtype), topic, self._writer_for(topic, writer), RECORD_QOS,
                                         raw=True)
        except BaseException:
            # Stopped while starting (SIGINT shuts rclpy's context down under the half-built node,
            # which its main never gets to close): the bag it opened is closed, not left open.
            self.close()
            raise

    def _writer_for(self, topic: str, writer: BagWriter) -> Callable[[bytes], None]:
        """The subscription callback of ``topic``: stamp with the node's ROS time, write, count.

        It carries the same write with the time given (``callback.at_time(t_ns, data)``,
        :func:`~scan_nodes.nodes.common.with_time_given`): an engine that has just set this
        node's clock to ``t_ns`` delivers through it without reading the clock back."""
        write_at = writer.topic_writer(topic, also_count=self.counts)
        clock = self.get_clock().handle  # read directly: this runs for every message of the graph
        sink = self.sink
        if sink is not None:
            write, sink_write = write_at, sink.write

            def write_at(t_ns: int, data: bytes | memoryview) -> None:
                write(t_ns, data)
                sink_write(topic, t_ns, bytes(data))

        def on_message(data: bytes) -> None:
            with clock:
                t_ns = clock.get_now().nanoseconds
            write_at(t_ns, data)

        return with_time_given(on_message, write_at)

    def close(self) -> None:
        """Close the bag (idempotent) and report what was received."""
        writer, self.writer = getattr(self, "writer", None), None
        sink, self.sink = getattr(self, "sink", None), None
        if sink is not None:
            sink.close()
        if writer is not None:
            writer.close()
            summary = ", ".join(f"{t}: {n}" for t, n in self.counts.items())
            self.get_logger().info(f"bag {self.bag_path} closed; received {summary}")


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(RecorderNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

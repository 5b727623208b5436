"""``recorder``: writes every topic of the graph, and ``/clock``, to a rosbag2 bag with MCAP storage.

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

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from scan_nodes.bag.errors import BagError
from scan_nodes.bag.typesys import GRAPH_TOPIC_TYPES
from scan_nodes.bag.writer import BagWriter
from scan_nodes.core.nodeparams import (
    RUN_CUSTOM_DATA_KEY,
    RUN_NAMESPACE_KEY,
    RecorderConfig,
    recorded_topic_name,
)
from scan_nodes.core.topics import resolve_topic
from scan_nodes.nodes.common import ParameterError, Parameters, run_node

RECORD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def message_class(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecorderNode(Node):
    """Records the graph's topics to ``bag_path``."""

    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        config: RecorderConfig = Parameters(self).config("recorder")
        bag_path, topics = config.bag_path, config.topics
        if not bag_path:
            raise ParameterError("recorder: parameter bag_path must name a directory to create, got ''")
        if Path(bag_path).exists():
            raise ParameterError(f"recorder: parameter bag_path must not exist yet, got {bag_path!r}")
        # Relative names resolve under the node's namespace (the run's): the bag holds the full names.
        relative = [recorded_topic_name(t) for t in topics]
        self.topics = {self.resolve_topic_name(t): GRAPH_TOPIC_TYPES[resolve_topic("", t)] for t in relative}
        # In an MCAP metadata record written on open (it survives a killed recorder) and in custom_data;
        # the namespace lets a reader find the graph's topics under it.
        run_metadata = {RUN_NAMESPACE_KEY: self.get_namespace()}
        if config.run_description:
            run_metadata[RUN_CUSTOM_DATA_KEY] = config.run_description
        try:
            self.writer = BagWriter(bag_path, self.topics, compression=config.compression, run_metadata=run_metadata).open()
        except BagError as exc:
            raise ParameterError(f"recorder: cannot create the bag at {bag_path!r}: {exc}") from None
        self.bag_path = bag_path
        self.counts = dict.fromkeys(self.topics, 0)
        for topic, msgtype in self.topics.items():
            self.create_subscription(message_class(msgtype), topic, self._writer_for(topic), RECORD_QOS, raw=True)

    def _writer_for(self, topic: str):
        write = self.writer.write
        counts = self.counts
        clock = self.get_clock().handle  # read directly: this runs for every message of the graph

        def on_message(data: bytes) -> None:
            with clock:
                t_ns = clock.get_now().nanoseconds
            write(topic, t_ns, data)
            counts[topic] += 1

        return on_message

    def close(self) -> None:
        """Close the bag (idempotent) and report what was received."""
        writer, self.writer = getattr(self, "writer", None), None
        if writer is not None:
            writer.close()
            summary = ", ".join(f"{t}: {n}" for t, n in self.counts.items())
            self.get_logger().info(f"bag {self.bag_path} closed; received {summary}")


def main(args: list[str] | None = None, spin: Callable[[Node], None] | None = None) -> int:
    return run_node(RecorderNode, args, spin=spin)


if __name__ == "__main__":
    sys.exit(main())

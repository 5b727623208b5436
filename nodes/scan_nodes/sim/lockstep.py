"""Lockstep across processes: the worker side, inside every node executable.

When a node executable is started by ``./scanner sim --processes``, the environment variable
``SCANNER_LOCKSTEP`` names the coordinator's Unix socket, and :func:`scan_nodes.nodes.common.run_node`
hands the node to :class:`LockstepWorker` instead of ``rclpy.spin``. Started any other way
(``ros2 run``), the node spins normally on ``/clock``.

The protocol is one text line per message:

- worker -> coordinator on connect: ``H <node> <subscribed topics> <published topics>``;
- ``R <topic>=<n>,...`` (coordinator): wait until each subscription sees that many publishers
  and each publisher that many subscribers; answer ``OK``;
- ``S <k> <t_ns> <topic>=<count>,...``: set the clock to ``t_ns``, take messages until each
  subscribed topic has delivered ``count`` messages in total (the coordinator sums what the
  publishers reported), run the timers due at ``t_ns`` (all of them at the first step), then
  answer ``D <topic>=<published count>,...``;
- ``Q <t_ns>``: take what is still waiting at the time of the last step begun, close the node
  (the recorder closes its bag) and answer ``B <topic>=<received>,...``.

Any failure is answered with ``E <reason>`` so the coordinator can name the node and stop.
"""

from __future__ import annotations

import os
import socket
import time

from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.time import Time

LOCKSTEP_ENV = "SCANNER_LOCKSTEP"
DELIVERY_TIMEOUT_S = 5.0


class LockstepError(RuntimeError):
    """The lockstep protocol broke (a message never arrived, the coordinator went away)."""


def lockstep_channel_from_env() -> str | None:
    """The coordinator's socket path when this process is stepped by one, else None."""
    return os.environ.get(LOCKSTEP_ENV) or None


def format_counts(counts: dict[str, int]) -> str:
    return ",".join(f"{t}={n}" for t, n in counts.items()) or "-"


def parse_counts(text: str) -> dict[str, int]:
    if text in ("", "-"):
        return {}
    out = {}
    for item in text.split(","):
        topic, _, n = item.rpartition("=")
        out[topic] = int(n)
    return out


class LineChannel:
    """Line-oriented messages over a connected stream socket."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self._buffer = b""

    def send(self, line: str) -> None:
        self.sock.sendall(line.encode() + b"\n")

    def recv(self) -> str:
        while b"\n" not in self._buffer:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise LockstepError("connection closed")
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line.decode()


class LockstepWorker:
    """Runs one node under the coordinator's steps."""

    def __init__(self, node: Node, channel: str) -> None:
        self.node = node
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.connect(channel)
        self.channel = LineChannel(sock)
        time_source = getattr(node, "_time_source", None)
        clock_sub = getattr(time_source, "_clock_sub", None)
        self.subscriptions = [s for s in node.subscriptions if s is not clock_sub]
        self.timers = [t for t in node.timers if t.clock.clock_type == ClockType.ROS_TIME]
        self.received = {s.topic_name: 0 for s in self.subscriptions}
        self.published: dict[str, int] = {}
        for pub in node.publishers:
            if pub.topic_name == "/parameter_events" or pub.topic_name.startswith("/rosout"):
                continue
            self._count_publications(pub)
        self.steps = 0

    def _count_publications(self, pub) -> None:
        topic = pub.topic_name
        self.published[topic] = 0
        publish = pub.publish
        published = self.published

        def counted(msg) -> None:
            publish(msg)
            published[topic] += 1

        pub.publish = counted

    def _take_all(self, sub: Subscription) -> None:
        handle = sub.handle
        with handle:
            while True:
                item = handle.take_message(sub.msg_type, sub.raw)
                if item is None:
                    return
                self.received[sub.topic_name] += 1
                if sub._callback_type is Subscription.CallbackType.MessageOnly:
                    sub.callback(item[0])
                else:
                    sub.callback(*item)

    def _deliver_until(self, expected: dict[str, int]) -> None:
        deadline = None
        while True:
            for sub in self.subscriptions:
                self._take_all(sub)
            missing = {t: n for t, n in expected.items() if self.received.get(t, 0) < n}
            if not missing:
                return
            now = time.monotonic()
            if deadline is None:
                deadline = now + DELIVERY_TIMEOUT_S
            elif now > deadline:
                detail = ", ".join(f"{t}: {self.received.get(t, 0)} of {n}" for t, n in missing.items())
                raise LockstepError(f"messages did not arrive within {DELIVERY_TIMEOUT_S:g} s ({detail})")

    def _wait_matched(self, expected: dict[str, int]) -> None:
        deadline = time.monotonic() + 30.0
        while True:
            missing = []
            for sub in self.subscriptions:
                want = expected.get(sub.topic_name)
                if want is not None and sub.get_publisher_count() < want:
                    missing.append(f"{sub.topic_name} has {sub.get_publisher_count()} of {want} publishers")
            for pub in self.node.publishers:
                want = expected.get(pub.topic_name)
                if want is not None and pub.topic_name in self.published and pub.get_subscription_count() < want:
                    missing.append(f"{pub.topic_name} has {pub.get_subscription_count()} of {want} subscribers")
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LockstepError("discovery incomplete after 30 s: " + "; ".join(missing))
            time.sleep(0.005)

    def _step(self, t_ns: int, expected: dict[str, int]) -> None:
        self.node.get_clock().set_ros_time_override(Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME))
        self._deliver_until(expected)
        first = self.steps == 0
        due = self.timers if first else [t for t in self.timers if t.handle.is_timer_ready()]
        for timer in due:
            if not first:
                with timer.handle:
                    timer.handle.call_timer()
            timer.callback()
        self.steps += 1

    def run(self) -> None:
        ch = self.channel
        subs = ",".join(sorted(self.received)) or "-"
        pubs = ",".join(sorted(self.published)) or "-"
        ch.send(f"H {self.node.get_name()} {subs} {pubs}")
        while True:
            try:
                line = ch.recv()
            except (LockstepError, OSError):
                return  # the coordinator went away: stop like on SIGINT
            kind, _, rest = line.partition(" ")
            try:
                if kind == "S":
                    _k, t_text, counts = rest.split(" ")
                    self._step(int(t_text), parse_counts(counts))
                    ch.send(f"D {format_counts(self.published)}")
                elif kind == "R":
                    self._wait_matched(parse_counts(rest))
                    ch.send("OK")
                elif kind == "Q":
                    # Messages still waiting were published in the last step the coordinator
                    # began (a run can end inside a step when a node fails): log them at it.
                    if rest:
                        self.node.get_clock().set_ros_time_override(
                            Time(nanoseconds=int(rest), clock_type=ClockType.ROS_TIME)
                        )
                    for sub in self.subscriptions:
                        self._take_all(sub)
                    close = getattr(self.node, "close", None)
                    if close is not None:
                        close()
                    ch.send(f"B {format_counts(self.received)}")
                    return
                else:
                    raise LockstepError(f"unknown request {line!r}")
            except Exception as exc:  # reported to the coordinator, which names this node
                ch.send(f"E {type(exc).__name__}: {exc}".replace("\n", " "))
                return

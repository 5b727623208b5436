"""A live view of recorded messages: the Foxglove WebSocket protocol, served with ``foxglove-sdk``.

:class:`FoxgloveServer` is a :class:`~scan_nodes.nodes.recorder.MessageSink`: the recorder (or a
bag replay) gives it every message it records, and it serves each topic as a Foxglove channel
with ``cdr`` encoding and the ``ros2msg`` schema the bag embeds, each payload exactly the CDR
bytes the bag records, logged at the bag time (simulated time, ns). Foxglove (``Open
connection`` -> ``Foxglove WebSocket``, ``ws://HOST:PORT``) or any client of the protocol
(subprotocol ``foxglove.sdk.v1``) subscribes to what it wants; a message on a channel nobody
subscribes to costs next to nothing. Messages logged before a client subscribed are not sent to it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .errors import BagArgumentError, BagError

if TYPE_CHECKING:
    from foxglove.channel import Channel

DEFAULT_HOST = "127.0.0.1"
# After a client's first subscription, how long no further one must come before a replay starts: a
# client subscribes to the channels it wants in one go (Foxglove: those of its panels).
SUBSCRIPTIONS_SETTLE_S = 0.3


def parse_address(text: str, *, name: str = "--foxglove") -> tuple[str, int]:
    """``[HOST:]PORT`` -> ``(host, port)``; port 0 picks a free one.

    Raises:
        ValueError: naming ``name`` and what is allowed.
    """
    host, _, port_text = text.rpartition(":")
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise BagArgumentError(f"{name} must be [HOST:]PORT with PORT 0..65535 (0: any free port), got {text!r}")
    return host, port


class FoxgloveServer:
    """Serves recorded messages over the Foxglove WebSocket protocol while they are recorded.

    Args:
        host, port: where to listen (port 0: a free port, see :attr:`port`).
        wait_for_subscriber: track subscriptions, for :meth:`wait_for_subscriber`.

    The server starts on construction (clients may connect at once) and stops on :meth:`close`.

    Raises:
        BagError: the server cannot listen there (address in use, not an address of this host).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = 0, *, wait_for_subscriber: bool = False) -> None:
        import foxglove

        self._foxglove = foxglove
        self._context = foxglove.Context()  # this server's channels only, whatever else runs in the process
        self._subscribed_at: float | None = None
        server = self

        class _Listener(foxglove.ServerListener):
            def on_subscribe(self, client: object, channel: object) -> None:
                server._subscribed_at = time.monotonic()

        listener = _Listener() if wait_for_subscriber else None
        self._server: Any = None
        try:
            self._server = foxglove.start_server(
                name="scanner", host=host, port=port, context=self._context, server_listener=listener,
            )
        except RuntimeError as err:
            raise BagError(f"cannot serve Foxglove on {host}:{port}: {err}") from None
        self.host = host
        self._channels: dict[str, Channel] = {}
        self._log: dict[str, Callable[..., None]] = {}

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def wait_for_subscriber(self, should_stop: Callable[[], bool] = lambda: False) -> bool:
        """Block until a client subscribed (and its subscriptions settled); False if ``should_stop``."""
        while not should_stop():
            subscribed_at = self._subscribed_at
            if subscribed_at is not None and time.monotonic() - subscribed_at >= SUBSCRIPTIONS_SETTLE_S:
                return True
            time.sleep(0.05)
        return False

    def open(self, topics: dict[str, tuple[str, str]]) -> None:
        """Advertise ``topic -> (message type, ros2msg schema text)``."""
        fox = self._foxglove
        for topic, (msgtype, schema_text) in topics.items():
            if topic in self._channels:
                continue
            channel = fox.Channel(
                topic, message_encoding="cdr", context=self._context,
                schema=fox.Schema(name=msgtype, encoding="ros2msg", data=schema_text.encode("utf-8")),
            )
            self._channels[topic] = channel
            self._log[topic] = channel.log

    def write(self, topic: str, timestamp_ns: int, cdr: bytes) -> None:
        """Send one message (its CDR bytes as recorded) to the clients subscribed to ``topic``."""
        self._log[topic](bytes(cdr), log_time=timestamp_ns)

    def close(self) -> None:
        """Stop serving (idempotent)."""
        server, self._server = getattr(self, "_server", None), None
        if server is not None:
            for channel in self._channels.values():
                channel.close()
            server.stop()

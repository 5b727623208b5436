"""Writing rosbag2 bags (MCAP storage) from already-serialised CDR bytes or message objects.

:class:`BagWriter` wraps rosbags' rosbag2 ``Writer`` with MCAP storage and adds what a
recorder needs: topic-keyed writes, per-topic counts and a durability guarantee.

How rosbags' MCAP writer buffers (rosbags 0.11.9, ``McapWriter``): messages are appended to
an in-memory chunk; when the chunk exceeds 1 MiB (fixed) it is written to the file as one
Chunk record followed by its MessageIndex records; the file object is an ordinary buffered
``open('xb')`` that is never flushed before close.  A chunk record larger than the file
buffer (8 KiB) passes straight to the OS, but the index records after it, and any chunk
smaller than the buffer, stay in the process until the buffer fills.  The summary, footer
and ``metadata.yaml`` are written only on close; the schemas and channels go into the first
chunk, so a writer killed before its first chunk leaves no usable data.

What :class:`BagWriter` changes: the chunk is closed at ``chunk_size`` (default 256 KiB; the
measured write rate is the same as with 1 MiB, see :mod:`.benchmark`) or when it is older
than ``flush_interval_s``, or on :meth:`BagWriter.flush`, and the file is flushed right after
every chunk.

Durability guarantee of :class:`BagWriter`:

- Closed normally, by leaving the ``with`` block, or by an exception propagating out of it
  (``KeyboardInterrupt`` from SIGINT, or whatever the caller raises on SIGTERM): the pending
  chunk, the summary, the footer and ``metadata.yaml`` are all written; nothing is lost.
  (rosbags alone *aborts* on an exception and drops the pending chunk and the metadata.)
- Killed outright (SIGKILL, crash of the interpreter): every message in a chunk that was
  completed is in the file, because each completed chunk is flushed to the operating system
  at once.  Lost are only the messages of the pending chunk: at most ``chunk_size`` bytes of
  records, and, with ``flush_interval_s`` set, at most the messages written during the last
  ``flush_interval_s`` seconds of wall time before the last write (the age is checked on
  each write, so when traffic stops, call :meth:`BagWriter.flush`, e.g. from a timer).
  :func:`repair_bag` recovers the completed chunks and regenerates ``metadata.yaml``;
  ``custom_data`` is only written on close and is lost with a kill.
- Power loss: data flushed to the OS may still be in the page cache; pass ``fsync=True`` to
  ``os.fsync`` after every chunk (slower) if that matters.

Chunk boundaries driven by ``flush_interval_s`` depend on wall time, so the byte layout of
two recordings of the same run may differ; the recorded messages and their order do not.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter

from .errors import BagError
from .typesys import scanner_typestore

if TYPE_CHECKING:
    from rosbags.interfaces import Connection, Qos
    from rosbags.typesys.store import Typestore

# rosbags closes a chunk when it exceeds 1 MiB whatever we ask for, so that is the largest
# chunk size we can honour; small chunks cost throughput (one Chunk + index records each).
MAX_CHUNK_SIZE = 2**20
MIN_CHUNK_SIZE = 1024
DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_FLUSH_INTERVAL_S = 1.0
ROSBAG2_VERSION = 9
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")


class _FlushingMcapWriter(McapWriter):
    """rosbags' MCAP storage writer that closes chunks early and flushes each one to the OS."""

    # Defaults; BagWriter sets the instance values right after the storage is created.
    chunk_size: int = MAX_CHUNK_SIZE
    flush_interval_s: float | None = None
    fsync: bool = False
    on_chunk_flushed: Callable[[int], None] | None = None

    def __init__(self, path: Path, compression: object) -> None:
        super().__init__(path, compression)  # type: ignore[arg-type]
        self.pending_messages = 0
        self.flushed_messages = 0
        self._chunk_opened_at = time.monotonic()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        # Same records and statistics as rosbags' McapWriter.write, packed with one struct
        # instead of a BytesIO and five int.to_bytes per message (about 4x faster; the
        # recorder pays this for every message of the graph).
        chunk = self.chunk
        if not self.pending_messages:
            self._chunk_opened_at = time.monotonic()
        self.pending_messages += 1
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        self.channel_stats[connection.id] += 1
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        bio = chunk.bio
        chunk.msgs[connection.id].append((timestamp, bio.tell()))
        # Message record: opcode 0x05, length, channel id, sequence 0, log and publish time.
        bio.write(_MESSAGE_HEADER.pack(0x05, 22 + len(data), connection.id, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() >= self.chunk_size or (
            self.flush_interval_s is not None
            and time.monotonic() - self._chunk_opened_at >= self.flush_interval_s
        ):
            self.close_chunk()

    def close_chunk(self) -> None:
        super().close_chunk()
        self.bio.flush()
        if self.fsync:
            os.fsync(self.bio.fileno())
        self.flushed_messages += self.pending_messages
        self.pending_messages = 0
        if self.on_chunk_flushed is not None:
            self.on_chunk_flushed(self.flushed_messages)

    def flush_pending(self) -> None:
        """Close the pending chunk now if it holds messages."""
        if self.pending_messages:
            self.close_chunk()


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _FlushingMcapWriter}  # type: ignore[dict-item]


class BagWriter:
    """Context manager writing one rosbag2 bag with MCAP storage.

    Args:
        path: bag directory to create (must not exist); the MCAP file is ``path/NAME.mcap``.
        topics: topic -> message type (``"scan_msgs/msg/MirrorState"``), registered on open.
        typestore: typestore knowing every message type; default :func:`scanner_typestore`.
        chunk_size: bytes of records after which a chunk is written and flushed,
            ``MIN_CHUNK_SIZE`` .. ``MAX_CHUNK_SIZE``; the most a SIGKILL can lose.
        flush_interval_s: also close the pending chunk when its first message is older than
            this (wall time, checked on each write); ``None``: size only.
        fsync: ``os.fsync`` after every chunk (survives power loss, slower).
        on_chunk_flushed: called with the total number of messages flushed so far after each
            chunk reached the OS.
        custom_data: string key/values stored in ``metadata.yaml`` (``custom_data``).
        offered_qos_profiles: topic -> the publishers' QoS (rosbags ``Qos``), stored in the
            bag for a later ``ros2 bag play``; topics not listed store none.

    Not thread-safe: call it from one thread (the recorder's executor thread).
    """

    def __init__(
        self,
        path: Path | str,
        topics: Mapping[str, str],
        *,
        typestore: Typestore | None = None,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval_s: float | None = DEFAULT_FLUSH_INTERVAL_S,
        fsync: bool = False,
        on_chunk_flushed: Callable[[int], None] | None = None,
        custom_data: Mapping[str, str] | None = None,
        offered_qos_profiles: Mapping[str, Sequence[Qos]] | None = None,
    ) -> None:
        if not MIN_CHUNK_SIZE <= chunk_size <= MAX_CHUNK_SIZE:
            raise ValueError(
                f"chunk_size must be {MIN_CHUNK_SIZE}..{MAX_CHUNK_SIZE} bytes, got {chunk_size}"
            )
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0 s or None, got {flush_interval_s}")
        self.path = Path(path)
        self.typestore = typestore if typestore is not None else scanner_typestore()
        self.chunk_size = chunk_size
        self.flush_interval_s = flush_interval_s
        self.fsync = fsync
        self.on_chunk_flushed = on_chunk_flushed
        self._initial_topics = dict(topics)
        self._custom_data = dict(custom_data or {})
        self._initial_qos = dict(offered_qos_profiles or {})
        self._writer: _Rosbag2Writer | None = None
        self._storage: _FlushingMcapWriter | None = None
        self._connections: dict[str, Connection] = {}
        self._msgtypes: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._closed = False

    # -- lifecycle -------------------------------------------------------------------------

    def open(self) -> BagWriter:
        """Create the bag directory and MCAP file and register the topics."""
        if self._writer is not None or self._closed:
            raise BagError(f"bag writer for {self.path} was already opened")
        try:
            writer = _Rosbag2Writer(
                self.path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP
            )
            writer.open()
        except WriterError as err:
            raise BagError(f"cannot create bag {self.path}: {err}") from err
        except OSError as err:
            raise BagError(f"cannot create bag {self.path}: {err.strerror}") from err
        storage = writer.storage
        if not isinstance(storage, _FlushingMcapWriter):  # an explicit check: python -O drops asserts
            raise BagError(f"bag writer for {self.path}: rosbags gave a {type(storage).__name__}, not the flushing MCAP storage")
        storage.chunk_size = self.chunk_size
        storage.flush_interval_s = self.flush_interval_s
        storage.fsync = self.fsync
        storage.on_chunk_flushed = self.on_chunk_flushed
        self._writer, self._storage = writer, storage
        try:
            for key, value in self._custom_data.items():
                self.set_custom_data(key, value)
            for topic, msgtype in self._initial_topics.items():
                self.add_topic(
                    topic, msgtype, offered_qos_profiles=self._initial_qos.get(topic, ())
                )
        except BaseException:
            self._abort()
            raise
        return self

    def close(self) -> None:
        """Write the pending chunk, the MCAP summary and footer, and ``metadata.yaml``."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        self._closed = True
        try:
            writer.close()
        except BaseException as err:
            # Keep whatever reached the file; repair_bag can restore the rest.
            try:
                writer.abort()
            except Exception:  # noqa: BLE001 - the close error is the one to report
                pass
            if isinstance(err, Exception):
                raise BagError(f"cannot close bag {self.path}: {err}") from err
            raise

    def _abort(self) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            self._closed = True
            writer.abort()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        # Close properly even when an exception (SIGINT's KeyboardInterrupt, ...) ends the
        # block: everything written so far is kept. rosbags would abort here instead.
        self.close()

    # -- topics ----------------------------------------------------------------------------

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        offered_qos_profiles: Sequence[Qos] = (),
        msgdef: str | None = None,
        rihs01: str | None = None,
    ) -> None:
        """Register ``topic`` with message type ``msgtype`` (the bag must be open).

        ``msgdef`` (the ``ros2msg`` text) and ``rihs01`` (its type hash) store a definition
        verbatim instead of generating it from the typestore (used by repair); give both.
        """
        writer = self._require_open()
        if (msgdef is None) != (rihs01 is None):
            raise ValueError("msgdef and rihs01 must be given together or not at all")
        if topic in self._connections:
            if self._msgtypes[topic] == msgtype:
                return
            raise BagError(
                f"topic {topic} is already registered with type {self._msgtypes[topic]}, "
                f"cannot re-register it as {msgtype}"
            )
        if msgdef is None and msgtype not in self.typestore.fielddefs:
            raise BagError(f"message type {msgtype} of topic {topic} is not in the typestore")
        try:
            connection = writer.add_connection(
                topic,
                msgtype,
                typestore=self.typestore,
                msgdef=msgdef,
                rihs01=rihs01,
                offered_qos_profiles=offered_qos_profiles,
            )
        except WriterError as err:
            raise BagError(f"cannot add topic {topic} ({msgtype}): {err}") from err
        self._connections[topic] = connection
        self._msgtypes[topic] = msgtype
        self._counts[topic] = 0

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` in ``custom_data`` of ``metadata.yaml`` (written on close)."""
        writer = self._require_open()
        try:
            writer.set_custom_data(key, value)
        except WriterError as err:
            raise BagError(f"cannot set custom_data {key!r}: {err}") from err

    @property
    def topics(self) -> dict[str, str]:
        """Registered topic -> message type."""
        return dict(self._msgtypes)

    # -- writing ---------------------------------------------------------------------------

    def write(self, topic: str, timestamp_ns: int, cdr: bytes | memoryview) -> None:
        """Write one already-serialised CDR message (the fast path for a raw recorder).

        Args:
            topic: a registered topic.
            timestamp_ns: the bag (log) time of the message, integer ns >= 0.
            cdr: the CDR bytes including the 4-byte encapsulation header.
        """
        writer = self._writer
        if writer is None:
            self._require_open()
        try:
            connection = self._connections[topic]
        except KeyError:
            raise BagError(
                f"topic {topic} is not registered; registered: {sorted(self._connections)}"
            ) from None
        if timestamp_ns < 0:
            raise BagError(f"timestamp_ns must be >= 0 ns, got {timestamp_ns} on {topic}")
        # rosbags' Writer.write only checks the connection (ours are registered) and counts;
        # going to the storage directly skips its per-message list scan.
        self._storage.write(connection, timestamp_ns, cdr)  # type: ignore[union-attr]
        writer.counts[connection.id] += 1  # type: ignore[union-attr]
        if timestamp_ns < writer.min_timestamp:  # type: ignore[union-attr]
            writer.min_timestamp = timestamp_ns  # type: ignore[union-attr]
        if timestamp_ns > writer.max_timestamp:  # type: ignore[union-attr]
            writer.max_timestamp = timestamp_ns  # type: ignore[union-attr]
        self._counts[topic] += 1

    def write_message(self, topic: str, timestamp_ns: int, message: object) -> None:
        """Serialise ``message`` (a typestore message object) to CDR and write it."""
        msgtype = self._msgtypes.get(topic)
        if msgtype is None:
            raise BagError(
                f"topic {topic} is not registered; registered: {sorted(self._connections)}"
            )
        try:
            cdr = self.typestore.serialize_cdr(message, msgtype)
        except Exception as err:
            raise BagError(f"cannot serialise a {msgtype} for {topic}: {err}") from err
        self.write(topic, timestamp_ns, cdr)

    def flush(self) -> None:
        """Write and flush the pending chunk now (e.g. from a timer when traffic stops)."""
        self._require_open()
        if self._storage is None:
            raise BagError(f"bag writer for {self.path} has no storage open")
        self._storage.flush_pending()

    # -- counts ----------------------------------------------------------------------------

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written in total."""
        return sum(self._counts.values())

    @property
    def flushed_count(self) -> int:
        """Messages in chunks that reached the OS: what a SIGKILL now would not lose."""
        return self._storage.flushed_messages if self._storage is not None else 0

    @property
    def mcap_path(self) -> Path:
        """The MCAP file of the bag."""
        return self.path / f"{self.path.name}.mcap"

    def _require_open(self) -> _Rosbag2Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not open"
            raise BagError(f"bag writer for {self.path} is {state}")
        return self._writer

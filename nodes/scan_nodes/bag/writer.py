"""Writing rosbag2 bags (MCAP storage) from already-serialised CDR bytes or message objects.

:class:`BagWriter` wraps rosbags' rosbag2 ``Writer`` with MCAP storage and adds what a
recorder needs: topic-keyed writes, per-topic counts, a durability guarantee, integrity data
(CRCs), chunk compression and run metadata.

How rosbags' MCAP writer buffers (rosbags 0.11.9, ``McapWriter``): messages are appended to
an in-memory chunk; when the chunk exceeds 1 MiB (fixed) it is written to the file as one
Chunk record followed by its MessageIndex records; the file object is an ordinary buffered
``open('xb')`` that is never flushed before close.  The summary, footer and
``metadata.yaml`` are written only on close; the schemas and channels go into the first
chunk.  Every CRC it writes is 0 (allowed by MCAP, but then no reader can detect damage), and
its only compression is zstd for everything.

What :class:`BagWriter`'s storage (:class:`_CheckedMcapWriter`) changes:

- the chunk is closed at ``chunk_size`` (default 256 KiB; the measured write rate is the same
  as with 1 MiB, see :mod:`.benchmark`) or when it is older than ``flush_interval_s``, or on
  :meth:`BagWriter.flush`, and the file is flushed right after every chunk;
- every chunk stores the CRC-32 of its records, DataEnd the CRC-32 of the whole data section
  and the footer that of the summary (checked by :mod:`.integrity`, mcap's reader with
  ``validate_crcs``, Foxglove's ``validateCrcs``; rosbags checks the chunk CRCs as it reads);
- chunks are compressed with ``compression``: ``none`` (default, as rosbag2), ``zstd`` or
  ``lz4`` (MCAP's two compressions);
- ``run_metadata`` goes into an MCAP Metadata record written and flushed on open, indexed in
  the summary, and into ``custom_data`` of ``metadata.yaml``;
- each channel's metadata holds ``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01), and
  each schema is the installed ``.msg`` text with its comments, as rosbag2 writes them
  (:mod:`.definitions`); ``chunk_size`` counts the message records of a chunk, not the schema
  and channel records rosbags puts in it (the schema texts with comments are several KiB).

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
  :func:`repair_bag` recovers the completed chunks and regenerates ``metadata.yaml``; the run
  metadata survives (its record is on disk from the start), other ``custom_data`` is only
  written on close and is lost with a kill.
- Power loss: data flushed to the OS may still be in the page cache; pass ``fsync=True`` to
  ``os.fsync`` after every chunk (slower) if that matters.

Chunk boundaries driven by ``flush_interval_s`` depend on wall time, so the byte layout of
two recordings of the same run may differ; the recorded messages and their order do not.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from io import BytesIO
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Final, cast

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import (
    Channel,
    CompressionMode,
    McapWriter,
    PendingChunk,
    write_channel,
    write_schema,
)

from scan_nodes.core.nodeparams import DEFAULT_BAG_COMPRESSION as DEFAULT_COMPRESSION

from .definitions import installed_rosbag2_definition, rosbag2_definition
from .errors import BagArgumentError, BagError
from .mcapfile import (
    COMPRESSIONS,
    FOOTER_BODY,
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    RECORD_HEADER,
    CrcFile,
    compress,
    prefixed,
    record_bytes,
    string_map,
)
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
ROSBAG2_VERSION: Final = 9
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start, message end, uncompressed size, crc
_CHANNEL_ID = struct.Struct("<H")
_CHANNEL_OFFSET = struct.Struct("<HQ")
_CHANNEL_COUNT = struct.Struct("<HQ")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
# Name of the MCAP Metadata record holding the run metadata given to BagWriter.
RUN_METADATA_RECORD = "scanner_run"


def _flat_index(chunk: PendingChunk) -> dict[int, list[int]]:
    """The pending chunk's message index per channel, kept as flat (log time, offset) pairs
    (rosbags keeps a list of tuples there), packed as they are when the chunk closes."""
    return cast("dict[int, list[int]]", chunk.msgs)


class _CheckedMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with CRCs, chunk compression, early chunks and metadata.

    Differences from rosbags' ``McapWriter`` (whose schema and channel bookkeeping it keeps):
    every chunk carries the CRC-32 of its records and is compressed with ``compression``
    (an MCAP compression string); the DataEnd record carries the data-section CRC and the
    footer the summary CRC, so readers that validate CRCs (mcap, Foxglove, rosbags for
    chunks, :mod:`.integrity`) can detect damage.  Chunks close at ``chunk_size`` bytes or
    ``flush_interval_s`` and are flushed to the OS at once; Metadata records can be written
    at any time between chunks (:meth:`write_metadata`) and are indexed in the summary.
    """

    # Defaults; BagWriter sets the instance values right after the storage is created.
    chunk_size: int = MAX_CHUNK_SIZE
    flush_interval_s: float | None = None
    fsync: bool = False
    on_chunk_flushed: Callable[[int], None] | None = None
    compression: str = ""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        # rosbags wrote the magic and the Header record; the data-section CRC starts there.
        self.bio.flush()
        self._crc_bio = CrcFile(self.bio, zlib.crc32(self.path.read_bytes()))
        self.bio = self._crc_bio  # type: ignore[assignment]  # rosbags types it BufferedWriter; CrcFile writes like one
        self.compression = ""
        self.pending_messages = 0
        self.flushed_messages = 0
        self._chunk_opened_at = time.monotonic()
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []
        self._definition_bytes = 0  # schema and channel records in the pending chunk
        # Messages of the pending chunk that BagWriter.topic_writer handed over and that are not
        # in the chunk's records yet: (channel id, log time, CDR), written out in one go
        # (_materialize) when the chunk closes or before anything else goes into it.
        self.batch: list[tuple[int, int, bytes]] = []
        self.fill = 0  # bytes of message records in the pending chunk, the batch's included
        self.owner: Writer | None = None  # the rosbags writer whose counts and time bounds the batch updates

    def add_msgtype(self, connection: Connection) -> None:
        self._materialize()  # the records in the order they came
        before = self.chunk.bio.tell()
        super().add_msgtype(connection)
        self._definition_bytes += self.chunk.bio.tell() - before

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Register a channel with the metadata rosbag2 gives it: the QoS and the type hash."""
        metadata = string_map({
            "offered_qos_profiles": offered_qos_profiles, "topic_type_hash": connection.digest,
        })[_U32.size:]  # rosbags' Channel keeps the map's entries without their length prefix
        if not isinstance(connection.ext, ConnectionExtRosbag2):
            raise BagError(f"topic {connection.topic}: a rosbag2 writer got a {type(connection.ext).__name__} connection")
        self._materialize()  # the records in the order they came
        self.channels.append(Channel(
            connection.id, connection.msgtype, connection.topic, connection.ext.serialization_format, metadata,
        ))
        self.channel_stats[connection.id] = 0
        before = self.chunk.bio.tell()
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)
        self._definition_bytes += self.chunk.bio.tell() - before

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        # Same records and statistics as rosbags' McapWriter.write, packed with one struct
        # instead of a BytesIO and five int.to_bytes per message (about 4x faster; the
        # recorder pays this for every message of the graph). BagWriter.topic_writer does the
        # same, batched: change both together.
        self._materialize()  # the records in the order they came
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
        start = bio.tell()
        _flat_index(chunk)[connection.id] += (timestamp, start)
        # Message record: opcode 0x05, length, channel id, sequence 0, log and publish time (one write).
        size = 22 + len(data)
        bio.write(_MESSAGE_HEADER.pack(0x05, size, connection.id, 0, timestamp, timestamp) + data)
        self.fill = start + 9 + size - self._definition_bytes
        if self.fill >= self.chunk_size or (
            self.flush_interval_s is not None
            and time.monotonic() - self._chunk_opened_at >= self.flush_interval_s
        ):
            self.close_chunk()

    def _materialize(self) -> None:
        """Write the batch's messages into the pending chunk, with the records, indexes,
        statistics and counts :meth:`write` gives each (in one loop: the recorder hands over
        about 70,000 messages per simulated second)."""
        batch = self.batch
        if not batch:
            return
        chunk = self.chunk
        bio = chunk.bio
        offset = bio.tell()
        index, stats = _flat_index(chunk), self.channel_stats
        owner_counts = self.owner.counts if self.owner is not None else None
        pack = _MESSAGE_HEADER.pack
        records: list[bytes] = []
        low = high = batch[0][1]
        for cid, timestamp, data in batch:
            index[cid] += (timestamp, offset)
            size = 22 + len(data)
            records.append(pack(0x05, size, cid, 0, timestamp, timestamp))
            records.append(data)
            offset += 9 + size
            stats[cid] += 1
            if owner_counts is not None:
                owner_counts[cid] += 1
            if timestamp < low:
                low = timestamp
            elif timestamp > high:
                high = timestamp
        bio.write(b"".join(records))
        self.pending_messages += len(batch)
        if low < self.message_start_time:
            self.message_start_time = low
        if high > self.message_end_time:
            self.message_end_time = high
        if low < chunk.message_start_time:
            chunk.message_start_time = low
        if high > chunk.message_end_time:
            chunk.message_end_time = high
        owner = self.owner
        if owner is not None:
            if low < owner.min_timestamp:
                owner.min_timestamp = low
            if high > owner.max_timestamp:
                owner.max_timestamp = high
        batch.clear()

    def close_chunk(self) -> None:
        """Write the pending chunk (compressed, with CRC) and its message indexes; flush."""
        self._materialize()
        chunk = self.chunk
        records = chunk.bio.getvalue()
        data = compress(records, self.compression)
        # A chunk of schemas and channels only (topics added, no message since) spans no time.
        start, end = (chunk.message_start_time, chunk.message_end_time) if chunk.msgs else (0, 0)
        head = (
            _CHUNK_HEAD.pack(start, end, len(records), zlib.crc32(records))
            + prefixed(self.compression) + _U64.pack(len(data))
        )
        bio = self.bio
        chunk_start = bio.tell()
        bio.write(RECORD_HEADER.pack(OP_CHUNK, len(head) + len(data)))
        bio.write(head)
        bio.write(data)
        chunk_end = bio.tell()
        index_offsets = []
        for channel_id, entries in chunk.msgs.items():
            index_offsets.append(_CHANNEL_OFFSET.pack(channel_id, bio.tell()))
            flat = entries  # (log time, offset) pairs, flat (write, _materialize)
            body = _CHANNEL_ID.pack(channel_id) + _U32.pack(8 * len(flat))
            bio.write(RECORD_HEADER.pack(OP_MESSAGE_INDEX, len(body) + 8 * len(flat)))
            bio.write(body)
            bio.write(struct.pack(f"<{len(flat)}Q", *flat))
        offsets = b"".join(index_offsets)
        self._chunk_indexes.append(
            struct.pack("<QQQQ", start, end, chunk_start, chunk_end - chunk_start)
            + _U32.pack(len(offsets)) + offsets
            + _U64.pack(bio.tell() - chunk_end) + prefixed(self.compression)
            + _U64.pack(len(data)) + _U64.pack(len(records))
        )
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        self._definition_bytes = 0
        self.fill = 0
        bio.flush()
        if self.fsync:
            os.fsync(bio.fileno())
        self.flushed_messages += self.pending_messages
        self.pending_messages = 0
        if self.on_chunk_flushed is not None:
            self.on_chunk_flushed(self.flushed_messages)

    def flush_pending(self) -> None:
        """Close the pending chunk now if it holds messages."""
        if self.pending_messages or self.batch:
            self.close_chunk()

    def write_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write a Metadata record now (outside any chunk) and flush it to the OS."""
        offset = self.bio.tell()
        self.bio.write(record_bytes(OP_METADATA, prefixed(name) + string_map(dict(values))))
        self._metadata_indexes.append((offset, self.bio.tell() - offset, name))
        self.bio.flush()

    def close(self, version: int, metadata: str) -> None:
        """Write the pending chunk, the rosbag2 metadata, DataEnd, summary and footer."""
        _ = version
        if self.chunk.bio.tell() or self.batch:
            self.close_chunk()
        self.write_metadata("rosbag2", {"serialized_metadata": metadata})
        bio = self._crc_bio
        bio.write(record_bytes(OP_DATA_END, _U32.pack(bio.crc)))
        summary_start = bio.tell()
        bio.crc = 0  # from here on: the summary CRC

        groups: list[tuple[int, int, int]] = []  # opcode, start, length

        def group(opcode: int, records: list[bytes]) -> None:
            if records:
                start = bio.tell()
                for record in records:
                    bio.write(record)
                groups.append((opcode, start, bio.tell() - start))

        schemas, channels = BytesIO(), BytesIO()
        for schema in self.schemas:
            write_schema(schemas, schema)
        for channel in self.channels:
            write_channel(channels, channel, self.schemas)
        group(OP_SCHEMA, [schemas.getvalue()] if self.schemas else [])
        group(OP_CHANNEL, [channels.getvalue()] if self.channels else [])
        group(OP_CHUNK_INDEX, [record_bytes(OP_CHUNK_INDEX, body) for body in self._chunk_indexes])
        group(OP_METADATA_INDEX, [
            record_bytes(OP_METADATA_INDEX, struct.pack("<QQ", offset, length) + prefixed(name))
            for offset, length, name in self._metadata_indexes
        ])
        counts = b"".join(_CHANNEL_COUNT.pack(cid, n) for cid, n in sorted(self.channel_stats.items()))
        statistics = (
            struct.pack("<QHIIII", sum(self.channel_stats.values()), len(self.schemas),
                        len(self.channels), 0, len(self._metadata_indexes), len(self._chunk_indexes))
            + struct.pack("<QQ", self.message_start_time, self.message_end_time)
            + _U32.pack(len(counts)) + counts
        )
        group(OP_STATISTICS, [record_bytes(OP_STATISTICS, statistics)])
        summary_offset_start = bio.tell()
        for opcode, start, length in groups:
            bio.write(record_bytes(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, start, length)))
        bio.write(RECORD_HEADER.pack(OP_FOOTER, FOOTER_BODY.size))
        bio.write(struct.pack("<QQ", summary_start, summary_offset_start))
        bio.write(_U32.pack(bio.crc))
        bio.write(MAGIC)
        bio.flush()
        if self.fsync:
            os.fsync(bio.fileno())
        bio.close()


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _CheckedMcapWriter}


class BagWriter:
    """Context manager writing one rosbag2 bag with MCAP storage.

    Args:
        path: bag directory to create (must not exist); the MCAP file is ``path/NAME.mcap``.
        topics: topic -> message type (``"scan_msgs/msg/MirrorState"``), registered on open.
        typestore: typestore knowing every message type; default :func:`scanner_typestore`,
            built only when first needed (a type whose interface files are not installed,
            :meth:`write_message`): a graph of installed types records without it.
        chunk_size: bytes of message records after which a chunk is written and flushed,
            ``MIN_CHUNK_SIZE`` .. ``MAX_CHUNK_SIZE``; the most a SIGKILL can lose.
        flush_interval_s: also close the pending chunk when its first message is older than
            this (wall time, checked on each write); ``None``: size only.
        fsync: ``os.fsync`` after every chunk (survives power loss, slower).
        on_chunk_flushed: called with the total number of messages flushed so far after each
            chunk reached the OS.
        custom_data: string key/values stored in ``metadata.yaml`` (``custom_data``).
        offered_qos_profiles: topic -> the publishers' QoS (rosbags ``Qos``), stored in the
            bag for a later ``ros2 bag play``; topics not listed store none.
        compression: chunk compression, one of :data:`COMPRESSIONS` (``none``, ``zstd``,
            ``lz4``); ``none`` is rosbag2's default.
        run_metadata: name -> text describing the run; written on open as an MCAP Metadata
            record named :data:`RUN_METADATA_RECORD` (so it survives a kill of the writer)
            and into ``custom_data``; read back with :func:`~.metadata.bag_run_metadata`.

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
        compression: str = DEFAULT_COMPRESSION,
        run_metadata: Mapping[str, str] | None = None,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise BagArgumentError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
            )
        self._run_metadata = _checked_text_map("run_metadata", run_metadata)
        custom = _checked_text_map("custom_data", custom_data)
        for key, value in self._run_metadata.items():
            if custom.get(key, value) != value:
                raise BagArgumentError(
                    f"run_metadata and custom_data both set {key!r}, to different values"
                )
        if not MIN_CHUNK_SIZE <= chunk_size <= MAX_CHUNK_SIZE:
            raise BagArgumentError(
                f"chunk_size must be {MIN_CHUNK_SIZE}..{MAX_CHUNK_SIZE} bytes, got {chunk_size}"
            )
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise BagArgumentError(f"flush_interval_s must be > 0 s or None, got {flush_interval_s}")
        self.path = Path(path)
        self._typestore = typestore
        self.chunk_size = chunk_size
        self.flush_interval_s = flush_interval_s
        self.fsync = fsync
        self.on_chunk_flushed = on_chunk_flushed
        self._initial_topics = dict(topics)
        self.compression = compression
        self._custom_data = {**custom, **self._run_metadata}
        self._initial_qos = dict(offered_qos_profiles or {})
        self._writer: _Rosbag2Writer | None = None
        self._storage: _CheckedMcapWriter | None = None
        self._connections: dict[str, Connection] = {}
        self._msgtypes: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._closed = False

    @property
    def typestore(self) -> Typestore:
        """The typestore given, or :func:`scanner_typestore` (built on first use: a quarter of a
        second, which a recorder of installed types never pays)."""
        if self._typestore is None:
            self._typestore = scanner_typestore()
        return self._typestore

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
        if not isinstance(storage, _CheckedMcapWriter):  # an explicit check: python -O drops asserts
            raise BagError(f"bag {self.path}: rosbags created a {type(storage).__name__} storage, not the checked MCAP one")
        storage.chunk_size = self.chunk_size
        storage.flush_interval_s = self.flush_interval_s
        storage.fsync = self.fsync
        storage.on_chunk_flushed = self.on_chunk_flushed
        storage.compression = COMPRESSIONS[self.compression]
        storage.owner = writer
        self._writer, self._storage = writer, storage
        try:
            if self._run_metadata:
                storage.write_metadata(RUN_METADATA_RECORD, self._run_metadata)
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
            if self._storage is not None:
                self._storage._materialize()  # the counts and time bounds of metadata.yaml
            writer.close()
        except BaseException as err:
            # Keep whatever reached the file; repair_bag can restore the rest.
            try:
                writer.abort()
            except Exception as abort_error:  # noqa: BLE001 - the close error is the one to report; this one goes with it
                err.add_note(f"aborting the writer failed too: {abort_error}")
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
        verbatim (used by repair); give both. Without them the definition is rosbag2's: the
        installed ``.msg`` files with their comments and rosidl's type hash
        (:func:`~.definitions.rosbag2_definition`), or the typestore's for a type not installed.
        """
        writer = self._require_open()
        if (msgdef is None) != (rihs01 is None):
            raise BagArgumentError("msgdef and rihs01 must be given together or not at all")
        if topic in self._connections:
            if self._msgtypes[topic] == msgtype:
                return
            raise BagError(
                f"topic {topic} is already registered with type {self._msgtypes[topic]}, "
                f"cannot re-register it as {msgtype}"
            )
        if msgdef is None:
            # As rosbag2 records: the installed .msg text (comments, units) and rosidl's hash;
            # the typestore only for a type whose files are not all installed.
            installed = installed_rosbag2_definition(msgtype)
            if installed is not None:
                msgdef, rihs01 = installed
            elif msgtype not in self.typestore.fielddefs:
                raise BagError(f"message type {msgtype} of topic {topic} is not in the typestore")
            else:
                msgdef, rihs01, _ = rosbag2_definition(msgtype, self.typestore)
        try:
            connection = writer.add_connection(
                topic,
                msgtype,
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

    def schema_text(self, topic: str) -> str:
        """The ``ros2msg`` text the bag embeds for registered ``topic`` (its MCAP schema)."""
        try:
            return self._connections[topic].msgdef.data
        except KeyError:
            raise BagError(f"topic {topic} is not registered; registered: {sorted(self._connections)}") from None

    def type_hash(self, topic: str) -> str:
        """The RIHS01 type hash the bag stores for registered ``topic``."""
        try:
            return self._connections[topic].digest
        except KeyError:
            raise BagError(f"topic {topic} is not registered; registered: {sorted(self._connections)}") from None

    # -- writing ---------------------------------------------------------------------------

    def write(self, topic: str, timestamp_ns: int, cdr: bytes | memoryview) -> None:
        """Write one already-serialised CDR message (the fast path for a raw recorder).

        Args:
            topic: a registered topic.
            timestamp_ns: the bag (log) time of the message, integer ns >= 0.
            cdr: the CDR bytes including the 4-byte encapsulation header.
        """
        writer, storage = self._writer, self._storage
        if writer is None or storage is None:  # open() sets both
            self._require_open()
            raise BagError(f"bag writer for {self.path} has no storage open")
        connection = self._connection(topic)
        if timestamp_ns < 0:
            raise BagError(f"timestamp_ns must be >= 0 ns, got {timestamp_ns} on {topic}")
        # rosbags' Writer.write only checks the connection (ours are registered) and counts;
        # going to the storage directly skips its per-message list scan.
        storage.write(connection, timestamp_ns, cdr)
        writer.counts[connection.id] += 1
        if timestamp_ns < writer.min_timestamp:
            writer.min_timestamp = timestamp_ns
        if timestamp_ns > writer.max_timestamp:
            writer.max_timestamp = timestamp_ns
        self._counts[topic] += 1

    def _connection(self, topic: str) -> Connection:
        """The connection of registered ``topic``; a :class:`BagError` naming the registered ones."""
        try:
            return self._connections[topic]
        except KeyError:
            raise BagError(f"topic {topic} is not registered; registered: {sorted(self._connections)}") from None

    def topic_writer(
        self, topic: str, also_count: dict[str, int] | None = None
    ) -> Callable[[int, bytes | memoryview], None]:
        """``write(timestamp_ns, cdr)`` for registered ``topic``: :meth:`write` for that topic,
        the same records, statistics and counts, in one Python call instead of three (what the
        storage's ``write`` does written out here, the topic's lookups done once); with
        ``also_count``, each message is counted in ``also_count[topic]`` too.

        For a recorder writing every message of a graph (about 70,000 per simulated second at
        0.1 ms control). Like :meth:`write`, it raises :class:`BagError` once the bag is closed.
        """
        self._require_open()
        storage = self._storage
        if storage is None:
            raise BagError(f"bag writer for {self.path} has no storage open")
        connection = self._connection(topic)
        cid = connection.id
        counts = self._counts
        batch = storage.batch
        append = batch.append
        chunk_size = storage.chunk_size
        interval = storage.flush_interval_s
        monotonic = time.monotonic

        def write(timestamp_ns: int, cdr: bytes | memoryview) -> None:
            if timestamp_ns < 0 or self._writer is None:
                self._refuse(topic, timestamp_ns)
            if type(cdr) is not bytes:
                cdr = bytes(cdr)  # kept until the chunk closes: a copy, not the caller's buffer
            # _CheckedMcapWriter.write, the record and its statistics left to the batch
            # (_CheckedMcapWriter._materialize): the same file.
            if not batch and not storage.pending_messages:
                storage._chunk_opened_at = monotonic()
            append((cid, timestamp_ns, cdr))
            fill = storage.fill + 31 + len(cdr)  # the message record: 9 bytes of record header, 22 of fields
            storage.fill = fill
            if fill >= chunk_size or (interval is not None and monotonic() - storage._chunk_opened_at >= interval):
                storage.close_chunk()
            # BagWriter.write (the rosbags writer's counts and time bounds: _materialize):
            counts[topic] += 1
            if also_count is not None:
                also_count[topic] += 1

        return write

    def _refuse(self, topic: str, timestamp_ns: int) -> None:
        """Raise what :meth:`write` raises for a closed bag or a negative time."""
        self._require_open()
        raise BagError(f"timestamp_ns must be >= 0 ns, got {timestamp_ns} on {topic}")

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

    def write_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record ``name`` with ``values`` now (indexed in the summary).

        The record goes to the file at once, between chunks: it survives a kill of the writer.
        """
        self._require_open()
        if self._storage is None:
            raise BagError(f"bag writer for {self.path} has no storage open")
        if not isinstance(name, str) or not name:
            raise BagArgumentError(f"metadata record name must be a non-empty string, got {name!r}")
        self._storage.write_metadata(name, _checked_text_map(f"metadata {name}", values))

    @property
    def run_metadata(self) -> dict[str, str]:
        """The run metadata given on construction."""
        return dict(self._run_metadata)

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


def _checked_text_map(what: str, mapping: Mapping[str, str] | None) -> dict[str, str]:
    """``mapping`` as a dict, checked to map non-empty strings to strings."""
    checked: dict[str, str] = {}
    for key, value in (mapping or {}).items():
        if not isinstance(key, str) or not key:
            raise BagArgumentError(f"{what}: names must be non-empty strings, got {key!r}")
        if not isinstance(value, str):
            raise BagArgumentError(
                f"{what}: value of {key!r} must be a string, got {type(value).__name__}"
            )
        checked[key] = value
    return checked

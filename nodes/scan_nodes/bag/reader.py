"""Reading the scanner's bags with rosbags: raw messages for replay, columns for analysis.

Messages are decoded with the type definitions embedded in the bag (no ``.msg`` files
needed), through rosbags' ``AnyReader``.  :func:`load_bag` gives per-topic columns (see
:mod:`.columns` for their names and types); :func:`iter_raw` gives the CDR bytes in bag-time
order for replay.  An independent decoder over mcap-ros2-support is :func:`.load_bag_mcap`.

A bag left incomplete by a killed recorder is refused with a :class:`BagError` unless
``repair=True`` is passed: then what :func:`.repair_bag` would recover is read from a
temporary copy outside the bag (:func:`.recovered_copy`); reading never writes into the bag.
A ``metadata.yaml`` that is not valid is refused with one line pointing to ``bag repair``.
Chunk CRCs are checked as the chunks are read (rosbags does).
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.storage_mcap import zstd  # the zstd module rosbags decompresses with

from .columns import STRING_TYPES, Column, ColumnBuilder, FieldSpec, MessageSpecs
from .errors import BagError
from .integrity import verify_mcap
from .layout import inspect_layout

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

    from .repair import RepairReport


class RawMessage(NamedTuple):
    """One recorded message as stored: topic, bag time and CDR bytes."""

    topic: str
    timestamp_ns: int
    cdr: bytes


@dataclass(frozen=True)
class BagData:
    """The decoded contents of a bag.

    Attributes:
        path: the bag directory.
        msgtypes: topic -> message type, for every topic of the bag (also the empty ones).
        topics: topic -> column name -> numpy array (numeric/bool/time) or list
            (strings, sequences); see :mod:`.columns`.
    """

    path: Path
    msgtypes: dict[str, str]
    topics: dict[str, dict[str, Column]]

    def __getitem__(self, topic: str) -> dict[str, Column]:
        try:
            return self.topics[topic]
        except KeyError:
            raise BagError(f"topic {topic} is not in bag {self.path}; topics: "
                           f"{sorted(self.topics)}") from None

    def count(self, topic: str) -> int:
        """Number of messages of ``topic``."""
        return len(self[topic]["log_time_ns"])


def _field_spec(name: str, desc: Any) -> FieldSpec:
    nodetype, detail = desc
    if nodetype == Nodetype.BASE:
        base, _bound = detail
        return FieldSpec(name, "string" if base in STRING_TYPES else "base", base)
    if nodetype == Nodetype.NAME:
        return FieldSpec(name, "message", detail)
    if nodetype in (Nodetype.SEQUENCE, Nodetype.ARRAY):
        (element_type, element_detail), _size = detail
        element = element_detail[0] if element_type == Nodetype.BASE else element_detail
        return FieldSpec(name, "sequence", element)
    raise BagError(f"field {name}: unsupported rosbags node type {nodetype!r}")


def specs_from_typestore(typestore: Typestore) -> MessageSpecs:
    """Field specs of every type a rosbags typestore knows."""
    return {
        typename: [_field_spec(name, desc) for name, desc in fields]
        for typename, (_consts, fields) in typestore.fielddefs.items()
    }


def _incomplete_error(path: Path | str) -> BagError | None:
    layout = inspect_layout(path)
    layout.require_metadata()
    if not layout.needs_repair:
        return None
    return BagError(
        f"bag {layout.bag_dir} is incomplete ({'; '.join(layout.problems())}), "
        "probably because the recorder was killed; repair it first "
        f"(`./scanner bag repair {layout.bag_dir}` or repair_bag())"
    )


def require_intact(mcap_path: Path, bag_dir: Path) -> None:
    """Refuse a complete MCAP file that does not match its CRCs, in one line.

    Checking the whole file first costs little (it runs about a hundred times faster than
    decoding) and turns any damage into this one error instead of whatever a decoder makes
    of damaged bytes.
    """
    report = verify_mcap(mcap_path)
    if not report.ok:
        more = f" (and {len(report.problems) - 1} more)" if len(report.problems) > 1 else ""
        raise BagError(
            f"bag {bag_dir} is damaged: {report.problems[0]}{more}; `./scanner bag info "
            f"{bag_dir}` lists the damage, `./scanner bag repair {bag_dir}` keeps what verifies"
        )


# What decoders raise on damaged bytes that no CRC covers (bags written before the CRCs):
# rosbags' ReaderError, zstd/lz4 errors (lz4 raises RuntimeError), bad lengths and text.
_DAMAGED_DATA_ERRORS = (
    AnyReaderError, ReaderError, ValueError, KeyError, IndexError, struct.error, RuntimeError,
    OverflowError, OSError, zstd.ZstdError,
)


class BagReader:
    """Context manager reading one rosbag2 bag through rosbags' ``AnyReader``.

    Args:
        path: the bag directory (or its ``.mcap`` file).
        repair: read an incomplete bag as :func:`.repair_bag` would recover it (from a
            temporary copy, removed on close; the bag is not changed) instead of raising
            :class:`BagError`.

    Attributes:
        path: the bag directory.
        repair_report: the report of that recovery when one was needed, else None.
    """

    def __init__(self, path: Path | str, *, repair: bool = False) -> None:
        self.path = Path(path)
        self._repair = repair
        self._reader: AnyReader | None = None
        self._connections: dict[str, Connection] = {}
        self._resources = ExitStack()
        self.repair_report: RepairReport | None = None

    def open(self) -> BagReader:
        from .repair import recovered_copy  # repair imports this package's writer

        if not self._repair and (error := _incomplete_error(self.path)) is not None:
            raise error
        try:
            readable, self.repair_report = self._resources.enter_context(
                recovered_copy(self.path)
            )
            self.path = self.repair_report.bag_dir if self.repair_report else readable
            if self.repair_report is None:
                require_intact(next(readable.glob("*.mcap")), readable)
            try:
                reader = AnyReader([readable])
                reader.open()
            except _DAMAGED_DATA_ERRORS as err:
                raise BagError(f"cannot read bag {self.path}: {err}") from err
            self._reader = reader
            for connection in reader.connections:
                if connection.topic in self._connections:
                    raise BagError(f"bag {self.path} has topic {connection.topic} more than once")
                self._connections[connection.topic] = connection
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        try:
            if self._reader is not None:
                reader, self._reader = self._reader, None
                reader.close()
        finally:
            self._resources.close()

    def __enter__(self) -> BagReader:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        self.close()

    def _require_open(self) -> AnyReader:
        if self._reader is None:
            raise BagError(f"bag reader for {self.path} is not open")
        return self._reader

    @property
    def msgtypes(self) -> dict[str, str]:
        """Topic -> message type, in the bag's connection order."""
        self._require_open()
        return {topic: c.msgtype for topic, c in self._connections.items()}

    @property
    def schemas(self) -> dict[str, tuple[str, str]]:
        """Topic -> (message type, the ``ros2msg`` text the bag embeds), in connection order."""
        self._require_open()
        return {topic: (c.msgtype, c.msgdef.data) for topic, c in self._connections.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Topic -> number of messages."""
        self._require_open()
        return {topic: c.msgcount for topic, c in self._connections.items()}

    @property
    def typestore(self) -> Typestore:
        """The typestore built from the bag's embedded definitions."""
        return self._require_open().typestore

    @property
    def namespace(self) -> str:
        """The ROS namespace the bag's graph ran under (``""``: the root), where its topics are.

        As the recorder stored it (run metadata ``scanner.namespace``); for a bag without it, the
        namespace its topic names hold the graph's topics under (``/sc1`` for ``/sc1/large/state``).
        """
        from scan_nodes.core.nodeparams import RUN_NAMESPACE_KEY
        from scan_nodes.core.topics import infer_namespace

        from .metadata import bag_run_metadata

        self._require_open()
        stored = bag_run_metadata(self.path).get(RUN_NAMESPACE_KEY)
        if stored is not None:
            return stored.rstrip("/")
        return infer_namespace(self.msgtypes)

    def _select(self, topics: Iterable[str] | None) -> list[Connection]:
        self._require_open()
        if topics is None:
            return list(self._connections.values())
        wanted = list(dict.fromkeys(topics))
        missing = [t for t in wanted if t not in self._connections]
        if missing:
            raise BagError(
                f"topics {missing} are not in bag {self.path}; topics: {sorted(self._connections)}"
            )
        return [self._connections[t] for t in wanted]

    def iter_raw(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Raw messages of ``topics`` (default all) in bag-time order."""
        reader = self._require_open()
        connections = self._select(topics)
        if not connections:
            return
        try:
            for connection, timestamp, data in reader.messages(connections=connections):
                yield RawMessage(connection.topic, timestamp, bytes(data))
        except _DAMAGED_DATA_ERRORS as err:
            raise BagError(
                f"cannot read messages of bag {self.path}: {err} (`./scanner bag info "
                f"{self.path}` locates the damage, `./scanner bag repair` keeps what verifies)"
            ) from err

    def iter_messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """Decoded messages ``(topic, timestamp_ns, message)`` in bag-time order."""
        reader = self._require_open()
        msgtypes = self.msgtypes
        for raw in self.iter_raw(topics):
            try:
                message = reader.deserialize(raw.cdr, msgtypes[raw.topic])
            except _DAMAGED_DATA_ERRORS as err:
                raise BagError(
                    f"cannot decode a {msgtypes[raw.topic]} on {raw.topic} at "
                    f"{raw.timestamp_ns} ns in bag {self.path}: {err}"
                ) from err
            yield raw.topic, raw.timestamp_ns, message

    def load(self, topics: Iterable[str] | None = None) -> BagData:
        """Decode ``topics`` (default all) into columns."""
        connections = self._select(topics)
        specs = specs_from_typestore(self.typestore)
        builders = {c.topic: ColumnBuilder(c.msgtype, specs) for c in connections}
        for topic, timestamp, message in self.iter_messages(builders):
            builders[topic].add(timestamp, message)
        return BagData(
            path=self.path,
            msgtypes={c.topic: c.msgtype for c in connections},
            topics={topic: builder.finish() for topic, builder in builders.items()},
        )


class RawMessageFeed:
    """One pass over a bag's raw messages, dealt out to several consumers by topic.

    Each consumer asks for a :meth:`lane` of its own topics before the first message is read;
    a lane yields that consumer's messages in bag-time order, the messages of several topics in
    the order the bag gives them, as its own :meth:`BagReader.iter_raw` over those topics
    would. Messages another lane has not taken yet wait in that lane (in lockstep, where every
    consumer takes each step's messages, no more than a step's worth). The reader stays the
    caller's: it is not closed here.
    """

    def __init__(self, reader: BagReader) -> None:
        self._reader = reader
        self._lanes: dict[str, deque[RawMessage]] = {}
        self._messages: Iterator[RawMessage] | None = None

    @property
    def msgtypes(self) -> dict[str, str]:
        """Topic -> message type of the bag."""
        return self._reader.msgtypes

    @property
    def schemas(self) -> dict[str, tuple[str, str]]:
        """Topic -> (message type, the ``ros2msg`` text the bag embeds)."""
        return self._reader.schemas

    def lane(self, topics: Iterable[str]) -> Iterator[RawMessage]:
        """The messages of ``topics`` (each topic in one lane only)."""
        if self._messages is not None:
            raise BagError(f"bag {self._reader.path}: a lane is asked for after reading began")
        wanted = list(dict.fromkeys(topics))
        taken = [t for t in wanted if t in self._lanes]
        if taken:
            raise BagError(f"bag {self._reader.path}: topics {taken} are in another lane already")
        self._reader._select(wanted)  # every topic is in the bag
        queue: deque[RawMessage] = deque()
        self._lanes.update(dict.fromkeys(wanted, queue))
        return self._drain(queue)

    def _drain(self, queue: deque[RawMessage]) -> Iterator[RawMessage]:
        while True:
            while not queue:
                if not self._read_one():
                    return
            yield queue.popleft()

    def _read_one(self) -> bool:
        if self._messages is None:
            self._messages = self._reader.iter_raw(list(self._lanes))
        message = next(self._messages, None)
        if message is None:
            return False
        self._lanes[message.topic].append(message)
        return True


def load_bag(
    path: Path | str, topics: Iterable[str] | None = None, *, repair: bool = False
) -> BagData:
    """Decode the bag at ``path`` into per-topic columns (rosbags decoder)."""
    with BagReader(path, repair=repair) as reader:
        return reader.load(topics)


def iter_raw(
    path: Path | str, topics: Iterable[str] | None = None, *, repair: bool = False
) -> Iterator[RawMessage]:
    """Yield the raw messages of ``topics`` (default all) of the bag in bag-time order."""
    with BagReader(path, repair=repair) as reader:
        yield from reader.iter_raw(topics)


def bag_namespace(path: Path | str) -> str:
    """The ROS namespace the graph of the bag at ``path`` ran under (:attr:`BagReader.namespace`)."""
    with BagReader(path) as reader:
        return reader.namespace


def bag_msgtypes(path: Path | str) -> dict[str, str]:
    """Topic -> message type of the bag at ``path``."""
    with BagReader(path) as reader:
        return reader.msgtypes

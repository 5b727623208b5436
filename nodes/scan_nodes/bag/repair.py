"""Repairing a bag whose recorder was killed: recover every complete chunk, rewrite the bag.

A killed :class:`~scan_nodes.bag.writer.BagWriter` leaves ``NAME.mcap`` without summary and
footer (its end possibly in the middle of a chunk) and no ``metadata.yaml``.  :func:`repair_bag`
reads the file front to back with mcap's non-seeking ``StreamReader``, through a stream that
refuses short reads, so a record cut off by the end of the file (a partial chunk, or a
message index) ends the scan instead of being half-decoded; every message of every complete
chunk is written, in file order and with its original log time and schema text, to a new
bag through rosbags' writer, which also writes the summary, footer and ``metadata.yaml``.
The original file is kept next to it as ``NAME.mcap.orig`` (``.orig1``, ... if taken), and
an existing ``metadata.yaml`` as ``metadata.yaml.orig``: nothing is deleted.
"""

from __future__ import annotations

import shutil
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError

from .errors import BagError
from .layout import MCAP_MAGIC, METADATA_NAME, inspect_layout
from .writer import MAX_CHUNK_SIZE, BagWriter

_REPAIR_DIR = ".repair-tmp"
# A record this large cannot come from BagWriter (chunks <= 1 MiB plus one message); a
# larger length field is garbage, not a reason to allocate gigabytes.
_RECORD_SIZE_LIMIT = 2**30


class _StrictStream:
    """File wrapper whose ``read`` raises ``EndOfFile`` instead of returning short data."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._stream = stream
        self.complete_offset = 0  # end of the last record that was read entirely

    def read(self, size: int = -1) -> bytes:
        data = self._stream.read(size)
        if size >= 0 and len(data) < size:
            raise EndOfFile()
        return data

    def tell(self) -> int:
        return self._stream.tell()


@dataclass
class RepairReport:
    """What :func:`repair_bag` found and did.

    Attributes:
        bag_dir: the bag directory.
        repaired: False when the bag was intact and left untouched.
        problems: what was wrong (empty when intact).
        recovered: topic -> messages in the repaired bag.
        topics: topic -> message type of the repaired bag.
        original_size: bytes of the original MCAP file.
        bytes_recovered: bytes of it up to the end of the last complete record read.
        stop_reason: why the scan stopped ("footer" for a file that was complete).
        backups: where the original files were moved.
    """

    bag_dir: Path
    repaired: bool
    problems: list[str] = field(default_factory=list)
    recovered: dict[str, int] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    original_size: int = 0
    bytes_recovered: int = 0
    stop_reason: str = ""
    backups: list[Path] = field(default_factory=list)

    @property
    def total_recovered(self) -> int:
        return sum(self.recovered.values())

    def summary(self) -> str:
        """A few lines for a person: what was wrong, what was recovered, where the original is."""
        if not self.repaired:
            return f"bag {self.bag_dir} is intact; nothing to repair"
        lines = [
            f"repaired bag {self.bag_dir}: {'; '.join(self.problems)}",
            f"  recovered {self.total_recovered} messages from {self.bytes_recovered} of "
            f"{self.original_size} bytes (scan stopped: {self.stop_reason})",
        ]
        lines += [f"  {topic}: {count}" for topic, count in self.recovered.items()]
        lines += [f"  original kept as {path.name}" for path in self.backups]
        return "\n".join(lines)


def _free_backup_path(path: Path) -> Path:
    candidate = path.with_name(path.name + ".orig")
    index = 1
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.orig{index}")
        index += 1
    return candidate


def _qos_of(channel: Channel) -> list:
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return parse_qos(text)
    except ReaderError:
        return []  # QoS is informative only; a bad entry must not stop the recovery


class _Recovery:
    """Streams the records of a damaged MCAP file into a new bag."""

    def __init__(self, writer: BagWriter) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.channel_topics: dict[int, str] = {}
        self.counts: Counter[str] = Counter()
        self.custom_data: dict[str, str] = {}

    def _add_channel(self, channel: Channel) -> None:
        if channel.id in self.channel_topics:
            return  # the summary section repeats the channels
        schema = self.schemas.get(channel.schema_id)
        if schema is None:
            raise BagError(f"channel {channel.topic} refers to unknown schema {channel.schema_id}")
        if schema.encoding != "ros2msg":
            raise BagError(f"topic {channel.topic}: schema encoding {schema.encoding} unsupported")
        text = schema.data.decode("utf-8")
        typestore = get_typestore(Stores.EMPTY)
        try:
            typestore.register(get_types_from_msg(text, schema.name))
            rihs01 = typestore.hash_rihs01(schema.name)
        except TypesysError as err:
            raise BagError(f"cannot parse the schema of {channel.topic}: {err}") from err
        self.writer.add_topic(
            channel.topic,
            schema.name,
            offered_qos_profiles=_qos_of(channel),
            msgdef=text,
            rihs01=rihs01,
        )
        self.channel_topics[channel.id] = channel.topic
        self.counts[channel.topic] += 0

    def _read_rosbag2_metadata(self, record: Metadata) -> None:
        # The rosbag2 metadata record only exists in a file that was closed; keep its
        # custom_data, which would otherwise be lost with a missing metadata.yaml.
        if record.name != "rosbag2":
            return
        from ruamel.yaml import YAML, YAMLError

        try:
            info = YAML(typ="safe").load(record.metadata.get("serialized_metadata", ""))
        except YAMLError:
            return
        custom = info.get("custom_data") if isinstance(info, dict) else None
        if isinstance(custom, dict):
            self.custom_data.update({str(k): str(v) for k, v in custom.items()})

    def run(self, stream: _StrictStream) -> str:
        """Copy every complete record; return why the scan stopped."""
        reader = StreamReader(stream, record_size_limit=_RECORD_SIZE_LIMIT)  # type: ignore[arg-type]
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    self.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    self._add_channel(record)
                elif isinstance(record, Message):
                    topic = self.channel_topics.get(record.channel_id)
                    if topic is None:
                        raise BagError(f"message on unknown channel {record.channel_id}")
                    self.writer.write(topic, record.log_time, record.data)
                    self.counts[topic] += 1
                elif isinstance(record, Metadata):
                    self._read_rosbag2_metadata(record)
                # A chunk's records are only yielded once the whole chunk has been read.
                stream.complete_offset = stream.tell()
        except EndOfFile:
            return "end of file inside a record"
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as err:
            return f"unreadable record ({type(err).__name__}: {err})"
        return "footer"


def repair_bag(path: Path | str) -> RepairReport:
    """Repair the bag at ``path`` if its MCAP file is truncated or ``metadata.yaml`` missing.

    An intact bag is left untouched (``report.repaired`` is False).

    Raises:
        BagError: ``path`` is not a bag, or the recovered records are inconsistent.
    """
    layout = inspect_layout(path)
    if not layout.needs_repair:
        return RepairReport(bag_dir=layout.bag_dir, repaired=False)
    with layout.mcap_path.open("rb") as head_stream:
        head = head_stream.read(len(MCAP_MAGIC))
    # A file shorter than the magic is a recorder killed at once; anything else must be MCAP.
    if len(head) == len(MCAP_MAGIC) and head != MCAP_MAGIC:
        raise BagError(f"{layout.mcap_path} is not an MCAP file (bad magic {head!r})")
    report = RepairReport(
        bag_dir=layout.bag_dir,
        repaired=True,
        problems=layout.problems(),
        original_size=layout.mcap_path.stat().st_size,
    )
    work_root = layout.bag_dir / _REPAIR_DIR
    if work_root.exists():
        shutil.rmtree(work_root)  # left by an interrupted earlier repair; only our own files
    new_bag = work_root / layout.mcap_path.stem
    writer = BagWriter(
        new_bag, {}, typestore=get_typestore(Stores.EMPTY), chunk_size=MAX_CHUNK_SIZE,
        flush_interval_s=None,
    )
    recovery = _Recovery(writer)
    try:
        with writer, layout.mcap_path.open("rb") as raw_stream:
            stream = _StrictStream(raw_stream)
            report.stop_reason = recovery.run(stream)
            report.bytes_recovered = stream.complete_offset
            for key, value in recovery.custom_data.items():
                writer.set_custom_data(key, value)
            writer.set_custom_data("repaired_from", layout.mcap_path.name)
    except BaseException:
        shutil.rmtree(work_root, ignore_errors=True)
        raise

    # Move the originals aside first, then the new files in: at every step the data is
    # in a file whose name says what it is.
    mcap_backup = _free_backup_path(layout.mcap_path)
    layout.mcap_path.rename(mcap_backup)
    report.backups.append(mcap_backup)
    if layout.has_metadata:
        metadata_backup = _free_backup_path(layout.metadata_path)
        layout.metadata_path.rename(metadata_backup)
        report.backups.append(metadata_backup)
    (new_bag / layout.mcap_path.name).rename(layout.mcap_path)
    (new_bag / METADATA_NAME).rename(layout.metadata_path)
    shutil.rmtree(work_root)

    report.recovered = dict(recovery.counts)
    report.topics = writer.topics
    return report

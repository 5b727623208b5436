"""Repairing a bag: keep every chunk that verifies, rebuild what is missing or damaged.

What can be wrong with a bag, and what :func:`repair_bag` does about it:

- a killed :class:`~scan_nodes.bag.writer.BagWriter` leaves ``NAME.mcap`` without summary and
  footer (its end possibly in the middle of a chunk) and no ``metadata.yaml``;
- a damaged file: a chunk whose CRC does not match, a record whose header is damaged, a
  data-section CRC that does not match (see :mod:`.integrity`);
- in all these cases the file is *recovered*: its records are walked front to back
  (:func:`~.integrity.walk_records`), every message of every chunk that verifies is written,
  in file order and with its original log time and schema text, to a new bag (same chunk
  compression), which gets a new summary, footer and ``metadata.yaml``.  A damaged chunk is
  left out and reported by its file offset; with a verified summary the walk resumes after a
  damaged record header at the next chunk the summary lists;
- an MCAP file that is complete and verifies, with ``metadata.yaml`` missing or invalid
  (``this: is: not [valid yaml``): only ``metadata.yaml`` is rebuilt, from the MCAP summary
  (:func:`~.metadata.metadata_from_summary`); the MCAP file is not touched.

The originals are kept next to the new files as ``NAME.mcap.orig`` and
``metadata.yaml.orig`` (``.orig1``, ... if taken): nothing is deleted.  Run metadata (the
``scanner_run`` Metadata record) and ``custom_data`` are carried over.

Reading never writes: :func:`recovered_copy` gives the readers (``bag info``, ``analyze``,
``replay``) what a repair would recover, in a temporary directory outside the bag.
"""

from __future__ import annotations

import shutil
import struct
import tempfile
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, Schema
from rosbags.typesys import Stores, get_typestore

from .errors import BagError, McapFormatError
from .integrity import IntegrityReport, read_trusted_summary, verify_mcap, walk_records
from .layout import METADATA_NAME, METADATA_ROOT, BagLayout, inspect_layout, read_metadata_file
from .mcapfile import (
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    RECORD_HEADER,
    Gap,
    RawRecord,
    parse_chunk,
    parse_metadata,
)
from .metadata import (
    ROSBAG2_RECORD,
    channel_type_hash,
    metadata_from_summary,
    qos_list,
    rosbag2_record_info,
    write_metadata_file,
)
from .writer import MAX_CHUNK_SIZE, RUN_METADATA_RECORD, BagWriter

_REPAIR_DIR = ".repair-tmp"
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
# MCAP compression string -> BagWriter's name for it.
_COMPRESSION_NAMES = {"": "none", "zstd": "zstd", "lz4": "lz4"}


@dataclass
class RepairReport:
    """What :func:`repair_bag` (or :func:`recovered_copy`) found and did.

    Attributes:
        bag_dir: the bag directory.
        repaired: False when the bag was intact and left untouched.
        problems: what was wrong (empty when intact), each damage with its file offset.
        recovered: topic -> messages in the repaired bag.
        topics: topic -> message type of the repaired bag.
        original_size: bytes of the original MCAP file.
        bytes_recovered: bytes of it up to the end of the last record read entirely.
        stop_reason: why the walk stopped ("footer" for a file that was complete).
        backups: where the original files were moved.
        action: "" (nothing done), "metadata" (metadata.yaml rebuilt from the MCAP summary)
            or "recovery" (the bag rewritten from the chunks that verify).
        dropped: the damaged parts left out, each with its file offset.
        preview: True for :func:`recovered_copy`: the bag itself was not changed.
        integrity: the CRC verification of the original MCAP file (None if it was truncated).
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
    action: str = ""
    dropped: list[str] = field(default_factory=list)
    preview: bool = False
    integrity: IntegrityReport | None = None

    @property
    def total_recovered(self) -> int:
        return sum(self.recovered.values())

    def summary(self) -> str:
        """A few lines for a person: what was wrong, what was recovered, where the original is."""
        if not self.repaired:
            lines = [f"bag {self.bag_dir} is intact; nothing to repair"]
            if self.integrity is not None:
                lines += [f"  {line}" for line in self.integrity.summary_lines()]
            return "\n".join(lines)
        if self.preview:
            lines = [
                f"bag {self.bag_dir} needs repair: {'; '.join(self.problems)}",
                f"  shown is what `./scanner bag repair {self.bag_dir}` would recover: "
                f"{self.total_recovered} messages from {self.bytes_recovered} of "
                f"{self.original_size} bytes; the bag itself was not changed",
            ]
        elif self.action == "metadata":
            lines = [
                f"repaired bag {self.bag_dir}: {'; '.join(self.problems)}",
                f"  rebuilt {METADATA_NAME} from the summary of the MCAP file, which verifies "
                f"({self.total_recovered} messages, file unchanged)",
            ]
        else:
            lines = [
                f"repaired bag {self.bag_dir}: {'; '.join(self.problems)}",
                f"  recovered {self.total_recovered} messages from {self.bytes_recovered} of "
                f"{self.original_size} bytes (scan stopped: {self.stop_reason})",
            ]
        lines += [f"  left out: {part}" for part in self.dropped]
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


class _Recovery:
    """Streams the intact records of a (damaged) MCAP file into a new bag.

    The new bag is opened at the first record that needs it, so that it can take the chunk
    compression of the original's first chunk.
    """

    def __init__(self, target: Path, report: RepairReport) -> None:
        self.target = target
        self.report = report
        self.writer: BagWriter | None = None
        self.compression = ""
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_topics: dict[int, str] = {}
        self.counts: Counter[str] = Counter()
        self.custom_data: dict[str, str] = {}
        self.pending_metadata: list[tuple[str, dict[str, str]]] = []
        self.orphans: Counter[int] = Counter()

    def _open(self) -> BagWriter:
        if self.writer is None:
            self.writer = BagWriter(
                self.target, {}, typestore=get_typestore(Stores.EMPTY), chunk_size=MAX_CHUNK_SIZE,
                flush_interval_s=None, compression=_COMPRESSION_NAMES.get(self.compression, "none"),
            ).open()
            for channel in sorted(self.channels.values(), key=lambda c: c.id):
                self._register(channel)
            for name, values in self.pending_metadata:
                self.writer.write_metadata(name, values)
        return self.writer

    def preload(self, schemas: dict[int, Schema], channels: dict[int, Channel]) -> None:
        """Schemas and channels of a verified summary: they survive a damaged first chunk."""
        self.schemas.update(schemas)
        self.channels.update(channels)

    def _register(self, channel: Channel) -> None:
        if channel.id in self.channel_topics:
            return  # registered already, from the verified summary preloaded
        schema = self.schemas.get(channel.schema_id)
        if schema is None:
            raise BagError(f"channel {channel.topic} refers to unknown schema {channel.schema_id}")
        if schema.encoding != "ros2msg":
            raise BagError(f"topic {channel.topic}: schema encoding {schema.encoding} unsupported")
        text = schema.data.decode("utf-8")
        self._open().add_topic(  # open already: _open registers the channels after creating the writer
            channel.topic, schema.name, offered_qos_profiles=qos_list(channel.metadata),
            msgdef=text, rihs01=channel_type_hash(channel.metadata, schema.name, text),
        )
        self.channel_topics[channel.id] = channel.topic
        self.counts[channel.topic] += 0

    def _records(self, data: bytes) -> None:
        writer = self._open()  # open already: every caller opens it first
        offset, size = 0, len(data)
        while offset + RECORD_HEADER.size <= size:
            opcode, length = RECORD_HEADER.unpack_from(data, offset)
            body_at = offset + RECORD_HEADER.size
            offset = body_at + length
            if offset > size:
                raise McapFormatError("a record inside the chunk runs past its end")
            if opcode == OP_MESSAGE:
                channel_id, _sequence, log_time, _publish = _MESSAGE_HEAD.unpack_from(data, body_at)
                topic = self.channel_topics.get(channel_id)
                if topic is None:
                    self.orphans[channel_id] += 1
                    continue
                writer.write(
                    topic, log_time, data[body_at + _MESSAGE_HEAD.size:offset]
                )
                self.counts[topic] += 1
            elif opcode == OP_SCHEMA:
                schema = Schema.read(ReadDataStream(BytesIO(data[body_at:offset])))
                self.schemas.setdefault(schema.id, schema)
            elif opcode == OP_CHANNEL:
                channel = Channel.read(ReadDataStream(BytesIO(data[body_at:offset])))
                self.channels.setdefault(channel.id, channel)
                self._register(channel)

    def _metadata(self, record: RawRecord) -> None:
        try:
            name, values = parse_metadata(record.body)
        except McapFormatError as err:
            self.report.dropped.append(f"metadata record at offset {record.offset}: {err}")
            return
        if name == ROSBAG2_RECORD:
            # Only a closed file has it; it keeps custom_data a missing metadata.yaml lost.
            stored = rosbag2_record_info(values.get("serialized_metadata", "")).get("custom_data")
            if isinstance(stored, dict):
                self.custom_data.update({str(k): str(v) for k, v in stored.items()})
            return
        if name == RUN_METADATA_RECORD:
            self.custom_data.update(values)
        if self.writer is None:
            self.pending_metadata.append((name, values))
        else:
            self.writer.write_metadata(name, values)

    def run(self, stream: IO[bytes], size: int, integrity: IntegrityReport) -> None:
        """Copy every intact record; fill the report's counts, offsets and dropped parts."""
        last_end = 0
        stopped_in_record = False
        for item, check, records in walk_records(stream, size, integrity):
            if isinstance(item, Gap):
                stopped_in_record = item.end >= size
                continue
            last_end = item.end
            if item.opcode == OP_CHUNK:
                if self.writer is None and records is not None:
                    self.compression = _chunk_compression(item)
                self._open()
                if records is None:
                    self.report.dropped.append(check.problem if check else f"chunk at {item.offset}")
                    continue
                try:
                    self._records(records)
                except (McapFormatError, McapError, struct.error, UnicodeDecodeError) as err:
                    self.report.dropped.append(f"part of chunk at offset {item.offset}: {err}")
            elif item.opcode == OP_METADATA:
                self._metadata(item)
            elif item.opcode in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                # An unchunked file holds these at the top level (not this package's files).
                self._open()
                self._records(RECORD_HEADER.pack(item.opcode, len(item.body)) + item.body)
        writer = self._open()
        for problem in integrity.problems:
            if problem.startswith("offset ") and problem not in self.report.dropped:
                self.report.dropped.append(problem)
        for channel_id, count in sorted(self.orphans.items()):
            self.report.dropped.append(
                f"{count} messages on channel {channel_id}, whose channel record was lost"
            )
        self.report.bytes_recovered = last_end
        self.report.stop_reason = (
            "footer" if integrity.complete else
            "end of file inside a record" if stopped_in_record else "end of file"
        )
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)


def _chunk_compression(record: RawRecord) -> str:
    try:
        return parse_chunk(record.body).compression
    except McapFormatError:
        return ""


def _old_custom_data(layout: BagLayout) -> dict[str, str]:
    if not layout.metadata_ok:
        return {}
    custom = read_metadata_file(layout.metadata_path).get("custom_data")
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _recover(layout: BagLayout, target: Path, report: RepairReport) -> None:
    """Write the recoverable content of ``layout``'s MCAP file as a new bag at ``target``."""
    recovery = _Recovery(target, report)
    recovery.custom_data.update(_old_custom_data(layout))
    size = layout.mcap_path.stat().st_size
    integrity = IntegrityReport(path=layout.mcap_path)
    try:
        with layout.mcap_path.open("rb") as stream:
            summary = read_trusted_summary(stream, size)
            if summary is not None:
                recovery.preload(summary.schemas, summary.channels)
            stream.seek(0)
            recovery.run(stream, size, integrity)
        writer = recovery._open()
        writer.set_custom_data("repaired_from", layout.mcap_path.name)
        writer.close()
    except BaseException:
        if recovery.writer is not None:
            recovery.writer.close()
        raise
    report.recovered = dict(recovery.counts)
    report.topics = recovery.writer.topics if recovery.writer is not None else {}


def _report(layout: BagLayout, integrity: IntegrityReport | None, *, preview: bool) -> RepairReport:
    return RepairReport(
        bag_dir=layout.bag_dir,
        repaired=True,
        problems=layout.problems() + (integrity.problems if integrity is not None else []),
        original_size=layout.mcap_path.stat().st_size,
        preview=preview,
        integrity=integrity,
        action="recovery",
    )


@contextmanager
def recovered_copy(
    path: Path | str, *, verify: bool = False
) -> Iterator[tuple[Path, RepairReport | None]]:
    """The bag at ``path`` as readers should see it, without writing into its folder.

    Yields ``(bag_dir, report)``: the bag itself and None when it needs no repair; otherwise
    a temporary bag (outside the bag's folder, removed on exit) holding what
    :func:`repair_bag` would recover, and the report of that recovery (``preview`` True).

    Args:
        verify: also check the CRCs of a complete file (reads it all) and recover a damaged
            one; without, only a truncated file or a missing ``metadata.yaml`` is recovered
            (the readers check the CRCs of what they read).

    Raises:
        BagError: no bag, not MCAP, or a ``metadata.yaml`` that is not valid (one line,
            pointing to ``bag repair``).
    """
    layout = inspect_layout(path)
    layout.require_metadata()
    integrity = verify_mcap(layout.mcap_path) if verify and layout.mcap_complete else None
    if not layout.needs_repair and (integrity is None or integrity.ok):
        yield layout.bag_dir, None
        return
    report = _report(layout, integrity, preview=True)
    with tempfile.TemporaryDirectory(prefix="scanner-recovered-") as scratch:
        target = Path(scratch) / layout.mcap_path.stem
        _recover(layout, target, report)
        yield target, report


def _rebuild_metadata(layout: BagLayout, report: RepairReport) -> bool:
    """Write ``metadata.yaml`` from the summary of the (verified) MCAP file; False if it has none."""
    try:
        document = metadata_from_summary(layout.mcap_path)
    except BagError:
        return False
    if layout.has_metadata:
        backup = _free_backup_path(layout.metadata_path)
        layout.metadata_path.rename(backup)
        report.backups.append(backup)
    write_metadata_file(layout.metadata_path, document)
    info = document[METADATA_ROOT]
    report.action = "metadata"
    report.recovered = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    report.topics = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
        for t in info["topics_with_message_count"]
    }
    report.bytes_recovered = report.original_size
    report.stop_reason = "footer"
    return True


def repair_bag(path: Path | str) -> RepairReport:
    """Repair the bag at ``path`` if anything is missing or damaged (see the module docstring).

    An intact bag (complete, CRCs matching, valid ``metadata.yaml``) is left untouched
    (``report.repaired`` is False).

    Raises:
        BagError: ``path`` is not a bag, or its file is not MCAP, or the recovered records
            are inconsistent.
    """
    layout = inspect_layout(path)
    integrity = verify_mcap(layout.mcap_path) if layout.mcap_complete else None
    mcap_intact = integrity is not None and integrity.ok
    if mcap_intact and layout.metadata_ok:
        return RepairReport(bag_dir=layout.bag_dir, repaired=False, integrity=integrity)
    report = _report(layout, integrity, preview=False)
    if mcap_intact and _rebuild_metadata(layout, report):
        return report

    work_root = layout.bag_dir / _REPAIR_DIR
    if work_root.exists():
        shutil.rmtree(work_root)  # left by an interrupted earlier repair; only our own files
    new_bag = work_root / layout.mcap_path.stem
    try:
        _recover(layout, new_bag, report)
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
    return report


"""Verifying an MCAP file against its own CRCs: which chunks are intact, and where the damage is.

:func:`verify_mcap` reads the whole file once.  It checks

- every chunk: that it decompresses to the size it states and to the CRC-32 it stores;
- the data section (every byte before the DataEnd record) against the DataEnd CRC;
- the summary section and footer against the footer's summary CRC;
- that each chunk the (verified) summary lists is found where the summary says.

A record whose length field is damaged breaks the chain of records; with a verified summary
the walk resumes at the next chunk it lists (:class:`~.mcapfile.RecordScan`), so one damaged
byte costs at most the records up to the next chunk.  Every finding names its file offset.
A CRC of 0 means "not computed" in MCAP (files written before this package wrote CRCs); such
parts are reported as unverified, not as damaged.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.summary import Summary

from .errors import BagError, McapFormatError
from .mcapfile import (
    DATA_END_SIZE,
    FOOTER_SIZE,
    MAGIC,
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    RECORD_HEADER,
    ChunkRecord,
    Gap,
    RawRecord,
    RecordScan,
    parse_chunk,
    parse_chunk_index_offset,
    parse_data_end,
    parse_footer,
    parse_metadata_index_offset,
)

# Opcodes a data section may hold outside chunks (this package's files: header, chunks,
# message indexes, metadata; other writers' unchunked files also schemas, channels, messages,
# attachments).  Anything else there is a damaged record header.
DATA_OPCODES = frozenset({
    OP_HEADER, OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE,
    OP_ATTACHMENT,
})


@dataclass(frozen=True)
class ChunkCheck:
    """The verdict on one chunk.

    Attributes:
        offset: file offset of the Chunk record.
        length: bytes of the record (header included).
        intact: True: CRC matches; False: damaged (``problem`` says how); None: no CRC stored.
        problem: what is wrong ("" when intact or unverified).
        message_start_ns, message_end_ns: the log-time range the chunk states.
    """

    offset: int
    length: int
    intact: bool | None
    problem: str = ""
    message_start_ns: int = 0
    message_end_ns: int = 0


@dataclass
class IntegrityReport:
    """What :func:`verify_mcap` found.

    Attributes:
        path: the MCAP file.
        size: its size in bytes.
        complete: the file ends with a footer and the magic.
        chunks: a verdict per chunk found, in file order.
        data_crc: "ok", "mismatch", "absent" (0 stored) or "unchecked" (no DataEnd reached).
        summary_crc: the same for the summary.
        problems: every damage found, each naming its offset (empty: nothing found).
    """

    path: Path
    size: int = 0
    complete: bool = False
    chunks: list[ChunkCheck] = field(default_factory=list)
    data_crc: str = "unchecked"
    summary_crc: str = "unchecked"
    problems: list[str] = field(default_factory=list)

    @property
    def damaged_chunks(self) -> list[ChunkCheck]:
        return [c for c in self.chunks if c.intact is False]

    @property
    def ok(self) -> bool:
        """Complete and nothing found damaged (parts without CRC count as not damaged)."""
        return self.complete and not self.problems

    @property
    def verified(self) -> bool:
        """Complete, and every chunk, the data section and the summary verified by CRC."""
        return (
            self.ok and self.data_crc == "ok" and self.summary_crc == "ok"
            and all(c.intact for c in self.chunks)
        )

    def summary_lines(self) -> list[str]:
        """A few lines for a person."""
        with_crc = sum(1 for c in self.chunks if c.intact is not None)
        if self.verified:
            chunks = f"{len(self.chunks)} chunk" + ("" if len(self.chunks) == 1 else "s")
            return [f"CRCs verified: {chunks}, data section, summary"]
        if self.ok:
            unverified = []
            if with_crc < len(self.chunks):
                unverified.append(f"{len(self.chunks) - with_crc} of {len(self.chunks)} chunks")
            for name, state in (("data section", self.data_crc), ("summary", self.summary_crc)):
                if state != "ok":
                    unverified.append(name)
            return [f"no damage found, but without CRC (not verifiable): {', '.join(unverified)}"]
        return [f"DAMAGED: {problem}" for problem in self.problems] or [
            "DAMAGED: the file is incomplete"
        ]


def _crc_state(stored: int, computed: int) -> str:
    """"absent" (0 stored: not computed by the writer), "ok" or "mismatch"."""
    if stored == 0:
        return "absent"
    return "ok" if stored == computed else "mismatch"


def _read_tail(stream: IO[bytes], size: int) -> tuple[int, int, int] | None:
    """The footer fields if the file ends with a footer and the magic."""
    if size < len(MAGIC) + FOOTER_SIZE + len(MAGIC):
        return None
    stream.seek(size - FOOTER_SIZE - len(MAGIC))
    tail = stream.read(FOOTER_SIZE + len(MAGIC))
    if not tail.endswith(MAGIC):
        return None
    opcode, length = RECORD_HEADER.unpack_from(tail, 0)
    if opcode != OP_FOOTER or length != FOOTER_SIZE - RECORD_HEADER.size:
        return None
    return parse_footer(tail[RECORD_HEADER.size:FOOTER_SIZE])


@dataclass
class _Summary:
    start: int  # where the summary section starts (the data section ends DATA_END_SIZE before)
    verified: bool
    chunk_offsets: list[int] = field(default_factory=list)
    metadata_offsets: list[int] = field(default_factory=list)


def _read_summary(stream: IO[bytes], size: int, report: IntegrityReport) -> _Summary | None:
    footer = _read_tail(stream, size)
    if footer is None:
        return None
    report.complete = True
    summary_start, summary_offset_start, stored_crc = footer
    footer_at = size - FOOTER_SIZE - len(MAGIC)
    if summary_start == 0:
        report.summary_crc = "absent"
        return None
    if not len(MAGIC) <= summary_start <= footer_at:
        report.problems.append(
            f"footer at offset {footer_at}: summary start {summary_start} lies outside the file"
        )
        return None
    stream.seek(summary_start)
    summary = stream.read(footer_at - summary_start)
    footer_fields = RECORD_HEADER.size + 16  # opcode, length, summary_start, summary_offset_start
    stream.seek(footer_at)
    computed = zlib.crc32(stream.read(footer_fields), zlib.crc32(summary))
    report.summary_crc = _crc_state(stored_crc, computed)
    if report.summary_crc == "mismatch":
        report.problems.append(
            f"summary at offset {summary_start} ({footer_at - summary_start} bytes): CRC "
            f"mismatch (stored 0x{stored_crc:08x}, computed 0x{computed:08x}); its index "
            "cannot be trusted"
        )
    result = _Summary(start=summary_start, verified=report.summary_crc == "ok")
    if not result.verified:
        return result
    offset = 0
    while offset + RECORD_HEADER.size <= len(summary):
        opcode, length = RECORD_HEADER.unpack_from(summary, offset)
        body = summary[offset + RECORD_HEADER.size:offset + RECORD_HEADER.size + length]
        try:
            if opcode == OP_CHUNK_INDEX:
                result.chunk_offsets.append(parse_chunk_index_offset(body)[0])
            elif opcode == OP_METADATA_INDEX:
                result.metadata_offsets.append(parse_metadata_index_offset(body))
        except McapFormatError as err:
            report.problems.append(f"summary record at offset {summary_start + offset}: {err}")
        offset += RECORD_HEADER.size + length
    return result


def read_trusted_summary(stream: IO[bytes], size: int) -> Summary | None:
    """mcap's parse of the summary section, if the file has one and it matches its CRC."""
    scratch = IntegrityReport(path=Path())
    summary = _read_summary(stream, size, scratch)
    if summary is None or not summary.verified:
        return None
    try:
        stream.seek(0)
        return make_reader(stream).get_summary()
    except (McapError, ValueError):
        return None


def check_chunk(record: RawRecord) -> tuple[ChunkCheck, ChunkRecord | None, bytes | None]:
    """Verdict on one Chunk record, its parsed fields and its decompressed records.

    The fields and records are None when they cannot be trusted (damaged chunk).
    """
    length = record.end - record.offset
    try:
        chunk = parse_chunk(record.body)
    except McapFormatError as err:
        return ChunkCheck(record.offset, length, False, f"chunk at offset {record.offset} "
                          f"({length} bytes): {err}"), None, None
    where = (
        f"chunk at offset {record.offset} ({length} bytes, log time "
        f"{chunk.message_start_time}..{chunk.message_end_time} ns)"
    )
    try:
        records = chunk.records()
    except McapFormatError as err:
        return ChunkCheck(record.offset, length, False, f"{where}: {err}",
                          chunk.message_start_time, chunk.message_end_time), None, None
    if chunk.uncompressed_crc == 0:
        return ChunkCheck(record.offset, length, None, "", chunk.message_start_time,
                          chunk.message_end_time), chunk, records
    computed = zlib.crc32(records)
    if computed != chunk.uncompressed_crc:
        return ChunkCheck(
            record.offset, length, False,
            f"{where}: CRC mismatch (stored 0x{chunk.uncompressed_crc:08x}, computed "
            f"0x{computed:08x})", chunk.message_start_time, chunk.message_end_time,
        ), None, None
    return ChunkCheck(record.offset, length, True, "", chunk.message_start_time,
                      chunk.message_end_time), chunk, records


def walk_records(
    stream: IO[bytes], size: int, report: IntegrityReport
) -> Iterator[tuple[RawRecord | Gap, ChunkCheck | None, bytes | None]]:
    """Walk the data section, filling ``report``; yield ``(record, check, chunk_records)``.

    ``check`` and ``chunk_records`` are set for Chunk records (``chunk_records`` None if the
    chunk is damaged); other records come with None, None.  Shared by :func:`verify_mcap` and
    the repair, so both judge a file the same way.
    """
    report.size = size
    summary = _read_summary(stream, size, report)
    stream.seek(0)
    known = [] if summary is None or not summary.verified else (
        summary.chunk_offsets + summary.metadata_offsets
    )
    data_end_at = summary.start - DATA_END_SIZE if summary is not None else size
    stop = summary.start if summary is not None else size
    scan = RecordScan(stream, stop=stop, resync=[*known, data_end_at])
    magic = scan.read_magic()
    if len(magic) < len(MAGIC):  # a writer killed at once: truncated, not foreign
        report.problems.append(f"the file ends after {len(magic)} bytes, inside the magic")
        return
    if magic != MAGIC:
        raise BagError(f"{report.path} is not an MCAP file (bad magic {magic!r})")
    seen_chunks: set[int] = set()
    for item in scan.records():
        if isinstance(item, Gap):
            what = "the file ends inside a record" if not report.complete and item.end == size \
                else f"{item.reason}: its header is damaged"
            report.problems.append(
                f"offset {item.offset}..{item.end} ({item.end - item.offset} bytes) unreadable: "
                f"{what}"
            )
            continue
        if item.opcode == OP_CHUNK:
            check, _chunk, records = check_chunk(item)
            report.chunks.append(check)
            seen_chunks.add(item.offset)
            if check.intact is False:
                report.problems.append(check.problem)
            yield item, check, records
            continue
        if item.opcode == OP_DATA_END:
            stored = parse_data_end(item.body)
            computed = scan.crc_before_last
            report.data_crc = _crc_state(stored, computed)
            if report.data_crc == "mismatch":
                report.problems.append(
                    f"data section (offset 0..{item.offset}): CRC mismatch (stored "
                    f"0x{stored:08x}, computed 0x{computed:08x})"
                    + ("; every chunk verifies, so the damage is outside the chunks"
                       if not report.problems else "")
                )
            yield item, None, None
            break  # the data section ends here; what follows is the summary
        if item.opcode not in DATA_OPCODES:
            report.problems.append(
                f"record at offset {item.offset}: unexpected opcode 0x{item.opcode:02x} in the "
                "data section (damaged record header?)"
            )
        yield item, None, None
    if summary is not None and summary.verified:
        for offset in sorted(set(summary.chunk_offsets) - seen_chunks):
            report.problems.append(
                f"chunk at offset {offset} listed in the summary was not found there "
                "(damaged record header)"
            )
    if report.complete and report.data_crc == "unchecked":
        report.problems.append(f"no DataEnd record found before offset {stop}")


def verify_mcap(path: Path | str) -> IntegrityReport:
    """Check the MCAP file at ``path`` against its CRCs (see the module docstring).

    Raises:
        BagError: the file cannot be read or does not start with the MCAP magic.
    """
    report = IntegrityReport(path=Path(path))
    try:
        with Path(path).open("rb") as stream:
            size = Path(path).stat().st_size
            for _ in walk_records(stream, size, report):
                pass
    except OSError as err:
        raise BagError(f"cannot read {path}: {err.strerror}") from err
    return report

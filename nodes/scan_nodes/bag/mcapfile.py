"""The MCAP record level: framing, chunk compression, CRCs, and a scan that keeps file offsets.

Every MCAP record is ``opcode (u8) | length (u64) | body``.  What this package needs below the
message level lives here, written from the MCAP specification (https://mcap.dev/spec) and
independent of the ``mcap`` package, which the tests use as the second implementation:

- :class:`CrcFile`: a write-only file that keeps the CRC-32 of everything written to it (the
  data-section CRC of the DataEnd record covers every byte before it, magic included).
- :data:`COMPRESSIONS`, :func:`compress`, :func:`decompress`: chunk compression ``none``,
  ``zstd`` and ``lz4`` (LZ4 frame format, as the spec prescribes).
- :class:`RecordScan`: walks the records of a file front to back, yielding each with its file
  offset; a record whose length runs past the end of the data is reported as a :class:`Gap`,
  and with resynchronisation offsets (chunk starts taken from a verified summary) the walk
  continues at the next known record instead of giving up.
- Parsers of the few record bodies the bag code reads itself: :func:`parse_chunk`,
  :func:`parse_metadata`, :func:`parse_footer`, :func:`parse_data_end`.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import IO

import lz4.frame
import zstandard

from scan_nodes.core.nodeparams import BAG_COMPRESSIONS

from .errors import McapFormatError

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = struct.Struct("<BQ")  # opcode, body length

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
KNOWN_OPCODES = frozenset(range(OP_HEADER, OP_DATA_END + 1))

# Footer body: summary_start u64, summary_offset_start u64, summary_crc u32.
FOOTER_BODY = struct.Struct("<QQI")
FOOTER_SIZE = RECORD_HEADER.size + FOOTER_BODY.size
# DataEnd body: data_section_crc u32.
DATA_END_SIZE = RECORD_HEADER.size + 4
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start, message end, uncompressed size, crc
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")

# Chunk compression: the name a user gives (recorder parameter ``compression``) -> the MCAP
# ``compression`` string.  ``none`` is rosbag2's default.
# Compression name (the recorder parameter) -> the MCAP chunk compression field.
COMPRESSIONS: dict[str, str] = {name: "" if name == "none" else name for name in BAG_COMPRESSIONS}
# zstd level 3 is zstd's and rosbag2's default: the graph's messages shrink about 3x (lz4: 2x)
# for about 15 % of the raw write rate (``python -m scan_nodes.bag.benchmark --compression zstd``).
_ZSTD_LEVEL = 3
_zstd_compressor = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)
_zstd_decompressor = zstandard.ZstdDecompressor()


def compress(data: bytes, compression: str) -> bytes:
    """Compress a chunk's records with the MCAP ``compression`` (``""``, ``zstd``, ``lz4``)."""
    if compression == "":
        return data
    if compression == "zstd":
        return _zstd_compressor.compress(data)
    if compression == "lz4":
        return lz4.frame.compress(data)
    raise McapFormatError(f"unsupported chunk compression {compression!r}")


def decompress(data: bytes, compression: str, uncompressed_size: int) -> bytes:
    """Inverse of :func:`compress`; raises :class:`McapFormatError` on undecodable data."""
    try:
        if compression == "":
            raw = data
        elif compression == "zstd":
            raw = _zstd_decompressor.decompress(data, max_output_size=uncompressed_size)
        elif compression == "lz4":
            raw = lz4.frame.decompress(data)
        else:
            raise McapFormatError(f"unsupported chunk compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError) as err:  # lz4 raises RuntimeError
        raise McapFormatError(f"cannot decompress ({compression}): {err}") from err
    if len(raw) != uncompressed_size:
        raise McapFormatError(
            f"decompressed to {len(raw)} bytes, the chunk says {uncompressed_size}"
        )
    return raw


class CrcFile:
    """A binary file opened for writing that keeps the CRC-32 of every byte written to it.

    Args:
        stream: the open file (positioned at its end).
        crc: CRC-32 of the bytes already in the file.
    """

    def __init__(self, stream: IO[bytes], crc: int = 0) -> None:
        self._stream = stream
        self.crc = crc

    def write(self, data: bytes | bytearray | memoryview) -> int:
        self.crc = zlib.crc32(data, self.crc)
        return self._stream.write(data)

    def tell(self) -> int:
        return self._stream.tell()

    def flush(self) -> None:
        self._stream.flush()

    def fileno(self) -> int:
        return self._stream.fileno()

    def close(self) -> None:
        self._stream.close()

    @property
    def closed(self) -> bool:
        return self._stream.closed


def record_bytes(opcode: int, body: bytes | bytearray) -> bytes:
    """One whole record."""
    return RECORD_HEADER.pack(opcode, len(body)) + bytes(body)


def prefixed(text: str) -> bytes:
    """A ``string``: u32 byte length, then UTF-8."""
    data = text.encode("utf-8")
    return _U32.pack(len(data)) + data


def string_map(mapping: dict[str, str]) -> bytes:
    """A ``Map<string, string>``: u32 byte length of the entries, then key, value, ..."""
    entries = b"".join(prefixed(k) + prefixed(v) for k, v in mapping.items())
    return _U32.pack(len(entries)) + entries


@dataclass(frozen=True)
class RawRecord:
    """One record as it lies in the file."""

    offset: int
    opcode: int
    body: bytes

    @property
    def end(self) -> int:
        return self.offset + RECORD_HEADER.size + len(self.body)


@dataclass(frozen=True)
class Gap:
    """Bytes ``offset .. end`` that could not be read as records, and why."""

    offset: int
    end: int
    reason: str


class RecordScan:
    """Front-to-back walk over the records of an MCAP file.

    Args:
        stream: the file, opened for binary reading, positioned at 0.
        stop: offset at which the walk ends (the file size, or where the summary starts).
        resync: offsets where a record is known to start (from a verified summary); after a
            record whose length runs past ``stop`` the walk jumps to the next of them.

    ``crc`` is the CRC-32 of every byte read so far (the magic included) and
    ``crc_before_last`` the CRC-32 of the bytes before the record (or gap) yielded last: at the
    DataEnd record, the data-section CRC.  Bytes skipped over a gap are read too.
    """

    def __init__(self, stream: IO[bytes], stop: int, resync: Iterable[int] = ()) -> None:
        self._stream = stream
        self.stop = stop
        self._resync = sorted(set(resync))
        self.offset = 0
        self.crc = 0
        self.crc_before_last = 0

    def _read(self, size: int) -> bytes:
        data = self._stream.read(size)
        self.crc = zlib.crc32(data, self.crc)
        self.offset += len(data)
        return data

    def read_magic(self) -> bytes:
        """The first eight bytes (compare with :data:`MAGIC`)."""
        return self._read(len(MAGIC))

    def _skip_to(self, target: int) -> None:
        while self.offset < target:
            if not self._read(min(target - self.offset, 1 << 20)):
                break

    def records(self) -> Iterator[RawRecord | Gap]:
        """Every record up to ``stop``, and a :class:`Gap` for each unreadable stretch."""
        while self.offset < self.stop:
            start = self.offset
            self.crc_before_last = self.crc
            available = self.stop - start
            if available < RECORD_HEADER.size:
                self._skip_to(self.stop)
                yield Gap(start, self.stop, f"{available} bytes, too few for a record header")
                return
            opcode, length = RECORD_HEADER.unpack(self._read(RECORD_HEADER.size))
            if length > available - RECORD_HEADER.size:
                reason = (
                    f"record (opcode 0x{opcode:02x}) of {length} bytes runs past offset "
                    f"{self.stop}"
                )
                target = next((o for o in self._resync if o > start), self.stop)
                self._skip_to(target)
                yield Gap(start, target, reason)
                continue
            yield RawRecord(start, opcode, self._read(length))


@dataclass(frozen=True)
class ChunkRecord:
    """The fields of a Chunk record body."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: bytes

    def records(self) -> bytes:
        """The decompressed records; raises :class:`McapFormatError` if that fails."""
        return decompress(self.data, self.compression, self.uncompressed_size)


def _string_at(body: bytes, offset: int) -> tuple[str, int]:
    (size,) = _U32.unpack_from(body, offset)
    end = offset + 4 + size
    if end > len(body):
        raise McapFormatError(f"string of {size} bytes runs past the record")
    return body[offset + 4:end].decode("utf-8"), end


def parse_chunk(body: bytes) -> ChunkRecord:
    try:
        start, end, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, offset = _string_at(body, _CHUNK_HEAD.size)
        (data_size,) = _U64.unpack_from(body, offset)
    except (struct.error, UnicodeDecodeError) as err:
        raise McapFormatError(f"bad chunk header: {err}") from err
    data = body[offset + 8:offset + 8 + data_size]
    if len(data) != data_size:
        raise McapFormatError(f"chunk data of {data_size} bytes runs past the record")
    return ChunkRecord(start, end, size, crc, compression, data)


def parse_metadata(body: bytes) -> tuple[str, dict[str, str]]:
    """Name and key/values of a Metadata record."""
    try:
        name, offset = _string_at(body, 0)
        (size,) = _U32.unpack_from(body, offset)
        offset += 4
        end = offset + size
        values: dict[str, str] = {}
        while offset < end:
            key, offset = _string_at(body, offset)
            values[key], offset = _string_at(body, offset)
    except (struct.error, UnicodeDecodeError) as err:
        raise McapFormatError(f"bad metadata record: {err}") from err
    return name, values


def parse_footer(body: bytes) -> tuple[int, int, int]:
    """``summary_start, summary_offset_start, summary_crc`` of a Footer record."""
    if len(body) != FOOTER_BODY.size:
        raise McapFormatError(f"footer body must be {FOOTER_BODY.size} bytes, got {len(body)}")
    return FOOTER_BODY.unpack(body)


def parse_data_end(body: bytes) -> int:
    """``data_section_crc`` of a DataEnd record."""
    if len(body) < 4:
        raise McapFormatError(f"data end body must hold 4 bytes, got {len(body)}")
    return _U32.unpack_from(body, 0)[0]


def parse_chunk_index_offset(body: bytes) -> tuple[int, int]:
    """``chunk_start_offset, chunk_length`` of a ChunkIndex record."""
    try:
        return struct.unpack_from("<QQ", body, 16)
    except struct.error as err:
        raise McapFormatError(f"bad chunk index: {err}") from err


def parse_metadata_index_offset(body: bytes) -> int:
    try:
        return _U64.unpack_from(body, 0)[0]
    except struct.error as err:
        raise McapFormatError(f"bad metadata index: {err}") from err

"""Bags that prove their integrity: every CRC is written, checked by others, and catches damage.

The CRCs are recomputed here from the MCAP specification with ``zlib`` over the file's bytes,
at offsets taken from ``mcap``'s own reader (not from this package); ``mcap``'s reader with
CRC validation and rosbags' reader are the independent checkers of an intact bag.  Each kind
of damage is made by flipping one byte at a place located the same independent way, and
must be found at exactly that place.
"""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import pytest
import zstandard
from conftest import serialised
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Message
from mcap.stream_reader import (
    CRCValidationError,
    StreamReader,
    breakup_chunk,
    get_chunk_data_stream,
)

from scan_nodes.bag import (
    COMPRESSIONS,
    SCAN_TOPICS,
    BagWriter,
    bag_info,
    iter_raw,
    repair_bag,
    scanner_typestore,
    verify_mcap,
)
from scan_nodes.cli.bag import main as bag_main

COUNT = 800
FOOTER_AND_MAGIC = 1 + 8 + 20 + 8


def records(count: int = COUNT) -> list[tuple[str, int, bytes]]:
    return serialised(count)


def write_bag(path: Path, compression: str = "none") -> Path:
    with BagWriter(path, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   compression=compression) as writer:
        for record in records():
            writer.write(*record)
    return path


@pytest.fixture(scope="module", params=list(COMPRESSIONS))
def bag(request, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An intact bag with small chunks, one per compression (the folder is named after it)."""
    return write_bag(tmp_path_factory.mktemp("integrity") / request.param, request.param)


def mcap_of(bag: Path) -> Path:
    return bag / f"{bag.name}.mcap"


def chunk_layout(mcap: Path) -> list[tuple[int, int, int]]:
    """(offset, length, messages) of every chunk, from mcap's summary and chunk decoding."""
    with mcap.open("rb") as stream:
        summary = make_reader(stream).get_summary()
        layout = []
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            stream.seek(index.chunk_start_offset)
            chunk = next(StreamReader(stream, skip_magic=True, emit_chunks=True).records)
            messages = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            layout.append((index.chunk_start_offset, index.chunk_length, messages))
    return layout


def flipped_copy(bag: Path, parent: Path, offset: int) -> Path:
    """A copy of ``bag`` in ``parent`` with the byte at ``offset`` of its MCAP file changed."""
    target = parent / bag.name
    shutil.copytree(bag, target)
    mcap = mcap_of(target)
    data = bytearray(mcap.read_bytes())
    data[offset] ^= 0x5A
    mcap.write_bytes(bytes(data))
    return target


def test_every_crc_is_written_and_matches_the_bytes(bag: Path) -> None:
    data = mcap_of(bag).read_bytes()
    chunks = [r for r in StreamReader(str(mcap_of(bag)), emit_chunks=True).records
              if isinstance(r, Chunk)]
    assert len(chunks) > 5
    expected_compression = COMPRESSIONS[bag.name]
    for chunk in chunks:
        assert chunk.compression == expected_compression
        stream, size = get_chunk_data_stream(chunk)  # mcap's decompression
        assert chunk.uncompressed_crc != 0
        assert chunk.uncompressed_crc == zlib.crc32(stream.read(size))
    # Footer: summary_start, summary_offset_start, summary_crc (spec: CRC of the summary
    # section and of the footer up to and including summary_offset_start).
    footer_at = len(data) - FOOTER_AND_MAGIC
    summary_start, _offset_start, summary_crc = struct.unpack_from("<QQI", data, footer_at + 9)
    assert summary_crc != 0
    assert summary_crc == zlib.crc32(data[summary_start:footer_at + 9 + 16])
    # DataEnd is the record right before the summary; its CRC covers every byte before it.
    data_end_at = summary_start - 13
    assert data[data_end_at] == 0x0F
    (data_crc,) = struct.unpack_from("<I", data, data_end_at + 9)
    assert data_crc != 0 and data_crc == zlib.crc32(data[:data_end_at])


def test_independent_readers_validate_the_crcs_of_an_intact_bag(bag: Path) -> None:
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    written = records()
    stream_records = list(StreamReader(str(mcap_of(bag)), validate_crcs=True).records)
    assert any(isinstance(r, DataEnd) and r.data_section_crc for r in stream_records)
    with mcap_of(bag).open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        decoded = [(c.topic, m.log_time, m.data) for _s, c, m, _d in reader.iter_decoded_messages(
            log_time_order=False)]
    assert decoded == written
    with AnyReader([bag]) as reader:  # rosbags checks chunk CRCs as it reads
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == written
    report = verify_mcap(mcap_of(bag))
    assert report.verified and report.problems == []
    assert len(report.chunks) == len(chunk_layout(mcap_of(bag)))


def test_a_byte_flipped_inside_a_chunk_is_found_at_that_chunk(bag: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    offset, length, _ = chunk_layout(mcap_of(bag))[3]
    broken = flipped_copy(bag, tmp_path / "flipped", offset + length - 40)
    # The damage is real: mcap's validating reader refuses the file too (an lz4 or zstd frame
    # may already fail to decompress, which lz4 reports as RuntimeError, zstd as ZstdError).
    with pytest.raises((CRCValidationError, RuntimeError, zstandard.ZstdError)):
        list(StreamReader(str(mcap_of(broken)), validate_crcs=True).records)
    report = verify_mcap(mcap_of(broken))
    assert [c.offset for c in report.damaged_chunks] == [offset]
    assert report.problems[0].startswith(f"chunk at offset {offset} ({length} bytes")
    assert bag_main(["info", str(broken)]) == 1
    out = capsys.readouterr().out
    assert f"DAMAGED: chunk at offset {offset} " in out


def test_info_of_an_intact_bag_says_verified_and_exits_0(bag: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert bag_main(["info", str(bag)]) == 0
    chunks = len(chunk_layout(mcap_of(bag)))
    assert f"Integrity:         CRCs verified: {chunks} chunks, data section, summary" in (
        capsys.readouterr().out.splitlines())


def test_repair_keeps_every_chunk_that_verifies(bag: Path, tmp_path: Path) -> None:
    layout = chunk_layout(mcap_of(bag))
    offset, length, in_chunk = layout[2]
    before = sum(n for _, _, n in layout[:2])
    broken = flipped_copy(bag, tmp_path / "flipped", offset + length // 2)
    report = repair_bag(broken)
    assert report.repaired and report.dropped[0].startswith(f"chunk at offset {offset} ")
    written = records()
    assert [tuple(m) for m in iter_raw(broken)] == written[:before] + written[before + in_chunk:]
    assert verify_mcap(mcap_of(broken)).verified
    assert list(StreamReader(str(mcap_of(broken)), validate_crcs=True).records)


def test_a_damaged_chunk_header_loses_only_that_chunk(bag: Path, tmp_path: Path) -> None:
    """The record length is damaged: the walk resumes at the next chunk the summary lists."""
    layout = chunk_layout(mcap_of(bag))
    offset, _length, in_chunk = layout[4]
    before = sum(n for _, _, n in layout[:4])
    broken = flipped_copy(bag, tmp_path / "header", offset + 1 + 5)  # a high byte of the length
    report = verify_mcap(mcap_of(broken))
    assert not report.ok and len(report.chunks) == len(layout) - 1
    assert any(p.startswith(f"offset {offset}..") for p in report.problems)
    assert any(f"chunk at offset {offset} listed in the summary" in p for p in report.problems)
    repair_bag(broken)
    written = records()
    assert [tuple(m) for m in iter_raw(broken)] == written[:before] + written[before + in_chunk:]


def test_damage_outside_the_chunks_fails_the_data_section_crc(bag: Path, tmp_path: Path) -> None:
    offset, length, _ = chunk_layout(mcap_of(bag))[1]
    # The message index records follow the chunk; flip a timestamp byte in the first one.
    broken = flipped_copy(bag, tmp_path / "index", offset + length + 1 + 8 + 2 + 4 + 3)
    report = verify_mcap(mcap_of(broken))
    assert report.damaged_chunks == [] and report.data_crc == "mismatch"
    assert report.problems == [p for p in report.problems if p.startswith("data section")]
    assert "outside the chunks" in report.problems[0]
    repair_bag(broken)  # every chunk kept
    assert [tuple(m) for m in iter_raw(broken)] == records()


def test_damage_in_the_summary_fails_the_summary_crc(bag: Path, tmp_path: Path) -> None:
    size = mcap_of(bag).stat().st_size
    broken = flipped_copy(bag, tmp_path / "summary", size - FOOTER_AND_MAGIC - 30)
    report = verify_mcap(mcap_of(broken))
    assert report.summary_crc == "mismatch" and report.damaged_chunks == []
    assert report.problems[0].startswith("summary at offset ")


def test_a_bag_without_crcs_is_unverified_but_not_damaged(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Bags written before CRCs (rosbags' own writer stores 0 everywhere) still read as whole."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    typestore = scanner_typestore()
    path = tmp_path / "old"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/clock", "rosgraph_msgs/msg/Clock", typestore=typestore)
        for topic, timestamp, cdr in records(50):
            if topic == "/clock":
                writer.write(connection, timestamp, cdr)
    report = verify_mcap(path / "old.mcap")
    assert report.ok and not report.verified
    assert [c.intact for c in report.chunks] == [None]
    assert (report.data_crc, report.summary_crc) == ("absent", "absent")
    assert bag_main(["info", str(path)]) == 0
    assert "without CRC (not verifiable): 1 of 1 chunks, data section, summary" in (
        capsys.readouterr().out)
    assert bag_info(path)["intact"]


def test_readers_refuse_a_damaged_chunk_in_one_line_pointing_to_bag_info(bag: Path,
                                                                       tmp_path: Path) -> None:
    from scan_nodes.bag import BagError, load_bag, load_bag_mcap

    offset, length, _ = chunk_layout(mcap_of(bag))[0]
    broken = flipped_copy(bag, tmp_path / "first", offset + length - 20)
    with pytest.raises(BagError) as caught:
        load_bag(broken)
    message = str(caught.value)
    assert message.startswith(f"bag {broken} is damaged: chunk at offset {offset} ")
    assert "\n" not in message and f"`./scanner bag info {broken}` lists the damage" in message
    with pytest.raises(BagError, match=f"is damaged: chunk at offset {offset} "):
        load_bag_mcap(broken)


def test_every_byte_of_the_file_is_protected(tmp_path: Path) -> None:
    """A byte changed anywhere (20 places spread over a zstd bag, and every third of the last
    40 bytes: footer and end magic) is found, readers refuse the file with a BagError and
    nothing else, and repair leaves a bag that verifies and holds a subsequence of the
    written messages.  (A sweep over 900 places of all three compressions found the same.)"""
    from scan_nodes.bag import BagError, load_bag

    source = write_bag(tmp_path / "source" / "run", "zstd")
    size = mcap_of(source).stat().st_size
    offsets = sorted({*range(0, size, size // 20), *range(size - 40, size, 3)})
    written = records()
    for offset in offsets:
        broken = flipped_copy(source, tmp_path / str(offset), offset)
        if offset < 8:  # the magic: not an MCAP file any more, refused as such everywhere
            with pytest.raises(BagError, match="is not an MCAP file"):
                verify_mcap(mcap_of(broken))
            continue
        assert not verify_mcap(mcap_of(broken)).ok, offset
        with pytest.raises(BagError):
            load_bag(broken)
        repair_bag(broken)
        assert verify_mcap(mcap_of(broken)).verified, offset
        recovered = [tuple(m) for m in iter_raw(broken)]
        remaining = iter(written)
        assert all(message in remaining for message in recovered), offset  # a subsequence

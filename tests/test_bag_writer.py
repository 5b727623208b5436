"""BagWriter: what is written is read back, counts, metadata.yaml, and the durability rules.

Durability is checked without timing: the MCAP file is copied while the writer is still
open (what a SIGKILL at that moment would leave) and the copy repaired; it must hold
exactly the messages the writer reports as flushed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import serialised
from ruamel.yaml import YAML

import scan_nodes.bag.writer as writer_module
from scan_nodes.bag import SCAN_TOPICS, BagError, BagWriter, iter_raw, repair_bag
from scan_nodes.bag.layout import inspect_layout
from scan_nodes.bag.samples import sample_message, sample_stream

COUNT = 1_200  # 120 per topic; with 4 KiB chunks about 30 chunks


def metadata(bag: Path) -> dict:
    return YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_raw_writes_are_stored_verbatim_with_counts(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    records = serialised(COUNT)
    with BagWriter(bag, SCAN_TOPICS, chunk_size=4096) as writer:
        for record in records:
            writer.write(*record)
    assert writer.counts == {topic: COUNT // len(SCAN_TOPICS) for topic in SCAN_TOPICS}
    assert writer.message_count == writer.flushed_count == COUNT
    assert (bag / "metadata.yaml").is_file() and (bag / "run.mcap").is_file()
    assert not inspect_layout(bag).needs_repair
    info = metadata(bag)
    assert info["storage_identifier"] == "mcap" and info["message_count"] == COUNT
    assert {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
            for t in info["topics_with_message_count"]} == {
        topic: (msgtype, COUNT // len(SCAN_TOPICS)) for topic, msgtype in SCAN_TOPICS.items()}
    # Times strictly increase in write order, so bag-time order is write order.
    assert [tuple(m) for m in iter_raw(bag)] == records


def test_write_message_equals_serialising_then_writing(tmp_path: Path) -> None:
    samples = sample_stream(200)
    with BagWriter(tmp_path / "objects", SCAN_TOPICS) as writer:
        for sample in samples:
            writer.write_message(*sample)
    with BagWriter(tmp_path / "raw", SCAN_TOPICS) as writer:
        for topic, timestamp, cdr in serialised(200):
            writer.write(topic, timestamp, cdr)
    assert list(iter_raw(tmp_path / "objects")) == list(iter_raw(tmp_path / "raw"))


def test_topic_writer_writes_the_same_file_as_write(tmp_path: Path) -> None:
    """The recorder's one-call path: the same bytes, chunks, indexes, summary and metadata."""
    records = serialised(COUNT)
    with BagWriter(tmp_path / "write" / "run", SCAN_TOPICS, chunk_size=4096, flush_interval_s=None) as writer:
        for record in records:
            writer.write(*record)
    with BagWriter(tmp_path / "fast" / "run", SCAN_TOPICS, chunk_size=4096, flush_interval_s=None) as fast:
        writers = {topic: fast.topic_writer(topic) for topic in SCAN_TOPICS}
        for topic, timestamp, cdr in records:
            writers[topic](timestamp, cdr)
        assert fast.counts == writer.counts and fast.flushed_count < COUNT
    assert fast.flushed_count == COUNT
    for name in ("run.mcap", "metadata.yaml"):
        assert (tmp_path / "fast" / "run" / name).read_bytes() == (tmp_path / "write" / "run" / name).read_bytes()


def test_topic_writer_mixed_with_write_and_a_late_topic_writes_the_same_file(tmp_path: Path) -> None:
    """The topic writer's batch goes into the chunk before anything else does: a message by
    ``write``, a topic added mid-chunk, an explicit flush; the file is ``write``'s byte for byte
    (``memoryview`` data copied when handed over, whatever the caller does with its buffer)."""
    records = serialised(COUNT)
    first, late = dict(list(SCAN_TOPICS.items())[:-1]), dict(list(SCAN_TOPICS.items())[-1:])
    late_topic, late_type = next(iter(late.items()))

    def run(path: Path, fast: bool) -> None:
        with BagWriter(path, first, chunk_size=4096, flush_interval_s=None) as writer:
            writers = {topic: writer.topic_writer(topic) for topic in first}
            for k, (topic, timestamp, cdr) in enumerate(records):
                if k == COUNT // 3:
                    writer.add_topic(late_topic, late_type)
                if k == COUNT // 2:
                    writer.flush()
                if topic == late_topic and k < COUNT // 3:
                    continue
                if fast and topic in writers and k % 5:
                    buffer = bytearray(cdr)
                    writers[topic](timestamp, memoryview(buffer))
                    buffer[:] = b"\xff" * len(buffer)  # the caller reuses its buffer
                else:
                    writer.write(topic, timestamp, cdr)

    run(tmp_path / "write" / "run", fast=False)
    run(tmp_path / "fast" / "run", fast=True)
    for name in ("run.mcap", "metadata.yaml"):
        assert (tmp_path / "fast" / "run" / name).read_bytes() == (tmp_path / "write" / "run" / name).read_bytes()


def test_topic_writer_refuses_a_closed_bag_and_a_bad_time(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "b", SCAN_TOPICS).open()
    topic, timestamp, cdr = serialised(1)[0]
    with pytest.raises(BagError, match="not registered"):
        writer.topic_writer("/not/a/topic")
    write = writer.topic_writer(topic)
    with pytest.raises(BagError, match="timestamp_ns must be >= 0"):
        write(-1, cdr)
    write(timestamp, cdr)
    writer.close()
    with pytest.raises(BagError, match="is closed"):
        write(timestamp, cdr)
    assert [tuple(m) for m in iter_raw(tmp_path / "b")] == [(topic, timestamp, cdr)]


def test_exception_in_block_still_closes_the_bag_completely(tmp_path: Path) -> None:
    """SIGINT raises KeyboardInterrupt in the recorder: nothing written may be lost."""
    bag = tmp_path / "interrupted"
    records = serialised(300)
    with pytest.raises(KeyboardInterrupt):
        with BagWriter(bag, SCAN_TOPICS, flush_interval_s=None) as writer:
            for record in records:
                writer.write(*record)
            assert writer.flushed_count < len(records)  # some are still pending in memory
            raise KeyboardInterrupt
    layout = inspect_layout(bag)
    assert layout.has_metadata and layout.mcap_complete
    assert [tuple(m) for m in iter_raw(bag)] == records


def test_a_copy_taken_while_writing_holds_exactly_the_flushed_messages(tmp_path: Path) -> None:
    bag = tmp_path / "live"
    records = serialised(COUNT)
    reports: list[int] = []
    snapshots: list[tuple[Path, int]] = []
    with BagWriter(bag, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   on_chunk_flushed=reports.append) as writer:
        for index, record in enumerate(records):
            writer.write(*record)
            if index in (5, 400, 777, 1100):  # before the first chunk, and in later ones
                snapshot = tmp_path / f"snapshot{index}"
                snapshot.mkdir()
                shutil.copyfile(writer.mcap_path, snapshot / "live.mcap")
                snapshots.append((snapshot, writer.flushed_count))
    assert reports == sorted(reports) and reports[-1] == COUNT and len(reports) > 10
    assert snapshots[0][1] == 0 and all(flushed > 0 for _, flushed in snapshots[1:])
    for snapshot, flushed in snapshots:
        report = repair_bag(snapshot)
        assert report.total_recovered == flushed
        assert [tuple(m) for m in iter_raw(snapshot)] == records[:flushed]


def test_flush_writes_the_pending_chunk_to_the_file(tmp_path: Path) -> None:
    records = serialised(60)
    snapshot = tmp_path / "snapshot"
    snapshot.mkdir()
    with BagWriter(tmp_path / "b", SCAN_TOPICS, flush_interval_s=None) as writer:
        for record in records[:50]:
            writer.write(*record)
        assert writer.flushed_count == 0
        writer.flush()
        assert writer.flushed_count == 50
        writer.flush()  # nothing pending: no empty chunk
        assert writer.flushed_count == 50
        for record in records[50:]:
            writer.write(*record)
        writer.flush()  # a chunk of ten small messages, far smaller than the file buffer
        shutil.copyfile(writer.mcap_path, snapshot / "snapshot.mcap")
    assert repair_bag(snapshot).total_recovered == 60


def test_flush_interval_closes_chunks_by_wall_time(tmp_path: Path, monkeypatch) -> None:
    """The time budget, with the writer's clock replaced so the test does not depend on speed."""
    now = [100.0]

    class FakeTime:
        @staticmethod
        def monotonic() -> float:
            return now[0]

    monkeypatch.setattr(writer_module, "time", FakeTime)
    records = serialised(20)
    with BagWriter(tmp_path / "b", SCAN_TOPICS, flush_interval_s=0.5) as writer:
        for record in records[:10]:
            writer.write(*record)
        assert writer.flushed_count == 0  # no time has passed
        now[0] += 0.5
        writer.write(*records[10])  # the chunk's first message is now 0.5 s old
        assert writer.flushed_count == 11
        for record in records[11:20]:
            writer.write(*record)
        assert writer.flushed_count == 11
    assert writer.flushed_count == 20  # close wrote the rest


def test_topics_can_be_added_and_qos_stored(tmp_path: Path) -> None:
    from rosbags.rosbag2.metadata import parse_qos

    never = {"sec": 0, "nsec": 0}
    qos = parse_qos([{"history": "keep_last", "depth": 10, "reliability": "reliable",
                      "durability": "volatile", "deadline": never, "lifespan": never,
                      "liveliness": "automatic", "liveliness_lease_duration": never,
                      "avoid_ros_namespace_conventions": False}])
    with BagWriter(tmp_path / "b", {"/large/state": SCAN_TOPICS["/large/state"]},
                   offered_qos_profiles={"/large/state": qos}, custom_data={"scenario": "s1"}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")  # same again: no-op
        w.write_message("/clock", 5, sample_message("rosgraph_msgs/msg/Clock", 1))
        assert w.topics == {"/large/state": SCAN_TOPICS["/large/state"],
                            "/clock": "rosgraph_msgs/msg/Clock"}
    info = metadata(tmp_path / "b")
    assert info["custom_data"] == {"scenario": "s1"}
    stored = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
              for t in info["topics_with_message_count"]}
    assert stored["/large/state"][0]["depth"] == 10 and stored["/clock"] == []


def test_errors_are_precise(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="chunk_size must be 1024..1048576 bytes, got 100"):
        BagWriter(tmp_path / "x", SCAN_TOPICS, chunk_size=100)
    with pytest.raises(ValueError, match="flush_interval_s must be > 0 s"):
        BagWriter(tmp_path / "x", SCAN_TOPICS, flush_interval_s=0)
    with pytest.raises(BagError, match="not in the typestore"):
        with BagWriter(tmp_path / "bad_type", {"/a": "nope_msgs/msg/Nope"}):
            pass
    with BagWriter(tmp_path / "b", SCAN_TOPICS) as writer:
        with pytest.raises(BagError, match="topic /nope is not registered"):
            writer.write("/nope", 0, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="timestamp_ns must be >= 0 ns, got -1"):
            writer.write("/clock", -1, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="already registered with type"):
            writer.add_topic("/clock", "scan_msgs/msg/ScanPoint")
    with pytest.raises(BagError, match="is closed"):
        writer.write("/clock", 0, b"\x00\x01\x00\x00")
    with pytest.raises(BagError, match="exists"):
        BagWriter(tmp_path / "b", SCAN_TOPICS).open()


def test_fsync_option_writes_a_normal_bag(tmp_path: Path) -> None:
    records = serialised(100)
    with BagWriter(tmp_path / "synced", SCAN_TOPICS, chunk_size=1024, fsync=True) as writer:
        for record in records:
            writer.write(*record)
    assert [tuple(m) for m in iter_raw(tmp_path / "synced")] == records

"""Reading bags: columns from rosbags and from mcap-ros2 are identical and equal the input.

The expected columns are built here directly from the sample message objects (not with
the package's column code), so a wrong decode or a wrong column mapping fails.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from scan_nodes.bag import (
    SCAN_TOPICS,
    BagError,
    BagReader,
    BagWriter,
    bag_msgtypes,
    iter_raw,
    load_bag,
    load_bag_mcap,
)
from scan_nodes.bag.columns import compare_columns
from scan_nodes.bag.samples import SampleMessage, sample_stream

COUNT = 660  # 66 per topic: every special value (cycle 11) six times on every topic
DTYPES = {  # the ROS type of each scalar field, from the .msg files
    "first_sign": np.int8, "rejected_inputs": np.uint32,
    "saturated": np.bool_, "stuck": np.bool_, "predicted": np.bool_, "fallback": np.bool_,
    "failed": np.bool_,
}
STRINGS = {"waveform", "frame_id"}
SEQUENCES = {"intervals", "solved_from", "target"}


def write_samples(bag: Path, samples: list[SampleMessage], **options) -> None:
    with BagWriter(bag, SCAN_TOPICS, **options) as writer:
        for sample in samples:
            writer.write_message(*sample)


def expected_columns(samples: list[SampleMessage], topic: str) -> dict[str, object]:
    """Columns of one topic computed directly from the message objects."""
    mine = [s for s in samples if s.topic == topic]
    columns: dict[str, object] = {
        "log_time_ns": np.array([s.timestamp_ns for s in mine], dtype=np.int64),
    }
    for sample in mine:
        message = sample.message
        flat: dict[str, object] = {}
        for name in (f.name for f in dataclasses.fields(message) if not f.name.startswith("__")):
            value = getattr(message, name)
            if name in ("header", "clock"):
                stamp = value.stamp if name == "header" else value
                flat["stamp_ns"] = stamp.sec * 1_000_000_000 + stamp.nanosec
                if name == "header":
                    flat["frame_id"] = value.frame_id
            elif name in SEQUENCES:
                flat[name] = tuple(float(v) for v in value)
            else:
                flat[name] = value
        for name, value in flat.items():
            columns.setdefault(name, []).append(value)
    for name, values in list(columns.items()):
        if name not in STRINGS | SEQUENCES and isinstance(values, list):
            columns[name] = np.array(values, dtype=DTYPES.get(name, np.int64 if name == "stamp_ns"
                                                               else np.float64))
    return columns


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[SampleMessage]]:
    samples = sample_stream(COUNT)
    path = tmp_path_factory.mktemp("reader") / "bag"
    write_samples(path, samples, chunk_size=8192)
    return path, samples


def test_load_bag_gives_the_written_values(bag) -> None:
    path, samples = bag
    data = load_bag(path)
    assert data.msgtypes == SCAN_TOPICS
    for topic in SCAN_TOPICS:
        got = data[topic]
        expected = expected_columns(samples, topic)
        assert set(got) == set(expected) | {"log_time_s", "stamp_s"}, topic
        for name, want in expected.items():
            have = got[name]
            if isinstance(want, np.ndarray):
                assert have.dtype == want.dtype, f"{topic}.{name}"
                assert have.tobytes() == want.tobytes(), f"{topic}.{name}"  # NaN bitwise
            else:
                assert compare_columns({"t": {"c": have}}, {"t": {"c": want}}) == [], name
        # Seconds columns are the ns columns / 1e9 (float64), log time and header stamp.
        assert np.array_equal(got["log_time_s"], got["log_time_ns"] / 1e9)
        assert np.array_equal(got["stamp_s"], got["stamp_ns"] / 1e9)
        assert data.count(topic) == COUNT // len(SCAN_TOPICS)


def test_rosbags_and_mcap_ros2_decoders_agree_exactly(bag) -> None:
    path, _ = bag
    assert compare_columns(load_bag(path).topics, load_bag_mcap(path).topics) == []
    subset = ["/large/controller_status", "/clock"]
    a, b = load_bag(path, subset), load_bag_mcap(path, subset)
    assert list(a.topics) == subset and set(b.topics) == set(subset)
    assert compare_columns(a.topics, b.topics) == []


def test_compare_columns_sees_a_single_changed_nan_bit(bag) -> None:
    """The agreement test above can fail: one NaN payload bit is a difference."""
    path, _ = bag
    a, b = load_bag(path, ["/large/state"]), load_bag(path, ["/large/state"])
    velocity = b["/large/state"]["velocity"]
    nan_at = int(np.flatnonzero(np.isnan(velocity))[0])
    velocity.view(np.uint64)[nan_at] ^= 1
    assert compare_columns(a.topics, b.topics) == [
        "/large/state.velocity: arrays differ (float64 vs float64)"]


def test_iter_raw_in_time_order_and_filtered(bag) -> None:
    path, samples = bag
    everything = list(iter_raw(path))
    assert [m.timestamp_ns for m in everything] == sorted(s.timestamp_ns for s in samples)
    assert [m.topic for m in everything] == [s.topic for s in samples]
    only = list(iter_raw(path, ["/scan/point", "/clock"]))
    assert {m.topic for m in only} == {"/scan/point", "/clock"}
    assert len(only) == 2 * COUNT // len(SCAN_TOPICS)
    with BagReader(path) as reader:
        assert reader.msgtypes == SCAN_TOPICS == bag_msgtypes(path)
        assert reader.counts == {t: COUNT // len(SCAN_TOPICS) for t in SCAN_TOPICS}
        first_topic, first_time, message = next(reader.iter_messages(["/large/command"]))
        want = next(s for s in samples if s.topic == "/large/command")
        assert (first_topic, first_time, message.voltage) == (
            want.topic, want.timestamp_ns, want.message.voltage)


def test_empty_topics_have_typed_empty_columns(tmp_path: Path) -> None:
    path = tmp_path / "empty"
    with BagWriter(path, SCAN_TOPICS):
        pass
    data = load_bag(path)
    assert compare_columns(data.topics, load_bag_mcap(path).topics) == []
    status = data["/small/controller_status"]
    assert status["first_sign"].dtype == np.int8 and len(status["first_sign"]) == 0
    assert status["intervals"] == [] and status["frame_id"] == []


def test_equal_log_times_keep_arrival_order_in_both_decoders(tmp_path: Path) -> None:
    samples = [SampleMessage(s.topic, 1000, s.message)
               for s in sample_stream(40, {"/large/state": SCAN_TOPICS["/large/state"]})]
    path = tmp_path / "ties"
    write_samples(path, samples)
    a, b = load_bag(path), load_bag_mcap(path)
    assert compare_columns(a.topics, b.topics) == []
    assert a["/large/state"]["angle"].tolist() == [s.message.angle for s in samples]


def test_incomplete_bag_is_refused_unless_repair_is_asked(bag, tmp_path: Path) -> None:
    path, _ = bag
    broken = tmp_path / "broken"
    shutil.copytree(path, broken)
    (broken / "metadata.yaml").unlink()
    with pytest.raises(BagError, match="incomplete.*metadata.yaml is missing"):
        load_bag(broken)
    assert compare_columns(load_bag(broken, repair=True).topics, load_bag(path).topics) == []


def test_reader_errors_are_bag_errors(bag, tmp_path: Path) -> None:
    path, _ = bag
    with pytest.raises(BagError, match="does not exist"):
        load_bag(tmp_path / "missing")
    with pytest.raises(BagError, match="holds no .mcap file"):
        load_bag(tmp_path)
    with pytest.raises(BagError, match=r"topics \['/nope'\] are not in bag"):
        load_bag(path, ["/nope"])
    with pytest.raises(BagError, match="is not in bag"):
        load_bag(path, ["/clock"])["/scan/point"]

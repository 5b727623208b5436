"""Chunk compression none (default, as rosbag2), zstd and lz4: written as asked, read back by both
independent readers with CRC validation, kept by repair, and offered by the recorder node."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from conftest import requires_ros, serialised
from mcap.reader import make_reader

from scan_nodes.bag import (
    COMPRESSIONS,
    DEFAULT_COMPRESSION,
    SCAN_TOPICS,
    BagWriter,
    iter_raw,
    load_bag,
    load_bag_mcap,
    repair_bag,
)
from scan_nodes.bag.columns import compare_columns

COUNT = 600


def chunk_compressions(bag: Path) -> set[str]:
    """The compression of every chunk, as mcap's reader finds it in the summary."""
    with next(bag.glob("*.mcap")).open("rb") as stream:
        return {index.compression for index in make_reader(stream).get_summary().chunk_indexes}


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("compression")
    records = serialised(COUNT)
    paths = {}
    for name in COMPRESSIONS:
        with BagWriter(root / name, SCAN_TOPICS, chunk_size=8192, compression=name) as writer:
            for record in records:
                writer.write(*record)
        paths[name] = root / name
    return paths


def test_the_default_is_none_as_in_rosbag2() -> None:
    assert DEFAULT_COMPRESSION == "none" and COMPRESSIONS == {"none": "", "zstd": "zstd", "lz4": "lz4"}


@pytest.mark.parametrize("name", list(COMPRESSIONS))
def test_chunks_are_compressed_as_asked_and_read_back_by_both_readers(bags, name: str) -> None:
    bag = bags[name]
    assert chunk_compressions(bag) == {COMPRESSIONS[name]}
    assert [tuple(m) for m in iter_raw(bag)] == serialised(COUNT)  # rosbags, chunk CRCs checked
    # mcap-ros2-support with CRC validation on decodes the same values as rosbags.
    assert compare_columns(load_bag(bag).topics, load_bag_mcap(bag).topics) == []
    assert compare_columns(load_bag(bag).topics, load_bag(bags["none"]).topics) == []


def test_compression_makes_the_file_smaller(bags) -> None:
    """The sample messages repeat a lot; a compressor that did nothing would not shrink them."""
    sizes = {name: next(path.glob("*.mcap")).stat().st_size for name, path in bags.items()}
    assert sizes["zstd"] < 0.8 * sizes["none"] and sizes["lz4"] < 0.8 * sizes["none"]


@pytest.mark.parametrize("name", ["zstd", "lz4"])
def test_repair_keeps_the_compression(bags, tmp_path: Path, name: str) -> None:
    bag = tmp_path / name
    shutil.copytree(bags[name], bag)
    (bag / "metadata.yaml").unlink()
    os.truncate(bag / f"{name}.mcap", (bag / f"{name}.mcap").stat().st_size // 2)
    report = repair_bag(bag)
    assert 0 < report.total_recovered < COUNT
    assert chunk_compressions(bag) == {COMPRESSIONS[name]}
    assert [tuple(m) for m in iter_raw(bag)] == serialised(COUNT)[:report.total_recovered]


def test_an_unknown_compression_is_refused_naming_the_choices(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="compression must be one of none, zstd, lz4, got 'gzip'"):
        BagWriter(tmp_path / "x", SCAN_TOPICS, compression="gzip")
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def context():
    from scan_nodes.sim.inprocess import private_context

    with private_context() as ctx:
        yield ctx


def recorder(context, args: list[str]):
    from scan_nodes.sim.inprocess import node_class

    return node_class("recorder")(context=context, cli_args=["--ros-args", *args])


@requires_ros
@pytest.mark.parametrize("name", [None, *COMPRESSIONS])
def test_recorder_parameter_compression(context, tmp_path: Path, name: str | None) -> None:
    bag = tmp_path / "recorded"
    args = ["-p", f"bag_path:={bag}"] + ([] if name is None else ["-p", f"compression:={name}"])
    node = recorder(context, args)
    try:
        node.writer.write("/clock", 5, serialised(COUNT)[0][2])
        node.close()
    finally:
        node.destroy_node()
    assert chunk_compressions(bag) == {COMPRESSIONS[name or "none"]}
    assert [m.topic for m in iter_raw(bag)] == ["/clock"]


@requires_ros
def test_recorder_refuses_an_unknown_compression(context, tmp_path: Path) -> None:
    from scan_nodes.nodes.common import ParameterError

    with pytest.raises(ParameterError, match="compression must be one of none, zstd, lz4, got 'gzip'"):
        recorder(context, ["-p", f"bag_path:={tmp_path / 'b'}", "-p", "compression:=gzip"])
    assert not (tmp_path / "b").exists()

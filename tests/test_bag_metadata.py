"""A bag's metadata: a damaged ``metadata.yaml`` and the run metadata of the writer.

- ``metadata.yaml`` that is not valid (``this: is: not [valid yaml``): every reader says so in
  one line pointing to ``bag repair``; ``bag repair`` rebuilds it from the MCAP summary, equal
  to the one rosbags' writer wrote (the independent value), and leaves the MCAP file alone.
- Run metadata (``BagWriter(run_metadata=...)``): an MCAP Metadata record, read back by
  ``bag_run_metadata`` and by mcap's own reader, also in ``custom_data``; it survives a killed
  writer and every kind of repair.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from conftest import serialised
from mcap.reader import make_reader
from ruamel.yaml import YAML

from scan_nodes.bag import (
    RUN_METADATA_RECORD,
    SCAN_TOPICS,
    BagError,
    BagWriter,
    bag_info,
    bag_run_metadata,
    iter_raw,
    load_bag,
    repair_bag,
    verify_mcap,
)
from scan_nodes.cli.bag import main as bag_main

BAD_YAML = "this: is: not [valid yaml"
RUN = {"scenario": "section6", "spec": '{"duration_s": 2.0, "nodes": ["plant"]}',
       "note": "line one\nline two", "unicode": "gro\u00dfer Spiegel \u2192 \u03c6", "empty": ""}
COUNT = 400


def parsed_metadata(bag: Path) -> dict:
    return YAML(typ="safe").load((bag / "metadata.yaml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("metadata") / "run"
    with BagWriter(bag, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   custom_data={"operator": "me"}, run_metadata=RUN) as writer:
        for record in serialised(COUNT):
            writer.write(*record)
    return bag


def copy_with_metadata(source: Path, target_parent: Path, text: str | bytes) -> Path:
    bag = target_parent / source.name
    shutil.copytree(source, bag)
    metadata = bag / "metadata.yaml"
    metadata.write_bytes(text if isinstance(text, bytes) else text.encode())
    return bag


# -- a damaged metadata.yaml ---------------------------------------------------------------

def test_bag_info_names_invalid_yaml_in_one_line(source: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bag = copy_with_metadata(source, tmp_path, BAD_YAML)
    assert bag_main(["info", str(bag)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.splitlines()) == 1
    assert captured.err == (
        f"scanner bag info: error: {bag / 'metadata.yaml'} is not valid YAML (mapping values are "
        f"not allowed here at line 1, column 9); `./scanner bag repair {bag}` rebuilds it "
        "from run.mcap\n"
    )


@pytest.mark.parametrize("text, problem", [
    ("[1, 2]", "has no rosbag2_bagfile_information mapping"),
    (b"\xff\xfe not text", "not UTF-8 text"),
    ("a: [1, 2", "is not valid YAML (expected ',' or ']'"),
])
def test_other_damaged_metadata_is_one_line_too(source: Path, tmp_path: Path, text, problem) -> None:
    bag = copy_with_metadata(source, tmp_path, text)
    with pytest.raises(BagError) as caught:
        load_bag(bag)
    assert problem in str(caught.value) and "\n" not in str(caught.value)
    assert "bag repair" in str(caught.value)


def test_repair_rebuilds_invalid_metadata_from_the_mcap_summary(source: Path, tmp_path: Path,
                                                                capsys) -> None:
    bag = copy_with_metadata(source, tmp_path, BAD_YAML)
    assert bag_main(["repair", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "intact" not in out
    assert out.startswith(f"repaired bag {bag}: {bag / 'metadata.yaml'} is not valid YAML")
    assert "rebuilt metadata.yaml from the summary of the MCAP file" in out
    assert "original kept as metadata.yaml.orig" in out
    # The rebuilt file equals the one rosbags' writer wrote; the damaged one is kept.
    assert parsed_metadata(bag) == parsed_metadata(source)
    assert (bag / "metadata.yaml.orig").read_text() == BAD_YAML
    assert (bag / "run.mcap").read_bytes() == (source / "run.mcap").read_bytes()
    assert bag_main(["info", str(bag)]) == 0
    assert bag_info(bag)["intact"]


# -- run metadata --------------------------------------------------------------------------

def test_run_metadata_reads_back_three_ways(source: Path) -> None:
    assert bag_run_metadata(source) == RUN
    custom = parsed_metadata(source)["rosbag2_bagfile_information"]["custom_data"]
    assert custom == {"operator": "me", **RUN}
    with (source / "run.mcap").open("rb") as stream:  # mcap's reader, independently
        records = [r for r in make_reader(stream).iter_metadata() if r.name == RUN_METADATA_RECORD]
    assert [r.metadata for r in records] == [RUN]


def test_a_bag_without_run_metadata_has_none(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "plain", SCAN_TOPICS):
        pass
    assert bag_run_metadata(tmp_path / "plain") == {}


def test_run_metadata_survives_a_killed_writer_and_its_repair(tmp_path: Path) -> None:
    """Written on open, flushed at once: even a copy taken before the first chunk holds it."""
    snapshots = []
    with BagWriter(tmp_path / "live", SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   run_metadata=RUN) as writer:
        for index, record in enumerate(serialised(COUNT)):
            writer.write(*record)
            if index in (3, 300):
                snapshot = tmp_path / f"snapshot{index}" / "live"
                snapshot.mkdir(parents=True)
                shutil.copyfile(writer.mcap_path, snapshot / "live.mcap")
                snapshots.append((snapshot, writer.flushed_count))
    assert snapshots[0][1] == 0 and snapshots[1][1] > 0
    for snapshot, flushed in snapshots:
        assert bag_run_metadata(snapshot) == RUN  # truncated: read by a scan, nothing written
        report = repair_bag(snapshot)
        assert report.total_recovered == flushed
        assert bag_run_metadata(snapshot) == RUN
        custom = parsed_metadata(snapshot)["rosbag2_bagfile_information"]["custom_data"]
        assert {k: custom[k] for k in RUN} == RUN


def test_run_metadata_survives_every_kind_of_repair(source: Path, tmp_path: Path) -> None:
    rebuilt = copy_with_metadata(source, tmp_path / "a", BAD_YAML)
    assert repair_bag(rebuilt).action == "metadata"
    assert bag_run_metadata(rebuilt) == RUN
    assert parsed_metadata(rebuilt)["rosbag2_bagfile_information"]["custom_data"] == {
        "operator": "me", **RUN}

    damaged = tmp_path / "b" / source.name
    shutil.copytree(source, damaged)
    chunk = verify_mcap(damaged / "run.mcap").chunks[2]
    data = bytearray((damaged / "run.mcap").read_bytes())
    data[chunk.offset + chunk.length // 2] ^= 0xFF
    (damaged / "run.mcap").write_bytes(bytes(data))
    report = repair_bag(damaged)
    assert report.action == "recovery" and report.dropped
    assert bag_run_metadata(damaged) == RUN

    truncated = tmp_path / "c" / source.name
    shutil.copytree(source, truncated)
    (truncated / "metadata.yaml").unlink()
    os.truncate(truncated / "run.mcap", 5000)
    repair_bag(truncated)
    assert bag_run_metadata(truncated) == RUN
    assert len(list(iter_raw(truncated))) < COUNT


@pytest.mark.parametrize("run_metadata, custom_data, message", [
    ({"a": 1}, None, "run_metadata: value of 'a' must be a string, got int"),
    ({"": "x"}, None, "run_metadata: names must be non-empty strings"),
    ({"a": "x"}, {"a": "y"}, "run_metadata and custom_data both set 'a', to different values"),
])
def test_bad_run_metadata_is_refused(tmp_path: Path, run_metadata, custom_data, message) -> None:
    with pytest.raises(ValueError, match=message):
        BagWriter(tmp_path / "x", SCAN_TOPICS, run_metadata=run_metadata, custom_data=custom_data)
    assert not (tmp_path / "x").exists()

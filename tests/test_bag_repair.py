"""repair_bag: a bag cut off anywhere gives back every message of its complete chunks.

The chunk boundaries come from the intact file's chunk index (mcap's seeking reader) and
the message counts per chunk from the writer's flush reports, so for every cut point the
number of recoverable messages is known exactly.  A writer killed with SIGKILL must lose
nothing it reported as flushed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import serialised
from mcap.reader import make_reader
from ruamel.yaml import YAML

from scan_nodes.bag import (
    SCAN_TOPICS,
    BagError,
    BagWriter,
    bag_info,
    iter_raw,
    load_bag,
    load_bag_mcap,
    repair_bag,
    scanner_typestore,
)
from scan_nodes.bag.columns import compare_columns
from scan_nodes.bag.layout import inspect_layout
from scan_nodes.bag.samples import sample_stream

COUNT = 1_000
NODES_DIR = Path(__file__).resolve().parents[1] / "nodes"


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory):
    """An intact bag with small chunks, its records, chunk ends and messages per chunk end."""
    records = serialised(COUNT)
    flushed: list[int] = []
    path = tmp_path_factory.mktemp("repair") / "run"
    with BagWriter(path, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   custom_data={"scenario": "s"}, on_chunk_flushed=flushed.append) as writer:
        for record in records:
            writer.write(*record)
    with (path / "run.mcap").open("rb") as stream:
        summary = make_reader(stream).get_summary()
    chunk_ends = sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    assert len(chunk_ends) == len(flushed) > 5
    return path, records, chunk_ends, flushed


def damaged_copy(source: Path, target_parent: Path, size: int | None) -> Path:
    bag = target_parent / "run"
    shutil.copytree(source, bag)
    (bag / "metadata.yaml").unlink()
    if size is not None:
        os.truncate(bag / "run.mcap", size)
    return bag


def recoverable(chunk_ends: list[int], flushed: list[int], cut: int) -> int:
    complete = [count for end, count in zip(chunk_ends, flushed, strict=True) if end <= cut]
    return complete[-1] if complete else 0


# Cut points, as functions of (file size, chunk ends).
CUTS = {
    "last_byte": lambda size, ends: size - 1,           # end magic damaged: all chunks intact
    "footer_gone": lambda size, ends: size - 37,
    "summary_gone": lambda size, ends: ends[-1] + 1,     # just after the last chunk
    "at_chunk_3_end": lambda size, ends: ends[2],        # exactly after a chunk
    "one_short_of_chunk_3": lambda size, ends: ends[2] - 1,
    "mid_chunk_4": lambda size, ends: (ends[2] + ends[3]) // 2,
    "before_first_chunk": lambda size, ends: ends[0] - 10,
    "inside_header": lambda size, ends: 5,
    "empty_file": lambda size, ends: 0,
}


@pytest.mark.parametrize("cut_name", CUTS)
def test_truncated_bag_recovers_every_complete_chunk(written, tmp_path: Path, cut_name: str) -> None:
    source, records, chunk_ends, flushed = written
    size = (source / "run.mcap").stat().st_size
    cut = CUTS[cut_name](size, chunk_ends)
    expected = recoverable(chunk_ends, flushed, cut)
    bag = damaged_copy(source, tmp_path, cut)

    report = repair_bag(bag)

    assert report.repaired and report.total_recovered == expected
    assert report.original_size == cut and report.bytes_recovered <= cut
    assert [tuple(m) for m in iter_raw(bag)] == records[:expected]
    # Nothing deleted: the damaged original is kept byte for byte.
    assert (bag / "run.mcap.orig").stat().st_size == cut
    layout = inspect_layout(bag)
    assert layout.has_metadata and layout.mcap_complete
    info = bag_info(bag)
    assert info["repair"] is None and info["message_count"] == expected
    per_topic = {t["name"]: t["count"] for t in info["topics"]}
    assert per_topic == report.recovered or expected == 0


def test_repaired_bag_decodes_identically_with_both_readers(written, tmp_path: Path) -> None:
    source, _, chunk_ends, _ = written
    bag = damaged_copy(source, tmp_path, (chunk_ends[3] + chunk_ends[4]) // 2)
    repair_bag(bag)
    assert compare_columns(load_bag(bag).topics, load_bag_mcap(bag).topics) == []


def test_missing_metadata_only_is_rebuilt_from_the_summary(written, tmp_path: Path) -> None:
    """The MCAP file verifies: only metadata.yaml is written, equal to the one rosbags wrote."""
    source, records, _, _ = written
    original = YAML(typ="safe").load((source / "metadata.yaml").read_text())
    bag = damaged_copy(source, tmp_path, None)
    report = repair_bag(bag)
    assert report.problems == ["metadata.yaml is missing"] and report.action == "metadata"
    assert report.total_recovered == COUNT and report.backups == []
    assert (bag / "run.mcap").read_bytes() == (source / "run.mcap").read_bytes()
    assert YAML(typ="safe").load((bag / "metadata.yaml").read_text()) == original
    assert [tuple(m) for m in iter_raw(bag)] == records
    assert bag_info(bag)["custom_data"] == {"scenario": "s"}


def test_a_rewritten_bag_keeps_custom_data_of_the_closed_file(written, tmp_path: Path) -> None:
    """Cut off the end magic: the rosbag2 metadata record, inside the file, still holds it."""
    source, records, _, _ = written
    bag = damaged_copy(source, tmp_path, (source / "run.mcap").stat().st_size - 1)
    report = repair_bag(bag)
    assert report.action == "recovery" and report.total_recovered == COUNT
    assert [tuple(m) for m in iter_raw(bag)] == records
    assert bag_info(bag)["custom_data"] == {"scenario": "s", "repaired_from": "run.mcap"}


def test_intact_bag_is_left_alone(written) -> None:
    source, _, _, _ = written
    before = {p.name: p.read_bytes() for p in source.iterdir()}
    report = repair_bag(source)
    assert not report.repaired and "nothing to repair" in report.summary()
    assert {p.name: p.read_bytes() for p in source.iterdir()} == before


def test_second_repair_keeps_both_originals(written, tmp_path: Path) -> None:
    source, _, chunk_ends, _ = written
    bag = damaged_copy(source, tmp_path, chunk_ends[4])
    repair_bag(bag)
    (bag / "metadata.yaml").unlink()
    os.truncate(bag / "run.mcap", (bag / "run.mcap").stat().st_size - 100)
    repair_bag(bag)
    assert {p.name for p in bag.iterdir()} == {
        "run.mcap", "run.mcap.orig", "run.mcap.orig1", "metadata.yaml"}


def test_not_an_mcap_file_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "fake"
    bag.mkdir()
    (bag / "fake.mcap").write_bytes(b"this is no mcap file at all")
    with pytest.raises(BagError, match="is not an MCAP file"):
        repair_bag(bag)
    assert (bag / "fake.mcap").read_bytes() == b"this is no mcap file at all"


KILLED_WRITER = textwrap.dedent(
    """
    import sys
    from scan_nodes.bag import SCAN_TOPICS, BagWriter, scanner_typestore
    from scan_nodes.bag.samples import sample_stream

    typestore = scanner_typestore()
    pool = [(s.topic, bytes(typestore.serialize_cdr(s.message, SCAN_TOPICS[s.topic])))
            for s in sample_stream(1000)]

    def report(flushed):  # printed only after the chunk reached the OS
        print(flushed, flush=True)

    with BagWriter(sys.argv[1], SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   on_chunk_flushed=report) as writer:
        index = 0
        while True:  # until killed
            topic, cdr = pool[index % len(pool)]
            writer.write(topic, 1000 + index * 1000, cdr)
            index += 1
            if index % 13 == 0:
                # Small chunks as a recorder's flush timer makes them: smaller than the
                # file buffer, so without BagWriter's flush they would sit in the process.
                writer.flush()
    """
)


def test_sigkill_loses_nothing_that_was_flushed(tmp_path: Path) -> None:
    script = tmp_path / "writer.py"
    script.write_text(KILLED_WRITER)
    bag = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(NODES_DIR), *filter(None, [os.environ.get("PYTHONPATH")])]))
    process = subprocess.Popen([sys.executable, str(script), str(bag)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=env)
    reported: list[int] = []
    try:
        assert process.stdout is not None
        while not reported or reported[-1] < 20_000:
            line = process.stdout.readline()
            if not line:
                pytest.fail(f"writer ended early: {process.wait()} {process.stderr.read()}")
            reported.append(int(line))
        os.kill(process.pid, signal.SIGKILL)
        rest, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == -signal.SIGKILL
    reported += [int(line) for line in rest.split()]  # lines printed before the kill landed
    last_flushed = reported[-1]

    assert not (bag / "metadata.yaml").exists() and inspect_layout(bag).needs_repair
    report = repair_bag(bag)

    assert report.total_recovered >= last_flushed
    # The recovered messages are the first ones written, in order, with the right payloads.
    pool_size = 1000
    recovered = list(iter_raw(bag))
    assert len(recovered) == report.total_recovered
    typestore = scanner_typestore()
    expected_pool = [(s.topic, bytes(typestore.serialize_cdr(s.message, SCAN_TOPICS[s.topic])))
                     for s in sample_stream(pool_size)]
    for index, message in enumerate(recovered):
        assert message.timestamp_ns == 1000 + index * 1000
        assert (message.topic, message.cdr) == expected_pool[index % pool_size]


def test_cli_repair(written, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from scan_nodes.cli.bag import main

    source, _, chunk_ends, flushed = written
    bag = damaged_copy(source, tmp_path, chunk_ends[1] + 3)
    assert main(["repair", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"recovered {flushed[1]} messages" in out and "original kept as run.mcap.orig" in out
    assert main(["repair", str(bag)]) == 0
    assert "nothing to repair" in capsys.readouterr().out


def test_cli_repair_that_recovers_no_message_exits_1(written, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from scan_nodes.cli.bag import main

    source, _, chunk_ends, _ = written
    bag = damaged_copy(source, tmp_path, chunk_ends[0] - 10)  # cut inside the first chunk: nothing whole
    assert main(["repair", str(bag)]) == 1
    captured = capsys.readouterr()
    assert "recovered 0 messages" in captured.out
    assert captured.err.strip() == f"scanner bag repair: recovered no message from {bag}"

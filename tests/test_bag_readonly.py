"""Reading never writes: ``bag info``, the readers and ``replay`` read a truncated or damaged bag
without writing into its folder.

As root, a read-only folder (chmod) does not stop writes, so each test checks both that the
bag folder's listing, sizes and modification times are unchanged and, with the writer
patched to record where it writes, that no bag was created inside the bag's folder.  The
temporary copy a reader may read from is removed when it is done.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from conftest import folder_state, requires_ros, serialised

import scan_nodes.bag.writer as writer_module
from scan_nodes.bag import (
    SCAN_TOPICS,
    BagReader,
    BagWriter,
    bag_info,
    bag_run_metadata,
    iter_raw,
    load_bag,
    recovered_copy,
    repair_bag,
    verify_mcap,
)
from scan_nodes.cli.bag import main as bag_main

COUNT = 500


def scratch_copies() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("scanner-recovered-*")}


@pytest.fixture(autouse=True)
def own_scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """This test's own temporary folder for the readers' scratch copies: the copies the test
    counts are its own, not those of a test running beside it (pytest-xdist workers)."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))


@pytest.fixture()
def writes(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """Where bags are created while the test runs."""
    created: list[Path] = []
    original_open = writer_module.BagWriter.open

    def recording_open(self):
        created.append(Path(self.path).resolve())
        return original_open(self)

    monkeypatch.setattr(writer_module.BagWriter, "open", recording_open)
    return created


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("readonly") / "run"
    with BagWriter(bag, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None,
                   run_metadata={"scenario": "s"}) as writer:
        for record in serialised(COUNT):
            writer.write(*record)
    return bag


@pytest.fixture()
def truncated(intact: Path, tmp_path: Path) -> Path:
    """A killed recorder's bag: no metadata.yaml, the MCAP file cut in the middle of a chunk."""
    bag = tmp_path / "killed" / intact.name
    shutil.copytree(intact, bag)
    (bag / "metadata.yaml").unlink()
    os.truncate(bag / "run.mcap", (bag / "run.mcap").stat().st_size // 2 + 7)
    return bag


@pytest.fixture()
def damaged(intact: Path, tmp_path: Path) -> Path:
    """A closed bag with one byte of a chunk changed."""
    bag = tmp_path / "damaged" / intact.name
    shutil.copytree(intact, bag)
    chunk = verify_mcap(bag / "run.mcap").chunks[1]
    data = bytearray((bag / "run.mcap").read_bytes())
    data[chunk.offset + chunk.length - 9] ^= 0x01
    (bag / "run.mcap").write_bytes(bytes(data))
    return bag


def inside(path: Path, folder: Path) -> bool:
    return path == folder.resolve() or folder.resolve() in path.parents


def test_bag_info_of_a_truncated_bag_writes_nothing(truncated: Path, writes: list[Path],
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    before, copies = folder_state(truncated.parent), scratch_copies()
    assert bag_main(["info", str(truncated)]) == 1
    assert "the bag itself was not changed" in capsys.readouterr().out
    info = bag_info(truncated)
    assert folder_state(truncated.parent) == before
    assert writes and not any(inside(path, truncated.parent) for path in writes)
    assert scratch_copies() == copies  # the temporary copy is gone
    assert 0 < info["message_count"] < COUNT


def test_bag_info_of_a_damaged_bag_writes_nothing(damaged: Path, writes: list[Path],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    before = folder_state(damaged.parent)
    assert bag_main(["info", str(damaged)]) == 1
    assert "DAMAGED: chunk at offset" in capsys.readouterr().out
    assert folder_state(damaged.parent) == before
    assert not any(inside(path, damaged.parent) for path in writes)


def test_readers_of_a_truncated_bag_write_nothing(truncated: Path, writes: list[Path]) -> None:
    before, copies = folder_state(truncated.parent), scratch_copies()
    recovered = list(iter_raw(truncated, repair=True))
    columns = load_bag(truncated, repair=True)
    with BagReader(truncated, repair=True) as reader:
        assert reader.repair_report is not None and reader.repair_report.preview
        assert sum(reader.counts.values()) == len(recovered)
        assert reader.path == truncated
    assert bag_run_metadata(truncated) == {"scenario": "s"}
    assert sum(columns.count(t) for t in columns.topics) == len(recovered)
    assert folder_state(truncated.parent) == before
    assert not any(inside(path, truncated.parent) for path in writes)
    assert scratch_copies() == copies
    # The readers saw exactly what the repair then recovers.
    assert repair_bag(truncated).total_recovered == len(recovered)
    assert list(iter_raw(truncated)) == recovered


def test_recovered_copy_is_outside_the_bag_and_removed(truncated: Path) -> None:
    with recovered_copy(truncated) as (readable, report):
        assert report is not None and not inside(readable.resolve(), truncated.parent)
        assert readable.is_dir()
    assert not readable.exists()


def test_an_intact_bag_is_read_in_place(intact: Path, writes: list[Path]) -> None:
    with recovered_copy(intact) as (readable, report):
        assert (readable, report) == (intact, None)
    assert writes == []


@requires_ros
def test_replay_of_a_truncated_bag_writes_nothing(truncated: Path) -> None:
    before = folder_state(truncated.parent)
    expected = sum(1 for m in iter_raw(truncated, repair=True) if m.topic != "/clock")
    proc = subprocess.run(
        [sys.executable, "-m", "scan_nodes.cli.replay", str(truncated), "--rate", "0"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"replayed {expected} messages")
    assert folder_state(truncated.parent) == before

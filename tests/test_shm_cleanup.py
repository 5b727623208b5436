"""The Fast DDS shared-memory files of a dead node are removed after its run, and nothing else.

Files in a folder of the test's own (the rules of :mod:`scan_nodes.sim.shm`); the whole path
with a SIGKILLed node of ``./scanner sim --processes`` is in ``test_graph_interruption.py``.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from scan_nodes.sim.shm import remove_left_by_dead_nodes, snapshot

DEAD_SEGMENT = "fastrtps_0123456789abcdef"
LIVE_SEGMENT = "fastrtps_fedcba9876543210"
OLD_SEGMENT = "fastrtps_00000000000000aa"
DEAD_PORT = "fastrtps_port7413"


def make(directory: Path, *names: str) -> None:
    for name in names:
        (directory / name).write_bytes(b"")


def test_only_new_files_of_dead_owners_go(tmp_path: Path) -> None:
    make(tmp_path, OLD_SEGMENT, OLD_SEGMENT + "_el", "unrelated")
    before = snapshot(tmp_path)
    make(tmp_path, DEAD_SEGMENT, DEAD_SEGMENT + "_el", LIVE_SEGMENT, LIVE_SEGMENT + "_el",
         DEAD_PORT, DEAD_PORT + "_el", f"sem.{DEAD_PORT}_mutex")
    live = os.open(tmp_path / (LIVE_SEGMENT + "_el"), os.O_RDONLY)
    fcntl.flock(live, fcntl.LOCK_EX)  # as its living owner holds it
    try:
        removed = remove_left_by_dead_nodes(before, {"large_controller": -9, "plant": 0}, tmp_path)
    finally:
        os.close(live)
    assert sorted(removed) == sorted([DEAD_SEGMENT, DEAD_SEGMENT + "_el", DEAD_PORT, DEAD_PORT + "_el",
                                      f"sem.{DEAD_PORT}_mutex"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [OLD_SEGMENT, OLD_SEGMENT + "_el", "unrelated", LIVE_SEGMENT, LIVE_SEGMENT + "_el"])


def test_a_clean_run_removes_nothing(tmp_path: Path) -> None:
    before = snapshot(tmp_path)
    make(tmp_path, DEAD_SEGMENT, DEAD_SEGMENT + "_el")
    assert remove_left_by_dead_nodes(before, {"plant": 0, "recorder": 0}, tmp_path) == []
    assert (tmp_path / DEAD_SEGMENT).exists()


def test_no_shared_memory_folder_is_no_error(tmp_path: Path) -> None:
    assert snapshot(tmp_path / "none") == frozenset()
    assert remove_left_by_dead_nodes(frozenset(), {"plant": -9}, tmp_path / "none") == []

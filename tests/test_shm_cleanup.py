"""The Fast DDS shared-memory files of a dead node are removed after its run, and nothing else.

Files in a folder of the test's own (the rules of :mod:`scan_nodes.sim.shm`); the whole path
with a SIGKILLed node of ``./scanner sim --processes`` is in ``test_graph_interruption.py``.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path

from scan_nodes.sim.shm import held_by, remove_left_by_dead_nodes, snapshot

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


def test_a_port_file_from_before_the_run_that_a_dead_node_held_goes(tmp_path: Path) -> None:
    """Port numbers like 7000, 7001, ... are the whole machine's: a node can take over a port whose
    files another process left before the run; held by the node, they are the run's to clean."""
    reused = "fastrtps_port7005"
    make(tmp_path, reused, reused + "_el", f"sem.{reused}_mutex", OLD_SEGMENT, OLD_SEGMENT + "_el")
    before = snapshot(tmp_path)
    removed = remove_left_by_dead_nodes(before, {"large_controller": -9}, tmp_path, held={reused + "_el"})
    assert sorted(removed) == sorted([reused, reused + "_el", f"sem.{reused}_mutex"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([OLD_SEGMENT, OLD_SEGMENT + "_el"])


def test_a_held_file_another_process_took_since_stays(tmp_path: Path) -> None:
    """The dead node's port, taken by a live process after it died: that process's now."""
    make(tmp_path, DEAD_PORT, DEAD_PORT + "_el")
    taken = os.open(tmp_path / (DEAD_PORT + "_el"), os.O_RDONLY)
    fcntl.flock(taken, fcntl.LOCK_EX)
    try:
        assert remove_left_by_dead_nodes(frozenset(), {"large_controller": -9}, tmp_path, held={DEAD_PORT + "_el"}) == []
    finally:
        os.close(taken)
    assert (tmp_path / DEAD_PORT).exists() and (tmp_path / (DEAD_PORT + "_el")).exists()


def test_held_by_names_the_lock_files_a_process_has_open(tmp_path: Path) -> None:
    make(tmp_path, DEAD_SEGMENT, DEAD_SEGMENT + "_el", DEAD_PORT + "_el", "fastrtps_not_a_lock")
    code = ("import fcntl, os, sys\n"
            "fds = [os.open(os.path.join(sys.argv[1], n), os.O_RDONLY) for n in sys.argv[2:]]\n"
            "[fcntl.flock(fd, fcntl.LOCK_EX) for fd in fds]\n"
            "print('holding', flush=True)\n"
            "sys.stdin.read()\n")
    child = subprocess.Popen([sys.executable, "-c", code, str(tmp_path), DEAD_SEGMENT + "_el", DEAD_SEGMENT,
                              "fastrtps_not_a_lock"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline() == "holding\n"
        assert held_by([child.pid], tmp_path) == {DEAD_SEGMENT + "_el"}  # lock files only
        assert held_by([os.getpid()], tmp_path) == frozenset()
    finally:
        child.kill()
        child.wait()
    assert held_by([child.pid], tmp_path) == frozenset()  # ended: nothing to read

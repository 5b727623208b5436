"""Fast DDS shared-memory files a killed node leaves in ``/dev/shm``, removed after the run.

A participant of Fast DDS's shared-memory transport makes, per segment, ``fastrtps_<16 hex>``
and its lock file ``..._el`` (``_sl`` in some versions), and per port ``fastrtps_port<N>``, its
lock file and ``sem.fastrtps_port<N>_mutex``. A process that ends normally removes its own; one
killed with SIGKILL cannot (36-38 files per killed node of a ``--processes`` run, issue 17). The
owner holds an ``flock`` on each lock file while it lives, so a lock file nobody holds marks a
dead owner's files: the rule of Fast DDS's own ``fastdds shm clean``.

That tool cleans every such file of the machine; here only the files that appeared while this
run ran (:func:`snapshot` before, :func:`remove_left_by_dead_nodes` after) and that no live
process holds are removed, so the leftovers of other users' or other runs' processes, and any
file a live process uses, are left alone.
"""

from __future__ import annotations

import fcntl
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["SHM_DIR", "remove_left_by_dead_nodes", "snapshot"]

SHM_DIR = Path("/dev/shm")
_LOCK = re.compile(r"fastrtps_(?:[0-9a-z]{16}|port\d{1,5})_(?:el|sl)")


def snapshot(directory: Path = SHM_DIR) -> frozenset[str]:
    """The Fast DDS files in ``directory`` now (empty where there is no such directory)."""
    try:
        return frozenset(n for n in os.listdir(directory) if n.startswith(("fastrtps_", "sem.fastrtps_")))
    except OSError:
        return frozenset()


def held_by_a_live_process(path: Path) -> bool:
    """True when a live process holds the lock file at ``path`` (or it cannot be checked)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _files_of(lock_name: str) -> tuple[str, ...]:
    base = lock_name[:-3]
    return (lock_name, base, f"sem.{base}_mutex") if "_port" in base else (lock_name, base)


def remove_left_by_dead_nodes(before: Iterable[str], exit_codes: Mapping[str, int | None],
                              directory: Path = SHM_DIR) -> list[str]:
    """Remove the Fast DDS files that appeared since ``before`` and whose owner is dead, when a
    node of the run did not exit by itself with 0 (``exit_codes``: node -> exit code); the names
    removed. Nothing to do after a clean run: its nodes removed their own files."""
    if all(code == 0 for code in exit_codes.values()):
        return []
    known = set(before)
    removed: list[str] = []
    for name in sorted(snapshot(directory) - known):
        if not _LOCK.fullmatch(name) or held_by_a_live_process(directory / name):
            continue
        for file in _files_of(name):
            try:
                os.unlink(directory / file)
            except FileNotFoundError:
                continue
            except OSError:
                continue  # another user's file: not ours to remove
            removed.append(file)
    return removed

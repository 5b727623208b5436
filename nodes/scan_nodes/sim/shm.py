"""Fast DDS shared-memory files a killed node leaves in ``/dev/shm``, removed after the run.

A participant of Fast DDS's shared-memory transport makes, per segment, ``fastrtps_<16 hex>``
and its lock file ``..._el`` (``_sl`` in some versions), and per port ``fastrtps_port<N>``, its
lock file and ``sem.fastrtps_port<N>_mutex``. A process that ends normally removes its own; one
killed with SIGKILL cannot (36-38 files per killed node of a ``--processes`` run, issue 17). The
owner holds an ``flock`` on each lock file while it lives, so a lock file nobody holds marks a
dead owner's files: the rule of Fast DDS's own ``fastdds shm clean``.

That tool cleans every such file of the machine; here only the files of this run that no live
process holds are removed: those that appeared while it ran (:func:`snapshot` before,
:func:`remove_left_by_dead_nodes` after) and those its nodes held once they had all started
(:func:`held_by`). The second set matters because some port numbers are shared by the whole
machine (Fast DDS gives a participant the first free ``fastrtps_port7000``, ``7001``, ...
whatever its domain): a node can take over a port whose files another process left before the
run began. The leftovers of other users' or other runs' processes, and any file a live process
uses (a port another process took after the node died, say), are left alone.
"""

from __future__ import annotations

import fcntl
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["SHM_DIR", "held_by", "remove_left_by_dead_nodes", "snapshot"]

SHM_DIR = Path("/dev/shm")
_LOCK = re.compile(r"fastrtps_(?:[0-9a-z]{16}|port\d{1,5})_(?:el|sl)")


def snapshot(directory: Path = SHM_DIR) -> frozenset[str]:
    """The Fast DDS files in ``directory`` now (empty where there is no such directory)."""
    try:
        return frozenset(n for n in os.listdir(directory) if n.startswith(("fastrtps_", "sem.fastrtps_")))
    except OSError:
        return frozenset()


def held_by(pids: Iterable[int], directory: Path = SHM_DIR) -> frozenset[str]:
    """The Fast DDS lock files in ``directory`` that one of ``pids`` has open now (its
    ``/proc/<pid>/fd``: the owner keeps each lock file open with its ``flock``)."""
    where = directory.resolve()
    found = set()
    for pid in pids:
        fd_dir = f"/proc/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue  # ended, or not ours to look at
        for fd in fds:
            try:
                target = Path(os.readlink(f"{fd_dir}/{fd}"))
            except OSError:
                continue
            if target.parent == where and _LOCK.fullmatch(target.name):
                found.add(target.name)
    return frozenset(found)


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
                              directory: Path = SHM_DIR, *, held: Iterable[str] = ()) -> list[str]:
    """Remove the Fast DDS files of the run whose owner is dead, when a node of the run did not
    exit by itself with 0 (``exit_codes``: node -> exit code): those that appeared since
    ``before`` and those of the lock files its nodes held (``held``, from :func:`held_by`);
    the names removed. Nothing to do after a clean run: its nodes removed their own files."""
    if all(code == 0 for code in exit_codes.values()):
        return []
    present = snapshot(directory)
    removed: list[str] = []
    for name in sorted((present - set(before)) | (present & set(held))):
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

"""The processes below a process, read from ``/proc`` (Linux): a run's nodes, a study's workers.

One walk of ``/proc`` gives every process's parent; the tree is what hangs below the root. A
process that ends during the walk is left out (its entry is gone, or its ``stat`` unreadable).
"""

from __future__ import annotations

from pathlib import Path


def _parents() -> dict[int, list[int]]:
    """Every live process's children, by parent pid."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                # The command name in parentheses may hold spaces or ")": the fields follow its last ")".
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    return children


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (children, their children, ...), ``pid`` itself not included."""
    children = _parents()
    found: list[int] = []
    todo = list(children.get(pid, []))
    while todo:
        child = todo.pop()
        found.append(child)
        todo += children.get(child, [])
    return found


def command_line(pid: int) -> list[bytes]:
    """The arguments ``pid`` was started with (empty when it has ended)."""
    try:
        return [a for a in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0") if a]
    except OSError:
        return []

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


def process_name(pid: int) -> str:
    """``pid``'s name as ``ps -e`` shows it (``/proc/<pid>/comm``: 15 characters at most; empty
    when it has ended)."""
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def node_processes(node: str, root: int) -> list[int]:
    """The processes below ``root`` that run ROS node ``node`` of a ``--processes`` run: started
    from its executable (``__node:=<node>`` on the command line) or forked by the node launcher
    (named after its node: :mod:`scan_nodes.sim.launcher`)."""
    remap = f"__node:={node}".encode()
    return [pid for pid in descendants(root)
            if remap in command_line(pid) or (process_name(pid) == node[:15] and _forked_by_launcher(pid))]


def _forked_by_launcher(pid: int) -> bool:
    from scan_nodes.sim import launcher

    return launcher.__name__.encode() in command_line(pid)

"""``scan_nodes.sim.proctree``: the processes below a process, as ``/proc`` shows them."""

from __future__ import annotations

import os
import subprocess
import sys

from conftest import requires_ros

pytestmark = requires_ros

# A child that starts a grandchild, prints its pid, and waits for its stdin to close.
PARENT = """
import subprocess, sys
grandchild = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()", "grandchild-marker"],
                              stdin=subprocess.PIPE)
print(grandchild.pid, flush=True)
sys.stdin.read()
grandchild.stdin.close()
grandchild.wait()
"""


def test_descendants_are_the_children_and_theirs_and_not_the_root() -> None:
    from scan_nodes.sim.proctree import command_line, descendants

    child = subprocess.Popen([sys.executable, "-c", PARENT], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        grandchild = int(child.stdout.readline())
        below = descendants(os.getpid())
        assert child.pid in below and grandchild in below and os.getpid() not in below
        assert sorted(descendants(child.pid)) == [grandchild]
        assert b"grandchild-marker" in command_line(grandchild)
    finally:
        child.communicate("")
    assert descendants(child.pid) == [] and command_line(child.pid) == []  # ended: nothing below, no arguments

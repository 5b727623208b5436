"""Checks in production code survive ``python -O``, which removes every ``assert``.

- No module of scan_nodes has an ``assert`` statement (found by parsing each one).
- The CDR layouts the hot nodes rely on are checked explicitly: a layout that differs raises
  a CdrError naming the node, the message and the fields; the real layouts pass, also when
  the node modules are imported under ``python -O``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import requires_ros

PACKAGE = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"


def test_no_production_module_uses_assert() -> None:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Assert):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}")
    assert found == [], f"assert in production code (python -O removes it): {found}"


@requires_ros
def test_a_layout_the_node_was_not_written_for_is_refused_naming_it() -> None:
    from scan_msgs.msg import MirrorState
    from scan_nodes.nodes.fastcdr import CdrError, codec

    state = codec(MirrorState)
    state.require_fields(("angle", "velocity", "current"), start=3, user="controller")  # the real one
    with pytest.raises(CdrError, match=r"controller: MirrorState fields 3\.\.5 are \('angle', 'velocity', 'current'\)"):
        state.require_fields(("angle", "current", "velocity"), start=3, user="controller")
    with pytest.raises(CdrError, match="plant: MirrorState"):  # a field more than the node knows
        state.require_fields(state.names[:-1], complete=True, user="plant")


@requires_ros
def test_the_node_modules_check_their_layouts_under_python_O() -> None:
    code = "import scan_nodes.nodes.controller, scan_nodes.nodes.plant, scan_nodes.nodes.scan_geometry; print(__debug__)"
    proc = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"  # really optimised: asserts would be gone here

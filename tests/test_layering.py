"""The package's layers import downward only, and no module imports itself through others.

Order: core < bag < nodes < sim < analysis < {study, testing} < cli (``study`` and ``testing``
side by side: neither imports the other). Every import counts, also those inside functions;
imports under ``if TYPE_CHECKING:`` are for type checkers only and never run, so they count
for the layers but not for the circles. The core imports no ROS (rclpy or any ROS package).
The test parses the sources (no import of the package), so it runs without a ROS environment.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import source_imports

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"
RANK = {"core": 0, "bag": 1, "nodes": 2, "sim": 3, "analysis": 4, "study": 5, "testing": 5, "cli": 6}
ROS_MODULES = ("rclpy", "rcl_interfaces", "rosgraph_msgs", "scan_msgs", "builtin_interfaces", "ament_index_python", "std_msgs")


def module_files(root: Path = PACKAGE_DIR) -> dict[str, Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "scan_nodes" else None


def layering_violations(root: Path = PACKAGE_DIR) -> list[str]:
    known = module_files(root)
    bad = []
    for name, path in known.items():
        own = layer(name)
        if own is None:
            continue
        if own not in RANK:
            bad.append(f"{name}: in no layer (known: {', '.join(RANK)})")
            continue
        for target, line, _ in source_imports(path, name):
            if own == "core" and target.split(".")[0] in ROS_MODULES:
                bad.append(f"{path.name}:{line} core imports ROS ({target})")
            other = layer(target)
            if other is None or other == own:
                continue
            if other not in RANK or RANK[other] >= RANK[own]:  # same rank, other layer: study vs testing
                bad.append(f"{name} ({path.name}:{line}) imports {target}: {own} may not import {other}")
    return bad


def import_cycles(root: Path = PACKAGE_DIR) -> list[list[str]]:
    """Strongly connected groups of modules (run-time imports), largest first."""
    known = module_files(root)
    graph = {
        name: {t for t, _, typing_only in source_imports(path, name) if t in known and t != name and not typing_only}
        for name, path in known.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(groups, key=len, reverse=True)


def test_every_import_goes_down_the_layers() -> None:
    assert layering_violations() == []


def test_no_module_imports_itself_through_others() -> None:
    assert import_cycles() == []


def clean_tree(tmp_path: Path) -> Path:
    """A small package laid out like the real one, with only downward imports."""
    root = tmp_path / "scan_nodes"
    files = {
        "__init__.py": "", "testing.py": "x = 1\n",
        "core/__init__.py": "", "core/closedloop.py": "", "core/demand.py": "import math\n",
        "nodes/__init__.py": "", "nodes/common.py": "from scan_nodes.core import demand\n",
        "sim/__init__.py": "", "sim/a.py": "", "sim/b.py": "from scan_nodes.sim import a\n", "sim/lockstep.py": "",
        "analysis/__init__.py": "", "analysis/phase.py": "from scan_nodes.core import closedloop\n",
        "study/__init__.py": "", "study/run.py": "from scan_nodes.analysis import phase\n",
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


@pytest.mark.parametrize("source, snippet, expected", [
    # the two circles of issue 8, put back: each must be caught
    ("core/closedloop.py", "def _f():\n    from scan_nodes.analysis.phase import auto_phase_shift_deg\n", "core may not import analysis"),
    ("nodes/common.py", "def _f():\n    from scan_nodes.sim.lockstep import LockstepWorker\n", "nodes may not import sim"),
    ("core/demand.py", "import rclpy\n", "core imports ROS"),
    ("study/run.py", "from scan_nodes.testing import x\n", "study may not import testing"),
    ("sim/a.py", "def _f():\n    from . import b\n", "cycle"),
])
def test_a_wrong_import_is_caught(tmp_path: Path, source: str, snippet: str, expected: str) -> None:
    root = clean_tree(tmp_path)
    assert layering_violations(root) == [] and import_cycles(root) == []
    path = root / source
    path.write_text(path.read_text() + snippet)
    if expected == "cycle":
        assert import_cycles(root) == [["scan_nodes.sim.a", "scan_nodes.sim.b"]]
    else:
        assert any(expected in v for v in layering_violations(root)), layering_violations(root)


def test_type_checking_imports_do_not_make_a_cycle(tmp_path: Path) -> None:
    root = clean_tree(tmp_path)
    (root / "sim" / "a.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from scan_nodes.sim.b import B\n")
    assert import_cycles(root) == []

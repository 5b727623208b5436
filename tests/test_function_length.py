"""No function of the package is longer than 80 lines (issue 16: the house a newcomer can take over).

A function that long holds several concerns (the coordinator's 347-line ``_run`` with its twelve
closures was the case that set the rule); the test names each one that grows past the limit, with
its length, so that it is split where it is written rather than found in a review. Lines are the
function's whole extent (``def`` to its last line, docstring and comments included), as an editor
shows it. The sources are parsed, not imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"
MAX_LINES = 80


def long_functions(root: Path = PACKAGE_DIR, limit: int = MAX_LINES) -> list[str]:
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > limit:
                    found.append(f"{path.relative_to(root.parent)}:{node.lineno} {node.name}: {lines} lines")
    return found


def test_no_function_of_the_package_exceeds_80_lines() -> None:
    assert long_functions() == []


def test_the_check_names_a_long_function(tmp_path: Path) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(80))
    (tmp_path / "m.py").write_text(f"def short():\n    pass\n\n\ndef too_long():\n{body}")
    assert long_functions(tmp_path) == [f"{tmp_path.name}/m.py:5 too_long: 81 lines"]

"""No swallowed errors: an ``except Exception`` (or ``BaseException``, or a bare ``except``) either
re-raises or reports what it caught (uses the exception it bound: a message, a row, a note).

Issue 17: ``sim/stock.py`` caught ``Exception`` where it meant rclpy's timeout. The sources are
parsed (no import), so the test runs without ROS.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"
BROAD = {"Exception", "BaseException"}


def _broad(handler: ast.ExceptHandler) -> bool:
    if handler.type is None:
        return True
    names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
    return any(isinstance(n, ast.Name) and n.id in BROAD for n in names)


def _handles(handler: ast.ExceptHandler) -> bool:
    """The handler re-raises, or uses the exception it bound."""
    for node in ast.walk(ast.Module(body=handler.body, type_ignores=[])):
        if isinstance(node, ast.Raise):
            return True
        if handler.name and isinstance(node, ast.Name) and node.id == handler.name:
            return True
    return False


def swallows(source: str) -> list[int]:
    """Lines of the broad handlers of ``source`` that neither re-raise nor report."""
    return [h.lineno for h in ast.walk(ast.parse(source)) if isinstance(h, ast.ExceptHandler) and _broad(h) and not _handles(h)]


def test_no_broad_except_swallows_what_it_caught() -> None:
    found = [f"{path.relative_to(PACKAGE_DIR)}:{line}"
             for path in sorted(PACKAGE_DIR.rglob("*.py"))
             for line in swallows(path.read_text(encoding="utf-8"))]
    assert found == [], "broad except clauses that neither re-raise nor report:\n" + "\n".join(found)


def test_the_check_can_fail() -> None:
    assert swallows("try:\n    f()\nexcept Exception:\n    pass\n") == [3]
    assert swallows("try:\n    f()\nexcept:\n    x = 1\n") == [3]
    assert swallows("try:\n    f()\nexcept (ValueError, Exception) as e:\n    pass\n") == [3]
    assert swallows("try:\n    f()\nexcept Exception as e:\n    log(e)\n") == []
    assert swallows("try:\n    f()\nexcept Exception:\n    raise\n") == []
    assert swallows("try:\n    f()\nexcept OSError:\n    pass\n") == []

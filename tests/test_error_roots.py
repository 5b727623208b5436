"""One error root per package: ``sim`` raises :class:`SimError` subclasses, ``bag`` :class:`BagError` ones.

The sources are parsed (no import), so the test runs without a ROS environment. A class counts
as an exception class when one of its bases, followed through the package's own classes, is a
builtin exception; it must reach the package's root. A ``raise`` of a class by name must name a
class under the root; raises inside the dunder methods of Python's protocols (``__getitem__``
raising ``KeyError``, ``__getattr__`` ``AttributeError``) are what the protocol asks for.
"""

from __future__ import annotations

import ast
import builtins
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"
ROOTS = {"sim": "SimError", "bag": "BagError"}
PROTOCOL_METHODS = {"__getitem__", "__getattr__", "__next__", "__delitem__"}


def _trees(package: str) -> dict[Path, ast.Module]:
    return {p: ast.parse(p.read_text(encoding="utf-8")) for p in sorted((PACKAGE_DIR / package).rglob("*.py"))}


def _class_bases(trees: dict[Path, ast.Module]) -> dict[str, list[str]]:
    bases: dict[str, list[str]] = {}
    for tree in trees.values():
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                bases[node.name] = [ast.unparse(b).split(".")[-1] for b in node.bases]
    return bases


def _is_exception(name: str, bases: dict[str, list[str]], seen: frozenset[str] = frozenset()) -> bool:
    builtin = getattr(builtins, name, None)
    if isinstance(builtin, type) and issubclass(builtin, BaseException):
        return True
    return name not in seen and any(_is_exception(b, bases, seen | {name}) for b in bases.get(name, ()))


def _under(name: str, root: str, bases: dict[str, list[str]], seen: frozenset[str] = frozenset()) -> bool:
    if name == root:
        return True
    return name not in seen and any(_under(b, root, bases, seen | {name}) for b in bases.get(name, ()))


@pytest.mark.parametrize("package", sorted(ROOTS))
def test_every_exception_class_of_the_package_derives_from_its_root(package: str) -> None:
    root = ROOTS[package]
    bases = _class_bases(_trees(package))
    assert root in bases, f"{package} defines no {root}"
    strays = sorted(n for n in bases if _is_exception(n, bases) and not _under(n, root, bases))
    assert strays == [], f"exception classes of {package} not under {root}: {strays}"


def _raised_names(tree: ast.Module) -> list[tuple[int, str]]:
    """``(line, class name)`` of every ``raise Name(...)`` / ``raise Name`` outside protocol methods."""
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST, in_protocol: bool) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_protocol = node.name in PROTOCOL_METHODS
        if isinstance(node, ast.Raise) and node.exc is not None and not in_protocol:
            target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(target, (ast.Name, ast.Attribute)):
                name = ast.unparse(target).split(".")[-1]
                if name[:1].isupper():
                    found.append((node.lineno, name))
        for child in ast.iter_child_nodes(node):
            visit(child, in_protocol)

    visit(tree, False)
    return found


@pytest.mark.parametrize("package", sorted(ROOTS))
def test_the_package_raises_only_its_own_errors(package: str) -> None:
    root = ROOTS[package]
    trees = _trees(package)
    bases = _class_bases(trees)
    # Control flow of the language itself, not an error of the package.
    allowed_builtin = {"StopIteration", "NotImplementedError", "AssertionError", "KeyboardInterrupt", "SystemExit"}
    strays = [
        f"{path.relative_to(PACKAGE_DIR)}:{line} raises {name}"
        for path, tree in trees.items()
        for line, name in _raised_names(tree)
        if name not in allowed_builtin and name in bases | vars(builtins) and not _under(name, root, bases)
    ]
    assert strays == [], f"{package} raises errors outside {root}:\n" + "\n".join(strays)


def test_the_check_sees_a_stray_raise() -> None:
    """The walk finds a builtin error raised by name (the check can fail)."""
    tree = ast.parse("def f():\n    raise ValueError('x')\nclass C:\n    def __getitem__(self, k):\n        raise KeyError(k)\n")
    assert _raised_names(tree) == [(2, "ValueError")]

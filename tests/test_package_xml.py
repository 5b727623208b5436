"""``package.xml`` of scan_nodes declares every module its executables and the CLI import.

After ``rosdep install --from-paths src`` on a full ROS 2 install every executable must import:
so each third-party top-level module in the import closure of each entry point (``setup.py``'s
console scripts and pytest plugin) and of the CLI (``scan_nodes.cli.main`` and its subcommands)
must be an ``exec_depend`` of ``package.xml`` under its rosdep key, or, where rosdep has no key,
be named by its PyPI name in the package's comment ``pip-only:``. The closure is computed from
the source (``ast``): every import of every module reached, inside functions too, following
``scan_nodes`` modules (a submodule imports its packages' ``__init__`` as well), without the
``if TYPE_CHECKING:`` blocks, which do not run.
"""

from __future__ import annotations

import re
import runpy
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import setuptools
from conftest import source_imports

NODES = Path(__file__).resolve().parents[1] / "nodes"
PACKAGE = "scan_nodes"

# Top-level module -> the rosdep key of what provides it (ROS packages: their own name), or
# None where rosdep has no key (then its PyPI name must be in package.xml's pip-only comment).
ROSDEP_KEYS: dict[str, str | None] = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "numba": "python3-numba",
    "llvmlite": "python3-numba",  # numba's own dependency, imported directly to read its version
    "yaml": "python3-yaml",
    "ruamel": "python3-ruamel.yaml",
    "matplotlib": "python3-matplotlib",
    "zstandard": None,
    "lz4": "python3-lz4",
    "pytest": "python3-pytest",
    "dask": None,
    "distributed": None,
    "rosbags": None,
    "mcap": None,
    "mcap_ros2": None,
    "pyarrow": None,
    "foxglove": None,
    "control": None,
    "websockets": None,
}
# PyPI distribution of each module without a rosdep key.
PIP_NAMES = {"zstandard": "zstandard", "dask": "dask", "distributed": "distributed", "rosbags": "rosbags", "mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "pyarrow": "pyarrow",
             "foxglove": "foxglove-sdk", "control": "control", "websockets": "websockets"}
# ROS packages are imported under their package name (rclpy, std_msgs, ...).
ROS_PACKAGES = re.compile(r"^(rclpy|ament_index_python|builtin_interfaces|[a-z0-9_]+_msgs|[a-z0-9_]+_interfaces)$")
# Modules the recorder imports by name at run time (importlib): the packages of its message types.
RUNTIME_IMPORTS = ("rosgraph_msgs.msg", "scan_msgs.msg", "rcl_interfaces.msg", "std_msgs.msg")


def module_file(name: str) -> Path | None:
    """The source file of ``scan_nodes`` module ``name`` (None for a name that is an attribute)."""
    base = NODES / Path(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return base.with_suffix(".py") if base.with_suffix(".py").is_file() else None


def imports_of(path: Path, module: str) -> set[str]:
    """Every module name ``path`` imports at run time (absolute names; a name may be an attribute)."""
    return {name for name, _, typing_only in source_imports(path, module) if not typing_only}


def closure(roots: list[str]) -> set[str]:
    """Top-level third-party modules reached from ``roots`` (``scan_nodes`` modules followed)."""
    seen: set[str] = set()
    third_party: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        top = name.split(".")[0]
        if top != PACKAGE:
            if top not in sys.stdlib_module_names:
                third_party.add(top)
            continue
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__ and a/b/__init__
            prefix = ".".join(parts[:i])
            if prefix in seen:
                continue
            path = module_file(prefix)
            if path is None:
                continue  # an attribute imported from a module, not a module
            seen.add(prefix)
            todo.extend(imports_of(path, prefix))
    return third_party


def entry_points() -> dict[str, str]:
    """Entry point name -> module, as ``setup.py`` declares them (run with setup() captured).

    A console script ``exe = scan_nodes.sim.executables:exe`` imports ``scan_nodes.nodes.exe`` by
    name (``run_executable``): that module is its root.
    """
    captured: dict = {}
    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(NODES)
    try:
        runpy.run_path(str(NODES / "setup.py"))
    finally:
        monkeypatch.undo()
    points = {}
    for group in captured["entry_points"].values():
        for line in group:
            name, _, target = line.partition("=")
            module, _, function = target.strip().partition(":")
            node_module = f"{PACKAGE}.nodes.{function}"
            points[name.strip()] = node_module if function and module_file(node_module) else module
    return points


def cli_roots() -> list[str]:
    from scan_nodes.cli.main import SUBCOMMANDS

    return ["scan_nodes.cli.main", *(f"scan_nodes.cli.{module}" for module, _ in SUBCOMMANDS.values())]


def declared() -> tuple[set[str], str]:
    """The ``exec_depend`` keys of package.xml, and the text of its comments."""
    text = (NODES / "package.xml").read_text(encoding="utf-8")
    root = ET.fromstring(text)
    keys = {e.text.strip() for e in root.iter("exec_depend") if e.text}
    comments = " ".join(re.findall(r"<!--(.*?)-->", text, re.S))
    return keys, comments


def missing(modules: set[str]) -> list[str]:
    keys, comments = declared()
    pip_only = re.search(r"pip-only:(.*)", comments, re.S)
    pip_text = pip_only.group(1) if pip_only else ""
    problems = []
    for module in sorted(modules):
        if ROS_PACKAGES.match(module) and module not in ROSDEP_KEYS:
            if module not in keys:
                problems.append(f"{module} (ROS package): no <exec_depend>{module}</exec_depend>")
            continue
        if module not in ROSDEP_KEYS:
            problems.append(f"{module}: unknown to this test; add its rosdep key (or None) to ROSDEP_KEYS")
            continue
        key = ROSDEP_KEYS[module]
        if key is not None and key not in keys:
            problems.append(f"{module}: no <exec_depend>{key}</exec_depend>")
        if key is None and not re.search(rf"(?<![\w-]){re.escape(PIP_NAMES[module])}(?![\w-])", pip_text):
            problems.append(f"{module}: no rosdep key, and {PIP_NAMES[module]} is not named in the pip-only comment")
    return problems


def test_every_entry_point_is_found() -> None:
    points = entry_points()
    assert {"demand_generator", "controller", "plant", "scan_geometry", "recorder"} <= set(points)
    assert all(module_file(module) is not None for module in points.values())


@pytest.mark.parametrize("name", sorted(entry_points()))
def test_an_executables_imports_are_declared(name: str) -> None:
    roots = [entry_points()[name], f"{PACKAGE}.sim.executables"]
    if name == "recorder":
        roots.extend(RUNTIME_IMPORTS)
    assert missing(closure(roots)) == []


def test_the_clis_imports_are_declared() -> None:
    modules = closure([*cli_roots(), *RUNTIME_IMPORTS])
    assert {"numpy", "rclpy", "rosbags", "mcap"} <= modules  # the walk reaches the lazy imports
    assert missing(modules) == []


def test_the_check_fails_for_an_undeclared_module() -> None:
    """A module the closure holds but package.xml does not declare is named."""
    assert missing({"numpy"}) == []
    assert missing({"websockets"}) == ["websockets: no rosdep key, and websockets is not named in the pip-only comment"]
    assert missing({"not_a_module_we_know"})[0].startswith("not_a_module_we_know: unknown")


def test_walk_follows_imports_inside_functions(tmp_path: Path) -> None:
    source = tmp_path / "m.py"
    source.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import hidden\n"
                      "def f():\n    import numba\n    from .sibling import x\n")
    assert imports_of(source, "scan_nodes.pkg.m") == {"typing", "typing.TYPE_CHECKING", "numba",
                                                      "scan_nodes.pkg.sibling", "scan_nodes.pkg.sibling.x"}

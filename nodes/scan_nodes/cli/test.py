"""``./scanner test [PATH ...] [pytest args]``: pytest in the set-up environment.

Without a path it runs the project's suite in ``tests/``, in parallel: one pytest-xdist worker
per core (``-n auto``, ``--dist loadgroup``: a file's tests on one worker unless the file
splits itself into groups; each worker is its own session on its own reserved ROS domain, and every
run the tests make is hermetic, so workers never see each other). ``-n 0`` runs it in one
process; given paths run in one process unless ``-n`` is given. A path outside the checkout (a user's
own tests, with ``pytest_plugins = ["scan_nodes.testing"]`` in their conftest) runs with
pytest's own choice of root directory and configuration there, in the project's environment.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

NO_TESTS_COLLECTED = 5


def repo_root() -> Path:
    """The checkout that ``./scanner`` runs from (it exports SCANNER_ROOT)."""
    root = os.environ.get("SCANNER_ROOT")
    if not root:
        raise SystemExit("scanner test: SCANNER_ROOT is not set; run it as ./scanner test")
    return Path(root)


def _test_paths(args: list[str]) -> list[Path]:
    """The arguments that name test files or folders (``file.py::test`` included)."""
    return [Path(a.split("::", 1)[0]) for a in args if not a.startswith("-") and Path(a.split("::", 1)[0]).exists()]


def _inside(path: Path, root: Path) -> bool:
    return path.resolve().is_relative_to(root.resolve())


def _names_workers(args: list[str]) -> bool:
    """Whether the arguments already choose pytest-xdist's workers (or turn the plugin off)."""
    return any(a == "no:xdist" or a.startswith(("-n", "--numprocesses", "--dist")) for a in args)


def pytest_command(args: list[str], root: Path) -> list[str]:
    """The pytest command line for ``./scanner test`` arguments ``args``."""
    args = list(args)
    paths = _test_paths(args)
    options = ["-p", "no:cacheprovider"]
    if not paths:
        if not _names_workers(args):
            # A group's tests stay on one worker (a file's, unless a long file splits itself:
            # tests/conftest.py), so its module-scoped runs are made once; groups start in the
            # suite's order (longest files first), not xdist's order by count of tests.
            options += ["-n", "auto", "--dist", "loadgroup", "--no-loadscope-reorder"]
        args.append(str(root / "tests"))
    if all(_inside(p, root) for p in paths):
        options += ["--rootdir", str(root)]
    # A fresh interpreter, as a user's `python -m pytest` is: the package is not imported yet
    # when pytest loads its plugin entry point (so pytest can rewrite its asserts, no warning).
    return [sys.executable, "-m", "pytest", *options, *args]


def pytest_environment(environ: dict[str, str]) -> dict[str, str]:
    """The environment of the pytest process: ``environ`` with one OpenBLAS thread per process
    unless the user chose a number. The suite's workers already take a core each, and so do the
    node processes and study workers the tests start: OpenBLAS's own threads (one per core in
    every process that calls it) then spin on cores that other processes hold, and a test of
    10,000 plans checked with ``expm`` took 13.70 s of CPU (41.85 s) against 2.13 s (10.69 s)
    with one thread, on a loaded machine."""
    return {**environ, "OPENBLAS_NUM_THREADS": environ.get("OPENBLAS_NUM_THREADS", "1")}


def main(argv: list[str] | None = None) -> int:
    process = subprocess.Popen(pytest_command(list(argv or []), repo_root()), env=pytest_environment(dict(os.environ)))
    try:
        code = process.wait()
    except KeyboardInterrupt:
        code = process.wait()  # pytest got the same SIGINT and ends its session itself
    if code < 0:
        return 128 - code  # killed by a signal: the shell's convention
    # An empty suite is not a failure of the set-up.
    return 0 if code == NO_TESTS_COLLECTED else code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

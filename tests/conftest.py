"""Shared fixtures: an isolated ROS environment for every test session.

The runs the tests make isolate themselves (``scan_nodes.sim.isolation``: no discovery in one
process, a reserved domain over processes). What the tests start on their own (single node
executables, foreign publishers, probes) runs in this session's environment: the user's
discovery settings removed (``ROS_LOCALHOST_ONLY``, profile files, peers, ...), discovery
limited to this host, and a ROS domain reserved for the session, so that test sessions running
side by side on one machine never see each other's nodes.
"""

from __future__ import annotations

import atexit
import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _isolate_session() -> int | None:
    """Put this session on a reserved domain with host-only discovery; its id (None without
    the workspace, whose tests are skipped then)."""
    try:
        from scan_nodes.sim.isolation import DomainReservation, hermetic_environment, user_domain_id
    except ImportError:
        return None
    reservation = DomainReservation(avoid=user_domain_id(os.environ))
    domain_id = reservation.acquire()
    # Held until the session ends; its nodes may have been killed, so the domain then cools.
    atexit.register(reservation.release, clean=False)
    env = hermetic_environment(os.environ, domain_id=domain_id, discovery_range="LOCALHOST")
    os.environ.clear()
    os.environ.update(env)
    return domain_id


SESSION_DOMAIN_ID = _isolate_session()


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


def ros_available() -> bool:
    try:
        import rclpy  # noqa: F401 - imported only to see whether it imports
        from ament_index_python.packages import get_package_prefix

        get_package_prefix("scan_nodes")
    except Exception:
        return False
    return True


requires_ros = pytest.mark.skipif(not ros_available(), reason="needs the built workspace: run ./scanner test")


def held_by_a_live_process(name: str) -> bool:
    """Whether a live process holds the /dev/shm file ``name`` (Fast DDS's lock: the package's check)."""
    from scan_nodes.sim.shm import SHM_DIR
    from scan_nodes.sim.shm import held_by_a_live_process as held

    return held(SHM_DIR / name)


# --- helpers shared by the test modules (``from conftest import ...``) -------------------------

def wait_for(predicate: Callable[[], object], timeout_s: float, what: str, poll_s: float = 0.02) -> None:
    """Wait until ``predicate()`` is true (a state the test can see), failing after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)


def folder_state(folder: Path) -> list[tuple[str, int, int]]:
    """Every entry under ``folder`` (the folder itself too) with its size and mtime (ns): equal
    before and after means nothing was written there."""
    return sorted((str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns)
                  for p in [folder, *folder.rglob("*")])


def shm_files_locked_by(pids: set[int]) -> set[str]:
    """The /dev/shm files (Fast DDS's ``*_el`` lock files) on which one of ``pids`` holds a flock:
    Fast DDS holds one on each of its segments' and ports' lock files while the owner lives."""
    inodes = set()
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if len(fields) >= 6 and fields[1] == "FLOCK" and fields[4].isdigit() and int(fields[4]) in pids:
            inodes.add(int(fields[5].rsplit(":", 1)[1]))
    found = set()
    for entry in Path("/dev/shm").iterdir():
        try:
            if entry.stat().st_ino in inodes:
                found.add(entry.name)
        except OSError:
            pass
    return found


def source_imports(path: Path, module: str) -> list[tuple[str, int, bool]]:
    """``(imported name, line, only for type checking)`` of every import in the source ``path`` of
    ``module`` (parsed, not run; imports inside functions too): for ``from m import a`` both ``m``
    and ``m.a`` (``a`` may be a submodule); relative imports made absolute."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and (
                (isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING")
                or (isinstance(node.test, ast.Attribute) and node.test.attr == "TYPE_CHECKING")):
            typing_only.update(id(n) for child in node.body for n in ast.walk(child))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            names = [source] + [f"{source}.{alias.name}" for alias in node.names]
        else:
            continue
        found.extend((name, node.lineno, id(node) in typing_only) for name in names)
    return found


def unheld_files_of(lock_files: set[str], *, segments: bool = False) -> list[str]:
    """The lock files of ``lock_files`` (Fast DDS's ``*_el``, from :func:`shm_files_locked_by`),
    and with ``segments`` their segments or ports, still in /dev/shm while no live process holds
    the lock: left behind. A lock a live process holds is that process's: port numbers 7000,
    7001, ... are the whole machine's, and another participant (another run, another test suite,
    on any domain) may take the port of a process that ended."""
    left = []
    for lock in sorted(lock_files):
        held = Path("/dev/shm", lock).exists() and held_by_a_live_process(lock)
        names = (lock, lock[:-3]) if segments else (lock,)
        left += [name for name in names if not held and Path("/dev/shm", name).exists()]
    return left


def none_left_unheld(lock_files: set[str], *, segments: bool = False) -> list[str]:
    """:func:`unheld_files_of`, looked at again for a while when not empty: a process taking one
    of the ports makes its file before it locks it (a leftover stays unheld)."""
    deadline = time.monotonic() + 10
    while (left := unheld_files_of(lock_files, segments=segments)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def threads_of(pid: int) -> str:
    """What the threads of a live process ``pid`` are doing, for the message of a test whose
    process hangs: each thread's name and kernel wait channel, and with gdb on the machine the
    native stacks (``thread apply all bt``, first 200 lines); a hang that does not recur shows
    where it was."""
    import shutil
    import subprocess

    lines = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*")):
        try:
            name = (task / "comm").read_text().strip()
            wchan = (task / "wchan").read_text().strip() or "-"
        except OSError:
            continue
        lines.append(f"  thread {task.name} {name}: waiting in {wchan}")
    gdb = shutil.which("gdb")
    if gdb:
        try:
            trace = subprocess.run([gdb, "-p", str(pid), "-batch", "-ex", "thread apply all bt"],
                                   capture_output=True, text=True, timeout=60).stdout
            lines += trace.splitlines()[:200]
        except (OSError, subprocess.TimeoutExpired):
            lines.append("  (gdb gave no stacks)")
    return "\n".join(lines)


def serialised(count: int) -> list[tuple[str, int, bytes]]:
    """``count`` sample messages of every scanner topic as (topic, bag time, CDR bytes)."""
    from scan_nodes.bag import SCAN_TOPICS, scanner_typestore
    from scan_nodes.bag.samples import sample_stream

    typestore = scanner_typestore()
    return [(s.topic, s.timestamp_ns, bytes(typestore.serialize_cdr(s.message, SCAN_TOPICS[s.topic])))
            for s in sample_stream(count)]


# --- how the parallel suite shares its tests out (``./scanner test``: ``--dist loadgroup``) -----

# The files whose tests take longest (runs of node processes, studies on clusters, signals),
# longest first. Their groups start first, so that the last group handed to a worker is a short
# one and no worker idles while another finishes a long file (in xdist's own order, files with
# the most tests first, these few-test files started last and bounded the whole suite). An order
# of work, not a bound on any test; a file missing here runs after them, in collection order.
LONGEST_FIRST = (
    "test_graph_interruption.py",
    "test_study_dask.py",
    "test_bench_soak.py",
    "test_graph_foreign.py",
    "test_executables.py",
    "test_graph_multiprocess.py",
    "test_concurrent_runs.py",
    "test_testing_plugin.py",
    "test_replay_into.py",
    "test_study_worker_log.py",
    "test_study_sensing.py",
    "test_foxglove_live.py",
    "test_graph_reference.py",
    "test_analyze.py",
    "test_study_engines.py",
)


def xdist_group_of(item: pytest.Item) -> str:
    """The group ``item`` runs in: the one its test names (``@pytest.mark.xdist_group``; a long
    file splits itself so that its parts go to different workers), else its file, so that a
    module-scoped run is made once, on the one worker that runs the file."""
    names = sorted(str(m.args[0] if m.args else m.kwargs["name"]) for m in item.iter_markers("xdist_group"))
    return "_".join(names) if names else item.path.name


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(xdist_group_of(item)))
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    # Stable: a group's tests keep their order, the files outside the list their collection order.
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))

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
    """Fast DDS holds an flock on a segment's ``_el`` file for as long as its owner lives."""
    import fcntl

    try:
        fd = os.open(f"/dev/shm/{name}", os.O_RDWR)
    except OSError:
        return True  # gone or not ours to open: not a leak of this test
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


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


def serialised(count: int) -> list[tuple[str, int, bytes]]:
    """``count`` sample messages of every scanner topic as (topic, bag time, CDR bytes)."""
    from scan_nodes.bag import SCAN_TOPICS, scanner_typestore
    from scan_nodes.bag.samples import sample_stream

    typestore = scanner_typestore()
    return [(s.topic, s.timestamp_ns, bytes(typestore.serialize_cdr(s.message, SCAN_TOPICS[s.topic])))
            for s in sample_stream(count)]

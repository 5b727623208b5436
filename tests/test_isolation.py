"""A run's ROS environment and its domain reservation (scan_nodes.sim.isolation; no ROS needed).

Hermetic: none of the user's discovery settings survive, whatever they are (checked against a
hand-written dirty environment). Reserved: two holders never get the same domain, an explicit
domain held by another run is refused naming it, a holder's death frees the domain (the kernel
drops the flock), and a domain a run left with a killed node cools before it is handed out again.
"""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scan_nodes.sim import isolation
from scan_nodes.sim.isolation import (
    COOLING_S,
    DomainReservation,
    IsolationError,
    check_domain_id,
    hermetic_environment,
    run_environment,
    user_domain_id,
)

# What a ROS user's shell may hold; every one of these widens discovery or brings foreign
# participant settings (Fast DDS 2.x reads FASTRTPS_*, 3.x FASTDDS_*).
DIRTY = {
    "ROS_DOMAIN_ID": "7",
    "ROS_LOCALHOST_ONLY": "1",
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
    "ROS_STATIC_PEERS": "192.168.1.20;10.0.0.3",
    "ROS_DISCOVERY_SERVER": "127.0.0.1:11811",
    "ROS_SUPER_CLIENT": "TRUE",
    "FASTRTPS_DEFAULT_PROFILES_FILE": "/home/user/fastdds.xml",
    "FASTDDS_DEFAULT_PROFILES_FILE": "/home/user/fastdds3.xml",
    "FASTDDS_ENVIRONMENT_FILE": "/home/user/fastdds.json",
    "RMW_FASTRTPS_USE_QOS_FROM_XML": "1",
}
UNRELATED = {"HOME": "/home/user", "PATH": "/usr/bin", "AMENT_PREFIX_PATH": "/opt/ws", "ROS_LOG_DIR": "/tmp/log"}


@pytest.mark.parametrize("discovery_range", ["OFF", "LOCALHOST"])
def test_hermetic_environment_drops_every_discovery_setting_of_the_user(discovery_range: str) -> None:
    env = hermetic_environment({**DIRTY, **UNRELATED}, domain_id=42, discovery_range=discovery_range)
    assert env == {
        **UNRELATED,
        "ROS_AUTOMATIC_DISCOVERY_RANGE": discovery_range,
        "ROS_DOMAIN_ID": "42",
        "SKIP_DEFAULT_XML_FILE": "1",  # no DEFAULT_FASTRTPS_PROFILES.xml from the working directory
    }


def test_hermetic_environment_without_a_domain_leaves_the_default_domain() -> None:
    env = hermetic_environment(DIRTY, domain_id=None, discovery_range="OFF")
    assert "ROS_DOMAIN_ID" not in env and "ROS_LOCALHOST_ONLY" not in env


def test_hermetic_environment_refuses_a_wide_discovery_range() -> None:
    with pytest.raises(ValueError, match="OFF or LOCALHOST, got 'SUBNET'"):
        hermetic_environment({}, domain_id=None, discovery_range="SUBNET")


def test_a_visible_run_keeps_the_users_discovery_settings_on_its_own_domain() -> None:
    env = run_environment({**DIRTY, **UNRELATED}, domain_id=12, explicit=True, discovery_range="OFF")
    assert env == {**DIRTY, **UNRELATED, "ROS_DOMAIN_ID": "12"}


@pytest.mark.parametrize("bad", [-1, 233, 1000, True, 3.0, "3", None])
def test_domain_ids_outside_0_to_232_are_refused_naming_the_range(bad: object) -> None:
    with pytest.raises(ValueError, match=r"--domain-id must be an integer in \[0, 232\]"):
        check_domain_id(bad, name="--domain-id")


@pytest.mark.parametrize("good", [0, 101, 232])
def test_domain_ids_at_the_ends_of_the_range_are_accepted(good: int) -> None:
    assert check_domain_id(good) == good


@pytest.mark.parametrize("text, expected", [("7", (7,)), ("", ()), ("abc", ()), ("500", ())])
def test_the_users_domain_is_read_for_avoiding(text: str, expected: tuple[int, ...]) -> None:
    assert user_domain_id({"ROS_DOMAIN_ID": text}) == expected


def test_two_reservations_never_hold_the_same_domain(tmp_path: Path) -> None:
    held = [DomainReservation(directory=tmp_path) for _ in range(5)]
    ids = [r.acquire() for r in held]
    try:
        assert len(set(ids)) == 5
        assert all(d in isolation.SAFE_DOMAIN_IDS for d in ids)
    finally:
        for r in held:
            r.release()


def test_the_users_domain_is_avoided(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(isolation, "SAFE_DOMAIN_IDS", range(1, 3))
    with DomainReservation(avoid=(1,), directory=tmp_path) as domain_id:
        assert domain_id == 2


def test_an_explicit_domain_held_by_another_run_is_refused_naming_it(tmp_path: Path) -> None:
    with DomainReservation(7, directory=tmp_path) as domain_id:
        assert domain_id == 7
        with pytest.raises(IsolationError, match="ROS domain 7 is in use by another scanner run"):
            DomainReservation(7, directory=tmp_path).acquire()
    with DomainReservation(7, directory=tmp_path) as again:  # released: free again
        assert again == 7


def test_no_free_domain_is_an_error_naming_the_range(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(isolation, "SAFE_DOMAIN_IDS", range(1, 3))
    with DomainReservation(directory=tmp_path), DomainReservation(directory=tmp_path):
        with pytest.raises(IsolationError, match="no free ROS domain: all of 1-2 are held"):
            DomainReservation(directory=tmp_path).acquire()


HOLDER = """
import sys, time
from pathlib import Path
from scan_nodes.sim.isolation import DomainReservation
reservation = DomainReservation(int(sys.argv[2]), directory=Path(sys.argv[1]))
reservation.acquire()
print("held", flush=True)
time.sleep(60)
"""


def test_a_killed_holder_frees_its_domain_and_leaves_it_cooling(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path), "5"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(IsolationError, match="domain 5 is in use"):
            DomainReservation(5, directory=tmp_path).acquire()
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait()
    # The kernel dropped the flock: the domain can be named explicitly at once ...
    with DomainReservation(5, directory=tmp_path):
        pass
    # ... but an automatic pick passes over it while the dead run's participants may still be
    # announced (the explicit hold above released it cleanly: leave a killed run's mark again).
    (tmp_path / "domain-5.used").touch()
    monkeypatch.setattr(isolation, "SAFE_DOMAIN_IDS", range(5, 7))
    for _ in range(10):  # whatever the random start
        with DomainReservation(directory=tmp_path) as domain_id:
            assert domain_id == 6
    old = time.time() - COOLING_S - 1
    os.utime(tmp_path / "domain-5.used", (old, old))
    picked = set()
    for _ in range(40):
        with DomainReservation(directory=tmp_path) as domain_id:
            picked.add(domain_id)
    assert picked == {5, 6}


def test_a_run_released_after_a_killed_node_leaves_its_domain_cooling(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(isolation, "SAFE_DOMAIN_IDS", range(3, 5))
    first = DomainReservation(directory=tmp_path)
    taken = first.acquire()
    first.release(clean=False)
    for _ in range(10):
        with DomainReservation(directory=tmp_path) as domain_id:
            assert domain_id != taken
    clean = DomainReservation(taken, directory=tmp_path)
    clean.acquire()
    clean.release(clean=True)  # a clean release removes the mark: no cooling
    assert not (tmp_path / f"domain-{taken}.used").exists()


def test_the_machine_wide_lock_directory_is_shared_like_tmp() -> None:
    mode = stat.S_IMODE(isolation.lock_directory().stat().st_mode)
    assert mode == 0o1777, oct(mode)

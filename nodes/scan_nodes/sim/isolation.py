"""Runs that cannot see each other: the ROS discovery environment of a run, and ROS domains
reserved machine-wide for the runs that need one.

A user's shell often holds ROS settings (``ROS_DOMAIN_ID``, ``ROS_LOCALHOST_ONLY``,
``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``ROS_STATIC_PEERS``, a Fast DDS profile file or discovery
server). Inherited, they put two simultaneous runs on one domain, each plant integrating the
other run's commands. So a run sets its own, whatever the environment holds:

- in one process, automatic discovery is ``OFF`` (traffic stays inside the process);
- over processes, the run reserves a domain that no other run on the machine holds at the same
  time (:class:`DomainReservation`: an ``flock`` on a lock file per domain id in a machine-wide
  directory, held for the run and released by the kernel when the process ends, however it
  ends), with discovery limited to the host;
- in both, every variable that could widen discovery or load foreign participant settings is
  removed (:data:`DISCOVERY_VARIABLES`), and so is ``ROS_LOCALHOST_ONLY``, which rcl prefers
  over ``ROS_AUTOMATIC_DISCOVERY_RANGE`` when it is set.

A run meant to be seen from outside (another ROS tool watching it, nodes on another host) is
started with an explicit domain id (``./scanner sim --domain-id N``): it then uses domain ``N``
(still reserved, so that no other run of this project joins it) and the user's own discovery
settings (:func:`visible_environment`).

This module has no rclpy import: it only computes environments and holds locks.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import random
import stat
import tempfile
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from scan_nodes.sim.errors import GraphError, SimError

# ROS 2 on Linux: domain ids 0-101 keep every participant's ports below the ephemeral range
# (0-232 are valid, the rest collide with ephemeral ports on many hosts).
DOMAIN_ID_MAX = 232
SAFE_DOMAIN_IDS = range(1, 102)  # reserved automatically; 0 is everybody's default, left alone

# Removed from a hermetic run's environment (Fast DDS 2.x spells its variables FASTRTPS_, 3.x
# FASTDDS_; both go): each can widen discovery or bring foreign participant settings in.
DISCOVERY_VARIABLES: tuple[str, ...] = (
    "ROS_DOMAIN_ID",
    "ROS_LOCALHOST_ONLY",  # deprecated, but rcl honours it over the discovery range
    "ROS_AUTOMATIC_DISCOVERY_RANGE",
    "ROS_STATIC_PEERS",
    "ROS_DISCOVERY_SERVER",  # Fast DDS: client of a discovery server
    "ROS_SUPER_CLIENT",
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    "FASTDDS_DEFAULT_PROFILES_FILE",
    "FASTDDS_ENVIRONMENT_FILE",  # may set ROS_DISCOVERY_SERVER
    "RMW_FASTRTPS_USE_QOS_FROM_XML",
)
# Fast DDS also loads DEFAULT_FASTRTPS_PROFILES.xml from the working directory unless told not to.
SKIP_DEFAULT_PROFILES = {"SKIP_DEFAULT_XML_FILE": "1"}

LOCK_DIR_NAME = "scanner-ros-domains"
# A participant that dies without saying goodbye (SIGKILL) stays in the others' view of the
# domain until its lease runs out (Fast DDS: 20 s). A domain left that way is not handed out
# again for this long, so that a later run does not take the ghost for a foreign publisher.
COOLING_S = 30.0


class IsolationError(SimError, RuntimeError):
    """No ROS domain can be reserved, or an explicit one is held by another run."""


def check_domain_id(domain_id: object, *, name: str = "domain id") -> int:
    """``domain_id`` as an int in [0, DOMAIN_ID_MAX], else ValueError naming ``name`` and what
    is allowed."""
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= DOMAIN_ID_MAX:
        raise GraphError(
            f"{name} must be an integer in [0, {DOMAIN_ID_MAX}] "
            f"({SAFE_DOMAIN_IDS.start - 1}-{SAFE_DOMAIN_IDS.stop - 1} are safe on Linux), got {domain_id!r}"
        )
    return domain_id


def hermetic_environment(base: Mapping[str, str], *, domain_id: int | None, discovery_range: str) -> dict[str, str]:
    """``base`` without any discovery setting of its own: ``discovery_range`` (``OFF`` or
    ``LOCALHOST``) and ``domain_id`` (when given) instead."""
    if discovery_range not in ("OFF", "LOCALHOST"):
        raise GraphError(f"a hermetic run's discovery range is OFF or LOCALHOST, got {discovery_range!r}")
    env = {k: v for k, v in base.items() if k not in DISCOVERY_VARIABLES}
    env.update(SKIP_DEFAULT_PROFILES)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
    return env


def visible_environment(base: Mapping[str, str], *, domain_id: int) -> dict[str, str]:
    """``base`` on domain ``domain_id``, its own discovery settings kept (a run meant to be seen)."""
    env = dict(base)
    env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
    return env


def run_environment(base: Mapping[str, str], *, domain_id: int | None, explicit: bool, discovery_range: str) -> dict[str, str]:
    """The environment of a run: hermetic, or visible on an explicitly requested domain."""
    if explicit:
        if domain_id is None:
            raise GraphError("an explicit domain needs a domain id")
        return visible_environment(base, domain_id=domain_id)
    return hermetic_environment(base, domain_id=domain_id, discovery_range=discovery_range)


@contextmanager
def process_environment(env: Mapping[str, str]) -> Iterator[None]:
    """This process's environment replaced by ``env`` (what rcl and Fast DDS read when a context
    and its first participant are created), the previous one restored afterwards."""
    previous = dict(os.environ)
    _replace_environ(env)
    try:
        yield
    finally:
        _replace_environ(previous)


def _replace_environ(env: Mapping[str, str]) -> None:
    for key in [k for k in os.environ if k not in env]:
        del os.environ[key]
    for key, value in env.items():
        if os.environ.get(key) != value:
            os.environ[key] = value


def lock_directory() -> Path:
    """The machine-wide directory of the domain lock files (world-writable, sticky, like /tmp:
    runs of every user on the machine share the domains)."""
    path = Path(tempfile.gettempdir()) / LOCK_DIR_NAME
    try:
        path.mkdir(mode=0o1777, exist_ok=True)
        info = path.lstat()
        if not stat.S_ISDIR(info.st_mode):
            raise IsolationError(f"{path} exists and is not a directory; remove it")
        if info.st_uid == os.getuid() and stat.S_IMODE(info.st_mode) != 0o1777:
            path.chmod(0o1777)  # mkdir's mode is cut by the umask
    except OSError as exc:
        raise IsolationError(f"cannot use the domain lock directory {path}: {exc.strerror}") from None
    return path


class DomainReservation:
    """An exclusive hold on one ROS domain id among this project's runs on the machine.

    ``with DomainReservation() as domain_id:`` takes the first free id of
    :data:`SAFE_DOMAIN_IDS` (starting at a random offset, so that runs started together rarely
    try the same ids), skipping ``avoid`` (the user's own domain) and any domain a run left
    less than :data:`COOLING_S` ago with a participant that died unannounced;
    ``DomainReservation(7)`` takes exactly 7 or raises :class:`IsolationError`.

    The hold is an ``flock`` on ``domain-<id>.lock``: the kernel releases it when the process
    ends, however it ends, so a killed run never leaves a domain taken. Beside it,
    ``domain-<id>.used`` says the domain is in use: removed by a clean :meth:`release`, kept
    (with its time) by ``release(clean=False)``, refreshed by :meth:`touch` while a run goes
    on, so that a run killed with its participants still announced leaves its time behind.
    """

    def __init__(self, domain_id: int | None = None, *, avoid: tuple[int, ...] = (), directory: Path | None = None) -> None:
        self.requested = None if domain_id is None else check_domain_id(domain_id)
        self.avoid = avoid
        self.directory = directory
        self.domain_id: int | None = None
        self._fd: int | None = None
        self._marker: Path | None = None

    def _try(self, directory: Path, domain_id: int, *, cooling: bool) -> bool:
        path = directory / f"domain-{domain_id}.lock"
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o444)
        except OSError as exc:
            raise IsolationError(f"cannot open the domain lock file {path}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return False
            raise IsolationError(f"cannot lock {path}: {exc.strerror}") from None
        marker = directory / f"domain-{domain_id}.used"
        if cooling:
            try:
                age = time.time() - marker.stat().st_mtime
            except OSError:
                age = math.inf
            if age < COOLING_S:
                os.close(fd)
                return False
        self._fd = fd
        self._marker = marker
        self.domain_id = domain_id
        self.touch()
        return True

    def acquire(self) -> int:
        if self._fd is not None:
            raise IsolationError(f"domain {self.domain_id} is already held by this reservation")
        directory = self.directory if self.directory is not None else lock_directory()
        if self.requested is not None:
            if not self._try(directory, self.requested, cooling=False):
                raise IsolationError(
                    f"ROS domain {self.requested} is in use by another scanner run on this machine; "
                    "choose another --domain-id, or leave it out to get a free private domain"
                )
            return self.requested
        ids = [d for d in SAFE_DOMAIN_IDS if d not in self.avoid]
        start = random.SystemRandom().randrange(len(ids))
        for domain_id in ids[start:] + ids[:start]:
            if self._try(directory, domain_id, cooling=True):
                return domain_id
        raise IsolationError(
            f"no free ROS domain: all of {SAFE_DOMAIN_IDS.start}-{SAFE_DOMAIN_IDS.stop - 1} are held by other "
            f"scanner runs or were left by a killed one less than {COOLING_S:g} s ago (lock files in {directory})"
        )

    def touch(self) -> None:
        """Mark the domain as in use now (best effort: another user's marker is left alone)."""
        if self._marker is None:
            return
        try:
            self._marker.touch()
        except OSError:
            pass

    def release(self, *, clean: bool = True) -> None:
        """Give the domain back; ``clean=False``: a participant of the run died unannounced, so
        the domain cools for :data:`COOLING_S` before it is handed out again."""
        fd, self._fd = self._fd, None
        marker, self._marker = self._marker, None
        if fd is None:
            return
        if marker is not None:
            try:
                if clean:
                    marker.unlink()
                else:
                    marker.touch()
            except OSError:
                pass
        os.close(fd)  # closing the only descriptor drops the flock
        self.domain_id = None

    def __enter__(self) -> int:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def user_domain_id(env: Mapping[str, str]) -> tuple[int, ...]:
    """The domain id the user's environment names (to be avoided by a private run), if any."""
    try:
        value = int(env.get("ROS_DOMAIN_ID", ""))
    except ValueError:
        return ()
    return (value,) if 0 <= value <= DOMAIN_ID_MAX else ()

"""The node launcher of ``--processes`` runs: every node forked from one process that has imported it.

A node process started from its installed executable spends most of its start-up importing
(numpy, numba, rclpy, scipy, the package) and loading its compiled kernels: about 0.4-1.2 s of
CPU per node, the same work seven times over in a run of seven nodes, before the first step.
The launcher does that work once per run, then forks each node from the loaded state, as a
forkserver does (Python's ``multiprocessing``; Android's zygote). Each node is still its own
process with its own session, its own rclpy context and DDS participant (both created after the
fork), the environment and ``--ros-args`` its executable would get, and the same entry point
(:func:`scan_nodes.sim.executables.run_executable`), so it computes exactly what the executable
computes. ``ros2 run scan_nodes <exe>`` and the launch file start the executables themselves;
``run_in_processes(..., node_start="exec")`` does too.

The launcher forks only while it has one thread (a fork copies only the thread that calls it:
a lock another thread held would stay held forever in the child); it refuses otherwise. After
the fork the child closes every descriptor it did not get on purpose, takes its own session, and
names itself after its node (``/proc/<pid>/comm``, what ``ps -e`` and ``top`` show; its command
line stays the launcher's).

Its protocol, over a ``SOCK_SEQPACKET`` Unix socket pair (one message per packet, so a
descriptor passed with a message stays with it), one JSON object per message:

- coordinator -> launcher: ``{"start": name, "executable": exe, "argv": [...]}``, with the
  write end of the node's stderr pipe passed along (``SCM_RIGHTS``);
- launcher -> coordinator: ``{"started": name, "pid": n}`` or ``{"refused": name, "reason": s}``,
  and, whenever a node ends, ``{"exited": pid, "code": c}`` (``c`` as ``subprocess`` gives it:
  ``-n`` for a node killed by signal ``n``).

The launcher ends when the coordinator closes its end (or dies).
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import select
import signal
import socket
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import IO, Any

from scan_nodes.sim.errors import SimError

__all__ = ["LOST_CODE", "LaunchedNode", "LauncherError", "NodeLauncher", "Start", "Started", "Refused", "Exited", "decode", "encode"]

_PACKET = 65536  # the largest message: a node's arguments (a few hundred bytes) fit many times
_STOP_TIMEOUT_S = 5.0
_MAX_FD = os.sysconf("SC_OPEN_MAX") if hasattr(os, "sysconf") else 65536
LOST_CODE = 255  # a node's exit code when the launcher that would report it died first


class LauncherError(SimError, RuntimeError):
    """The node launcher could not start, broke its protocol, or went away."""


@dataclass(frozen=True, slots=True)
class Start:
    """Coordinator -> launcher: fork node ``name`` running ``executable``, its ``sys.argv`` ``argv``
    (the command line that would start its installed executable)."""

    name: str
    executable: str
    argv: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Started:
    """Launcher -> coordinator: node ``name`` runs as process ``pid``."""

    name: str
    pid: int


@dataclass(frozen=True, slots=True)
class Refused:
    """Launcher -> coordinator: node ``name`` was not started, and why."""

    name: str
    reason: str


@dataclass(frozen=True, slots=True)
class Exited:
    """Launcher -> coordinator: process ``pid`` ended with ``code`` (``-n``: killed by signal n)."""

    pid: int
    code: int


Message = Start | Started | Refused | Exited


def encode(message: Message) -> bytes:
    """One packet of the launcher's protocol."""
    if isinstance(message, Start):
        fields: dict[str, Any] = {"start": message.name, "executable": message.executable, "argv": list(message.argv)}
    elif isinstance(message, Started):
        fields = {"started": message.name, "pid": message.pid}
    elif isinstance(message, Refused):
        fields = {"refused": message.name, "reason": message.reason}
    else:
        fields = {"exited": message.pid, "code": message.code}
    return json.dumps(fields).encode()


def _field(fields: dict[str, Any], key: str, kind: type) -> Any:
    value = fields.get(key)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise LauncherError(f"launcher message {fields!r}: {key!r} must be a {kind.__name__}, got {value!r}")
    return value


def decode(packet: bytes) -> Message:
    """The message of ``packet``; a :class:`LauncherError` naming what is wrong if it is none."""
    try:
        fields = json.loads(packet)
    except ValueError:
        raise LauncherError(f"launcher message {packet[:80]!r} is not JSON") from None
    if not isinstance(fields, dict):
        raise LauncherError(f"launcher message {packet[:80]!r} is not an object")
    if "start" in fields:
        argv = _field(fields, "argv", list)
        if not argv or not all(isinstance(a, str) for a in argv):
            raise LauncherError(f"launcher message {fields!r}: 'argv' must be a non-empty list of strings")
        return Start(_field(fields, "start", str), _field(fields, "executable", str), tuple(argv))
    if "started" in fields:
        return Started(_field(fields, "started", str), _field(fields, "pid", int))
    if "refused" in fields:
        return Refused(_field(fields, "refused", str), _field(fields, "reason", str))
    if "exited" in fields:
        return Exited(_field(fields, "exited", int), _field(fields, "code", int))
    raise LauncherError(f"launcher message {fields!r} is none of start, started, refused, exited")


# -- the launcher process ------------------------------------------------------------------------

# The kernels each node loads at its start (its module calls the same warm_up; checked by
# tests/test_node_launcher.py): loaded once here, the nodes find them loaded.
WARM_UPS = {
    "controller": "scan_nodes.core.controller",
    "plant": "scan_nodes.core.stickslip",
    "sensor": "scan_nodes.core.sensor",
    "estimator": "scan_nodes.core.estimator",
}


def preload(executables: Sequence[str]) -> None:
    """Import what the nodes of ``executables`` import that has no thread and no ROS in it: the
    whole core (numpy, numba and the kernels, loaded as each node's start-up loads them) and, for
    a recorder, the bag writer. rclpy is left to each node: loading it starts the LTTng tracer's
    threads (liblttng-ust, linked by rcl), and a fork copies no thread."""
    import scan_nodes.core

    for info in pkgutil.iter_modules(scan_nodes.core.__path__):
        importlib.import_module(f"scan_nodes.core.{info.name}")
    for executable in dict.fromkeys(executables):
        if executable in WARM_UPS:
            importlib.import_module(WARM_UPS[executable]).warm_up()
    if "recorder" in executables:
        importlib.import_module("scan_nodes.bag.writer")


def _threads() -> int:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:  # no /proc: what Python knows of
        import threading

        return threading.active_count()


def _run_child(start: Start, stderr_fd: int) -> None:
    """In the forked child: become node ``start.name`` and run its executable; never returns."""
    code = 1
    try:
        os.setsid()
        devnull = os.open(os.devnull, os.O_RDWR)
        os.dup2(devnull, 0)
        os.dup2(devnull, 1)
        os.dup2(stderr_fd, 2)
        os.closerange(3, _MAX_FD)  # the launcher's socket, its pidfds, this node's pipe ends
        try:
            with open("/proc/self/comm", "w") as comm:
                comm.write(start.name[:15])  # the kernel keeps 15 characters
        except OSError:
            pass
        from scan_nodes.sim.executables import run_executable

        sys.argv = list(start.argv)
        try:
            result = run_executable(start.executable)
            code = result if isinstance(result, int) else 0
        except SystemExit as exc:
            if exc.code is None or isinstance(exc.code, int):
                code = exc.code or 0
            else:
                print(exc.code, file=sys.stderr)
                code = 1
        # What the interpreter does at exit: its exit functions (the node's modules registered
        # them, as in its executable); the streams are flushed below.
        import atexit

        atexit._run_exitfuncs()
    except BaseException as exc:  # noqa: BLE001 - a node's last words go to its stderr, as an executable's
        traceback.print_exception(exc)
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)


def _fork_node(start: Start, stderr_fd: int) -> Message:
    threads = _threads()
    if threads != 1:  # see the module docstring
        return Refused(start.name, f"the launcher has {threads} threads; it forks only with one")
    for stream in (sys.stdout, sys.stderr):
        stream.flush()  # or the child would write the launcher's buffered output again
    pid = os.fork()
    if pid == 0:
        _run_child(start, stderr_fd)
    return Started(start.name, pid)


def _handle(packet: bytes, fds: list[int]) -> Message:
    """The answer to one packet from the coordinator (the node forked, or why not)."""
    try:
        message = decode(packet)
    except LauncherError as exc:
        return Refused("?", str(exc))
    if not isinstance(message, Start) or len(fds) != 1:
        return Refused(getattr(message, "name", "?"), f"expected a start with its stderr descriptor, got {packet[:80]!r}")
    return _fork_node(message, fds[0])


def serve(sock: socket.socket) -> None:
    """The launcher's loop: fork the nodes asked for, report each one's end, until EOF."""
    children: dict[int, int] = {}  # pidfd -> pid
    control = sock.fileno()
    while True:
        ready, _, _ = select.select([control, *children], [], [])
        for fd in ready:
            if fd in children:
                pid = children.pop(fd)
                os.close(fd)
                _, status = os.waitpid(pid, 0)
                sock.send(encode(Exited(pid, os.waitstatus_to_exitcode(status))))
        if control not in ready:
            continue
        packet, fds, _flags, _addr = socket.recv_fds(sock, _PACKET, 1)
        if not packet:
            return
        try:
            reply = _handle(packet, fds)
        finally:
            for fd in fds:  # the child has its own copy
                os.close(fd)
        if isinstance(reply, Started):
            children[os.pidfd_open(reply.pid)] = reply.pid
        sock.send(encode(reply))


def main(argv: list[str] | None = None) -> int:
    """``python -m scan_nodes.sim.launcher FD EXECUTABLE...``: preload, then serve on socket FD."""
    args = sys.argv[1:] if argv is None else argv
    if not args or not args[0].isdigit():
        print("usage: python -m scan_nodes.sim.launcher FD EXECUTABLE...", file=sys.stderr)
        return 2
    sock = socket.socket(fileno=int(args[0]))
    preload(args[1:])
    try:
        serve(sock)
    except (BrokenPipeError, ConnectionResetError):  # the coordinator went away: so do we
        pass
    return 0


# -- the coordinator's side ----------------------------------------------------------------------

class NodeLauncher:
    """The launcher process of one run, seen from the coordinator: :meth:`start` forks a node."""

    def __init__(self, executables: Sequence[str], env: dict[str, str], *, start_timeout_s: float) -> None:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.sock = ours
        self.start_timeout_s = start_timeout_s
        self.codes: dict[int, int] = {}  # pid -> exit code, as the launcher reports them
        self.gone: str | None = None  # why the launcher can report no more
        with theirs:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "scan_nodes.sim.launcher", str(theirs.fileno()), *dict.fromkeys(executables)],
                env=env, pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, start_new_session=True)

    def start(self, name: str, executable: str, argv: Sequence[str]) -> LaunchedNode:
        """Fork node ``name``; raises :class:`LauncherError` if the launcher refuses or is gone."""
        read_end, write_end = os.pipe()
        try:
            socket.send_fds(self.sock, [encode(Start(name, executable, tuple(argv)))], [write_end])
        except OSError:
            os.close(read_end)
            raise LauncherError(f"the node launcher did not start {name}: {self._describe()}") from None
        finally:
            os.close(write_end)
        deadline = time.monotonic() + self.start_timeout_s
        while True:
            message = self._receive(max(deadline - time.monotonic(), 0.0))
            if isinstance(message, Started) and message.name == name:
                return LaunchedNode(self, message.pid, os.fdopen(read_end, "rb"))
            if isinstance(message, Refused) or self.gone is not None or time.monotonic() > deadline:
                os.close(read_end)
                why = message.reason if isinstance(message, Refused) else self.gone or "no answer"
                raise LauncherError(f"the node launcher did not start {name}: {why}")

    def _receive(self, timeout: float) -> Message | None:
        """The next message within ``timeout`` s (an exit is recorded on the way)."""
        if self.gone is not None:
            return None
        ready, _, _ = select.select([self.sock], [], [], timeout)
        if not ready:
            return None
        try:
            packet = self.sock.recv(_PACKET)
        except OSError:
            packet = b""
        if not packet:
            self.gone = self._describe()
            return None
        message = decode(packet)
        if isinstance(message, Exited):
            self.codes[message.pid] = message.code
        return message

    def exit_code(self, pid: int, timeout: float) -> int | None:
        """``pid``'s exit code once the launcher reports it (None: not within ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while pid not in self.codes and self.gone is None:
            remaining = deadline - time.monotonic()
            if self._receive(max(remaining, 0.0)) is None and remaining <= 0:
                break
        return self.codes.get(pid)

    def _describe(self) -> str:
        code = self.proc.poll()
        if code is None:
            return "it closed its socket"
        last = ""
        if self.proc.stderr is not None:
            try:
                lines = self.proc.stderr.read().decode(errors="replace").strip().splitlines()
                last = f": {lines[-1]}" if lines else ""
            except (OSError, ValueError):  # the pipe broke or was closed meanwhile
                last = ""
        return f"it exited with code {code}{last}"

    def close(self) -> None:
        """Close the launcher's socket and wait for it to exit (it is killed if it does not)."""
        self.sock.close()
        try:
            self.proc.wait(timeout=_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stderr is not None:
            self.proc.stderr.close()


class LaunchedNode:
    """A node forked by a :class:`NodeLauncher`, with the part of ``subprocess.Popen``'s
    interface the coordinator uses (``pid``, ``returncode``, ``stderr``, ``poll``, ``wait``,
    ``send_signal``, ``kill``). Signals go through a pidfd, so they never reach a process that
    took the pid of a node already gone."""

    def __init__(self, launcher: NodeLauncher, pid: int, stderr: IO[bytes]) -> None:
        self.launcher, self.pid, self.stderr = launcher, pid, stderr
        self.args = [f"<node forked by the launcher, pid {pid}>"]
        self.returncode: int | None = None
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except OSError:  # already gone (and reaped)
            self._pidfd = None

    def poll(self) -> int | None:
        return self._code(0.0)

    def wait(self, timeout: float | None = None) -> int:
        code = self._code(1e9 if timeout is None else timeout)
        if code is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return code

    def _code(self, timeout: float) -> int | None:
        if self.returncode is None:
            code = self.launcher.exit_code(self.pid, timeout)
            if code is None and self.launcher.gone is not None and not self._alive():
                code = LOST_CODE
            if code is not None:
                self.returncode = code
                if self._pidfd is not None:
                    os.close(self._pidfd)
                    self._pidfd = None
        return self.returncode

    def _alive(self) -> bool:
        if self._pidfd is None:
            return False
        ready, _, _ = select.select([self._pidfd], [], [], 0)
        return not ready

    def send_signal(self, signum: int) -> None:
        if self.returncode is None and self._pidfd is not None:
            try:
                signal.pidfd_send_signal(self._pidfd, signum)
            except ProcessLookupError:  # ended meanwhile
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


if __name__ == "__main__":
    sys.exit(main())

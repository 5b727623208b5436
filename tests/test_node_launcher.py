"""The node launcher of ``--processes`` runs (``scan_nodes.sim.launcher``): its protocol, what it
preloads, and the nodes it forks as the coordinator sees them (exit codes, stderr, signals).

That a forked graph records the in-process run's values is ``test_graph_multiprocess.py``'s;
signals and killed nodes of whole runs are ``test_graph_interruption.py``'s."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys

import pytest
from conftest import requires_ros, wait_for

from scan_nodes.sim.launcher import (
    WARM_UPS,
    Exited,
    LauncherError,
    Refused,
    Start,
    Started,
    decode,
    encode,
)

EXECUTABLES = ("demand_generator", "controller", "plant", "scan_geometry", "recorder", "sensor", "estimator")


@pytest.mark.parametrize("message", [
    Start("large_controller", "controller", ("/x/lib/scan_nodes/controller", "--ros-args", "-r", "__node:=large_controller")),
    Started("large_controller", 4242),
    Refused("large_controller", "the launcher has 3 threads; it forks only with one"),
    Exited(4242, -9),
    Exited(4242, 0),
])
def test_every_message_round_trips(message: object) -> None:
    assert decode(encode(message)) == message  # type: ignore[arg-type]  # every kind, parametrised


@pytest.mark.parametrize("packet, says", [
    (b"start large_plant", "not JSON"),
    (b"[1, 2]", "not an object"),
    (b'{"start": "p", "executable": "plant", "argv": []}', "'argv' must be a non-empty list"),
    (b'{"start": "p", "executable": "plant", "argv": ["x", 3]}', "'argv' must be a non-empty list"),
    (b'{"start": "p", "executable": 7, "argv": ["x"]}', "'executable' must be a str"),
    (b'{"started": "p", "pid": "12"}', "'pid' must be a int"),
    (b'{"exited": 12, "code": true}', "'code' must be a int"),
    (b'{"hello": 1}', "none of start, started, refused, exited"),
])
def test_a_malformed_packet_is_refused_naming_what_is_wrong(packet: bytes, says: str) -> None:
    with pytest.raises(LauncherError, match=says):
        decode(packet)


def test_a_launcher_with_more_than_one_thread_refuses_to_fork(monkeypatch: pytest.MonkeyPatch) -> None:
    from scan_nodes.sim import launcher

    monkeypatch.setattr(launcher, "_threads", lambda: 3)
    monkeypatch.setattr(os, "fork", lambda: pytest.fail("forked with three threads"))
    reply = launcher._fork_node(Start("plant", "plant", ("plant",)), 2)
    assert reply == Refused("plant", "the launcher has 3 threads; it forks only with one")


@requires_ros
def test_the_warm_ups_are_those_the_nodes_call() -> None:
    """The launcher loads the kernels each node loads at its start: the same functions."""
    for executable in EXECUTABLES:
        node_module = importlib.import_module(f"scan_nodes.nodes.{executable}")
        theirs = getattr(node_module, "warm_up", None)
        ours = importlib.import_module(WARM_UPS[executable]).warm_up if executable in WARM_UPS else None
        assert theirs is ours, executable


def test_preloading_every_node_loads_no_ros_and_starts_no_thread() -> None:
    """What a fork copies is one thread: the preload must start none (rclpy's tracer would)."""
    code = ("import os, sys; from scan_nodes.sim.launcher import preload; "
            f"preload({list(EXECUTABLES)!r}); "
            "print(len(os.listdir('/proc/self/task')), sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'scan_msgs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}).stdout
    assert out.split(" ", 1) == ["1", "[]\n"], out


@pytest.fixture
def launcher():
    from scan_nodes.sim.launcher import NodeLauncher

    launched = NodeLauncher(["controller"], {**os.environ, "OPENBLAS_NUM_THREADS": "1"}, start_timeout_s=300.0)
    yield launched
    killed = launched.proc.returncode is not None  # by the test that kills it
    launched.close()
    assert killed or launched.proc.returncode == 0


def controller_argv(*parameters: str) -> list[str]:
    from scan_nodes.sim.multiprocess import executable_path

    return [str(executable_path("controller")), "--ros-args", "-r", "__node:=t_launched_controller",
            "-p", "use_sim_time:=true", *parameters]


@requires_ros
def test_a_forked_node_that_refuses_a_parameter_exits_2_with_its_reason_on_stderr(launcher) -> None:
    node = launcher.start("t_launched_controller", "controller", controller_argv("-p", "u0_v:=-3"))
    assert node.wait(timeout=300) == 2  # a hang guard, not a bound of speed
    err = node.stderr.read().decode()
    assert "u0_v" in err and "Traceback" not in err, err


@requires_ros
def test_a_forked_node_killed_is_reported_with_its_signal_and_named_after_its_node(launcher) -> None:
    from scan_nodes.sim.proctree import node_processes

    node = launcher.start("t_launched_controller", "controller", controller_argv())
    wait_for(lambda: node_processes("t_launched_controller", os.getpid()) == [node.pid], 300, "the node's name")
    assert node.poll() is None
    node.kill()
    assert node.wait(timeout=300) == -signal.SIGKILL
    node.kill()  # gone: nothing is signalled


@requires_ros
def test_a_launcher_that_died_is_named_when_a_node_is_asked_for(launcher) -> None:
    launcher.proc.kill()
    launcher.proc.wait()
    with pytest.raises(LauncherError, match="did not start t_launched_controller: it exited with code -9"):
        launcher.start("t_launched_controller", "controller", controller_argv())

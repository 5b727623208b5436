"""Every executable of scan_nodes starts the way ``ros2 run`` starts it and stops cleanly.

``ros2 run scan_nodes <exe>`` looks the executable up at
``<get_package_prefix('scan_nodes')>/lib/scan_nodes/<exe>``; we resolve it the same way, start
it with ``--ros-args -r __node:=<name> -p ...``, send SIGINT once it spins (it answers a
parameter service request, which only a spinning node does), and require a clean exit with no
Fast DDS shared-memory files left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest
from conftest import none_left_unheld, requires_ros, shm_files_locked_by, threads_of, wait_for

pytestmark = requires_ros

EXECUTABLES = {
    "demand_generator": ["-p", "large.amplitude_deg:=5.0"],
    "controller": ["-p", "mirror:=small", "-p", "u0_v:=10.0"],
    "plant": ["-p", "mirror:=large", "-p", "friction_tc_nm:=0.1"],
    "scan_geometry": ["-p", "range_m:=150.0"],
    "recorder": [],  # bag_path added per test
    "sensor": ["-p", "mirror:=small", "-p", "angle_resolution_bits:=12"],
    "estimator": ["-p", "mirror:=large", "-p", "disturbance:=torque"],
}


def executable_path(exe: str) -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("scan_nodes")) / "lib" / "scan_nodes" / exe


def isolated_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def start(exe: str, args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [str(executable_path(exe)), "--ros-args", "-r", f"__node:=test_{exe}", "-p", "use_sim_time:=true", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=isolated_env(),
    )


def wait_until_spinning(name: str, proc: subprocess.Popen) -> None:
    """Wait until node ``name`` answers ``list_parameters`` (its executor spins), failing if
    ``proc`` exits first."""
    import rclpy
    from rcl_interfaces.srv import ListParameters
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = rclpy.create_node(f"probe_{name}", context=context)
        client = probe.create_client(ListParameters, f"/{name}/list_parameters")
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        answered: list[bool] = []

        def asked() -> bool:
            if proc.poll() is not None:
                out, err = proc.communicate()
                pytest.fail(f"{name} exited with {proc.returncode} before it spun: {err}")
            if client.service_is_ready():
                future = client.call_async(ListParameters.Request())
                executor.spin_until_future_complete(future, timeout_sec=1.0)
                answered.append(future.done())
            else:
                executor.spin_once(timeout_sec=0.1)
            return answered and answered[-1]

        wait_for(asked, 300.0, f"{name} to answer list_parameters")
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize("exe", sorted(EXECUTABLES))
def test_executable_resolves_like_ros2_run(exe: str) -> None:
    path = executable_path(exe)
    assert path.is_file() and os.access(path, os.X_OK), path


@pytest.mark.parametrize("exe", sorted(EXECUTABLES))
def test_executable_starts_spins_and_stops_on_sigint(exe: str, tmp_path: Path) -> None:
    args = list(EXECUTABLES[exe])
    if exe == "recorder":
        args += ["-p", f"bag_path:={tmp_path / 'bag'}"]
    proc = start(exe, args)
    try:
        wait_until_spinning(f"test_{exe}", proc)  # its graph is empty: it spins waiting for /clock
        # Its own Fast DDS files (what appears in /dev/shm meanwhile may be any process's: a node
        # another test killed, another suite's run).
        files = shm_files_locked_by({proc.pid})
        assert any(name.endswith("_el") for name in files), files
        proc.send_signal(signal.SIGINT)
        # A hang detector, not a speed bound: a clean exit takes a fraction of this.
        try:
            out, err = proc.communicate(timeout=120.0)
        except subprocess.TimeoutExpired:
            # Seen once in dozens of suites (sensor, an idle machine): say where it hung.
            pytest.fail(f"{exe} did not exit within 120 s of SIGINT; its threads:\n{threads_of(proc.pid)}")
    except BaseException:
        proc.kill()
        proc.communicate()
        raise
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    leftover = none_left_unheld(files)
    assert not leftover, f"{exe} left Fast DDS files in /dev/shm: {sorted(leftover)}"
    if exe == "recorder":
        assert (tmp_path / "bag" / "metadata.yaml").is_file()


def test_a_shutdown_while_the_node_is_starting_is_an_interruption_not_a_traceback() -> None:
    """SIGINT while a node is still being built (the controller and plant load compiled kernels
    first): rclpy's handler shuts the context down and the half-built node's next rcl call
    fails. run_node must exit 0 as for any interruption; before the fix it raised RCLError."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    from scan_nodes.nodes.common import run_node

    def starting_node() -> Node:
        node = Node("starting")
        rclpy.shutdown()  # what rclpy's SIGINT handler does
        node.create_publisher(String, "/starting/out", 10)
        return node

    assert run_node(starting_node, ["--ros-args"]) == 0


@pytest.mark.parametrize(
    "exe, args, expected",
    [
        ("controller", ["-p", "u0_v:=-3"], "u0_v"),
        ("controller", ["-p", "mirror:=medium"], "mirror"),
        ("plant", ["-p", "friction_tc_nm:=abc"], "friction_tc_nm"),
        ("plant", ["-p", "order:=4"], "order"),
        ("demand_generator", ["-p", "small.waveform:=triangle"], "small.waveform"),
        ("scan_geometry", ["-p", "range_m:=0.0"], "range_m"),
        ("recorder", [], "bag_path"),
        ("sensor", ["-p", "latency_s:=0.0015"], "latency_s"),
        ("estimator", ["-p", "disturbance:=bias"], "disturbance"),
    ],
)
def test_bad_parameter_is_refused_at_start_with_its_name(exe: str, args: list[str], expected: str) -> None:
    proc = start(exe, args)
    try:
        # A hang detector, not a speed bound: a node refuses as soon as it has read its
        # parameters, after its imports (seconds on a busy machine: 10 s was seen too short).
        out, err = proc.communicate(timeout=300.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"{exe} neither refused {args} nor exited within 300 s")
    assert proc.returncode == 2, (out, err)
    assert expected in err and "Traceback" not in err, err

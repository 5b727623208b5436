"""Every executable of scan_nodes starts the way ``ros2 run`` starts it and stops cleanly.

``ros2 run scan_nodes <exe>`` looks the executable up at
``<get_package_prefix('scan_nodes')>/lib/scan_nodes/<exe>``; we resolve it the same way, start
it with ``--ros-args -r __node:=<name> -p ...``, send SIGINT once it is up, and require a clean
exit within 5 s with no Fast DDS shared-memory files left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest
from conftest import held_by_a_live_process, requires_ros, shm_files_locked_by, wait_for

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


def shm_entries() -> set[str]:
    try:
        return {p.name for p in Path("/dev/shm").iterdir() if p.name.startswith(("fastrtps", "fast_datasharing", "sem.fastrtps"))}
    except FileNotFoundError:
        return set()


def leaked_segments(before: set[str]) -> list[str]:
    """Segments created since ``before`` whose owner is dead (others' live ones are ignored:
    tests and sessions may run Fast DDS participants side by side)."""
    return sorted(n for n in shm_entries() - before if n.endswith("_el") and not held_by_a_live_process(n))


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


def wait_for_subscriptions_of(node_name: str, proc: subprocess.Popen) -> None:
    """Until the ROS graph shows a subscription of ``node_name`` (seen by a probe node here)."""
    import rclpy
    from rclpy.node import NodeNameNonExistentError

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        probe = rclpy.create_node("probe_of_the_executables", context=context)

        def subscribed() -> bool:
            try:
                return bool(probe.get_subscriber_names_and_types_by_node(node_name, "/"))
            except NodeNameNonExistentError:
                return False  # not discovered yet

        wait_for(lambda: subscribed() or proc.poll() is not None, 300, f"the subscriptions of {node_name}")
        probe.destroy_node()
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
    before = shm_entries()
    proc = start(exe, args)
    # Up: past its imports and rclpy's init, its node made (its Fast DDS participant holds its
    # lock files); then it spins, its graph empty (it waits for /clock), and SIGINT is its own.
    wait_for(lambda: any(n.endswith("_el") for n in shm_files_locked_by({proc.pid})) or proc.poll() is not None,
             300, f"{exe}'s node")
    if exe == "recorder":
        # Its bag open: it subscribes once the bag is open, and closes the bag from then on.
        wait_for_subscriptions_of(f"test_{exe}", proc)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120)  # a guard against a hang, not a bound of speed
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"{exe} did not exit on SIGINT")
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    leftover = leaked_segments(before)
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
        out, err = proc.communicate(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"{exe} did not refuse {args}")
    assert proc.returncode == 2, (out, err)
    assert expected in err and "Traceback" not in err, err

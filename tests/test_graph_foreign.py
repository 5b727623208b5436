"""A publisher that is not the graph's, on one of its topics, fails the run naming the topic.

Defence in depth behind the isolation (test_concurrent_runs): the engine and the lockstep
coordinator check the ROS graph's publishers of every topic (``count_publishers``), and the
messages taken against the publications they counted. Each check is tested alone:

- in one process, a foreign node in the run's context publishing on ``/large/command``:
  the graph check names it; with the graph check off, the message check names it;
- a run meant to be seen (``--domain-id``), in one process and with ``--processes``, gets a
  foreign publisher process on its domain: the run fails naming ``/large/command``, says how
  many steps it completed, and its bag holds those steps;
- a ``--processes`` run on its private domain gets a foreign process that found the domain
  (read from a node's environment): the run fails the same way.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros

TOPIC = "/large/command"
SCENARIO = "section6"  # 1 ms steps


def spec(duration_s: float):
    from scan_nodes.sim.scenarios import scenario

    return scenario(SCENARIO).spec.with_overrides({}, duration_s)


INTRUDER_VOLTAGE = 5.0  # a controller at 20 V never commands it


def step_with_a_foreign_publisher(graph_check_every: int, steps: int = 40) -> tuple[int, BaseException | None, list[float]]:
    """Step the in-process graph; from step 10 a node the engine does not know publishes a
    command at every step. Returns the step that failed, the error, and the voltages the large
    plant holds or has pending then."""
    from rclpy.node import Node

    from scan_msgs.msg import MirrorCommand
    from scan_nodes.nodes.common import GRAPH_QOS
    from scan_nodes.sim.inprocess import graph_in_process

    step_ns = spec(1.0).step_ns()
    with graph_in_process(spec(1.0), graph_check_every=graph_check_every) as (executor, nodes):
        intruder = Node("intruder", context=nodes["large_plant"].context)
        try:
            pub = None
            for k in range(steps):
                if k == 10:
                    pub = intruder.create_publisher(MirrorCommand, TOPIC, GRAPH_QOS)
                if pub is not None:
                    msg = MirrorCommand(voltage=INTRUDER_VOLTAGE)
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * step_ns, 1_000_000_000)
                    pub.publish(msg)
                try:
                    executor.step(k * step_ns)
                except Exception as exc:  # noqa: BLE001 - what the test looks at
                    plant = nodes["large_plant"]
                    return k, exc, [plant._held_v, *(v for _, v in plant._pending)]
            return steps, None, []
        finally:
            intruder.destroy_node()


def test_the_engine_finds_a_foreign_publisher_in_the_ros_graph() -> None:
    from scan_nodes.sim.engine import EngineError

    k, error, _ = step_with_a_foreign_publisher(graph_check_every=16)
    assert isinstance(error, EngineError), error
    assert f"foreign publisher on {TOPIC}" in str(error) and "2 publisher(s)" in str(error), error
    assert k == 16  # the first graph check after it appeared


def test_the_engine_finds_a_foreign_message_without_the_graph_check() -> None:
    from scan_nodes.sim.engine import EngineError

    k, error, voltages = step_with_a_foreign_publisher(graph_check_every=0)
    assert isinstance(error, EngineError), error
    assert f"unexpected message on {TOPIC}" in str(error), error
    # The large plant runs every 4 ms and takes one command per step (the controller's): the
    # first foreign one it takes, at step 16, is refused before its callback sees it.
    assert k == 16, k
    assert voltages and INTRUDER_VOLTAGE not in voltages, voltages


def test_without_a_stranger_the_checks_stay_silent() -> None:
    """The checks above are not simply always failing: the same steps without the intruder."""
    from scan_nodes.sim.inprocess import graph_in_process

    step_ns = spec(1.0).step_ns()
    with graph_in_process(spec(1.0), graph_check_every=1) as (executor, _nodes):
        for k in range(40):
            executor.step(k * step_ns)
        executor.drain()


FOREIGN_PUBLISHER = """
import sys, time
import rclpy
from rclpy.node import Node
from scan_msgs.msg import MirrorCommand
from scan_nodes.nodes.common import GRAPH_QOS
rclpy.init()
node = Node("intruder")
pub = node.create_publisher(MirrorCommand, sys.argv[1], GRAPH_QOS)
print("publishing", flush=True)
try:
    while rclpy.ok():
        pub.publish(MirrorCommand(voltage=5.0))  # never commanded at 20 V
        time.sleep(0.001)
except KeyboardInterrupt:
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


def start_foreign_publisher(domain_id: int) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([sys.executable, "-c", FOREIGN_PUBLISHER, TOPIC], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "publishing", proc.communicate()
    return proc


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def visible_domain():
    """A domain id free on this machine, for a run meant to be seen (released for the run)."""
    from scan_nodes.sim.isolation import DomainReservation

    reservation = DomainReservation()
    domain_id = reservation.acquire()
    reservation.release()
    return domain_id


def assert_failed_naming_the_topic(out: str, err: str, code: int, bag: Path) -> None:
    from scan_nodes.bag import load_bag

    assert code == 1, (out, err)
    assert "done:" not in out, out
    assert f"foreign publisher on {TOPIC}" in err or f"unexpected message on {TOPIC}" in err, err
    assert "Traceback" not in err, err
    completed = next(line for line in err.splitlines() if "steps completed" in line)
    steps = int(completed.split()[0])
    data = load_bag(bag)
    # The bag holds exactly the completed steps, and says so.
    assert data.count("/clock") in (steps, steps + 1), completed
    assert f"/clock {data.count('/clock')}" in completed, completed


@pytest.mark.parametrize("processes", [False, True], ids=["in_process", "processes"])
def test_a_foreign_publisher_on_a_visible_domain_fails_the_run_naming_the_topic(
    repo: Path, tmp_path: Path, visible_domain: int, processes: bool
) -> None:
    intruder = start_foreign_publisher(visible_domain)
    bag = tmp_path / "bag"
    try:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        proc = subprocess.run([str(repo / "scanner"), "sim", "--scenario", SCENARIO, "--duration", "20",
                               "--domain-id", str(visible_domain), "--bag", str(bag), "--no-analysis",
                               *(["--processes"] if processes else [])],
                              env=env, capture_output=True, text=True, timeout=300)
    finally:
        stop(intruder)
    assert_failed_naming_the_topic(proc.stdout, proc.stderr, proc.returncode, bag)


def node_environment(root: int, node_name: str) -> dict[str, str]:
    """The environment of the process below ``root`` that runs ``node_name``."""
    from scan_nodes.sim.proctree import node_processes

    for pid in node_processes(node_name, root):
        try:
            raw = Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            continue
        return dict(item.split("=", 1) for item in raw.decode().split("\0") if "=" in item)
    return {}


def test_a_foreign_process_that_finds_a_private_domain_fails_the_run_naming_the_topic(tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.multiprocess import NodeFailure, run_in_processes

    bag = tmp_path / "bag"
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome["summary"] = run_in_processes(spec(30.0), str(bag))
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            outcome["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 120
    env: dict[str, str] = {}
    while not env.get("ROS_DOMAIN_ID") and thread.is_alive() and time.monotonic() < deadline:
        env = node_environment(os.getpid(), "large_plant")
        time.sleep(0.05)
    assert env.get("ROS_DOMAIN_ID"), outcome
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_LOCALHOST_ONLY" not in env
    # Stepping (the recorder has flushed a chunk), not still in discovery, when the intruder comes.
    while not any(f.stat().st_size > 4096 for f in bag.glob("*.mcap")) and thread.is_alive():
        time.sleep(0.05)
    intruder = start_foreign_publisher(int(env["ROS_DOMAIN_ID"]))
    try:
        thread.join(timeout=120)
    finally:
        stop(intruder)
    assert not thread.is_alive(), "the run did not end"
    error = outcome.get("error")
    assert isinstance(error, NodeFailure), outcome
    assert TOPIC in error.reason and ("foreign publisher" in error.reason or "unexpected message" in error.reason), error
    assert error.summary is not None and 0 < error.summary.steps < spec(30.0).n_steps()
    data = load_bag(bag)
    assert data.count("/clock") == error.summary.steps == error.summary.received["/clock"]


def test_scanner_sim_refuses_a_domain_id_out_of_range_in_one_line(repo: Path, tmp_path: Path) -> None:
    proc = subprocess.run([str(repo / "scanner"), "sim", "--duration", "0.01", "--domain-id", "233", "--bag",
                           str(tmp_path / "bag")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc
    assert proc.stderr.strip().splitlines()[-1] == (
        "scanner sim: --domain-id must be an integer in [0, 232] (0-101 are safe on Linux), got 233")
    assert not (tmp_path / "bag").exists()


def test_scanner_sim_refuses_a_domain_another_run_holds(repo: Path, tmp_path: Path) -> None:
    from scan_nodes.sim.isolation import DomainReservation

    with DomainReservation() as held:  # as another run of this machine holds it
        proc = subprocess.run([str(repo / "scanner"), "sim", "--duration", "0.01", "--domain-id", str(held), "--bag",
                               str(tmp_path / "bag"), "--no-analysis"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc
    assert f"ROS domain {held} is in use by another scanner run" in proc.stderr and "Traceback" not in proc.stderr

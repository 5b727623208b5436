"""Interrupted runs leave readable bags; a dead node ends a multi-process run with its name.

- SIGINT or SIGTERM to ``./scanner sim`` (the installed command, as a user runs it) stops the
  run at the end of a step: exit 130, a complete bag with ``metadata.yaml``, counts that
  agree with the number of steps done.
- SIGKILL to the recorder of a multi-process run: the run fails naming the recorder; the bag
  lost at most its unflushed last chunk, and ``./scanner bag info`` shows what ``bag repair`` recovers.
- SIGKILL to ``large_controller`` of a multi-process run: the run fails naming it (no hang),
  and the recorder closes the bag written so far.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import requires_ros

pytestmark = requires_ros

STEP_NS = 100_000  # section 7.2: 0.1 ms control, so the engine steps by 0.1 ms
DEMAND_NS = 4_000_000
PERIOD_NS = {"/clock": STEP_NS, "/large/demand": DEMAND_NS, "/small/demand": DEMAND_NS, "/scan/point": DEMAND_NS}


def period_of(topic: str) -> int:
    return PERIOD_NS.get(topic, STEP_NS)


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.05)


def assert_consecutive_prefixes(data) -> int:
    """Every topic holds its instants 0, P, 2P, ... without a gap; return the /clock count."""
    for topic in data.topics:
        stamps = data[topic]["stamp_ns"]
        assert len(stamps) > 0, topic
        np.testing.assert_array_equal(stamps, np.arange(len(stamps), dtype=np.int64) * period_of(topic), err_msg=topic)
        np.testing.assert_array_equal(data[topic]["log_time_ns"], stamps, err_msg=topic)
    return data.count("/clock")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_scanner_sim_leaves_a_complete_bag(repo: Path, tmp_path: Path, signum: int) -> None:
    from scan_nodes.bag import load_bag, load_bag_mcap

    bag = tmp_path / "bag"
    # 30 s simulated: far longer than the test waits, so the signal always lands mid-run.
    proc = subprocess.Popen([str(repo / "scanner"), "sim", "--scenario", "section7.2", "--duration", "30",
                             "--bag", str(bag), "--no-analysis"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: bag.exists() or proc.poll() is not None, 120, "the recorder to create the bag")
        assert proc.poll() is None, proc.communicate()
        time.sleep(3.0)
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (out, err)
    assert "interrupted:" in out and "Traceback" not in err, (out, err)
    assert (bag / "metadata.yaml").is_file()
    data = load_bag(bag)  # complete: no repair needed
    n = assert_consecutive_prefixes(data)
    assert n > 10
    # The run stopped at the end of a step: every topic has exactly that step's count.
    for topic in data.topics:
        assert data.count(topic) == (n - 1) * STEP_NS // period_of(topic) + 1, topic
    printed = {line.split()[0]: int(line.split()[1]) for line in out.splitlines() if line.startswith("  /")}
    assert printed == {t: data.count(t) for t in data.topics}
    assert f"{n} steps" in out
    assert {t: load_bag_mcap(bag).count(t) for t in data.topics} == printed


# --- multi-process runs with a node killed -------------------------------------------------

def children_named(node_name: str, parent: int | None = None) -> list[int]:
    """Pids of the children of ``parent`` (default this process) with ``__node:=<node_name>``."""
    me = os.getpid() if parent is None else parent
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == me and f"__node:={node_name}".encode() in cmdline:
            found.append(int(entry.name))
    return found


class BackgroundRun(threading.Thread):
    """run_in_processes in a thread; ``error`` is what it raised."""

    def __init__(self, bag: Path) -> None:
        super().__init__(daemon=True)
        self.bag = bag
        self.error: BaseException | None = None
        self.summary = None

    def run(self) -> None:
        from scan_nodes.sim.multiprocess import run_in_processes
        from scan_nodes.sim.scenarios import scenario

        try:
            self.summary = run_in_processes(scenario("section7.2").spec.with_overrides({}, 30.0), str(self.bag))
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            self.error = exc


def kill_mid_run(tmp_path: Path, victim: str) -> tuple[BackgroundRun, Path]:
    bag = tmp_path / "bag"
    run = BackgroundRun(bag)
    run.start()
    try:
        wait_for(lambda: bag.exists() or not run.is_alive(), 60, "the recorder to create the bag")
        assert run.is_alive(), run.error
        # Past discovery and stepping for over a second: the recorder has flushed a chunk.
        mcap = next(bag.glob("*.mcap"))
        wait_for(lambda: mcap.stat().st_size > 4096 or not run.is_alive(), 60, "a flushed chunk")
        time.sleep(1.0)
        pids = children_named(victim)
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        # "within a few seconds, never a hang": the coordinator notices at its next answer.
        run.join(timeout=20.0)
        assert not run.is_alive(), f"the run did not end within 20 s of killing {victim}"
    finally:
        if run.is_alive():  # do not leave our node processes behind a failed test
            for name in ("demand_generator", "large_plant", "small_plant", "large_controller",
                         "small_controller", "scan_geometry", "recorder"):
                for pid in children_named(name):
                    os.kill(pid, signal.SIGKILL)
            run.join(timeout=20.0)
    for name in ("recorder", "large_controller", "scan_geometry"):
        assert children_named(name) == [], f"{name} still running after the run ended"
    return run, bag


def test_killing_the_recorder_fails_the_run_and_bag_info_reads_what_was_flushed(tmp_path: Path, capsys) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.cli.bag import main as bag_main
    from scan_nodes.sim.multiprocess import NodeFailure

    run, bag = kill_mid_run(tmp_path, "recorder")
    assert isinstance(run.error, NodeFailure), run.error
    assert "recorder" in str(run.error)
    assert not (bag / "metadata.yaml").exists()  # killed: never closed
    capsys.readouterr()
    assert bag_main(["info", str(bag)]) == 1  # shown as bag repair would leave it: needs repair
    info = capsys.readouterr().out
    assert "/large/state" in info and "repair" in info.lower(), info
    data = load_bag(bag, repair=True)  # what bag repair recovers, read without writing
    n = assert_consecutive_prefixes(data)
    assert n > 0
    # Only a tail is lost, all topics alike: each one reaches to within a period of the end.
    last = max(int(data[t]["stamp_ns"][-1]) for t in data.topics)
    for topic in data.topics:
        assert data[topic]["stamp_ns"][-1] > last - period_of(topic) - STEP_NS, topic


@pytest.fixture(scope="module")
def controller_killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[BackgroundRun, Path]:
    return kill_mid_run(tmp_path_factory.mktemp("killed_controller"), "large_controller")


def test_killing_a_controller_fails_the_run_naming_it_and_the_bag_stays_readable(controller_killed) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.multiprocess import NodeFailure

    run, bag = controller_killed
    assert isinstance(run.error, NodeFailure), run.error
    assert "large_controller" in str(run.error)
    assert (bag / "metadata.yaml").is_file()  # the recorder was asked to close the bag
    data = load_bag(bag)
    for topic in data.topics:  # every topic: its instants 0, P, 2P, ... without a gap
        stamps = data[topic]["stamp_ns"]
        np.testing.assert_array_equal(stamps, np.arange(len(stamps), dtype=np.int64) * period_of(topic), err_msg=topic)
    n = data.count("/clock")
    assert n > 10
    # The run died inside a step: each topic has that step or the one before.
    for topic in data.topics:
        full = (n - 1) * STEP_NS // period_of(topic) + 1
        assert data.count(topic) in (full - 1, full), topic


def test_after_a_killed_controller_log_times_still_equal_the_stamps(controller_killed) -> None:
    from scan_nodes.bag import load_bag

    _run, bag = controller_killed
    data = load_bag(bag)
    for topic in data.topics:
        np.testing.assert_array_equal(data[topic]["log_time_ns"], data[topic]["stamp_ns"], err_msg=topic)


def test_scanner_sim_processes_reports_a_killed_node_in_one_line(repo: Path, tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag

    bag = tmp_path / "bag"
    proc = subprocess.Popen([str(repo / "scanner"), "sim", "--processes", "--scenario", "section7.2", "--duration", "30",
                             "--bag", str(bag), "--no-analysis"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: bag.exists() or proc.poll() is not None, 120, "the recorder to create the bag")
        # stepping (a chunk flushed), not still in discovery, when the node is killed
        wait_for(lambda: any(f.stat().st_size > 4096 for f in bag.glob("*.mcap")) or proc.poll() is not None,
                 60, "a flushed chunk")
        time.sleep(1.0)
        pids = children_named("large_controller", parent=proc.pid)  # only this run's child
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    load_bag(bag)  # readable in any case
    assert proc.returncode != 0
    assert "large_controller" in err
    assert "Traceback" not in err, err

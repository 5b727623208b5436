"""Interrupted runs leave readable bags; a dead node ends a multi-process run with its name.

- SIGINT, SIGTERM or SIGHUP (the terminal went away) to ``./scanner sim`` (the installed
  command, as a user runs it) stops the run at the end of a step: exit 128 + the signal (130,
  143, 129), also when SIGINT was ignored on entry (``&`` in a script), a complete bag
  with ``metadata.yaml``, counts that agree with the number of steps done; with
  ``--processes`` every node exits cleanly too: no ``scanner-lockstep-*`` folder and no Fast
  DDS file in ``/dev/shm`` of the run is left (SIGHUP used to kill the coordinator at once).
- SIGKILL to the recorder of a multi-process run: the run fails naming the recorder; the bag
  lost at most its unflushed last chunk, and ``./scanner bag info`` shows what ``bag repair`` recovers.
- SIGKILL to ``large_controller`` of a multi-process run: the run fails naming it (how fast is
  a benchmark's figure, not a test's), says how many steps completed and what the bag holds,
  and the recorder closes the bag written so far.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import none_left_unheld, requires_ros, shm_files_locked_by, wait_for

pytestmark = requires_ros

STEP_NS = 100_000  # section 7.2: 0.1 ms control, so the engine steps by 0.1 ms
DEMAND_NS = 4_000_000
PERIOD_NS = {"/clock": STEP_NS, "/large/demand": DEMAND_NS, "/small/demand": DEMAND_NS, "/scan/point": DEMAND_NS,
             "/joint_states": DEMAND_NS, "/scan/trail": DEMAND_NS, "/scan/ideal": 1_000_000_000}


def period_of(topic: str) -> int:
    return PERIOD_NS.get(topic, STEP_NS)


def assert_consecutive_prefixes(data) -> int:
    """Every topic holds its instants 0, P, 2P, ... without a gap; return the /clock count."""
    for topic in data.topics:
        stamps = data[topic]["stamp_ns"]
        assert len(stamps) > 0, topic
        np.testing.assert_array_equal(stamps, np.arange(len(stamps), dtype=np.int64) * period_of(topic), err_msg=topic)
        np.testing.assert_array_equal(data[topic]["log_time_ns"], stamps, err_msg=topic)
    return data.count("/clock")


def assert_complete_bag_of_whole_steps(bag: Path, out: str) -> None:
    """A closed bag (no repair needed) whose every topic holds whole steps, as printed."""
    from scan_nodes.bag import load_bag, load_bag_mcap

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


SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]
# The signals to one-process runs as a group of their own in the parallel suite: another worker
# can take them while one runs the multi-process half of this file.
ONE_PROCESS_RUNS = pytest.mark.xdist_group("interruption_one_process")


@ONE_PROCESS_RUNS
@pytest.mark.parametrize("signum", SIGNALS, ids=[s.name for s in SIGNALS])
def test_signal_during_scanner_sim_leaves_a_complete_bag(repo: Path, tmp_path: Path, signum: int) -> None:
    bag = tmp_path / "bag"
    # 30 s simulated: far longer than the test waits, so the signal always lands mid-run.
    proc = subprocess.Popen([str(repo / "scanner"), "sim", "--scenario", "section7.2", "--duration", "30",
                             "--bag", str(bag), "--no-analysis"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: bag.exists() or proc.poll() is not None, 900, "the recorder to create the bag")
        # Stepping (a chunk flushed), not still starting, when the signal comes.
        wait_for(lambda: any(f.stat().st_size > 4096 for f in bag.glob("*.mcap")) or proc.poll() is not None,
                 900, "a flushed chunk")
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signum, (out, err)
    assert "interrupted:" in out and "Traceback" not in err, (out, err)
    assert_complete_bag_of_whole_steps(bag, out)


@ONE_PROCESS_RUNS
def test_sigint_ignored_on_entry_still_stops_scanner_sim(repo: Path, tmp_path: Path) -> None:
    """Started with ``&`` from a script, a command inherits SIGINT ignored: it installs its own."""
    bag = tmp_path / "bag"
    proc = subprocess.Popen([str(repo / "scanner"), "sim", "--scenario", "section7.2", "--duration", "30",
                             "--bag", str(bag), "--no-analysis"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        wait_for(lambda: any(f.stat().st_size > 4096 for f in bag.glob("*.mcap")) or proc.poll() is not None,
                 900, "a flushed chunk")
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (out, err)
    assert_complete_bag_of_whole_steps(bag, out)


# --- multi-process runs with a node killed -------------------------------------------------

def children_named(node_name: str, parent: int | None = None) -> list[int]:
    """Pids of the processes below ``parent`` (default this process) that run node ``node_name``."""
    from scan_nodes.sim.proctree import node_processes

    return node_processes(node_name, os.getpid() if parent is None else parent)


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
        # The bag's folder is made before its file: wait for the file.
        wait_for(lambda: any(bag.glob("*.mcap")) or not run.is_alive(), 900, "the recorder to create the bag")
        assert run.is_alive(), run.error
        # Past discovery and stepping: the recorder has flushed a chunk.
        mcap = next(bag.glob("*.mcap"))
        wait_for(lambda: mcap.stat().st_size > 4096 or not run.is_alive(), 900, "a flushed chunk")
        pids = children_named(victim)
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        # The coordinator notices at its next answer; the timeout guards against a hang, it is
        # not a bound of speed (how fast is a benchmark's figure).
        run.join(timeout=120.0)
        assert not run.is_alive(), f"the run did not end after {victim} was killed"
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


def start_scanner_sim_processes(repo: Path, bag: Path) -> subprocess.Popen:
    """``./scanner sim --processes`` for 30 s, returned once it is stepping (a chunk flushed)."""
    proc = subprocess.Popen([str(repo / "scanner"), "sim", "--processes", "--scenario", "section7.2", "--duration", "30",
                             "--bag", str(bag), "--no-analysis"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: bag.exists() or proc.poll() is not None, 900, "the recorder to create the bag")
    # stepping (a chunk flushed), not still in discovery
    wait_for(lambda: any(f.stat().st_size > 4096 for f in bag.glob("*.mcap")) or proc.poll() is not None,
             900, "a flushed chunk")
    assert proc.poll() is None, proc.communicate()
    return proc


def test_scanner_sim_processes_reports_a_killed_node(repo: Path, tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag

    bag = tmp_path / "bag"
    proc = start_scanner_sim_processes(repo, bag)
    try:
        pids = children_named("large_controller", parent=proc.pid)  # only this run's child
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)  # a guard against a hang, not a bound of speed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1
    assert "Traceback" not in err, err
    assert "node large_controller died (exited with code -9)" in err, err
    data = load_bag(bag)  # closed by the recorder: no repair needed
    # "<k> of <n> steps completed (up to t = ... s simulated); bag <path> holds /clock <k>, ..."
    completed = next(line for line in err.splitlines() if "steps completed" in line)
    steps = int(completed.split()[0])
    assert completed.startswith(f"{steps} of 300001 steps completed (up to t = {(steps - 1) * STEP_NS * 1e-9:.9g} s")
    assert steps == data.count("/clock") > 10
    for topic in data.topics:
        assert f"{topic} {data.count(topic)}" in completed, (topic, completed)


# --- what a signalled --processes run leaves behind ------------------------------------------

def run_tree(root: int) -> set[int]:
    """``root`` and every process below it."""
    from scan_nodes.sim.proctree import descendants

    return {root, *descendants(root)}


def lockstep_folder_of(pids: set[int]) -> Path | None:
    for pid in pids:
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        for item in environ:
            if item.startswith(b"SCANNER_LOCKSTEP="):
                return Path(item.split(b"=", 1)[1].decode()).parent
    return None


@pytest.mark.parametrize("signum", SIGNALS, ids=[s.name for s in SIGNALS])
def test_signal_during_scanner_sim_processes_leaves_nothing_behind(repo: Path, tmp_path: Path, signum: int) -> None:
    bag = tmp_path / "bag"
    proc = start_scanner_sim_processes(repo, bag)
    try:
        tree = run_tree(proc.pid)
        assert len(tree) >= 8, tree  # the coordinator and its seven nodes
        folder = lockstep_folder_of(tree)
        assert folder is not None and folder.name.startswith("scanner-lockstep-") and folder.is_dir(), folder
        shm = shm_files_locked_by(tree)
        assert any(name.endswith("_el") for name in shm), shm
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signum, (out, err)
    assert "interrupted:" in out and "Traceback" not in err, (out, err)
    assert_complete_bag_of_whole_steps(bag, out)
    assert all(not Path(f"/proc/{pid}").exists() for pid in tree), "a process of the run is still running"
    assert not folder.exists(), f"{folder} left behind"
    left = none_left_unheld(shm)  # a port another participant is taking is not left behind
    assert left == [], f"Fast DDS files of the run left in /dev/shm: {left}"


def test_sigkill_of_a_node_leaves_no_fast_dds_file_of_it(repo: Path, tmp_path: Path) -> None:
    """A SIGKILLed node cannot remove its shared-memory files: the run does, once it has ended."""
    bag = tmp_path / "bag"
    proc = start_scanner_sim_processes(repo, bag)
    try:
        pids = children_named("large_controller", parent=proc.pid)
        assert len(pids) == 1, pids
        files = shm_files_locked_by(set(pids))
        assert any(name.endswith("_el") for name in files), files
        os.kill(pids[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)  # a guard against a hang, not a bound of speed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1 and "node large_controller died" in err, err
    # Its files (a port another participant took since is that one's: held by a live process).
    left = none_left_unheld(files, segments=True)
    assert left == [], f"Fast DDS files of the killed node left in /dev/shm, held by no process: {left}"

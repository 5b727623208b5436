"""Studies on real Dask clusters: every point exactly once, whatever happens to the run.

One small study (30 points of 0.1 s at 0.1 ms control; its summary plots one metric, not the
default five: the tests read its table, and the CLI draws the summary's figures at the end of every
study) is run straight through on a ``LocalCluster`` of two worker processes; that table is the
reference. The same study then
runs on a scheduler and a worker started as separate processes over TCP (``./scanner dask``),
with a worker SIGKILLed mid-study, and as ``./scanner study`` interrupted by SIGINT and resumed
(the same points of 0.5 s, against a reference of their own): each must give the reference table
(wall-clock columns aside), with every point once. Each
point's values are also held to the same point run in this process (runs are deterministic
across processes).
"""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import requires_ros, wait_for

pytestmark = requires_ros

STUDY = """\
description: a small study for the tests
base: sine-0.1ms-u20
duration_s: 0.1
metrics: [scan.steady.rms_m]
grid:
  large_controller.u0_v: [10, 12.5, 15, 17.5, 20]
  small_controller.u0_v: [15, 20, 25]
  friction:
    "with": {large_plant.friction_tc_nm: 0.1, small_plant.friction_tc_nm: 0.1}
    "without": {large_plant.friction_tc_nm: 0.0, small_plant.friction_tc_nm: 0.0}
"""
POINTS = 5 * 3 * 2
CLI = [sys.executable, "-m", "scan_nodes.cli.main"]


def deterministic(path: Path) -> tuple[object, list[dict]]:
    """The table's schema (with metadata) and rows without the wall-clock columns; NaN as a text,
    so that equal tables compare equal (NaN != NaN)."""
    import math

    import pyarrow.parquet as pq

    from scan_nodes.study.run import is_wall_clock

    table = pq.read_table(path)
    table = table.select([c for c in table.column_names if not is_wall_clock(c)])
    nan = lambda v: "NaN" if isinstance(v, float) and math.isnan(v) else v  # noqa: E731 -- a one-line helper of this comparison
    return table.schema, [{k: nan(v) for k, v in row.items()} for row in table.to_pylist()]


def same_table(a: Path, b: Path) -> bool:
    (schema_a, rows_a), (schema_b, rows_b) = deterministic(a), deterministic(b)
    return schema_a.equals(schema_b, check_metadata=True) and rows_a == rows_b


def rows_done(path: Path) -> int:
    import pyarrow.parquet as pq

    return pq.read_metadata(path).num_rows if path.exists() else 0


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("study") / "small.yaml"
    path.write_text(STUDY)
    return path


@pytest.fixture(scope="module")
def plan(study_file: Path):
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    return check_study(load_study(str(study_file)), "core")


@pytest.fixture(scope="module")
def reference(plan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The study straight through on a LocalCluster of 2 worker processes."""
    from scan_nodes.study.distribute import run_plan

    out = tmp_path_factory.mktemp("reference")
    outcome = run_plan(plan, out, workers=2)
    assert outcome.complete and outcome.ran == POINTS and outcome.failed == 0
    return out / "results.parquet"


def test_local_cluster_of_two_workers_runs_every_point_once(plan, reference: Path) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.run import PointTask, is_wall_clock, run_point

    rows = pq.read_table(reference).to_pylist()
    assert [r["id"] for r in rows] == [p.id for p in plan.points]
    assert {r["status"] for r in rows} == {"ok"}
    # Two points again in this process: the workers' values are the values of the point.
    for row, point in ((rows[0], plan.points[0]), (rows[-1], plan.points[-1])):
        mine = run_point(PointTask(point.id, plan.study.base, point.overrides(plan.study.fixed), plan.study.duration_s, "core"))
        for key, value in mine.items():
            if not is_wall_clock(key):
                assert row[key] == value or (value != value and row[key] != row[key]), key


def test_local_cluster_has_the_workers_asked_for() -> None:
    from scan_nodes.study.distribute import dask_client

    with dask_client(workers=2) as client:
        workers = client.scheduler_info()["workers"].values()
        assert len(workers) == 2 and all(w["nthreads"] == 1 for w in workers)
        assert len({w["host"] + str(w.get("pid", w["id"])) for w in workers}) == 2


def scheduler_address(file: Path) -> str | None:
    """The address in a scheduler file, None until the file holds it whole."""
    try:
        return json.loads(file.read_text())["address"]
    except (OSError, ValueError, KeyError):
        return None


class Cluster:
    """A ``dask scheduler`` and workers, each its own process, started with ``./scanner dask``."""

    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.processes: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        file = folder / "scheduler.json"
        self.scheduler = self._start(["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(file)], "scheduler")
        wait_for(lambda: scheduler_address(file) is not None, 60, "the scheduler's address")
        self.address = scheduler_address(file)

    def _start(self, args: list[str], name: str) -> subprocess.Popen:
        log = open(self.folder / f"{name}.log", "w")
        process = subprocess.Popen(CLI + args, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.processes.append(process)
        return process

    def add_worker(self) -> subprocess.Popen:
        n = len(self.workers)
        worker = self._start(["dask", "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                              "--name", f"w{n}"], f"worker{n}")
        self.workers.append(worker)
        return worker

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(n, timeout=120)

    def stop(self) -> None:
        # The workers first, each to its end, then the scheduler: a worker told to close while
        # its scheduler closes too waits on it (its close cancelled) until it is killed.
        for process in reversed(self.processes):
            if process.poll() is None:
                process.terminate()
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.stop()


def test_scheduler_and_worker_as_separate_processes_over_tcp(plan, reference: Path, cluster: Cluster, tmp_path: Path) -> None:
    from scan_nodes.study.distribute import run_plan

    assert cluster.address.startswith("tcp://127.0.0.1:")
    cluster.add_worker()
    cluster.wait_for_workers(1)
    outcome = run_plan(plan, tmp_path / "out", scheduler=cluster.address)
    assert outcome.complete and outcome.failed == 0
    assert same_table(tmp_path / "out" / "results.parquet", reference)


def test_a_worker_killed_mid_study_and_every_point_once(plan, reference: Path, cluster: Cluster, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.distribute import run_plan

    victim = cluster.add_worker()
    cluster.add_worker()
    cluster.wait_for_workers(2)
    seen: list[str] = []
    killed_after: list[int] = []

    def on_row(row: dict) -> None:
        seen.append(row["id"])
        if not killed_after:
            victim.send_signal(signal.SIGKILL)  # a worker with points queued and one running
            victim.wait(timeout=30)
            killed_after.append(len(seen))

    outcome = run_plan(plan, tmp_path / "out", scheduler=cluster.address, on_row=on_row)
    assert killed_after and killed_after[0] < POINTS  # the kill was mid-study
    assert outcome.complete and outcome.failed == 0
    ids = [r["id"] for r in pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()]
    assert ids == [p.id for p in plan.points]  # every point, once
    assert sorted(seen) == sorted(ids)
    assert same_table(tmp_path / "out" / "results.parquet", reference)


def test_a_lost_scheduler_stops_the_study_and_resume_completes_it(plan, reference: Path, cluster: Cluster,
                                                                  tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.distribute import run_plan

    cluster.add_worker()
    cluster.wait_for_workers(1)

    def on_row(row: dict) -> None:
        if cluster.scheduler.poll() is None:
            cluster.scheduler.send_signal(signal.SIGKILL)
            cluster.scheduler.wait(timeout=30)

    out = tmp_path / "out"
    outcome = run_plan(plan, out, scheduler=cluster.address, on_row=on_row)
    assert outcome.lost and not outcome.complete
    recorded = [r["id"] for r in pq.read_table(out / "results.parquet").to_pylist()]
    assert 1 <= len(recorded) < POINTS and len(set(recorded)) == len(recorded)

    second = Cluster(tmp_path / "second")
    try:
        second.add_worker()
        second.wait_for_workers(1)
        resumed = run_plan(plan, out, scheduler=second.address, resume=True)
    finally:
        second.stop()
    assert resumed.complete and resumed.before == len(recorded) and resumed.ran == POINTS - len(recorded)
    assert same_table(out / "results.parquet", reference)


# The studies stopped by signals (each its own ``./scanner study`` and local cluster) as a group of
# their own in the parallel suite: another worker takes them while one runs the tests above.
SIGNALLED_STUDIES = pytest.mark.xdist_group("study_dask_signals")
# Their study: the same points, of 0.5 s each (about 50 ms of a worker's time, against 10 ms at
# 0.1 s; still little beside the start of a study and its cluster, several seconds). The time
# from the first points the table shows to the last point is five times longer, so the signal
# lands mid-study on a busy machine too: at 0.1 s, a study under load had recorded all its
# points (exit 0) before the test could stop its workers, and was started again.
SIGNALLED_STUDY = STUDY.replace("duration_s: 0.1\n", "duration_s: 0.5\n")


@pytest.fixture(scope="module")
def signalled_study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("signalled") / "signalled.yaml"
    path.write_text(SIGNALLED_STUDY)
    return path


@pytest.fixture(scope="module")
def signalled_reference(signalled_study_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The signalled studies' study straight through (on one worker: runs are deterministic
    across processes, and a cluster of one starts in half the time of two)."""
    from scan_nodes.study.check import check_study
    from scan_nodes.study.distribute import run_plan
    from scan_nodes.study.spec import load_study

    out = tmp_path_factory.mktemp("signalled_reference")
    outcome = run_plan(check_study(load_study(str(signalled_study_file)), "core"), out, workers=1)
    assert outcome.complete and outcome.ran == POINTS and outcome.failed == 0
    return out / "results.parquet"


def interrupt_mid_study(run: subprocess.Popen, table: Path, send) -> tuple[str, str]:
    """Once the study has recorded points (a state, not a time; the study runs with ``--write-every
    0``, so its table shows every batch as it comes), stop its workers (SIGSTOP: no
    point can finish meanwhile, so the study is surely mid-way), ``send`` the signal, let the
    workers go on; the study's output. A study that ended first gets no signal."""
    wait_for(lambda: rows_done(table) >= 2 or run.poll() is not None, 900, "the first points")
    if run.poll() is not None:
        return run.communicate()
    from scan_nodes.sim.proctree import descendants

    workers = descendants(run.pid)  # the local cluster's workers and their helpers
    for pid in workers:
        os.kill(pid, signal.SIGSTOP)
    try:
        send()
    finally:
        for pid in workers:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    return run.communicate(timeout=120)


ATTEMPTS = 3


def signalled_mid_study(tmp_path: Path, start, send, kill) -> tuple[subprocess.Popen, str, Path]:
    """``start(out)`` a study, signal it mid-study (:func:`interrupt_mid_study`, ``send(run)``); its
    process, its stderr and its folder. The study's 30 points of 0.5 s take a few seconds in all:
    on a loaded machine this process can be held back that long between seeing the first points
    and stopping the workers, and a study that recorded every point before the signal (exit 0, a
    full table) shows nothing of the signal; that attempt is made again in a fresh folder, up to
    :data:`ATTEMPTS` times (a study that ignored its signal would fail every attempt)."""
    for attempt in range(ATTEMPTS):
        out = tmp_path / f"attempt{attempt}"
        run = start(out)
        try:
            _, stderr = interrupt_mid_study(run, out / "results.parquet", functools.partial(send, run))
        finally:
            if run.poll() is None:
                kill(run)
                run.wait()
        if not (run.returncode == 0 and rows_done(out / "results.parquet") == POINTS):
            return run, stderr, out
    pytest.fail(f"the study recorded all its points with exit 0 in {ATTEMPTS} attempts: its signal came after the "
                f"last point or was ignored; last stderr: {stderr}")


@SIGNALLED_STUDIES
def test_interrupted_study_resumed_gives_the_table_of_an_uninterrupted_one(signalled_study_file: Path,
                                                                          signalled_reference: Path,
                                                                          tmp_path: Path) -> None:
    study_file, reference = signalled_study_file, signalled_reference
    run, stderr, out = signalled_mid_study(
        tmp_path,
        lambda out: subprocess.Popen(CLI + ["study", str(study_file), "--out", str(out), "--workers", "2", "--write-every", "0"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        lambda run: run.send_signal(signal.SIGINT), lambda run: run.kill())
    table = out / "results.parquet"
    assert run.returncode == 130, stderr
    interrupted_rows = rows_done(table)
    assert 2 <= interrupted_rows < POINTS, "the study must be interrupted mid-way"
    assert "--resume" in stderr.strip().splitlines()[-1]
    assert (out / "summary.md").read_text().count("INCOMPLETE") == 1

    # The rest on one worker (a cluster of one starts in half the time of two on two cores).
    again = subprocess.run(CLI + ["study", str(study_file), "--out", str(out), "--workers", "1", "--resume"],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "from before" in again.stderr or interrupted_rows == POINTS
    assert same_table(table, reference)
    assert "complete" in (out / "summary.md").read_text()

    # Resuming a complete study runs nothing and changes nothing.
    before = table.read_bytes()
    third = subprocess.run(CLI + ["study", str(study_file), "--out", str(out), "--resume"], capture_output=True, text=True,
                           timeout=300)
    assert third.returncode == 0, third.stderr
    assert table.read_bytes() == before


@SIGNALLED_STUDIES
def test_sigint_to_the_process_group_of_a_study_started_in_the_background_stops_it(signalled_study_file: Path,
                                                                                  signalled_reference: Path,
                                                                                  tmp_path: Path) -> None:
    """``setsid ./scanner study ... &`` from a script (SIGINT ignored on entry), then SIGINT to its
    process group: the study stops with 130 and its table, whatever its workers got."""
    study_file, reference = signalled_study_file, signalled_reference
    run, stderr, out = signalled_mid_study(
        tmp_path,
        lambda out: subprocess.Popen(CLI + ["study", str(study_file), "--out", str(out), "--workers", "2", "--write-every", "0"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)),
        lambda run: os.killpg(run.pid, signal.SIGINT), lambda run: os.killpg(run.pid, signal.SIGKILL))
    table = out / "results.parquet"
    assert run.returncode == 130, stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert "interrupted:" in stderr.strip().splitlines()[-1]
    assert 2 <= rows_done(table) < POINTS
    # The rest on one worker (a cluster of one starts in half the time of two on two cores).
    again = subprocess.run(CLI + ["study", str(study_file), "--out", str(out), "--workers", "1", "--resume"],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert same_table(table, reference)


@SIGNALLED_STUDIES
def test_sigterm_stops_a_study_with_143(signalled_study_file: Path, tmp_path: Path) -> None:
    study_file = signalled_study_file
    # One worker: SIGTERM goes to the study's process, which stops its cluster whatever its size.
    run, stderr, out = signalled_mid_study(
        tmp_path,
        lambda out: subprocess.Popen(CLI + ["study", str(study_file), "--out", str(out), "--workers", "1", "--write-every", "0"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        lambda run: run.send_signal(signal.SIGTERM), lambda run: run.kill())
    table = out / "results.parquet"
    assert run.returncode == 143, stderr
    assert 2 <= rows_done(table) < POINTS and "--resume" in stderr.strip().splitlines()[-1]


def test_a_cluster_whose_workers_all_died_stops_the_study_and_resume_completes_it(plan, reference: Path,
                                                                                cluster: Cluster, tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.distribute import run_plan

    victim = cluster.add_worker()
    cluster.wait_for_workers(1)

    def on_row(row: dict) -> None:
        if victim.poll() is None:
            victim.send_signal(signal.SIGKILL)  # the only worker
            victim.wait(timeout=30)

    out = tmp_path / "out"
    # A short timeout keeps the test short; it is the option's value, not a bound the test asserts.
    outcome = run_plan(plan, out, scheduler=cluster.address, on_row=on_row, worker_timeout_s=2.0)
    assert outcome.lost is not None and "no worker for 2 s" in outcome.lost and "all 1 died" in outcome.lost, outcome
    assert not outcome.complete
    recorded = [r["id"] for r in pq.read_table(out / "results.parquet").to_pylist()]
    assert 1 <= len(recorded) < POINTS and len(set(recorded)) == len(recorded)

    cluster.add_worker()
    cluster.wait_for_workers(1)
    resumed = run_plan(plan, out, scheduler=cluster.address, resume=True)
    assert resumed.complete and resumed.before == len(recorded)
    assert same_table(out / "results.parquet", reference)


def test_a_scheduler_without_workers_ends_the_study_in_one_line(study_file: Path, cluster: Cluster,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(CLI + ["study", str(study_file), "--out", str(out), "--scheduler", cluster.address,
                                 "--worker-timeout", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("scanner study: no worker joined") and "--worker-timeout" in last, proc.stderr
    assert not (out / "results.parquet").exists()


HOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDONLY | os.O_DIRECTORY)
fcntl.flock(fd, fcntl.LOCK_EX)
print("held", flush=True)
sys.stdin.read()
"""


@pytest.mark.parametrize("resume", [False, True], ids=["new", "resume"])
def test_a_second_study_on_a_folder_in_use_is_refused_before_any_point(study_file: Path, reference: Path,
                                                                     tmp_path: Path, resume: bool) -> None:
    import shutil

    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(reference, out / "results.parquet")
    before = (out / "results.parquet").read_bytes()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)  # as a study running there holds it
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        proc = subprocess.run(CLI + ["study", str(study_file), "--out", str(out), "--workers", "1",
                                     *(["--resume"] if resume else [])], capture_output=True, text=True, timeout=300)
    finally:
        holder.communicate("")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"scanner study: {out.resolve()} is in use by another study running now; wait for it to end, or give another --out"]
    assert (out / "results.parquet").read_bytes() == before


def test_the_study_folder_lock_is_held_while_it_runs_and_reentrant(tmp_path: Path) -> None:
    from scan_nodes.study.distribute import hold_study_dir

    out = tmp_path / "out"
    with hold_study_dir(out), hold_study_dir(out):  # the CLI holds it, run_plan again
        probe = subprocess.run([sys.executable, "-c",
                                "import fcntl, os, sys\n"
                                "fd = os.open(sys.argv[1], os.O_RDONLY | os.O_DIRECTORY)\n"
                                "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
                                "except OSError:\n    sys.exit(3)\n", str(out)])
        assert probe.returncode == 3  # another process cannot take it
    with hold_study_dir(out):  # released: it can be taken again
        pass

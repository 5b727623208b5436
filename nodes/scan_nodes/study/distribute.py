"""Running a checked study's points as Dask tasks, each result written the moment it arrives.

Where the points run:

- by default on a ``distributed.LocalCluster`` of this machine: one worker process per core,
  one thread each (a point is one CPU-bound Python loop), no dashboard;
- with ``scheduler="tcp://HOST:PORT"`` on an existing Dask cluster, started with the
  ``dask scheduler`` / ``dask worker`` commands of the ``distributed`` package. Its workers need
  this project's environment (``scan_nodes`` importable, ``AMENT_PREFIX_PATH`` etc.):
  ``./scanner dask worker tcp://HOST:PORT`` starts one in it. Before submitting, every worker
  is probed for ``scan_nodes``, so a worker without it is one clear error, not a column of
  failed points.

Each point is one task (:func:`scan_nodes.study.run.run_point_packed`: its row as one pickled
value, one frame to send and read), all submitted in one message; finished points are taken in
batches as they complete, their rows fetched in one round trip, and written to the results table
at most every :data:`TABLE_WRITE_EVERY_S` while points keep arriving, at once when the study ends
or stops (see :mod:`scan_nodes.study.results`): on the local cluster the client shares the
machine's cores with the workers, so its work per point is kept small and constant. Exactly
once: the table keeps one row per id, and ``--resume`` submits only ids not in it. What can go wrong and what happens:

- a point fails: its row says so (``status: failed``), the others go on;
- a worker dies: Dask re-runs its tasks on the other workers (its ``allowed-failures``); a
  point that kills its worker every time ends as a failed row (``KilledWorker``);
- SIGINT (Ctrl-C), SIGTERM, SIGHUP: a flag the wait for points checks
  (:mod:`scan_nodes.sim.signals`, whatever the process inherited); the points running are
  cancelled and not recorded; the table holds every finished point; ``--resume`` runs the rest;
- the scheduler is lost, or the cluster has had no worker for ``worker_timeout_s`` (all died,
  or none ever joined): the study stops with one line naming it and what it has; ``--resume``
  (with a cluster again) runs the rest.

One study per results directory: :func:`hold_study_dir` takes an ``flock`` on the directory
for the whole study; a second study on it is refused before any point runs.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from scan_nodes.sim.signals import StopRequest, stop_on_signals
from scan_nodes.study import workerlog
from scan_nodes.study.check import Plan
from scan_nodes.study.errors import StudyError
from scan_nodes.study.results import ResultsTable
from scan_nodes.study.run import PointTask, run_point_packed, unpack_row

CONNECT_TIMEOUT_S = 10.0
POLL_S = 0.02
TABLE_WRITE_EVERY_S = 1.0
WATCH_S = 1.0  # between two looks at the cluster (one small RPC to the scheduler)
# A cluster without a worker for this long (all died, none joined) ends the study (--worker-timeout).
DEFAULT_WORKER_TIMEOUT_S = 30.0
# The local cluster's scheduler and nannies run in the study's process, on a core the workers
# need: what they do by the clock is made rarer.
LOCAL_CLUSTER_CONFIG = {
    # Every task goes to a worker at once (no queue in the scheduler): the scheduler runs in
    # this process, whose main thread also writes the results, so a worker waiting for its
    # next task from it would wait for that too; work stealing still evens out the load.
    "distributed.scheduler.worker-saturation": math.inf,
    # CPU and memory samples for dashboards (there are none): every 0.5 s by default, in the
    # scheduler and in each nanny; about a tenth of the event loop's time in a profile of a study.
    "distributed.admin.system-monitor.interval": "5s",
    # Each nanny's look at its worker's memory (to restart one past its limit): 0.1 s by default.
    "distributed.worker.memory.monitor-interval": "1s",
}


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _prepare_worker(local: bool) -> str:
    """Run on every worker before the points: fails where ``scan_nodes`` is missing, and loads
    what every point needs (the solver's compiled kernels, the analysis), so a worker's first
    point does not pay for it (its ``wall_s`` would be inflated by seconds).

    A worker of our own local cluster ignores SIGINT: Ctrl-C in a terminal reaches the whole
    process group, and the study (which stops the cluster itself) is the one to answer it.
    """
    import importlib
    import signal

    if local:
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the worker process's main thread: leave it
            pass
    importlib.import_module("scan_nodes.study.run")
    importlib.import_module("scan_nodes.analysis.report")
    importlib.import_module("scan_nodes.core.timeoptimal").warm_up()
    return "ok"


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None,
                worker_log: Path | None = None, *, fork_workers: bool = False) -> Iterator[Any]:
    """A ``distributed.Client``: of a new LocalCluster, or of the cluster at ``scheduler``.

    ``worker_log``: the file the local cluster's worker processes write their output to
    (:mod:`scan_nodes.study.workerlog`); without it they write to this process's terminal.
    ``fork_workers`` (with ``worker_log``): the workers are forked from a server that has loaded
    what a point needs (:func:`_forked_workers`). That server is the process's own, started with
    its first worker and kept: it is for a process that runs studies, as the study command's,
    not for one whose environment, directory or terminal change between them (a test session)."""
    import dask
    from distributed import Client, LocalCluster

    # The client's own log lines (reconnection attempts with tracebacks when a scheduler goes
    # away) would bury the study's one-line report of the same event.
    for name in ("distributed.client", "distributed.comm", "distributed.core"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler is not None:
        if "://" not in scheduler:
            raise StudyError(f"--scheduler takes an address like tcp://HOST:8786, got {scheduler!r}")
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot connect ({' '.join(str(exc).split())})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise StudyError(f"--workers must be >= 1, got {n}")
    # No dashboard; the scheduler's small HTTP server (health, metrics) on a free local port, so
    # that several studies (or another Dask cluster on 8787) never collide.
    cluster = None
    # The scheduler and the nannies run in this process (the workers in their own, see worker_log).
    shutdown_logs = [logging.getLogger(name) for name in ("distributed.scheduler", "distributed.nanny")]
    levels = [log.level for log in shutdown_logs]
    to_log: dict[str, Any] = {} if worker_log is None else {
        "preload": [workerlog.__name__], "env": {workerlog.WORKER_LOG_ENV: str(worker_log)}}
    forked = _forked_workers() if fork_workers and worker_log is not None else {}
    # For the cluster's whole life: a nanny restarting a worker starts it the same way.
    with dask.config.set({**LOCAL_CLUSTER_CONFIG, **forked}):
        try:
            with _sigint_blocked_for_workers():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                       scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                       silence_logs=logging.ERROR, **to_log)
            client = Client(cluster)
            try:
                yield client
            finally:
                # The shutdown this study begins is not news to its user: tasks cancelled at a
                # stop may still finish meanwhile, and the scheduler then logs a CRITICAL
                # traceback per message it can no longer send to the client that left, hundreds
                # of lines after Ctrl-C (once enough to fill a pipe); a nanny whose worker ends
                # before it logs the failure to unregister it from the scheduler already closed,
                # with a traceback.
                for log in shutdown_logs:
                    log.setLevel(logging.CRITICAL + 1)
                client.close()
        finally:
            if cluster is not None:
                cluster.close()
            for log, level in zip(shutdown_logs, levels, strict=True):
                log.setLevel(level)


# Loaded by the server the local workers are forked from (see _forked_workers).
FORKSERVER_PRELOAD = ("distributed", "scan_nodes.study.forkserver")


def _forked_workers() -> dict[str, str]:
    """The configuration that has the local cluster's workers forked from a server that has
    loaded what a point needs (:mod:`scan_nodes.study.forkserver`) instead of each started afresh;
    empty (workers spawned, Dask's default) where that cannot be had.

    distributed sets the forkserver's preload itself, once (to its own dependencies, imported
    into this process first), unless told it is set: its flag is private, so without it the
    workers are spawned as before."""
    import multiprocessing

    if not sys.platform.startswith("linux") or "forkserver" not in multiprocessing.get_all_start_methods():
        return {}
    import distributed.utils

    if getattr(distributed.utils, "_forkserver_preload_set", None) is None:
        return {}
    if not distributed.utils._forkserver_preload_set:
        multiprocessing.get_context("forkserver").set_forkserver_preload(list(FORKSERVER_PRELOAD))
        distributed.utils._forkserver_preload_set = True
    return {"distributed.worker.multiprocessing-method": "forkserver"}


@contextmanager
def _sigint_blocked_for_workers() -> Iterator[None]:
    """SIGINT blocked while the local cluster starts: its event-loop thread, and the worker
    processes it spawns (now and when a nanny restarts one), inherit the mask, so Ctrl-C in a
    terminal (the whole process group) reaches the study, which stops the cluster itself, and
    not its workers. A SIGINT meanwhile is delivered to this thread when the block ends."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


_held_dirs: dict[Path, tuple[int, int]] = {}  # directory -> (descriptor, holds) in this process


@contextmanager
def hold_study_dir(out_dir: str | Path) -> Iterator[Path]:
    """An ``flock`` on the results directory for the block: one study per directory.

    Re-entrant within a process (the CLI holds it, :func:`run_plan` again); the kernel drops it
    when the process ends, however it ends. Raises :class:`StudyError` when another study holds it.
    """
    import errno
    import fcntl

    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if out in _held_dirs:
        fd, holds = _held_dirs[out]
        _held_dirs[out] = (fd, holds + 1)
    else:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StudyError(f"{out} is in use by another study running now; wait for it to end, "
                                 "or give another --out") from None
            raise StudyError(f"cannot lock {out}: {exc.strerror}") from None
        _held_dirs[out] = (fd, 1)
    try:
        yield out
    finally:
        fd, holds = _held_dirs[out]
        if holds > 1:
            _held_dirs[out] = (fd, holds - 1)
        else:
            del _held_dirs[out]
            os.close(fd)  # the only descriptor: the flock goes with it


class ClusterWatch:
    """Looks at the cluster every :data:`WATCH_S`: why the study cannot go on, or None.

    Gone: the client lost its scheduler (closed, or reconnecting for longer than ``timeout_s``),
    or the cluster has had no worker for ``timeout_s`` (all workers died or left).
    """

    def __init__(self, client: Any, timeout_s: float, where: str) -> None:
        self.client, self.timeout_s, self.where = client, timeout_s, where
        self._next = 0.0
        self._no_workers_since: float | None = None
        self._unreachable_since: float | None = None
        self.seen_workers = 0

    def problem(self) -> str | None:
        now = time.monotonic()
        if now < self._next:
            return None
        self._next = now + WATCH_S
        status = self.client.status
        if status not in ("running", "connecting"):
            return f"the scheduler of {self.where} is gone (the client is {status})"
        if status == "connecting":
            self._unreachable_since = self._unreachable_since or now
            if now - self._unreachable_since >= self.timeout_s:
                return f"the scheduler of {self.where} has not answered for {self.timeout_s:g} s"
            return None
        self._unreachable_since = None
        try:
            n = int(self.client.scheduler_info(n_workers=0).get("n_workers", 0))
        except (OSError, TimeoutError):
            return None  # a broken connection shows in the status at the next look
        if n:
            self.seen_workers = max(self.seen_workers, n)
            self._no_workers_since = None
            return None
        self._no_workers_since = self._no_workers_since or now
        if now - self._no_workers_since < self.timeout_s:
            return None
        gone = f" (all {self.seen_workers} died or left)" if self.seen_workers else ""
        return f"{self.where} has had no worker for {self.timeout_s:g} s{gone} (--worker-timeout)"


def _check_workers(client: Any, scheduler: str | None, stream: TextIO, stop: StopRequest,
                   timeout_s: float) -> bool:
    """Wait for a worker (at most ``timeout_s``) and prepare every one; False when a signal came first."""
    if scheduler is not None and not client.scheduler_info().get("workers"):
        print(f"waiting for a worker to join {scheduler} (start one with: ./scanner dask worker {scheduler})",
              file=stream, flush=True)
        deadline = time.monotonic() + timeout_s
        while not client.scheduler_info(n_workers=0).get("n_workers"):
            if stop.requested:
                return False
            if time.monotonic() > deadline:
                raise StudyError(f"no worker joined {scheduler} within {timeout_s:g} s (--worker-timeout); "
                                 f"start one with: ./scanner dask worker {scheduler}")
            time.sleep(POLL_S * 5)
    answers = client.run(_prepare_worker, scheduler is None, on_error="return")
    bad = {w: a for w, a in answers.items() if a != "ok"}
    if bad:
        worker, error = next(iter(bad.items()))
        raise StudyError(f"worker {worker} cannot run study points ({type(error).__name__}: {error}); "
                         "start workers in the project's environment: ./scanner dask worker ADDRESS")
    return not stop.requested


class Progress:
    """Points done, failed and the estimated time left, on one line of ``stream``."""

    WIDTH = 24

    def __init__(self, total: int, before: int, stream: TextIO, every_s: float = 10.0) -> None:
        self.total, self.before, self.stream = total, before, stream
        self.start = time.monotonic()
        self.tty = getattr(stream, "isatty", lambda: False)()
        self.every_s = every_s
        self._last = -float("inf")
        self._shown: tuple[int, int] | None = None
        self.done = before
        self.failed = 0

    def update(self, done: int, failed: int, force: bool = False) -> None:
        self.done, self.failed = done, failed
        now = time.monotonic()
        if not (self.tty or force or now - self._last >= self.every_s) or (not self.tty and self._shown == (done, failed)):
            return
        self._last, self._shown = now, (done, failed)
        elapsed = now - self.start
        ran = done - self.before
        left = self.total - done
        eta = f"about {_clock(elapsed / ran * left)} left" if ran and left else ("done" if not left else "estimating")
        filled = int(self.WIDTH * done / max(self.total, 1))
        bar = "#" * filled + "." * (self.WIDTH - filled)
        line = (f"[{bar}] {done}/{self.total} points ({failed} failed"
                + (f", {self.before} from before" if self.before else "") + f"), {_clock(elapsed)} elapsed, {eta}")
        print(("\r" + line + "\033[K") if self.tty else line, end="" if self.tty else "\n", file=self.stream, flush=True)

    def close(self) -> None:
        self.update(self.done, self.failed, force=True)
        if self.tty:
            print(file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


@dataclass
class Outcome:
    """How a call of :func:`run_plan` ended."""

    total: int
    before: int  # points already in the table (resume)
    ran: int  # points recorded by this call
    failed: int  # failed rows in the table
    wall_s: float  # the whole call: cluster start, worker preparation, points
    points_wall_s: float = 0.0  # from the points' submission to the last one recorded
    interrupted: bool = False
    lost: str | None = None  # why the cluster was lost, when it was

    @property
    def complete(self) -> bool:
        return self.before + self.ran == self.total


def results_table(plan: Plan, out_dir: Path, resume: bool, write_every_s: float = 0.0) -> ResultsTable:
    """The study's results table in ``out_dir`` (existing rows loaded when resuming)."""
    study = plan.study
    labels = [a.name for a in study.grid if a.named]
    meta = {"name": study.name, "source": study.source, "base": study.base, "duration_s": plan.base_duration_s,
            "engine": plan.engine, "points": len(plan.points), "fingerprint": plan.fingerprint}
    return ResultsTable(out_dir / "results.parquet", leading=labels + list(study.parameters),
                        order={p.id: p.index for p in plan.points}, metadata=meta, resume=resume,
                        write_every_s=write_every_s)


def _leading_values(plan: Plan) -> dict[str, dict[str, Any]]:
    return {p.id: {**p.labels, **p.values} for p in plan.points}


def run_plan(plan: Plan, out_dir: str | Path, *, scheduler: str | None = None, workers: int | None = None,
             resume: bool = False, stream: TextIO | None = None,
             on_row: Callable[[dict[str, Any]], None] | None = None,
             worker_timeout_s: float = DEFAULT_WORKER_TIMEOUT_S,
             write_every_s: float = TABLE_WRITE_EVERY_S, fork_workers: bool = False) -> Outcome:
    """Run every point of ``plan`` not yet in ``out_dir/results.parquet``; see the module docstring.

    ``write_every_s``: the table is rewritten at most that often while points arrive (0: after
    every batch), and at once when the study ends or stops. ``fork_workers``: see
    :func:`dask_client` (the study command's choice)."""
    stream = sys.stderr if stream is None else stream
    if not worker_timeout_s > 0:
        raise StudyError(f"--worker-timeout must be > 0 s, got {worker_timeout_s:g}")
    start = time.monotonic()
    with stop_on_signals() as stop, hold_study_dir(out_dir) as out, results_table(plan, out, resume, write_every_s) as table:
        done = table.done_ids
        todo = [p for p in plan.points if p.id not in done]
        failed = table.failed
        outcome = Outcome(len(plan.points), len(done), 0, failed, 0.0)
        if not todo or stop.requested:
            outcome.interrupted = bool(todo)
            outcome.wall_s = time.monotonic() - start
            return outcome
        leading = _leading_values(plan)
        bags = str(out / "bags") if plan.engine == "graph" else None
        tag = hashlib.sha256(f"{plan.fingerprint}{out}".encode()).hexdigest()[:10]
        log = out / workerlog.WORKER_LOG_NAME if scheduler is None else None
        with dask_client(scheduler, workers, log, fork_workers=fork_workers) as client:
            if not _check_workers(client, scheduler, stream, stop, worker_timeout_s):
                outcome.interrupted = True
            else:
                where = scheduler or "the local cluster"
                _run_points(plan, todo, client, table, outcome, stop, ClusterWatch(client, worker_timeout_s, where),
                            leading, bags, tag, stream, on_row)
    outcome.wall_s = time.monotonic() - start
    return outcome


def _fetch(client: Any, batch: list[Any], give_up: Callable[[], str | None] = lambda: None) -> dict[Any, dict[str, Any]]:
    """The rows of the batch's successful futures, in one round trip (each ``future.result()``
    would be one); the others (errors, lost data) are left to :func:`_row_of`.

    The gather runs in a thread of its own while this one looks at ``give_up`` every
    :data:`WATCH_S`: a result that lived on a worker that died meanwhile is computed again,
    which never happens without workers, and ``Client.gather`` has no timeout. Given up, the
    batch goes to :func:`_row_of`, which gives up at once for the same reason; the abandoned
    gather ends with the client."""
    finished = [f for f in batch if f.status == "finished"]
    if len(finished) < 2:
        return {}
    import asyncio
    import concurrent.futures
    import threading

    box: dict[str, Any] = {}

    def gather() -> None:
        try:
            box["rows"] = client.gather(finished)
        except (OSError, TimeoutError, KeyError, asyncio.CancelledError, concurrent.futures.CancelledError):
            pass  # a worker's data lost meanwhile, the cluster gone: :func:`_row_of`, one future at a time

    thread = threading.Thread(target=gather, name="scanner-study-gather", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(WATCH_S)
        if thread.is_alive() and give_up():
            return {}
    rows = box.get("rows")
    return {} if rows is None else {future: unpack_row(packed) for future, packed in zip(finished, rows, strict=True)}


def _run_points(plan: Plan, todo: list[Any], client: Any, table: ResultsTable, outcome: Outcome, stop: StopRequest,
                watch: ClusterWatch, leading: dict[str, dict[str, Any]], bags: str | None, tag: str, stream: TextIO,
                on_row: Callable[[dict[str, Any]], None] | None) -> None:
    """Submit ``todo``, record each batch of finished points at once, until all are in, a signal
    comes (``outcome.interrupted``) or the cluster is lost (``outcome.lost``)."""
    from distributed import as_completed

    progress = Progress(len(plan.points), outcome.before, stream)
    progress.update(outcome.before, outcome.failed, force=True)
    tasks = [PointTask(p.id, plan.study.base, p.overrides(plan.study.fixed), plan.study.duration_s, plan.engine, bags)
             for p in todo]
    submitted = time.monotonic()  # the workers start on the first points while the rest are sent
    # One message for every task (one submit each was one message, and one graph update in the
    # scheduler, each).
    futures = dict(zip(client.map(run_point_packed, tasks, key=[f"scanner-study-{tag}-{p.id}" for p in todo]), todo,
                       strict=True))
    pending = as_completed(list(futures))

    def give_up() -> str | None:
        return "interrupted" if stop.requested else watch.problem()

    try:
        while not pending.is_empty():
            if stop.requested:
                outcome.interrupted = True
                break
            batch = pending.next_batch(block=False)
            if not batch:
                outcome.lost = watch.problem()
                if outcome.lost:
                    break
                time.sleep(POLL_S)
                continue
            rows = []
            fetched = _fetch(client, batch, give_up)
            try:
                for future in batch:
                    if stop.requested:  # the rest of the batch is run again by --resume
                        outcome.interrupted = True
                        break
                    point = futures[future]
                    try:
                        row = fetched[future] if future in fetched else _row_of(future, point, give_up)
                    except _GaveUp as exc:
                        outcome.interrupted = stop.requested
                        outcome.lost = None if stop.requested else exc.reason
                        break
                    del futures[future]
                    if row is None:  # the cluster is gone: stop with what is recorded
                        outcome.lost = "the scheduler connection was lost"
                        break
                    rows.append({**row, **leading[point.id]})
            finally:  # the batch's finished points are kept whatever comes next
                outcome.ran += table.add(rows)
            outcome.failed = table.failed
            for r in rows:
                if on_row is not None:
                    on_row(r)
            progress.update(outcome.before + outcome.ran, outcome.failed)
            outcome.points_wall_s = time.monotonic() - submitted
            if outcome.lost or outcome.interrupted:
                break
        table.flush()  # the last rows, before the points' time is taken
        outcome.points_wall_s = time.monotonic() - submitted
    finally:
        progress.close()
        if futures and client.status == "running":
            try:
                client.cancel(list(futures))
            except (OSError, TimeoutError):
                pass  # the scheduler went away meanwhile: nothing left to cancel


class _GaveUp(Exception):
    """Waiting for a result was given up: a signal came, or the cluster is gone (``reason``)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _result(future: Any, give_up: Callable[[], str | None]) -> Any:
    """``future.result()``, looking at ``give_up`` every :data:`WATCH_S` while it waits: a result
    that lived on a worker that died is computed again, which never happens without workers."""
    while True:
        try:
            return future.result(timeout=WATCH_S)
        except TimeoutError:  # still computing, or fetching on a busy machine: wait on
            reason = give_up()
            if reason:
                raise _GaveUp(reason) from None


def _row_of(future: Any, point: Any, give_up: Callable[[], str | None] = lambda: None) -> dict[str, Any] | None:
    """The row a finished future stands for; ``None`` when its result was lost with the cluster.

    Raises :class:`_GaveUp` when ``give_up`` says so while the result is computed again."""
    import asyncio
    import concurrent.futures

    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    if future.cancelled():
        return None
    try:
        return unpack_row(_result(future, give_up))
    except _GaveUp:
        raise
    except KilledWorker as exc:
        return {"id": point.id, "status": "failed", "wall_s": None,
                "error": f"KilledWorker: the point's worker died every time it ran it ({' '.join(str(exc).split())})"}
    except (CommClosedError, OSError, TimeoutError, asyncio.CancelledError, concurrent.futures.CancelledError):
        return None  # the connection to the scheduler broke while fetching the result
    except Exception as exc:
        # run_point never raises: this is a worker that could not even take the task.
        raise StudyError(f"point {point.id} could not run on its worker ({type(exc).__name__}: {exc}); "
                         "check the workers' environment (./scanner dask worker ADDRESS)") from None

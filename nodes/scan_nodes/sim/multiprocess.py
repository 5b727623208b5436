"""Run the graph as separate processes, each node its installed executable, in lockstep.

Each node is started as ``ros2 run scan_nodes <exe> --ros-args ...`` would start it (the
executable found through ``ament_index_python``), on a ROS domain reserved for this run (no
other run on the machine holds it at the same time), discovery limited to this host, and the
user's discovery settings removed from the nodes' environment (:mod:`scan_nodes.sim.isolation`);
a run meant to be seen from outside names its domain (``domain_id``). The coordinator (this process) publishes ``/clock`` and steps the nodes through the
protocol of :mod:`scan_nodes.sim.lockstep` so that the recorded values equal the in-process
run's (:mod:`scan_nodes.sim.engine`): in a step, a node sees what the nodes before it in
:data:`~scan_nodes.sim.graph.NODE_ORDER` published in that step, and the rest one step later.

What makes it fast, each without changing what a node sees:

- A node with timers is stepped only when one of them is due (it reports when, in its
  answer). The in-process engine delivers such a node's messages only then, too; a node not
  stepped simply gets a later clock jump (rcl timers drop missed periods, never fire twice).
- Steps are sent in windows of ``PIPELINE_STEPS``, every due node getting all its steps of
  the window at once, each with the message counts it must wait for predicted from the
  schedule: every node publishes exactly one message per topic when its timer fires (a
  controller once it has a state and a demand, which it has from t = 0). A node starts a
  step as soon as its inputs are in, so plants and controllers pipeline through the window
  without a round trip to this process per step. The answers are checked against the
  prediction step by step (:func:`commit`), and a mismatch ends the run naming the node.
- A sink (a node whose output nobody subscribes to: the recorder) is given the steps of a
  window once every other node has answered them, with exact counts, and may still be
  working on them while the graph runs the next window: it records on the other core. It
  takes each topic only up to its step's count, so its log times equal the stamps; after a
  failure it is given every step all nodes completed, and what was published in steps the
  run did not complete is left out of the bag.
- ``/clock`` is data only for the nodes that subscribe to it (the workers' clocks are set by
  their steps): when only sinks do, a batch's ``/clock`` messages are published together
  just before the batch is sent, off the critical path.
- The stepped nodes are pinned to the CPUs in turn (:func:`spread_over_cpus`); workers wait
  for the coordinator in ``poll`` (see :meth:`LineChannel.fill`), and the coordinator reads
  every answer that is in once it wakes.

Defence in depth: the coordinator knows how many messages each topic gets in each step and
checks every answer against it; each worker checks that the messages it takes carry the
publication sequence numbers of the topic's one publisher (a foreign message does not); and
every window the coordinator asks the ROS graph how many publishers each topic has
(``count_publishers``). A foreign publisher or message ends the run naming the topic.

A node that dies (the coordinator waits on a pidfd of each node, so a death wakes it at once),
or does not answer within ``answer_timeout_s``, ends the run with an error naming it; the
other nodes give up waiting for its messages when the coordinator tells them to close, and the
recorder closes its bag with every step all nodes completed, so what was recorded stays
readable. A failed run raises :class:`NodeFailure` with the steps completed and what the bag
holds. SIGINT, SIGTERM and SIGHUP stop the run at the end of a window; every node exits
cleanly (no Fast DDS files left in ``/dev/shm``) and the socket folder is removed.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from scan_nodes.sim.graph import NODE_NAMES, NODE_ORDER, GraphSpec
from scan_nodes.sim.inprocess import RunFailure, RunSummary, _stop_on_signals, completed_summary
from scan_nodes.sim.isolation import DomainReservation, process_environment, run_environment, user_domain_id
from scan_nodes.sim.launch_plan import launch_plan
from scan_nodes.sim.lockstep import (
    LOCKSTEP_ENV,
    LineChannel,
    LockstepError,
    format_counts,
    parse_counts,
    reduce_timer_slack,
)

# A sink (the recorder) is sent its steps in batches, one wake-up each, and may still be working
# on one batch while the graph runs the next: the messages wait in its DDS queue (1000 deep).
PIPELINE_STEPS = 32  # steps sent to the graph's nodes at once; with the recorder up to two windows
# behind, a topic has at most 3 x 32 messages unacknowledged, well inside the history of 1000
_SLICE_S = 0.25  # waits are cut into slices to check that every node is still alive
_CLOSE_TIMEOUT_S = 5.0  # a node asked to close that has not exited by then is interrupted


class NodeFailure(RunFailure):
    """A node process died, failed, stopped answering, or the graph got a foreign publisher."""


def spread_over_cpus(workers: list[_Worker]) -> None:
    """Pin the stepped nodes, every thread of each, to the CPUs in turn, in graph order.

    Left to the scheduler, the nodes of a step and their DDS threads wander between the
    CPUs and wake each other wherever they last ran; pinned in turn, the nodes that work at
    once in a step (the two plants, then the two controllers) run side by side, each
    controller where its plant's state arrives (on two cores, 0.1 ms steps: about a third
    faster).
    The coordinator and the sinks are left free to fill the gaps."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux: nothing to pin
        return
    if len(cpus) < 2:
        return
    for i, w in enumerate(workers):
        cpu = {cpus[i % len(cpus)]}
        try:
            threads = os.listdir(f"/proc/{w.proc.pid}/task")
        except OSError:
            continue
        for tid in threads:
            try:
                os.sched_setaffinity(int(tid), cpu)
            except OSError:  # a thread that just ended
                pass


def executable_path(exe: str) -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("scan_nodes")) / "lib" / "scan_nodes" / exe


class _Worker:
    def __init__(self, name: str, proc: subprocess.Popen) -> None:
        self.name = name
        self.proc = proc
        self.channel: LineChannel | None = None
        self.subscribes: list[str] = []
        self.publishes: list[str] = []
        self.sink = False
        self.next_due_ns: int | None = 0  # every node runs at the first step; None: every step
        self.outstanding = 0  # steps sent and not yet answered
        self.reply: str | None = None
        self.replies: list[str] = []  # answers to steps not yet committed (graph nodes)
        self.batch: list[str] = []  # steps not sent yet
        self.last_heard = 0.0  # time.monotonic() of the last answer (or of the first pending step)
        try:  # readable once the process has ended: a death wakes the coordinator's select
            self.pidfd: int | None = os.pidfd_open(proc.pid)
        except (AttributeError, OSError):  # not Linux >= 5.3: the wait slices find it
            self.pidfd = None

    def close_pidfd(self) -> None:
        fd, self.pidfd = self.pidfd, None
        if fd is not None:
            os.close(fd)

    def describe_exit(self) -> str:
        try:  # a process that just died may not be reaped yet
            code = self.proc.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            return "is running"
        err = ""
        if self.proc.stderr is not None:
            try:
                err = self.proc.stderr.read().decode(errors="replace").strip().splitlines()[-1:]
                err = f": {err[0]}" if err else ""
            except Exception:
                err = ""
        return f"exited with code {code}{err}"


def run_in_processes(
    spec: GraphSpec,
    bag_path: str | None,
    *,
    progress: Callable[[float, float, float], None] | None = None,
    answer_timeout_s: float = 5.0,
    start_timeout_s: float = 30.0,
    progress_every_s: float = 0.5,
    domain_id: int | None = None,
) -> RunSummary:
    """Run ``spec`` with every node in its own process; see the module docstring.

    ``domain_id``: run visibly on that ROS domain with the user's discovery settings (default:
    a reserved private domain, discovery limited to this host). Raises :class:`NodeFailure`
    (with what completed and what the bag holds) if a node fails, and
    :class:`~scan_nodes.sim.isolation.IsolationError` if no domain can be reserved.
    """
    # Held for the whole run: no other run of this project on the machine takes this domain.
    reservation = DomainReservation(domain_id, avoid=user_domain_id(os.environ))
    domain = reservation.acquire()
    exit_codes: dict[str, int | None] = {}  # of the nodes, filled as they exit
    try:
        env = run_environment(os.environ, domain_id=domain, explicit=domain_id is not None, discovery_range="LOCALHOST")
        # The coordinator's own participant is on the same domain with the same settings.
        with process_environment(env):
            return _run(spec, bag_path, domain, env, progress=progress, answer_timeout_s=answer_timeout_s,
                        start_timeout_s=start_timeout_s, progress_every_s=progress_every_s,
                        keepalive=reservation.touch, exit_codes=exit_codes)
    finally:
        # A node that did not exit by itself with 0 (killed) may still be announced on the domain.
        reservation.release(clean=all(code == 0 for code in exit_codes.values()))


def _run(
    spec: GraphSpec,
    bag_path: str | None,
    domain: int,
    env: dict[str, str],
    *,
    progress: Callable[[float, float, float], None] | None,
    answer_timeout_s: float,
    start_timeout_s: float,
    progress_every_s: float,
    keepalive: Callable[[], None],
    exit_codes: dict[str, int | None],
) -> RunSummary:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from scan_nodes.nodes.common import GRAPH_QOS
    from scan_nodes.nodes.fastcdr import codec

    CLOCK = codec(Clock)

    step_ns, n_steps = spec.step_ns(), spec.n_steps()
    reduce_timer_slack()
    env = dict(env)
    sock_dir = tempfile.mkdtemp(prefix="scanner-lockstep-")
    sock_path = os.path.join(sock_dir, "coordinator.sock")
    env[LOCKSTEP_ENV] = sock_path
    workers: dict[str, _Worker] = {}
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    context = Context()
    clock_node = None
    summary = RunSummary(steps=0, simulated_s=0.0, wall_s=0.0, bag_path=bag_path)
    sinks: list[_Worker] = []
    totals: dict[str, int] = {"/clock": 0}
    publishers: dict[str, int] = {}  # topic -> publishers in the graph (one each, checked)
    current_ns = 0
    completed = 0  # steps every node answered (committed)
    start = time.perf_counter()
    commit: Callable[[], None] | None = None  # counts the answered steps (set once stepping starts)

    def fail(worker: _Worker, what: str) -> NodeFailure:
        return NodeFailure(f"node {worker.name} {what} ({worker.describe_exit()})")

    def ask(worker: _Worker, line: str) -> None:
        try:
            worker.channel.send(line)
        except OSError:
            raise fail(worker, "is gone") from None

    clock_pending: list[int] = []  # /clock stamps counted in ``totals`` but not yet published

    def publish_clock(t_ns: int, *, now: bool) -> None:
        totals["/clock"] += 1
        clock_pending.append(t_ns)
        if now:
            flush_clock()

    def flush_clock() -> None:
        for t_ns in clock_pending:
            clock_pub.publish(CLOCK.encode(divmod(t_ns, 1_000_000_000)))
        clock_pending.clear()

    def send_batch(worker: _Worker) -> None:
        flush_clock()  # a sink's steps count on the /clock messages of those steps
        if not worker.batch:
            return
        if worker.outstanding == 0:
            worker.last_heard = time.monotonic()
        worker.outstanding += len(worker.batch)
        lines, worker.batch = "".join(worker.batch), []
        try:
            worker.channel.send_raw(lines.encode())
        except OSError:
            raise fail(worker, "is gone") from None

    def check_alive() -> None:
        for w in workers.values():
            if w.proc.poll() is not None:
                raise fail(w, "died")

    def check_graph() -> None:
        """A publisher on a topic of the graph that is not the graph's own: fail, naming it."""
        for topic, ours in publishers.items():
            found = clock_node.count_publishers(topic)
            if found > ours:
                raise NodeFailure(
                    f"foreign publisher on {topic}: the ROS graph of domain {domain} shows {found} "
                    f"publisher(s), the run has {ours}"
                )

    def handle(worker: _Worker, reply: str) -> None:
        if reply.startswith("E "):
            raise fail(worker, f"failed: {reply[2:]}")
        worker.outstanding -= 1
        worker.last_heard = time.monotonic()
        worker.reply = reply
        if not worker.sink:
            worker.replies.append(reply)

    def fill(worker: _Worker) -> None:
        try:
            worker.channel.fill()
        except (LockstepError, OSError):
            raise fail(worker, "died") from None

    pidfds: list[int] = []  # of every node: readable when it has ended

    def pump(waiting: list[_Worker], timeout: float, *, sink_lag: int | None = None) -> None:
        """Read answers until every worker of ``waiting`` has answered (and, with ``sink_lag``,
        until no sink is more than that many steps behind); answers of sinks are taken as
        they come.

        It sleeps on the socket of the node expected to answer last (the last in graph order:
        the earlier ones have answered by then), so that a step costs this process one
        wake-up, not one per node, and on every node's pidfd, so that a node that dies while
        another one waits for its messages is named at once. Every slice it also hears the
        others (a node that failed says so)."""
        started = time.monotonic()
        while True:
            for w in (*waiting, *sinks):  # complete lines already read
                while w.outstanding > 0 and w.channel.has_line():
                    handle(w, w.channel.recv())
            waiting = [w for w in waiting if w.outstanding > 0]
            lagging = [w for w in sinks if sink_lag is not None and w.outstanding > sink_lag]
            if not waiting and not lagging:
                return
            target = (waiting or lagging)[-1]
            ready, _, _ = select.select([target.channel.sock, *pidfds], [], [], _SLICE_S)
            if len(ready) > (target.channel.sock in ready):  # a node ended
                check_alive()
            others = {w.channel.sock: w for w in (*waiting, *sinks) if w.outstanding > 0 and w is not target}
            if others:  # the earlier nodes have mostly answered by now: read them all at once
                for sock in select.select(list(others), [], [], 0)[0]:
                    fill(others[sock])
            if target.channel.sock in ready:
                fill(target)
                continue
            check_alive()
            now = time.monotonic()
            for w in (*waiting, *lagging):
                if w.outstanding > 0 and now - max(started, w.last_heard) > timeout:
                    raise fail(w, f"did not answer within {timeout:g} s") from None

    def answer(worker: _Worker, timeout: float) -> str:
        worker.outstanding += 1
        pump([worker], timeout)
        return worker.reply

    failure: BaseException | None = None
    try:
        server.bind(sock_path)
        server.listen(len(NODE_ORDER))
        rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        clock_node = Node("sim_clock", context=context)
        clock_pub = clock_node.create_publisher(Clock, "/clock", GRAPH_QOS)
        with _stop_on_signals() as stop:
            for node in launch_plan(spec, bag_path):  # the nodes the launch file starts too
                cmd = [str(executable_path(node.executable)), *node.arguments, "--disable-external-lib-logs"]
                proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, start_new_session=True)
                workers[node.name] = _Worker(node.name, proc)
            pidfds[:] = [w.pidfd for w in workers.values() if w.pidfd is not None]
            # Each worker connects and says who it is.
            server.settimeout(0.2)
            deadline = time.monotonic() + start_timeout_s
            pending = set(workers)
            while pending:
                for name in list(pending):
                    if workers[name].proc.poll() is not None:
                        raise fail(workers[name], "did not start")
                if time.monotonic() > deadline:
                    raise NodeFailure(f"node(s) {', '.join(sorted(pending))} did not connect within {start_timeout_s:g} s")
                try:
                    conn, _ = server.accept()
                except socket.timeout:
                    continue
                channel = LineChannel(conn)
                conn.settimeout(start_timeout_s)
                hello = channel.recv().split(" ")
                _, name, subs, pubs = hello
                worker = workers[name]
                worker.channel = channel
                worker.subscribes = [] if subs == "-" else subs.split(",")
                worker.publishes = [] if pubs == "-" else pubs.split(",")
                pending.discard(name)
            # Wait for discovery: every subscription matched by every publisher of its topic.
            publishers["/clock"] = 1
            subscribers: dict[str, int] = {}
            for w in workers.values():
                for t in w.publishes:
                    publishers[t] = publishers.get(t, 0) + 1
                for t in w.subscribes:
                    subscribers[t] = subscribers.get(t, 0) + 1
            crowded = sorted(t for t, n in publishers.items() if n > 1)
            if crowded:
                raise NodeFailure(f"lockstep counts one publisher per topic; {', '.join(crowded)} have more")
            for w in workers.values():
                need = {t: publishers[t] for t in w.subscribes if t in publishers}
                need.update({t: subscribers[t] for t in w.publishes if t in subscribers})
                ask(w, f"R {format_counts(need)}")
            for w in workers.values():
                answer(w, start_timeout_s)
                # From here every wait is a select (sliced); a socket timeout would only add
                # a poll to every send and receive.
                w.channel.sock.settimeout(None)
            while clock_pub.get_subscription_count() < subscribers.get("/clock", 0):
                time.sleep(0.005)
            check_graph()
            for w in workers.values():
                for t in w.publishes:
                    totals.setdefault(t, 0)
            order = [workers[n] for n in NODE_NAMES if n in workers]
            for w in order:
                # Nobody waits for a sink's output, so nothing need wait for it.
                w.sink = not any(t in subscribers for t in w.publishes)
            sinks[:] = [w for w in order if w.sink]
            for w in order:
                w.replies.clear()  # the discovery answers
            graph = [w for w in order if not w.sink]
            spread_over_cpus(graph)
            # Schedule: a node with timers runs at the multiples of its period (timers are
            # created before t = 0; the engine fires them at t = 0 too), checked against the
            # next call each node reports from rcl.
            periods = spec.periods_ns()
            node_period = {w.name: periods.get(w.name) for w in graph}
            relied = {t for w in graph for t in w.subscribes}  # topics a graph node waits for
            predicted = dict(totals)
            scheduled: list[tuple[int, int, list[_Worker]]] = []  # (k, t_ns, nodes due) not committed
            # Workers' clocks are set by their steps; /clock is data only for the nodes that
            # subscribe to it. When only sinks do, it is published with their batch of steps,
            # in one burst: off the critical path, and one wake-up of the readers per batch.
            clock_first = any("/clock" in w.subscribes for w in graph)

            def commit() -> None:
                """Check and count the answers of every step all of whose nodes answered, in
                order; give the sinks those steps with their exact counts."""
                nonlocal current_ns, completed
                while scheduled:
                    k_done, t_done, due_nodes = scheduled[0]
                    if any(not w.replies for w in due_nodes):
                        return
                    for w in due_nodes:
                        _, counts, due = w.replies.pop(0).split(" ")
                        published = parse_counts(counts)
                        for t in w.publishes:
                            if t in relied and published.get(t) != totals[t] + 1:
                                raise NodeFailure(
                                    f"node {w.name} published {published.get(t, 0) - totals[t]} message(s) on {t} "
                                    f"at step {k_done} (t = {t_done * 1e-9:.9g} s); the lockstep counts on one "
                                    "per topic and tick from a node whose output another node waits for"
                                )
                        totals.update(published)
                        period = node_period[w.name]
                        if period is not None and due != "-" and int(due) != t_done + period:
                            raise NodeFailure(f"node {w.name} reports its next call at {due} ns, not at {t_done + period} ns")
                    totals["/clock"] = k_done + 1
                    for w in sinks:
                        expected = {t: totals[t] for t in w.subscribes if t in totals}
                        w.batch.append(f"S {k_done} {t_done} {format_counts(expected)}\n")
                    current_ns = t_done
                    completed = k_done + 1
                    scheduled.pop(0)

            start = time.perf_counter()
            next_report = start + progress_every_s
            next_keepalive = time.monotonic()
            k = 0
            while k < n_steps:
                if stop.signal is not None:
                    summary.interrupted = True
                    break
                # A window of steps is sent at once, each node's wait counts predicted (one
                # message per topic and tick): a node starts a step as soon as its inputs are
                # in, so the steps of a window pipeline without this process in the loop.
                window_end = min(k + PIPELINE_STEPS, n_steps)
                for kk in range(k, window_end):
                    t_ns = kk * step_ns
                    publish_clock(t_ns, now=clock_first)
                    due_nodes = [w for w in graph if node_period[w.name] is None or t_ns % node_period[w.name] == 0]
                    for w in due_nodes:
                        expected = {t: predicted[t] for t in w.subscribes if t in predicted}
                        w.batch.append(f"S {kk} {t_ns} {format_counts(expected)}\n")
                        for t in w.publishes:
                            predicted[t] += 1
                    scheduled.append((kk, t_ns, due_nodes))
                predicted["/clock"] = window_end
                for w in graph:
                    send_batch(w)
                pump(graph, answer_timeout_s)
                commit()
                check_graph()  # every window, off the nodes' critical path (they run the next one)
                for w in sinks:
                    send_batch(w)
                pump([], answer_timeout_s, sink_lag=2 * PIPELINE_STEPS)
                k = window_end
                if time.monotonic() >= next_keepalive:
                    keepalive()  # the domain is in use (for the case this process is killed)
                    next_keepalive = time.monotonic() + 1.0
                if progress is not None:
                    now = time.perf_counter()
                    if now >= next_report:
                        next_report = now + progress_every_s
                        t_s = (k - 1) * step_ns * 1e-9
                        progress(t_s, spec.duration_s, t_s / (now - start))
            # The sinks finish every step before they are asked to close (a failure is named).
            for w in sinks:
                send_batch(w)
            pump([], answer_timeout_s, sink_lag=0)
            check_graph()  # never "done" over a graph that had a stranger in it
            if progress is not None:
                done = max(completed - 1, 0) * step_ns * 1e-9
                progress(done, spec.duration_s, done / max(time.perf_counter() - start, 1e-9))
                print(file=sys.stderr)
    except BaseException as exc:
        failure = exc
    finally:
        unclosed = _close(workers, sinks, commit, send_batch, ask, summary, current_ns, exit_codes)
        server.close()
        try:
            os.unlink(sock_path)
        except OSError:
            pass
        try:
            os.rmdir(sock_dir)
        except OSError:
            pass
        if clock_node is not None:
            clock_node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    done = completed_summary(completed, step_ns, wall_s=time.perf_counter() - start, interrupted=summary.interrupted,
                             received=summary.received, bag_path=bag_path)
    if failure is None and unclosed is not None:
        failure = NodeFailure(unclosed)
    if isinstance(failure, Exception):  # a KeyboardInterrupt or SystemExit goes on as it is
        if isinstance(failure, RunFailure):
            raise failure.with_summary(done) from failure.__cause__
        raise NodeFailure(f"{type(failure).__name__}: {failure}", done) from failure
    if failure is not None:
        raise failure
    return done


def _close(
    workers: dict[str, _Worker],
    sinks: list[_Worker],
    commit: Callable[[], None] | None,
    send_batch: Callable[[_Worker], None],
    ask: Callable[[_Worker, str], None],
    summary: RunSummary,
    current_ns: int,
    exit_codes: dict[str, int | None],
) -> str | None:
    """Close every node (the recorder its bag, with every step all nodes completed) and wait
    for each to exit; put the recorder's counts in ``summary.received`` and each node's exit
    code in ``exit_codes``. Returns why the bag may not be complete (the recorder did not
    confirm), else None."""
    if commit is not None:
        try:  # the steps every node answered before a failure still go to the sinks
            commit()
        except NodeFailure:
            pass
    recorder = workers.get("recorder")
    # Every node is asked to close at once (the sinks have been sent every completed step); a
    # node waiting for the messages of a node that died gives up its step when it sees the
    # abort. Answers to steps still open come first and are skipped.
    closing = []
    unclosed = None
    for w in workers.values():
        if w.channel is None or w.proc.poll() is not None:
            continue
        try:
            if w.sink:  # it records every completed step, then closes
                send_batch(w)
                ask(w, f"Q {current_ns}")
            else:  # a step it still waits for (a node died) is given up
                w.batch.clear()
                ask(w, f"A {current_ns}")
            closing.append(w)
        except NodeFailure:
            pass
    for w in closing:
        reply = None
        try:
            deadline = time.monotonic() + _CLOSE_TIMEOUT_S
            w.channel.sock.settimeout(_SLICE_S)
            while reply is None or reply.startswith("D "):  # answers to open steps first
                try:
                    reply = w.channel.recv()
                except socket.timeout:
                    if time.monotonic() > deadline or w.proc.poll() is not None:
                        reply = None
                        break
        except (LockstepError, OSError):
            reply = None
        if w is recorder:
            if reply is not None and reply.startswith("B "):
                summary.received = parse_counts(reply[2:])
            else:
                got = f"it answered {reply!r}" if reply else w.describe_exit()
                unclosed = f"node recorder did not confirm closing its bag ({got})"
    for w in workers.values():
        try:
            w.proc.wait(timeout=_CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            w.proc.send_signal(signal.SIGINT)
            try:
                w.proc.wait(timeout=_CLOSE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                w.proc.kill()
                w.proc.wait()
        exit_codes[w.name] = w.proc.returncode
        w.close_pidfd()
        if w.proc.stderr is not None:
            w.proc.stderr.close()
    return unclosed

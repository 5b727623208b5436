"""Run the graph as separate processes, each node its own process, in lockstep.

Each node runs what ``ros2 run scan_nodes <exe> --ros-args ...`` would run (the entry point of
its executable, found through ``ament_index_python``, with the same arguments), forked from one
launcher that has imported the nodes once (:mod:`scan_nodes.sim.launcher`; ``node_start="exec"``
starts each executable itself instead), on a ROS domain reserved for this run (no
other run on the machine holds it at the same time), discovery limited to this host, and the
user's discovery settings removed from the nodes' environment (:mod:`scan_nodes.sim.isolation`);
a run meant to be seen from outside names its domain (``domain_id``). The coordinator (this
process, a :class:`Coordinator`) publishes ``/clock`` and steps the nodes through the protocol of :mod:`scan_nodes.sim.protocol` so that the recorded values equal the in-process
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
  without a round trip to this process per step. A node answers a window's steps in one
  send, once it has run them all (one wake-up of this process per window, not per step), and
  ``WINDOWS_IN_FLIGHT`` windows are sent ahead: while this process checks one window's
  answers and hands it to the sinks, the nodes already run the next. The answers are checked
  against the prediction step by step (:meth:`Coordinator.commit`), and a mismatch ends the
  run naming the node.
- A sink (a node whose output nobody subscribes to: the recorder) is given the steps of a
  window once every other node has answered them, with exact counts, and may still be
  working on them while the graph runs the next windows: it records on the other core, at
  most ``SINK_LAG_STEPS`` behind the steps committed, so that it never falls further behind
  the publishers than the messages they keep for a late reader (``GRAPH_QOS.depth``). It
  takes each topic only up to its step's count, so its log times equal the stamps; after a
  failure it is given every step all nodes completed, and what was published in steps the
  run did not complete is left out of the bag.
- ``/clock`` is data only for the nodes that subscribe to it (the workers' clocks are set by
  their steps): when only sinks do, a batch's ``/clock`` messages are published together
  just before the batch is sent, off the critical path.
- The stepped nodes are pinned to the CPUs in turn (:func:`spread_over_cpus`); workers wait
  for the coordinator in ``poll`` (see :meth:`~scan_nodes.sim.protocol.LineChannel.fill`),
  and the coordinator reads every answer that is in once it wakes.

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
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from scan_nodes.nodes.common import GRAPH_QOS
from scan_nodes.sim import shm
from scan_nodes.sim.errors import GraphError
from scan_nodes.sim.graph import NODE_NAMES, NODE_ORDER, GraphSpec
from scan_nodes.sim.inprocess import RunFailure, RunSummary, completed_summary
from scan_nodes.sim.isolation import DomainReservation, process_environment, run_environment, user_domain_id
from scan_nodes.sim.launch_plan import NodeLaunch, launch_plan
from scan_nodes.sim.launcher import LaunchedNode, LauncherError, NodeLauncher
from scan_nodes.sim.lockstep import LOCKSTEP_ENV, reduce_timer_slack
from scan_nodes.sim.protocol import (
    Abort,
    Close,
    Closed,
    Failed,
    Hello,
    LineChannel,
    LockstepError,
    Match,
    Message,
    ProtocolError,
    Steps,
    StepsDone,
    decode,
    encode,
)
from scan_nodes.sim.signals import StopRequest, stop_on_signals

# A sink (the recorder) is sent its steps in batches, one wake-up each, and may still be working
# on one batch while the graph runs the next: the messages wait in its DDS queue (1000 deep).
PIPELINE_STEPS = 32  # steps sent to the graph's nodes at once (a window)
WINDOWS_IN_FLIGHT = 2  # windows sent ahead of the answers
# A sink may fall behind the graph's publishers by at most what they keep for a late reader
# (GRAPH_QOS.depth): a message the sink's transport dropped under load is resent from there, and
# a message it never gets ends the run. The graph runs up to WINDOWS_IN_FLIGHT windows ahead of
# the steps committed, so a sink may lag the committed steps by what is left: here one window
# (3 x 32 = 96 publications per topic unacknowledged at most, within the depth of 100).
SINK_LAG_STEPS = GRAPH_QOS.depth - 4 - WINDOWS_IN_FLIGHT * PIPELINE_STEPS
if SINK_LAG_STEPS < 0:
    raise LockstepError("the windows in flight alone exceed the publishers' history (GRAPH_QOS.depth)")
_SLICE_S = 0.25  # waits are cut into slices to check that every node is still alive
_CLOSE_TIMEOUT_S = 5.0  # a node asked to close that has not exited by then is interrupted
# How the nodes are started: forked from one launcher that has imported them (sim/launcher.py), or
# each from its installed executable. Forking needs Linux's pidfds (the launcher waits on them).
NODE_STARTS = ("fork", "exec")
DEFAULT_NODE_START = "fork" if sys.platform == "linux" and hasattr(os, "pidfd_open") else "exec"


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


def node_command(node: NodeLaunch) -> list[str]:
    """The command line that starts ``node`` of a launch plan, as ``ros2 run scan_nodes <exe>
    --ros-args ...`` would."""
    return [str(executable_path(node.executable)), *node.arguments, "--disable-external-lib-logs"]


class _Worker:
    """One node process, as the coordinator sees it: its connection, topics and open steps."""

    def __init__(self, name: str, proc: subprocess.Popen | LaunchedNode) -> None:
        self.name = name
        self.proc = proc
        self.channel: LineChannel | None = None
        self.subscribes: tuple[str, ...] = ()
        self.publishes: tuple[str, ...] = ()
        self.sink = False
        self.outstanding = 0  # steps (or requests) sent and not yet answered
        self.reply: Message | None = None  # the last answer
        # Answers to steps not yet committed (graph nodes), oldest first, and the first step of
        # the oldest not committed yet.
        self.replies: deque[StepsDone] = deque()
        self.reply_pos = 0
        self.batch = Steps([], [], {})  # steps not sent yet
        self.counted: tuple[str, ...] = ()  # the subscribed topics whose counts its steps give
        self.last_heard = 0.0  # time.monotonic() of the last answer (or of the first pending step)
        try:  # readable once the process has ended: a death wakes the coordinator's select
            self.pidfd: int | None = os.pidfd_open(proc.pid)
        except (AttributeError, OSError):  # not Linux >= 5.3: the wait slices find it
            self.pidfd = None

    @property
    def sock(self) -> socket.socket:
        if self.channel is None:  # stepped only once connected
            raise LockstepError(f"node {self.name} is not connected")
        return self.channel.sock

    def failure(self, what: str) -> NodeFailure:
        return NodeFailure(f"node {self.name} {what} ({self.describe_exit()})")

    def ask(self, message: Message) -> None:
        self.send_raw(encode(message))

    def send_raw(self, data: bytes) -> None:
        if self.channel is None:  # stepped only once connected
            raise LockstepError(f"node {self.name} is not connected")
        try:
            self.channel.send_raw(data)
        except OSError:  # a node killed meanwhile died; one still running closed its end
            exit_text = self.describe_exit()
            verb = "is gone" if exit_text == "is running" else "died"
            raise NodeFailure(f"node {self.name} {verb} ({exit_text})") from None

    def fill(self) -> None:
        if self.channel is None:  # stepped only once connected
            raise LockstepError(f"node {self.name} is not connected")
        try:
            self.channel.fill()
        except (LockstepError, OSError):
            raise self.failure("died") from None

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
                lines = self.proc.stderr.read().decode(errors="replace").strip().splitlines()[-1:]
                err = f": {lines[0]}" if lines else ""
            except (OSError, ValueError):  # the pipe broke or was closed meanwhile
                err = ""
        return f"exited with code {code}{err}"

    def stop(self) -> int | None:
        """Wait for the process to exit (interrupt it, then kill it, if it does not); its code."""
        try:
            self.proc.wait(timeout=_CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=_CLOSE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.close_pidfd()
        if self.proc.stderr is not None:
            self.proc.stderr.close()
        return self.proc.returncode


def run_in_processes(
    spec: GraphSpec,
    bag_path: str | None,
    *,
    progress: Callable[[float, float, float], None] | None = None,
    answer_timeout_s: float = 5.0,
    start_timeout_s: float = 30.0,
    progress_every_s: float = 0.5,
    domain_id: int | None = None,
    node_start: str = DEFAULT_NODE_START,
) -> RunSummary:
    """Run ``spec`` with every node in its own process; see the module docstring.

    ``domain_id``: run visibly on that ROS domain with the user's discovery settings (default:
    a reserved private domain, discovery limited to this host). ``node_start``: ``"fork"``, every
    node forked from one launcher that has imported the nodes once (:mod:`scan_nodes.sim.launcher`;
    the default on Linux), or ``"exec"``, every node started from its installed executable, as
    ``ros2 run`` starts it. Raises :class:`NodeFailure`
    (with what completed and what the bag holds) if a node fails, and
    :class:`~scan_nodes.sim.isolation.IsolationError` if no domain can be reserved.
    """
    if node_start not in NODE_STARTS:
        raise GraphError(f"node_start must be one of {', '.join(NODE_STARTS)}, got {node_start!r}")
    # Held for the whole run: no other run of this project on the machine takes this domain.
    reservation = DomainReservation(domain_id, avoid=user_domain_id(os.environ))
    domain = reservation.acquire()
    coordinator: Coordinator | None = None
    shm_before = shm.snapshot()
    try:
        env = run_environment(os.environ, domain_id=domain, explicit=domain_id is not None, discovery_range="LOCALHOST")
        # The coordinator's own participant is on the same domain with the same settings.
        with process_environment(env):
            coordinator = Coordinator(spec, bag_path, domain, env, progress=progress, answer_timeout_s=answer_timeout_s,
                                      start_timeout_s=start_timeout_s, progress_every_s=progress_every_s,
                                      keepalive=reservation.touch, node_start=node_start)
            return coordinator.run()
    finally:
        exit_codes = coordinator.exit_codes if coordinator is not None else {}
        held = coordinator.shm_held if coordinator is not None else ()
        shm.remove_left_by_dead_nodes(shm_before, exit_codes, held=held)  # a SIGKILLed node could not remove its own
        # A node that did not exit by itself with 0 (killed) may still be announced on the domain.
        codes = exit_codes.values()
        reservation.release(clean=all(code == 0 for code in codes))


def _decoded(line: bytes) -> Message | None:
    try:
        return decode(line)
    except ProtocolError:
        return None


class Coordinator:
    """One ``--processes`` run: starts the node processes, steps them window by window through
    :mod:`scan_nodes.sim.protocol`, checks every answer against the schedule, closes them.

    :meth:`run` does it all once; ``exit_codes`` holds each node's exit code afterwards."""

    def __init__(
        self,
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
        node_start: str = DEFAULT_NODE_START,
    ) -> None:
        self.spec, self.bag_path, self.domain = spec, bag_path, domain
        self.node_start = node_start
        self.launcher: NodeLauncher | None = None  # with node_start "fork", once the nodes start
        self.progress, self.progress_every_s, self.keepalive = progress, progress_every_s, keepalive
        self.answer_timeout_s, self.start_timeout_s = answer_timeout_s, start_timeout_s
        self.step_ns, self.n_steps = spec.step_ns(), spec.n_steps()
        self.sock_dir = tempfile.mkdtemp(prefix="scanner-lockstep-")
        self.sock_path = os.path.join(self.sock_dir, "coordinator.sock")
        # One OpenBLAS thread per node unless the user chose: a node's matrices (at most 5 x 5)
        # are never split over threads, and a pool only adds threads that spin (and that a
        # launcher could not fork).
        self.env = {"OPENBLAS_NUM_THREADS": "1", **env, LOCKSTEP_ENV: self.sock_path}
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.context: Any = None  # rclpy's, with the /clock publisher's node (made by _open_clock)
        self.clock_node: Any = None
        self.clock_pub: Any = None
        self.clock_codec: Any = None
        self.workers: dict[str, _Worker] = {}  # in graph order once connected
        self.exit_codes: dict[str, int | None] = {}  # of the nodes, filled as they exit
        self.shm_held: frozenset[str] = frozenset()  # the Fast DDS lock files the nodes held once discovered
        self.pidfds: list[int] = []  # of every node: readable when it has ended
        self.graph: list[_Worker] = []  # the nodes another node waits for, in graph order
        self.sinks: list[_Worker] = []  # the nodes whose output nobody waits for (the recorder)
        self.publishers: dict[str, int] = {}  # topic -> publishers in the graph (one each, checked)
        self.subscribers: dict[str, int] = {}
        self.totals: dict[str, int] = {"/clock": 0}  # publications of the committed steps
        self.predicted: dict[str, int] = {}  # publications of the steps sent
        self.node_period: dict[str, int | None] = {}  # of the graph's nodes (None: every step)
        self.relied: set[str] = set()  # topics a graph node waits for
        self.scheduled: deque[tuple[int, int, list[_Worker]]] = deque()  # (k, t_ns, nodes due) not committed
        self.windows: deque[dict[_Worker, int]] = deque()  # steps of each node per window sent, not committed
        self.clock_first = False  # a graph node subscribes to /clock: it is published before the steps
        self.clock_pending: list[int] = []  # /clock stamps counted in ``totals`` but not yet published
        self.summary = RunSummary(steps=0, simulated_s=0.0, wall_s=0.0, bag_path=bag_path)
        self.completed = 0  # steps every node answered (committed)
        self.current_ns = 0
        self.start = time.perf_counter()
        self._next_report = self._next_keepalive = 0.0

    def run(self) -> RunSummary:
        """Run the graph; the summary of what completed (raises :class:`NodeFailure` with it)."""
        reduce_timer_slack()
        failure: BaseException | None = None
        try:
            self._listen()
            with stop_on_signals() as stop:
                self.start_nodes()
                self.connect()
                self._open_clock()
                self.discover()
                # Before any can die: the files to clean should one be killed (see sim/shm.py).
                self.shm_held = shm.held_by(w.proc.pid for w in self.workers.values())
                self.step_all(stop)
                self.finish()
        except BaseException as exc:
            failure = exc
        finally:
            unclosed = self.close()
            self._release()
        return self._outcome(failure, unclosed)

    # -- starting ---------------------------------------------------------------------------

    def _listen(self) -> None:
        self.server.bind(self.sock_path)
        self.server.listen(len(NODE_ORDER))

    def _open_clock(self) -> None:
        """The ``/clock`` publisher's participant, made once every node is up: it announces
        itself while they listen. Made before them, its first announcements went out to no one,
        and the recorder matched ``/clock`` only at its next periodic one (about 2 s later)."""
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from scan_nodes.nodes.fastcdr import codec

        self.clock_codec = codec(Clock)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain, signal_handler_options=SignalHandlerOptions.NO)
        self.clock_node = Node("sim_clock", context=self.context)
        self.clock_pub = self.clock_node.create_publisher(Clock, "/clock", GRAPH_QOS)

    def start_nodes(self) -> None:
        """Start every node (the recorder only with a bag): forked from the launcher, or each
        from its executable (``node_start``)."""
        plan = launch_plan(self.spec, self.bag_path)  # the nodes the launch file starts too
        if self.node_start == "fork":
            self.launcher = NodeLauncher([node.executable for node in plan], self.env,
                                         start_timeout_s=self.start_timeout_s)
        for node in plan:
            proc: subprocess.Popen | LaunchedNode
            if self.launcher is not None:
                try:
                    proc = self.launcher.start(node.name, node.executable, node_command(node))
                except LauncherError as exc:
                    raise NodeFailure(f"node {node.name} did not start: {exc}") from None
            else:
                proc = subprocess.Popen(node_command(node), env=self.env,
                                        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                        start_new_session=True)
            self.workers[node.name] = _Worker(node.name, proc)
        self.pidfds = [w.pidfd for w in self.workers.values() if w.pidfd is not None]

    def connect(self) -> None:
        """Each worker connects and says who it is."""
        self.server.settimeout(0.2)
        deadline = time.monotonic() + self.start_timeout_s
        pending = set(self.workers)
        while pending:
            for name in list(pending):
                if self.workers[name].proc.poll() is not None:
                    raise self.workers[name].failure("did not start")
            if time.monotonic() > deadline:
                raise NodeFailure(f"node(s) {', '.join(sorted(pending))} did not connect within {self.start_timeout_s:g} s")
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            channel = LineChannel(conn)
            conn.settimeout(self.start_timeout_s)
            hello = channel.recv()
            if not isinstance(hello, Hello) or hello.node not in pending:
                raise NodeFailure(f"a node connected saying {hello!r}, not the hello of one of {', '.join(sorted(pending))}")
            worker = self.workers[hello.node]
            worker.channel, worker.subscribes, worker.publishes = channel, hello.subscribes, hello.publishes
            pending.discard(hello.node)

    def discover(self) -> None:
        """Wait for discovery (every subscription matched by every publisher of its topic),
        then plan the steps."""
        self.publishers["/clock"] = 1
        for w in self.workers.values():
            for t in w.publishes:
                self.publishers[t] = self.publishers.get(t, 0) + 1
            for t in w.subscribes:
                self.subscribers[t] = self.subscribers.get(t, 0) + 1
        crowded = sorted(t for t, n in self.publishers.items() if n > 1)
        if crowded:
            raise NodeFailure(f"lockstep counts one publisher per topic; {', '.join(crowded)} have more")
        for w in self.workers.values():
            need = {t: self.publishers[t] for t in w.subscribes if t in self.publishers}
            need.update({t: self.subscribers[t] for t in w.publishes if t in self.subscribers})
            w.ask(Match(need))
        for w in self.workers.values():
            self.answer(w, self.start_timeout_s)
            # From here every wait is a select (sliced); a socket timeout would only add
            # a poll to every send and receive.
            w.sock.settimeout(None)
        while self.clock_pub.get_subscription_count() < self.subscribers.get("/clock", 0):
            time.sleep(0.005)
        self.check_graph()
        self._plan()

    def _plan(self) -> None:
        """Sinks and graph nodes, pinned; each graph node's period and the predicted counts."""
        for w in self.workers.values():
            for t in w.publishes:
                self.totals.setdefault(t, 0)
        order = [self.workers[n] for n in NODE_NAMES if n in self.workers]
        for w in order:
            # Nobody waits for a sink's output, so nothing need wait for it.
            w.sink = not any(t in self.subscribers for t in w.publishes)
        self.sinks = [w for w in order if w.sink]
        self.graph = [w for w in order if not w.sink]
        spread_over_cpus(self.graph)
        # Schedule: a node with timers runs at the multiples of its period (timers are
        # created before t = 0; the engine fires them at t = 0 too), checked against the
        # next call each node reports from rcl.
        periods = self.spec.periods_ns()
        self.node_period = {w.name: periods.get(w.name) for w in self.graph}
        self.relied = {t for w in self.graph for t in w.subscribes}
        self.predicted = dict(self.totals)
        for w in order:  # the counts each node's steps give: predicted (graph nodes) or exact (sinks)
            w.counted = tuple(t for t in w.subscribes if t in self.totals)
            w.batch = self._empty_batch(w)
        # Workers' clocks are set by their steps; /clock is data only for the nodes that
        # subscribe to it. When only sinks do, it is published with their batch of steps,
        # in one burst: off the critical path, and one wake-up of the readers per batch.
        self.clock_first = any("/clock" in w.subscribes for w in self.graph)

    # -- stepping ---------------------------------------------------------------------------

    def step_all(self, stop: StopRequest) -> None:
        """Step the graph window by window until the end, or a signal (at a window's end).

        ``WINDOWS_IN_FLIGHT`` windows are sent ahead: while this process checks one window's
        answers and hands its steps to the sinks, the graph's nodes already run the next."""
        self.start = time.perf_counter()
        self._next_report = self.start + self.progress_every_s
        self._next_keepalive = time.monotonic()
        k = 0
        while True:
            if stop.signal is not None and k < self.n_steps:
                self.summary.interrupted = True
            while k < self.n_steps and not self.summary.interrupted and len(self.windows) < WINDOWS_IN_FLIGHT:
                k = self.send_window(k)
            if not self.windows:
                return
            self.complete_window()
            self._tick()

    def _tick(self) -> None:
        if time.monotonic() >= self._next_keepalive:
            self.keepalive()  # the domain is in use (for the case this process is killed)
            self._next_keepalive = time.monotonic() + 1.0
        if self.progress is not None:
            now = time.perf_counter()
            if now >= self._next_report:
                self._next_report = now + self.progress_every_s
                t_s = (self.completed - 1) * self.step_ns * 1e-9
                self.progress(t_s, self.spec.duration_s, t_s / (now - self.start))

    def send_window(self, k: int) -> int:
        """Send the graph's nodes the steps from ``k`` on, one window; the first step after it."""
        # A window of steps is sent at once, each node's wait counts predicted (one message
        # per topic and tick): a node starts a step as soon as its inputs are in, so the
        # steps of a window pipeline without this process in the loop.
        window_end = min(k + PIPELINE_STEPS, self.n_steps)
        for kk in range(k, window_end):
            self.schedule_step(kk)
        self.predicted["/clock"] = window_end
        self.windows.append({w: len(w.batch.k) for w in self.graph})
        for w in self.graph:
            self.send_batch(w)
        return window_end

    def complete_window(self) -> None:
        """Wait for the answers of the oldest window sent, commit its steps and give them to
        the sinks."""
        self.windows.popleft()
        later = {w: sum(window[w] for window in self.windows) for w in self.graph}  # steps sent after it
        self.pump([(w, later[w]) for w in self.graph], self.answer_timeout_s)
        self.commit()
        self.check_graph()  # every window, off the nodes' critical path (they run the next one)
        for w in self.sinks:
            self.send_batch(w)
        self.pump([], self.answer_timeout_s, sink_lag=SINK_LAG_STEPS)

    def schedule_step(self, k: int) -> None:
        """Queue step ``k`` for the graph nodes due then, with the counts predicted for it."""
        t_ns = k * self.step_ns
        self.publish_clock(t_ns, now=self.clock_first)
        predicted = self.predicted
        due_nodes = [w for w in self.graph if (p := self.node_period[w.name]) is None or t_ns % p == 0]
        for w in due_nodes:
            batch = w.batch
            batch.k.append(k)
            batch.t_ns.append(t_ns)
            expected = batch.expected
            for t in w.counted:
                expected[t].append(predicted[t])
            for t in w.publishes:
                predicted[t] += 1
        self.scheduled.append((k, t_ns, due_nodes))

    def publish_clock(self, t_ns: int, *, now: bool) -> None:
        self.totals["/clock"] += 1
        self.clock_pending.append(t_ns)
        if now:
            self.flush_clock()

    def flush_clock(self) -> None:
        for t_ns in self.clock_pending:
            self.clock_pub.publish(self.clock_codec.encode(divmod(t_ns, 1_000_000_000)))
        self.clock_pending.clear()

    def send_batch(self, worker: _Worker) -> None:
        self.flush_clock()  # a sink's steps count on the /clock messages of those steps
        if not worker.batch.k:
            return
        if worker.outstanding == 0:
            worker.last_heard = time.monotonic()
        worker.outstanding += len(worker.batch.k)
        data = encode(worker.batch)  # one line: the node answers the steps at once
        worker.batch = self._empty_batch(worker)
        try:
            worker.send_raw(data)
        except NodeFailure:
            self._last_words(worker)  # a worker that failed and went says why (its answers are in)
            raise

    def _last_words(self, worker: _Worker) -> None:
        """Take what a worker whose socket refused a send said before it went (with windows in
        flight, a node that failed may be sent the next window before its failure is read):
        the failure it reported is raised as it is, naming the cause, not as 'is gone'."""
        if worker.channel is None:  # stepped only once connected
            raise LockstepError(f"node {worker.name} is not connected")
        try:
            while select.select([worker.sock], [], [], 0.1)[0]:
                worker.channel.fill()
        except (LockstepError, OSError):  # the end of what it sent
            pass
        while worker.outstanding > 0 and worker.channel.has_line():
            self.receive(worker)

    @staticmethod
    def _empty_batch(worker: _Worker) -> Steps:
        return Steps([], [], {t: [] for t in worker.counted})

    def commit(self) -> None:
        """Check and count the answers of every step all of whose nodes answered, in order;
        give the sinks those steps with their exact counts."""
        totals = self.totals
        while self.scheduled:
            k_done, t_done, due_nodes = self.scheduled[0]
            if any(not w.replies for w in due_nodes):
                return
            for w in due_nodes:
                self._check_answer(w, k_done, t_done)
            totals["/clock"] = k_done + 1
            for w in self.sinks:
                batch = w.batch
                batch.k.append(k_done)
                batch.t_ns.append(t_done)
                for t, counts in batch.expected.items():
                    counts.append(totals[t])
            self.current_ns = t_done
            self.completed = k_done + 1
            self.scheduled.popleft()

    def _check_answer(self, w: _Worker, k_done: int, t_done: int) -> None:
        """Check ``w``'s answer to step ``k_done`` (its oldest not committed) and count it."""
        done, i = w.replies[0], w.reply_pos
        published = done.published
        for t in w.publishes:
            if t in self.relied and (n := published[t][i] if t in published else 0) != self.totals[t] + 1:
                raise NodeFailure(
                    f"node {w.name} published {n - self.totals[t]} message(s) on {t} "
                    f"at step {k_done} (t = {t_done * 1e-9:.9g} s); the lockstep counts on one "
                    "per topic and tick from a node whose output another node waits for"
                )
        for t, counts in published.items():
            self.totals[t] = counts[i]
        next_due_ns = done.next_due_ns[i]
        if i + 1 < len(done.next_due_ns):
            w.reply_pos = i + 1
        else:
            w.replies.popleft()
            w.reply_pos = 0
        period = self.node_period[w.name]
        if period is not None and next_due_ns is not None and next_due_ns != t_done + period:
            raise NodeFailure(f"node {w.name} reports its next call at {next_due_ns} ns, not at {t_done + period} ns")

    def finish(self) -> None:
        """The sinks finish every step before they are asked to close (a failure is named)."""
        for w in self.sinks:
            self.send_batch(w)
        self.pump([], self.answer_timeout_s, sink_lag=0)
        self.check_graph()  # never "done" over a graph that had a stranger in it
        if self.progress is not None:
            done = max(self.completed - 1, 0) * self.step_ns * 1e-9
            self.progress(done, self.spec.duration_s, done / max(time.perf_counter() - self.start, 1e-9))
            print(file=sys.stderr)

    # -- answers ----------------------------------------------------------------------------

    def check_alive(self) -> None:
        for w in self.workers.values():
            if w.proc.poll() is not None:
                if w.channel is not None:
                    # A node that failed says so, then exits: its pidfd may wake this process
                    # before its socket does (a forked node exits at once). Its failure is raised
                    # as it is, naming the cause, not as 'died'.
                    self._last_words(w)
                raise w.failure("died")

    def check_graph(self) -> None:
        """A publisher on a topic of the graph that is not the graph's own: fail, naming it."""
        for topic, ours in self.publishers.items():
            found = self.clock_node.count_publishers(topic)
            if found > ours:
                raise NodeFailure(
                    f"foreign publisher on {topic}: the ROS graph of domain {self.domain} shows {found} "
                    f"publisher(s), the run has {ours}"
                )

    def receive(self, worker: _Worker) -> None:
        """Take ``worker``'s next answer (a complete line is in its buffer)."""
        if worker.channel is None:  # stepped only once connected
            raise LockstepError(f"node {worker.name} is not connected")
        try:
            message = worker.channel.recv()
        except ProtocolError as exc:
            raise worker.failure(f"broke the lockstep protocol: {exc}") from None
        if isinstance(message, Failed):
            raise worker.failure(f"failed: {message.reason}")
        worker.last_heard = time.monotonic()
        worker.reply = message
        if isinstance(message, StepsDone):
            worker.outstanding -= len(message.next_due_ns)
            if not worker.sink:
                worker.replies.append(message)
        else:
            worker.outstanding -= 1

    def answer(self, worker: _Worker, timeout: float) -> Message | None:
        """Wait for ``worker``'s answer to the one request just sent."""
        worker.outstanding += 1
        self.pump([(worker, 0)], timeout)
        return worker.reply

    def pump(self, waiting: list[tuple[_Worker, int]], timeout: float, *, sink_lag: int | None = None) -> None:
        """Read answers until every worker of ``waiting`` has at most its number of steps
        unanswered (and, with ``sink_lag``, until no sink is more than that many steps behind);
        answers of sinks are taken as they come.

        It sleeps on the socket of the node expected to answer last (the last in graph order:
        the earlier ones have answered by then), so that a window costs this process one
        wake-up, not one per node, and on every node's pidfd, so that a node that dies while
        another one waits for its messages is named at once. Every slice it also hears the
        others (a node that failed says so)."""
        started = time.monotonic()
        while True:
            for w in (*(w for w, _ in waiting), *self.sinks):  # complete lines already read
                while w.outstanding > 0 and w.channel is not None and w.channel.has_line():
                    self.receive(w)
            waiting = [(w, allowed) for w, allowed in waiting if w.outstanding > allowed]
            lagging = [w for w in self.sinks if sink_lag is not None and w.outstanding > sink_lag]
            if not waiting and not lagging:
                return
            target = waiting[-1][0] if waiting else lagging[-1]
            watched: list[Any] = [target.sock, *self.pidfds]
            ready, _, _ = select.select(watched, [], [], _SLICE_S)
            if len(ready) > (target.sock in ready):  # a node ended
                self.check_alive()
            others = {w.sock: w for w in (*(w for w, _ in waiting), *self.sinks) if w.outstanding > 0 and w is not target}
            if others:  # the earlier nodes have mostly answered by now: read them all at once
                for sock in select.select(list(others), [], [], 0)[0]:
                    others[sock].fill()
            if target.sock in ready:
                target.fill()
                continue
            self.check_alive()
            now = time.monotonic()
            for w in (*(w for w, _ in waiting), *lagging):
                if w.outstanding > 0 and now - max(started, w.last_heard) > timeout:
                    raise w.failure(f"did not answer within {timeout:g} s") from None

    # -- closing ----------------------------------------------------------------------------

    def close(self) -> str | None:
        """Close every node (the recorder its bag, with every step all nodes completed) and wait
        for each to exit; put the recorder's counts in ``summary.received`` and each node's exit
        code in ``exit_codes``. Returns why the bag may not be complete (the recorder did not
        confirm), else None."""
        try:  # the steps every node answered before a failure still go to the sinks
            self.commit()
        except NodeFailure:
            pass
        unclosed = None
        for w in self._ask_to_close():
            line, message = self._closing_answer(w)
            if w.name != "recorder":
                continue
            if isinstance(message, Closed):
                self.summary.received = message.received
            else:
                got = f"it answered {line!r}" if line else w.describe_exit()
                unclosed = f"node recorder did not confirm closing its bag ({got})"
        for w in self.workers.values():
            self.exit_codes[w.name] = w.stop()
        return unclosed

    def _ask_to_close(self) -> list[_Worker]:
        """Ask every node to close at once (the sinks have been sent every completed step); a
        node waiting for the messages of a node that died gives up its step when it sees the
        abort. The nodes asked."""
        closing = []
        for w in self.workers.values():
            if w.channel is None or w.proc.poll() is not None:
                continue
            try:
                if w.sink:  # it records every completed step, then closes
                    self.send_batch(w)
                    w.ask(Close(self.current_ns))
                else:  # a step it still waits for (a node died) is given up
                    w.batch = self._empty_batch(w)
                    w.ask(Abort(self.current_ns))
                closing.append(w)
            except NodeFailure:
                pass
        return closing

    @staticmethod
    def _closing_answer(w: _Worker) -> tuple[str | None, Message | None]:
        """The answer to a close request (answers to steps still open come first and are
        skipped): its line and message (None: no answer, or not one of the protocol's)."""
        if w.channel is None:  # stepped only once connected
            raise LockstepError(f"node {w.name} is not connected")
        try:
            deadline = time.monotonic() + _CLOSE_TIMEOUT_S
            w.sock.settimeout(_SLICE_S)
            while True:
                try:
                    line = w.channel.recv_line()
                except TimeoutError:
                    if time.monotonic() > deadline or w.proc.poll() is not None:
                        return None, None
                    continue
                message = _decoded(line)
                if not isinstance(message, StepsDone):
                    return line.decode(errors="replace"), message
        except (LockstepError, OSError):
            return None, None

    def _release(self) -> None:
        import rclpy

        if self.launcher is not None:  # every node has exited (close() waited for each)
            self.launcher.close()
        self.server.close()
        try:
            os.unlink(self.sock_path)
        except OSError:
            pass
        try:
            os.rmdir(self.sock_dir)
        except OSError:
            pass
        if self.clock_node is not None:
            self.clock_node.destroy_node()
        if self.context is not None and self.context.ok():
            rclpy.shutdown(context=self.context)

    def _outcome(self, failure: BaseException | None, unclosed: str | None) -> RunSummary:
        done = completed_summary(self.completed, self.step_ns, wall_s=time.perf_counter() - self.start,
                                 interrupted=self.summary.interrupted, received=self.summary.received,
                                 bag_path=self.bag_path)
        if failure is None and unclosed is not None:
            failure = NodeFailure(unclosed)
        if isinstance(failure, Exception):  # a KeyboardInterrupt or SystemExit goes on as it is
            if isinstance(failure, RunFailure):
                raise failure.with_summary(done) from failure.__cause__
            raise NodeFailure(f"{type(failure).__name__}: {failure}", done) from failure
        if failure is not None:
            raise failure
        return done

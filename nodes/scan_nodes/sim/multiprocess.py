"""Run the graph as separate processes, each node its installed executable, in lockstep.

Each node is started as ``ros2 run scan_nodes <exe> --ros-args ...`` would start it (the
executable found through ``ament_index_python``), on a private ROS domain limited to this
host. The coordinator (this process) publishes ``/clock`` and steps the nodes through the
protocol of :mod:`scan_nodes.sim.lockstep`, phase by phase in the graph's order, so that the
recorded values equal the in-process run's. A node that dies, or does not answer within
``answer_timeout_s``, ends the run with an error naming it; the recorder is then asked to
close its bag (or interrupted), so what was recorded stays readable.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import tempfile
import time
import uuid
from collections.abc import Callable
from pathlib import Path

from scan_nodes.sim.graph import NODE_ORDER, GraphSpec
from scan_nodes.sim.inprocess import RunSummary, _stop_on_signals
from scan_nodes.sim.lockstep import LOCKSTEP_ENV, LineChannel, LockstepError, format_counts, parse_counts

# Nodes of one phase depend only on earlier phases (or on earlier steps), so they run together.
PHASES: tuple[tuple[str, ...], ...] = (
    ("demand_generator", "large_plant", "small_plant"),
    ("large_controller", "small_controller"),
    ("scan_geometry",),
    ("recorder",),
)


class NodeFailure(RuntimeError):
    """A node process died, failed, or stopped answering."""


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
) -> RunSummary:
    """Run ``spec`` with every node in its own process; see the module docstring."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from scan_nodes.nodes.common import GRAPH_QOS

    step_ns, n_steps = spec.step_ns(), spec.n_steps()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(1 + uuid.uuid4().int % 200))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    sock_dir = tempfile.mkdtemp(prefix="scanner-lockstep-")
    sock_path = os.path.join(sock_dir, "coordinator.sock")
    env[LOCKSTEP_ENV] = sock_path
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(sock_path)
    server.listen(len(NODE_ORDER))
    workers: dict[str, _Worker] = {}
    old_domain = os.environ.get("ROS_DOMAIN_ID")
    old_range = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    clock_node = Node("sim_clock", context=context)
    clock_pub = clock_node.create_publisher(Clock, "/clock", GRAPH_QOS)
    clock_msg = Clock()
    summary = RunSummary(steps=0, simulated_s=0.0, wall_s=0.0, bag_path=bag_path)
    totals: dict[str, int] = {"/clock": 0}
    current_ns = 0

    def fail(worker: _Worker, what: str) -> NodeFailure:
        return NodeFailure(f"node {worker.name} {what} ({worker.describe_exit()})")

    def ask(worker: _Worker, line: str) -> None:
        try:
            worker.channel.send(line)
        except OSError:
            raise fail(worker, "is gone") from None

    def check_alive() -> None:
        for w in workers.values():
            if w.proc.poll() is not None:
                raise fail(w, "died")

    def answer(worker: _Worker, timeout: float) -> str:
        # Wait in short slices, checking that every node still lives: a node that dies while
        # another one waits for its messages is named at once, not after the other's timeout.
        deadline = time.monotonic() + timeout
        worker.channel.sock.settimeout(0.25)
        while True:
            try:
                reply = worker.channel.recv()
                break
            except socket.timeout:
                check_alive()
                if time.monotonic() > deadline:
                    raise fail(worker, f"did not answer within {timeout:g} s") from None
            except (LockstepError, OSError):
                raise fail(worker, "died") from None
        if reply.startswith("E "):
            raise fail(worker, f"failed: {reply[2:]}")
        return reply

    try:
        with _stop_on_signals() as stop:
            for name, exe in NODE_ORDER:
                if exe == "recorder" and bag_path is None:
                    continue
                extra = {"bag_path": bag_path} if exe == "recorder" else None
                cmd = [str(executable_path(exe)), *spec.ros_args(name, extra=extra), "--disable-external-lib-logs"]
                proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, start_new_session=True)
                workers[name] = _Worker(name, proc)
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
            publishers = {"/clock": 1}
            subscribers: dict[str, int] = {}
            for w in workers.values():
                for t in w.publishes:
                    publishers[t] = publishers.get(t, 0) + 1
                for t in w.subscribes:
                    subscribers[t] = subscribers.get(t, 0) + 1
            for w in workers.values():
                need = {t: publishers[t] for t in w.subscribes if t in publishers}
                need.update({t: subscribers[t] for t in w.publishes if t in subscribers})
                ask(w, f"R {format_counts(need)}")
            for w in workers.values():
                answer(w, start_timeout_s)
            while clock_pub.get_subscription_count() < subscribers.get("/clock", 0):
                time.sleep(0.005)
            for w in workers.values():
                for t in w.publishes:
                    totals.setdefault(t, 0)
            phases = [[workers[n] for n in phase if n in workers] for phase in PHASES]
            start = time.perf_counter()
            next_report = start + progress_every_s
            k = 0
            for k in range(n_steps):
                if stop.signal is not None:
                    summary.interrupted = True
                    break
                t_ns = current_ns = k * step_ns
                clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
                clock_pub.publish(clock_msg)
                totals["/clock"] += 1
                for phase in phases:
                    for w in phase:
                        expected = {t: totals[t] for t in w.subscribes if t in totals}
                        ask(w, f"S {k} {t_ns} {format_counts(expected)}")
                    for w in phase:
                        reply = answer(w, answer_timeout_s)
                        totals.update(parse_counts(reply[2:]))
                if progress is not None and (k & 63) == 0:
                    now = time.perf_counter()
                    if now >= next_report:
                        next_report = now + progress_every_s
                        progress(t_ns * 1e-9, spec.duration_s, t_ns * 1e-9 / (now - start))
            else:
                k = n_steps
            summary.steps = k
            summary.simulated_s = max(k - 1, 0) * step_ns * 1e-9
            summary.wall_s = time.perf_counter() - start
    finally:
        recorder = workers.get("recorder")
        for w in workers.values():
            if w.channel is None or w.proc.poll() is not None:
                continue
            try:
                ask(w, f"Q {current_ns}")
                reply = answer(w, answer_timeout_s)
                if w is recorder:
                    summary.received = parse_counts(reply[2:])
            except NodeFailure:
                pass
        for w in workers.values():
            try:
                w.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                w.proc.send_signal(signal.SIGINT)
                try:
                    w.proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    w.proc.kill()
        server.close()
        try:
            os.unlink(sock_path)
            os.rmdir(sock_dir)
        except OSError:
            pass
        clock_node.destroy_node()
        rclpy.shutdown(context=context)
        for key, old in (("ROS_DOMAIN_ID", old_domain), ("ROS_AUTOMATIC_DISCOVERY_RANGE", old_range)):
            if old is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = old
    return summary

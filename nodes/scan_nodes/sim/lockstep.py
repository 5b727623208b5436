"""Lockstep across processes: the worker side, inside every node executable.

When a node executable is started by ``./scanner sim --processes``, the environment variable
``SCANNER_LOCKSTEP`` names the coordinator's Unix socket, and :func:`scan_nodes.nodes.common.run_node`
hands the node to :class:`LockstepWorker` instead of ``rclpy.spin``. Started any other way
(``ros2 run``), the node spins normally on ``/clock``.

The protocol (what is asked, what is answered, in which order) is :mod:`scan_nodes.sim.protocol`;
this module is its worker side. A window's steps come in one ``Steps`` line: each is handled in
turn, as soon as its messages are in, and the steps run are answered in one ``StepsDone`` line.

A topic's publications are counted by the DDS publication sequence number of each message
(one publisher per topic, which the coordinator checks), not by the messages taken, so
that a subscription whose queue dropped old messages still knows when the expected one is in.
Delivery stops at the expected publication, so that a node that is a few steps behind (the
recorder) never takes a later step's message early. Waiting for DDS blocks in an rcl wait
set (a spinning worker would take the CPU from the node it waits for: two cores).

The sequence numbers also show a message of another publisher: the numbers of the topic's one
publisher only increase and never pass the count the coordinator gave, so a message numbered
at or below the last one taken, or above the expected publication, is not the graph's: the
step fails naming the topic, before any callback sees the message.

While it waits for messages a worker also watches its socket: when the coordinator aborts
(``A``: another node died, or the run was stopped) or goes away, it gives up the step at once
instead of waiting for messages that will never come. A sink is sent ``Q`` instead: every step
before it was completed by the graph, so its messages are on their way and it records them.

Any failure is answered with ``E <reason>`` so the coordinator can name the node and stop.
"""

from __future__ import annotations

import ctypes
import os
import socket
import sys
import time

import rclpy
from rclpy.clock import ClockType, ROSClock
from rclpy.node import Node

from scan_nodes.sim.engine import count_publications
from scan_nodes.sim.errors import SimError
from scan_nodes.sim.protocol import (
    Abort,
    Close,
    Closed,
    Failed,
    Hello,
    LineChannel,
    LockstepError,
    Match,
    Matched,
    Steps,
    StepsDone,
    decode,
    encode,
)
from scan_nodes.sim.rclpy_internals import Inbox, WaitSet, deliver, drop_clock_subscription, ros_time_point

__all__ = ["LOCKSTEP_ENV", "LockstepError", "LockstepWorker", "lockstep_channel_from_env", "reduce_timer_slack"]

LOCKSTEP_ENV = "SCANNER_LOCKSTEP"
DELIVERY_TIMEOUT_S = 5.0
_WAIT_SLICE_NS = 20_000_000  # a wait for DDS is woken by the data; the slice bounds how late a
# close request is seen
# A step that waits for publications of later steps (a node stepped every few steps, such as the
# scan geometry, sent its step with the window) sleeps through most of them instead of waking
# for each: the expected rest times the interval seen between publications, this fraction of it.
_PACE_FRACTION = 0.8
_PACE_MIN_S = 0.001  # shorter sleeps are not worth a wake-up saved (poll counts milliseconds)
_PACE_MAX_S = _WAIT_SLICE_NS * 1e-9
_PR_SET_TIMERSLACK = 29


def reduce_timer_slack() -> None:
    """Wake from short timed waits on time (Linux's default 50 us slack inflates each one)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: nothing to tune
        pass


def batch_scheduling() -> None:
    """Put every thread of this process (DDS's included) under SCHED_BATCH.

    A woken batch thread does not preempt the running one: a node that publishes finishes its
    step before the readers it woke run, instead of being switched out and back for each of
    them (on two cores this cut the context switches per step by a third, and the CPU time
    per step by 15 %)."""
    try:
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_BATCH, os.sched_param(0))
    except (OSError, AttributeError):
        pass


class _AbortRequested(SimError):
    """The coordinator aborted the run (or went away) while this node waited for a step's
    messages: the step is given up."""


def lockstep_channel_from_env() -> str | None:
    """The coordinator's socket path when this process is stepped by one, else None."""
    return os.environ.get(LOCKSTEP_ENV) or None



class LockstepWorker:
    """Runs one node under the coordinator's steps."""

    def __init__(self, node: Node, channel: str) -> None:
        reduce_timer_slack()
        batch_scheduling()
        self.node = node
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.connect(channel)
        self.channel = LineChannel(sock, wait_for_input=True)
        # The coordinator sets this node's clock itself: /clock delivered to the time source
        # would only wake this process once more per step, for nothing.
        drop_clock_subscription(node)
        self.subscriptions = list(node.subscriptions)
        self.timers = [t for t in node.timers if t.clock.clock_type == ClockType.ROS_TIME]
        # The rcl handles are used without rclpy's ``with handle`` (a use count against
        # destruction by another thread): the worker runs every callback in this one thread, and
        # rcl refuses a destroyed handle itself (as the in-process engine does).
        self._timer_handles = [(t, t.handle) for t in self.timers]
        self._interval_s = 0.0  # seen between two publications of a topic waited for (0: not yet)
        self.inboxes = [Inbox(s) for s in self.subscriptions]  # each counts what it delivered
        self.published: dict[str, int] = {}
        for pub in node.publishers:
            if pub.topic_name == "/parameter_events" or pub.topic_name.startswith("/rosout"):
                continue
            count_publications(pub, self.published)
        self.steps = 0
        # Answers of the steps run and not sent yet: per topic the counts published after each
        # step, and each step's next due time.
        self._answered: dict[str, list[int]] = {topic: [] for topic in self.published}
        self._due_ns: list[int | None] = []
        self._wait_set = WaitSet(len(self.subscriptions), 0, 0, 0, 0, 0, node.context.handle)
        clock = node.get_clock()
        if not isinstance(clock, ROSClock):  # an rclpy Node's clock is one (get_clock() is annotated Clock)
            raise LockstepError(f"node {node.get_name()}: its clock is not a ROS clock")
        self._clock = clock.handle

    def _plan(self, expected: dict[str, list[int]]) -> list[tuple[Inbox, list[int] | None]]:
        """Each subscription with its expected publications over a window's steps (None: a topic
        the coordinator gives no count for, delivered as it comes); built once per window, so a
        step reads its counts by index instead of building a dict."""
        return [(box, expected.get(box.topic)) for box in self.inboxes]

    def received(self) -> dict[str, int]:
        """The messages taken so far, per subscribed topic."""
        return {box.topic: box.taken for box in self.inboxes}

    def _deliver_until(self, plan: list[tuple[Inbox, list[int] | None]], i: int) -> None:
        """Deliver each subscription's messages up to its publication expected at the window's
        step ``i``, waiting for those not in yet."""
        waiting: list[tuple[Inbox, int]] = []
        for box, counts in plan:
            if counts is None:
                deliver(box, LockstepError)
                continue
            upto = counts[i]
            # A topic whose expected publication is already delivered is not asked (the
            # recorder subscribes to 13 topics, 6 of them published every few ms only).
            if box.last_sequence < upto:
                deliver(box, LockstepError, upto=upto)
                if box.last_sequence < upto:
                    waiting.append((box, upto))
        if not waiting:
            return
        deadline = time.monotonic() + DELIVERY_TIMEOUT_S
        mark: tuple[Inbox, float, int] | None = None
        wait_set = self._wait_set
        while waiting:
            wait_set.clear_entities()
            for box, _ in waiting:
                wait_set.add_subscription(box.handle)
            wait_set.wait(_WAIT_SLICE_NS)
            still = []
            for box, upto in waiting:
                deliver(box, LockstepError, upto=upto)
                if box.last_sequence < upto:
                    still.append((box, upto))
            waiting = still
            if not waiting:
                return
            if self.channel.abort_requested():
                raise _AbortRequested()
            now = time.monotonic()
            if now > deadline:
                detail = ", ".join(f"{b.topic}: {b.last_sequence} of {upto}" for b, upto in waiting)
                raise LockstepError(f"messages did not arrive within {DELIVERY_TIMEOUT_S:g} s ({detail})")
            mark = self._pace(waiting, mark, now)

    def _pace(
        self, waiting: list[tuple[Inbox, int]], mark: tuple[Inbox, float, int] | None, now: float
    ) -> tuple[Inbox, float, int]:
        """When more than one publication of a topic is still to come (the node was sent a step
        the publishers have not reached yet: the scan geometry, stepped every 40 steps, gets
        its step with the window), sleep through most of them instead of waking for each;
        woken early by the coordinator (an abort). Returns the mark (the topic furthest behind,
        the time, its last publication delivered) the interval between publications is
        measured from at the next wake-up.

        Values are unchanged: the step still takes each message up to the expected one, in
        order; only the wake-ups are fewer (for the scan geometry, a few per step instead of
        about 40, on a core the plants and controllers need)."""
        box, upto = max(waiting, key=lambda entry: entry[1] - entry[0].last_sequence)
        if mark is not None and mark[0] is box and box.last_sequence > mark[2]:
            interval = (now - mark[1]) / (box.last_sequence - mark[2])
            self._interval_s = interval if self._interval_s == 0.0 else 0.5 * (self._interval_s + interval)
        sleep_s = (upto - box.last_sequence - 1) * self._interval_s * _PACE_FRACTION
        if sleep_s >= _PACE_MIN_S:
            self.channel.wait_input(min(sleep_s, _PACE_MAX_S))
        return box, now, box.last_sequence

    def _wait_matched(self, expected: dict[str, int]) -> None:
        deadline = time.monotonic() + 30.0
        while True:
            missing = []
            for sub in self.subscriptions:
                want = expected.get(sub.topic_name)
                if want is not None and sub.get_publisher_count() < want:
                    missing.append(f"{sub.topic_name} has {sub.get_publisher_count()} of {want} publishers")
            for pub in self.node.publishers:
                want = expected.get(pub.topic_name)
                if want is not None and pub.topic_name in self.published and pub.get_subscription_count() < want:
                    missing.append(f"{pub.topic_name} has {pub.get_subscription_count()} of {want} subscribers")
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LockstepError("discovery incomplete after 30 s: " + "; ".join(missing))
            time.sleep(0.005)

    def _step(self, t_ns: int, plan: list[tuple[Inbox, list[int] | None]], i: int) -> int | None:
        """Run the step at ``t_ns`` (step ``i`` of the window ``plan`` is for); return when this
        node is next due (None: no timer)."""
        self._clock.set_ros_time_override(ros_time_point(t_ns))
        self._deliver_until(plan, i)
        first = self.steps == 0
        due = self._timer_handles if first else [(t, h) for t, h in self._timer_handles if h.is_timer_ready()]
        for timer, handle in due:
            if not first:
                handle.call_timer()
            timer.callback()
        self.steps += 1
        next_due = None
        for _, handle in self._timer_handles:
            if handle.is_timer_canceled():
                continue
            wait_ns = handle.time_until_next_call()
            if wait_ns is not None:
                due_ns = t_ns + wait_ns
                next_due = due_ns if next_due is None else min(next_due, due_ns)
        return next_due

    def run(self, *, exit_when_closed: bool = True) -> None:
        """Serve the coordinator's requests until it closes the node (or goes away).

        On a close request the node is closed (the recorder closes its bag), destroyed and its
        context shut down (its participant leaves the domain, its shared-memory files go), and
        only then is ``Closed`` answered; with ``exit_when_closed`` the process then ends at once
        (``os._exit(0)``): the interpreter's own teardown (hundreds of ms with numba and scipy
        loaded on a busy machine) would only delay the end of the run."""
        ch = self.channel
        ch.send(Hello(self.node.get_name(), tuple(sorted(self.received())), tuple(sorted(self.published))))
        abandoned = False  # a step was given up on a close request: only the close is left to do
        while True:
            try:
                line = ch.recv_line()
            except (LockstepError, OSError):
                return  # the coordinator went away: stop like on SIGINT
            try:
                request = decode(line)
                if isinstance(request, Steps):
                    abandoned = self._run_steps(request, abandoned)
                    self._send_answers()
                elif isinstance(request, Match):
                    self._wait_matched(request.counts)
                    ch.send(Matched())
                elif isinstance(request, Close | Abort):
                    self._send_answers()
                    self._close(exit_when_closed)
                    return
                else:
                    raise LockstepError(f"unexpected request {request!r}")
            except Exception as exc:  # reported to the coordinator, which names this node
                self._send_answers()  # the steps run before the failure count as done
                ch.send(Failed(f"{type(exc).__name__}: {exc}"))
                return

    def _run_steps(self, request: Steps, abandoned: bool) -> bool:
        """Run the steps of ``request`` in turn, keeping their answers; True once a step was
        given up (an abort came in: the steps after it are not run)."""
        published = self.published
        topics = list(published)
        answered = self._answered
        due_ns = self._due_ns
        plan = self._plan(request.expected)
        for i, t_ns in enumerate(request.t_ns):
            if abandoned or self.channel.abort_requested():
                # Steps after an abort (a node died; up to two windows may be queued here):
                # the run ends, they are not run. The abort is read after them.
                return True
            try:
                next_due = self._step(t_ns, plan, i)
            except _AbortRequested:
                return True  # the abort is read next (after any steps sent before it)
            for topic in topics:
                answered[topic].append(published[topic])
            due_ns.append(next_due)
        return abandoned

    def _send_answers(self) -> None:
        """The answers of the steps run since the last ones sent, in one line and one send."""
        if self._due_ns:
            done = StepsDone(self._answered, self._due_ns)
            self._answered = {topic: [] for topic in self.published}
            self._due_ns = []
            self.channel.send_raw(encode(done))

    def _close(self, exit_when_closed: bool) -> None:
        # Every step the run completed has been sent (and handled) before this; what still
        # waits was published in steps the run did not complete (a node failed): it is not
        # part of the run, and is left untaken.
        close = getattr(self.node, "close", None)
        if close is not None:
            close()
        received = self.received()
        context = self.node.context
        self.node.destroy_node()
        rclpy.try_shutdown(context=context)
        self.channel.send(Closed(received))
        if exit_when_closed:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)

"""The lockstep protocol between the coordinator and the node workers, as typed messages.

A ``--processes`` run (:mod:`scan_nodes.sim.multiprocess`) steps every node process (the worker
side: :mod:`scan_nodes.sim.lockstep`) over one Unix stream socket per node. Each message is one
line of ASCII text, fields separated by single spaces; :func:`encode` writes a message and
:func:`decode` reads one back, refusing anything malformed with a :class:`ProtocolError` that
says what is wrong. Both ends use only these two functions.

Counts (``topic=n,...``, ``-`` when empty) map topic names to publication counts; counts lists
(``topic=n:n:...,...``) map them to one count per step; topic lists (``topic,...``, ``-`` when
empty) are comma-separated names. A topic name has no space, comma, colon or ``=``.

The conversation:

1. The worker connects and says :class:`Hello` (``H <node> <subscribed> <published>``).
2. The coordinator sends :class:`Match` (``R <counts>``): wait until each subscription sees that
   many publishers and each publisher that many subscribers (discovery); the worker answers
   :class:`Matched` (``OK``).
3. Stepping, in windows. The coordinator sends a node all its steps of a window of steps in one
   :class:`Steps` line (``S <k:...> <t_ns:...> <counts lists>``, each list ``:``-separated, one
   entry per step); step ``i`` says: set the clock to ``t_ns[i]``, deliver each subscribed
   topic's messages up to its ``count[i]``-th publication (predicted by the coordinator from the
   schedule: one message per topic and tick), run the timers due at ``t_ns[i]``. The worker
   handles them in turn, each as soon as its messages are in, so the plants and controllers
   pipeline through the window without the coordinator in the loop, and answers the steps it
   ran in one :class:`StepsDone` line (``D <published counts lists> <next due ns:...>``, ``-``
   for a node without timers): one ``send``, one line to decode and one wake-up of the
   coordinator per window, not per step. Two windows are in flight: the next is sent before
   the answers of the last are in, so the nodes never wait for the coordinator between
   windows. A step is not started once an :class:`Abort` is in (the worker looks at its socket
   before each step). The coordinator checks every answer against its prediction, step by
   step, before it counts the step as completed; a node is sent only the steps at which one of
   its timers is due. A sink (the recorder) is sent a window's steps, with exact counts, once
   every other node has answered them, and may lag one window behind the steps committed (with
   two in flight, 96 steps behind the graph's publishers at most: within the 100 messages they
   keep for a late reader).
4. Closing: :class:`Close` (``Q <t_ns>``, to sinks: record every step sent, close) or
   :class:`Abort` (``A <t_ns>``, to the others: a step still waiting for its messages is given
   up, the steps after it are not run). The worker answers :class:`Closed`
   (``B <received counts>``) and exits.

Any failure of a worker is answered with :class:`Failed` (``E <reason>``), whatever was asked.
"""

from __future__ import annotations

import re
import select
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from scan_nodes.sim.errors import SimError


class LockstepError(SimError, RuntimeError):
    """The lockstep protocol broke (a message never arrived or was not the graph's, the
    coordinator went away)."""


class ProtocolError(LockstepError):
    """A line that is not a message of the lockstep protocol (says which field and why)."""


Counts = dict[str, int]
CountsList = dict[str, list[int]]  # one count per step


@dataclass(slots=True)
class Hello:
    """Worker -> coordinator, on connecting: who it is and its topics."""

    node: str
    subscribes: tuple[str, ...]
    publishes: tuple[str, ...]


@dataclass(slots=True)
class Match:
    """Coordinator -> worker: wait for discovery (publishers per subscription, subscribers per
    publisher)."""

    counts: Counts = field(default_factory=dict)


@dataclass(slots=True)
class Matched:
    """Worker -> coordinator: discovery complete."""


@dataclass(slots=True)
class Steps:
    """Coordinator -> worker: run steps ``k[i]`` at ``t_ns[i]`` in turn, each once every topic's
    ``expected[topic][i]``-th publication is delivered; then answer them (:class:`StepsDone`)."""

    k: list[int]
    t_ns: list[int]
    expected: CountsList = field(default_factory=dict)


@dataclass(slots=True)
class StepsDone:
    """Worker -> coordinator: the steps run of the last :class:`Steps`, in order: after each,
    the counts published so far and when the node is next due (None: no timer)."""

    published: CountsList
    next_due_ns: list[int | None]


@dataclass(slots=True)
class Close:
    """Coordinator -> sink: record every step sent, then close."""

    t_ns: int


@dataclass(slots=True)
class Abort:
    """Coordinator -> graph node: give up a step still waiting, then close."""

    t_ns: int


@dataclass(slots=True)
class Closed:
    """Worker -> coordinator: closed; the messages it took per topic."""

    received: Counts


@dataclass(slots=True)
class Failed:
    """Worker -> coordinator: the node failed (one line, the reason)."""

    reason: str


Message = Hello | Match | Matched | Steps | StepsDone | Close | Abort | Closed | Failed

ABORT_PREFIX = b"A "  # an abort is recognised in a worker's input buffer without decoding it


def _topic(name: str, what: str) -> str:
    if not name or any(c in name for c in " ,=:\n"):
        raise ProtocolError(f"{what}: topic name {name!r} is empty or has a space, comma, colon, '=' or newline")
    return name


def _count(text: str, what: str) -> int:
    if not text.isdigit() or not text.isascii():
        raise ProtocolError(f"{what}: expected an integer >= 0, got {text!r}")
    return int(text)


def encode_counts(counts: Counts) -> str:
    return ",".join(f"{t}={n}" for t, n in counts.items()) or "-"


def decode_counts(text: str, what: str = "counts") -> Counts:
    if text == "-":
        return {}
    out: Counts = {}
    for item in text.split(","):
        topic, eq, n = item.rpartition("=")
        if not eq:
            raise ProtocolError(f"{what}: expected topic=count, got {item!r}")
        topic = _topic(topic, what)
        if topic in out:
            raise ProtocolError(f"{what}: topic {topic} given twice")
        out[topic] = _count(n, f"{what} of {topic}")
    return out


def _encode_list(values: list[int]) -> str:
    return ":".join(map(str, values))


def encode_counts_list(counts: CountsList) -> str:
    return ",".join(f"{t}={_encode_list(v)}" for t, v in counts.items()) or "-"


_INTEGERS = re.compile(r"[0-9]+(?::[0-9]+)*")


def _decode_list(text: str, what: str) -> list[int]:
    if _INTEGERS.fullmatch(text):
        return list(map(int, text.split(":")))
    for item in text.split(":"):  # says which entry is wrong
        _count(item, what)
    raise ProtocolError(f"{what}: expected integers >= 0 separated by ':', got {text!r}")


def decode_counts_list(text: str, n: int, what: str) -> CountsList:
    """Counts lists of ``n`` steps each."""
    if text == "-":
        return {}
    out: CountsList = {}
    for item in text.split(","):
        topic, eq, values = item.rpartition("=")
        if not eq:
            raise ProtocolError(f"{what}: expected topic=count:count:..., got {item!r}")
        topic = _topic(topic, what)
        if topic in out:
            raise ProtocolError(f"{what}: topic {topic} given twice")
        counts = _decode_list(values, f"{what} of {topic}")
        if len(counts) != n:
            raise ProtocolError(f"{what} of {topic}: {len(counts)} count(s) for {n} step(s)")
        out[topic] = counts
    return out


def _encode_topics(topics: tuple[str, ...]) -> str:
    return ",".join(topics) or "-"


def _decode_topics(text: str, what: str) -> tuple[str, ...]:
    return () if text == "-" else tuple(_topic(t, what) for t in text.split(","))


def encode(message: Message) -> bytes:
    """The line of ``message``, newline included."""
    return (_text(message) + "\n").encode()


def _text(message: Message) -> str:
    if isinstance(message, Steps):
        return f"S {_encode_list(message.k)} {_encode_list(message.t_ns)} {encode_counts_list(message.expected)}"
    if isinstance(message, StepsDone):
        due = ":".join("-" if d is None else str(d) for d in message.next_due_ns)
        return f"D {encode_counts_list(message.published)} {due}"
    if isinstance(message, Hello):
        return f"H {message.node} {_encode_topics(message.subscribes)} {_encode_topics(message.publishes)}"
    if isinstance(message, Match):
        return f"R {encode_counts(message.counts)}"
    if isinstance(message, Matched):
        return "OK"
    if isinstance(message, Close):
        return f"Q {message.t_ns}"
    if isinstance(message, Abort):
        return f"A {message.t_ns}"
    if isinstance(message, Closed):
        return f"B {encode_counts(message.received)}"
    if isinstance(message, Failed):
        return "E " + message.reason.replace("\n", " ")
    raise ProtocolError(f"not a lockstep message: {message!r}")


def _fields(line: str, kind: str, n: int) -> list[str]:
    parts = line.split(" ")
    if len(parts) != n + 1 or not all(parts[1:]):
        raise ProtocolError(f"{kind} message takes {n} field(s) separated by single spaces, got {line!r}")
    return parts[1:]


def _decode_steps(line: str) -> Steps:
    ks, ts, counts = _fields(line, "S (steps)", 3)
    k = _decode_list(ks, "S step indices")
    t_ns = _decode_list(ts, "S times (ns)")
    if len(t_ns) != len(k):
        raise ProtocolError(f"S times (ns): {len(t_ns)} time(s) for {len(k)} step(s)")
    return Steps(k, t_ns, decode_counts_list(counts, len(k), "S expected counts"))


def _decode_steps_done(line: str) -> StepsDone:
    counts, dues = _fields(line, "D (steps done)", 2)
    due: list[int | None] = [None if d == "-" else _count(d, "D next due (ns)") for d in dues.split(":")]
    return StepsDone(decode_counts_list(counts, len(due), "D published counts"), due)


def _decode_hello(line: str) -> Hello:
    node, subs, pubs = _fields(line, "H (hello)", 3)
    return Hello(node, _decode_topics(subs, "H subscribed topics"), _decode_topics(pubs, "H published topics"))


def _decode_matched(line: str) -> Matched:
    if line != "OK":
        raise ProtocolError(f"OK message takes no field, got {line!r}")
    return Matched()


def _decode_failed(line: str) -> Failed:
    if not line.startswith("E ") or len(line) < 3:
        raise ProtocolError(f"E (failed) message needs a reason, got {line!r}")
    return Failed(line[2:])


_DECODERS: dict[str, Callable[[str], Message]] = {
    "S": _decode_steps,
    "D": _decode_steps_done,
    "H": _decode_hello,
    "R": lambda line: Match(decode_counts(_fields(line, "R (match)", 1)[0], "R counts")),
    "OK": _decode_matched,
    "Q": lambda line: Close(_count(_fields(line, "Q (close)", 1)[0], "Q time (ns)")),
    "A": lambda line: Abort(_count(_fields(line, "A (abort)", 1)[0], "A time (ns)")),
    "B": lambda line: Closed(decode_counts(_fields(line, "B (closed)", 1)[0], "B received counts")),
    "E": _decode_failed,
}


def decode(line: str | bytes) -> Message:
    """The message of one line (without its newline); :class:`ProtocolError` if malformed."""
    if isinstance(line, bytes):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            raise ProtocolError(f"line is not ASCII: {line[:80]!r}") from None
    if "\n" in line:
        raise ProtocolError(f"one message per line, got a newline inside {line[:80]!r}")
    kind = line.split(" ", 1)[0]
    decoder = _DECODERS.get(kind)
    if decoder is None:
        raise ProtocolError(f"unknown message kind {kind!r} (expected one of {', '.join(_DECODERS)}) in {line[:80]!r}")
    return decoder(line)


class LineChannel:
    """The protocol's messages over a connected stream socket, one line each."""

    def __init__(self, sock: socket.socket, *, wait_for_input: bool = False) -> None:
        self.sock = sock
        self._buffer = b""
        self._poll: select.poll | None = None
        self._aborted = False  # an abort line has come in (it stays in until it is read)
        if wait_for_input:
            self._poll = select.poll()
            self._poll.register(sock, select.POLLIN)

    def send(self, message: Message) -> None:
        self.sock.sendall(encode(message))

    def send_raw(self, data: bytes) -> None:
        """Send encoded messages at once (each line ending in a newline)."""
        self.sock.sendall(data)

    def has_line(self) -> bool:
        """A complete line has been read and waits in the buffer."""
        return b"\n" in self._buffer

    def fill(self) -> None:
        """Read what the socket has (one ``recv``; blocks only if it has nothing).

        A blocking ``recv`` on a Unix stream socket is also woken, for nothing, each time the
        peer reads what this side sent (the socket becomes writable and both wait on one
        queue): a worker would be switched in and out once more per step. A wait in ``poll``
        for input only is woken by input only."""
        if self._poll is not None:
            self._poll.poll()
        self._read()

    def _read(self) -> None:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise LockstepError("connection closed")
        # An abort is looked for in what came in (with the newline before it), not in the whole
        # buffer at every step: the buffer holds up to two windows of steps.
        if not self._aborted:
            seam = self._buffer[-2:] + chunk
            self._aborted = (not self._buffer and chunk.startswith(ABORT_PREFIX)) or b"\n" + ABORT_PREFIX in seam
        self._buffer += chunk

    def recv_line(self) -> bytes:
        """The next line, without its newline (blocks until it is in)."""
        while b"\n" not in self._buffer:
            self.fill()
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line

    def recv(self) -> Message:
        """The next message; :class:`ProtocolError` if its line is malformed."""
        return decode(self.recv_line())

    def wait_input(self, timeout_s: float) -> None:
        """Sleep up to ``timeout_s``, woken early by input (read into the buffer), or the peer
        going away (seen by the next :meth:`abort_requested`)."""
        if self._poll is not None:
            ready = bool(self._poll.poll(max(timeout_s * 1e3, 0.0)))
        else:
            ready = bool(select.select([self.sock], [], [], max(timeout_s, 0.0))[0])
        if ready:
            try:
                self._read()
            except (LockstepError, OSError):
                self._aborted = True

    def abort_requested(self) -> bool:
        """Without blocking: an abort (``A``) has come in, or the peer went away."""
        if self._poll is not None:
            ready = bool(self._poll.poll(0))
        else:
            ready = bool(select.select([self.sock], [], [], 0)[0])
        if ready:
            try:
                self._read()
            except (LockstepError, OSError):
                return True
        return self._aborted

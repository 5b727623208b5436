"""The one place where the simulation engines touch rclpy's private parts.

Both engines (the in-process :class:`~scan_nodes.sim.engine.LockstepExecutor` and the
multi-process :class:`~scan_nodes.sim.lockstep.LockstepWorker`) drive nodes below rclpy's public
API: they take messages from a subscription's rcl handle, call timers through theirs, set ROS
clocks through the clock handle, skip the time source's ``/clock`` subscription and build
their own wait sets. What they rely on is listed in :data:`REQUIRED` and checked when this
module is imported: an rclpy that renamed or dropped one of these attributes fails at once,
with an :class:`RclpyInternalsError` naming it, instead of silently running a different
engine (``getattr(..., None)`` would).

rclpy's instance attributes (``Subscription._callback_type``, ``Node._time_source``,
``TimeSource._clock_sub``, ``Time._time_handle``) exist only on objects; they are checked on
the code that assigns them (the attribute names the methods' bytecode stores), which is where
a rename would show.

:func:`deliver` is the message delivery of both engines: take, check the DDS publication
sequence number against the publications the engine counted, run the callback.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import partial
from types import FunctionType
from typing import Any

from rclpy.clock import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.time import Time
from rclpy.time_source import TimeSource

from scan_nodes.sim.errors import SimError


class RclpyInternalsError(SimError, ImportError):
    """The installed rclpy lacks an internal attribute the simulation engines rely on."""


class MessageTypeError(SimError, TypeError):
    """A publisher was given a message of another type (what rclpy's ``publish`` raises as TypeError)."""


# (module, object path, attribute): the attribute must exist on the object; when the object is a
# function or property, the attribute must be one its code assigns or reads (co_names).
REQUIRED: tuple[tuple[str, str, str], ...] = (
    ("rclpy.impl.implementation_singleton", "", "rclpy_implementation"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation", "WaitSet"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation", "rcl_time_point_t"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Subscription", "take_message"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Publisher", "publish"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Publisher", "publish_raw"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Timer", "is_timer_ready"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Timer", "is_timer_canceled"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Timer", "call_timer"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Timer", "time_until_next_call"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Clock", "set_ros_time_override"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.Clock", "get_now"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.WaitSet", "clear_entities"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.WaitSet", "add_subscription"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation.WaitSet", "wait"),
    ("rclpy.impl.implementation_singleton", "rclpy_implementation", "rclpy_get_validation_error_for_namespace"),
    ("rclpy.subscription", "Subscription.CallbackType", "MessageOnly"),
    ("rclpy.subscription", "Subscription.callback.fset", "_callback_type"),
    ("rclpy.node", "Node.__init__", "_time_source"),
    ("rclpy.time_source", "TimeSource.__init__", "_clock_sub"),
    ("rclpy.time", "Time.__init__", "_time_handle"),
)


def missing_internals(required: tuple[tuple[str, str, str], ...] = REQUIRED) -> list[str]:
    """The entries of ``required`` that the installed rclpy does not have, as ``module:path.attr``."""
    missing = []
    for module_name, path, attribute in required:
        where = f"{module_name}:{path + '.' if path else ''}{attribute}"
        try:
            obj: Any = importlib.import_module(module_name)
            for part in filter(None, path.split(".")):
                obj = getattr(obj, part)
        except (ImportError, AttributeError):
            missing.append(where)
            continue
        code = obj.__code__ if isinstance(obj, FunctionType) else None
        if code is not None:
            if attribute not in code.co_names:
                missing.append(where)
        elif not hasattr(obj, attribute):
            missing.append(where)
    return missing


def _check() -> None:
    missing = missing_internals()
    if missing:
        raise RclpyInternalsError(
            "the installed rclpy lacks internals the simulation engines use: " + ", ".join(missing)
            + " (scan_nodes.sim.rclpy_internals is written for rclpy 7.1 of ROS 2 Jazzy)"
        )


_check()

WaitSet = _rclpy.WaitSet


def namespace_validation_error(namespace: str) -> str | None:
    """rcl's reason why ``namespace`` (absolute) is not a valid ROS namespace, or None."""
    problem = _rclpy.rclpy_get_validation_error_for_namespace(namespace)
    return None if problem is None else str(problem[0])


_TimePoint = _rclpy.rcl_time_point_t
_ROS_TIME = ClockType.ROS_TIME
# ``TimePoint(t_ns, ROS_TIME)`` is :func:`ros_time_point` without its Python frame (once per step).
TimePoint = _TimePoint
ROS_TIME = _ROS_TIME
_MESSAGE_ONLY = Subscription.CallbackType.MessageOnly


def ros_time_point(t_ns: int) -> Any:
    """The rcl time point of ``t_ns`` on the ROS clock (what ``Time(...)._time_handle`` is, without
    the ``Time`` object)."""
    return _TimePoint(t_ns, _ROS_TIME)


def time_point_of(time: Time) -> Any:
    """The rcl time point inside an rclpy ``Time``."""
    return time._time_handle


def clock_subscription(node: Node) -> Subscription | None:
    """The ``/clock`` subscription of ``node``'s time source (None when ``use_sim_time`` is off)."""
    return node._time_source._clock_sub


def drop_clock_subscription(node: Node) -> Subscription | None:
    """Destroy ``node``'s time-source ``/clock`` subscription (the engine sets the clock itself);
    returns the subscription that was destroyed, if any."""
    time_source: TimeSource = node._time_source
    clock_sub = time_source._clock_sub
    if clock_sub is not None:
        node.destroy_subscription(clock_sub)
        time_source._clock_sub = None
    return clock_sub


def message_only(sub: Subscription) -> bool:
    """``sub``'s callback takes the message alone (not the message and its info)."""
    return sub._callback_type is _MESSAGE_ONLY


def counting_publish(pub: Publisher, counts: dict[str, int]) -> Callable[[Any], None]:
    """A ``publish`` for ``pub`` that also counts each message in ``counts[topic]``.

    It does what ``Publisher.publish`` does (bytes are published as serialised CDR, a message
    of the publisher's type as a message, anything else is a TypeError), in one Python frame
    instead of three: the engines count every publication of the graph, 7 per 0.1 ms step.
    For the engines' single-threaded stepping only (see the comment inside)."""
    topic = pub.topic_name
    counts.setdefault(topic, 0)
    handle = pub.handle
    publish_raw, publish_message = handle.publish_raw, handle.publish
    msg_type: Any = pub.msg_type

    # Without rclpy's ``with handle`` (a use count against destruction by another thread): the
    # engines publish from their one thread, and rcl refuses a destroyed publisher itself.
    def publish(msg: Any) -> None:
        if type(msg) is bytes:
            publish_raw(msg)
        elif isinstance(msg, msg_type):
            publish_message(msg)
        else:
            raise MessageTypeError(f"Expected {msg_type}, got {type(msg)}")
        counts[topic] += 1

    return publish


def raw_take(sub: Subscription) -> Callable[[], Any]:
    """A call taking one message of ``sub`` as CDR bytes (``(bytes, info)``, None when none
    waits): rcl's take alone, without rclpy's executor around it."""
    return partial(sub.handle.take_message, sub.msg_type, True)


class Inbox:
    """One subscription as the engines deliver to it: what delivery needs, read once (rclpy's
    properties cost a call into the C layer each time, and this runs for every message), and
    what was delivered so far."""

    __slots__ = ("sub", "topic", "handle", "msg_type", "raw", "callback", "message_only", "taken", "last_sequence")

    def __init__(self, sub: Subscription) -> None:
        self.sub = sub
        self.topic: str = sub.topic_name
        self.handle = sub.handle
        self.msg_type = sub.msg_type
        self.raw: bool = sub.raw
        self.callback: Callable[..., None] = sub.callback
        self.message_only = message_only(sub)
        self.taken = 0  # messages taken so far
        self.last_sequence = 0  # publication sequence number of the last message taken


def too_many_taken(topic: str, taken: int, published: int) -> str:
    """Why a subscription that took ``taken`` messages of a topic the engine's nodes published
    ``published`` times on cannot have them all from those nodes."""
    return (f"unexpected message on {topic}: a subscription took {taken} messages, "
            f"the engine's nodes published {published} (another publisher is on the topic)")


def out_of_sequence(topic: str, sequence: int, last: int, upto: int | None = None) -> str:
    """Why publication ``sequence``, taken after ``last`` (and expected at most ``upto``), is not
    from the topic's one publisher."""
    bound = "" if upto is None else f", at most {upto}"
    return (f"unexpected message on {topic}: publication {sequence}, expected one after "
            f"{last}{bound} from the topic's one publisher (another publisher is on the topic)")


def deliver(
    box: Inbox,
    error: type[Exception],
    *,
    limit: int = -1,
    upto: int | None = None,
    published: int | None = None,
    single: bool = True,
) -> int:
    """Take ``box``'s waiting messages and run its callback on each; return how many were taken.

    Stops when no message waits, after ``limit`` messages (when >= 0), or once publication
    ``upto`` (a DDS publication sequence number) has been delivered. Before the callback sees a
    message it is checked, and ``error(reason)`` raised for one the engine's nodes cannot have
    published:

    - ``published``: the topic got that many messages from the engine's nodes; a subscription
      cannot have taken more;
    - ``single``: the topic has one publisher, whose sequence numbers increase (and do not pass
      ``upto``); an rmw that does not number publications (0) counts the messages taken instead.
    """
    handle, msg_type, raw, callback = box.handle, box.msg_type, box.raw, box.callback
    only = box.message_only
    take = handle.take_message
    before = box.taken
    last = box.last_sequence
    taken = 0
    # Locals in the loop, written back at the end (and before an error): this runs for every
    # message of the graph.
    with handle:
        while taken != limit and (upto is None or last < upto):
            item = take(msg_type, raw)
            if item is None:
                break
            taken += 1
            if published is not None and before + taken > published:
                box.taken, box.last_sequence = before + taken, last
                raise error(too_many_taken(box.topic, before + taken, published))
            if single:
                sequence = item[1]["publication_sequence_number"]
                if sequence:
                    if sequence <= last or (upto is not None and sequence > upto):
                        box.taken, box.last_sequence = before + taken, last
                        raise error(out_of_sequence(box.topic, sequence, last, upto))
                    last = sequence
                else:
                    last += 1
            # What was taken is recorded before the callback runs (a callback may raise).
            box.taken, box.last_sequence = before + taken, last
            if only:
                callback(item[0])
            else:
                callback(*item)
    return taken

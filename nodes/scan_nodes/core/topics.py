"""The graph's topic names: relative to the run's namespace, as ROS resolves them.

Every node publishes and subscribes under relative names (``large/state``, ``scan/point``), so
a run started under a namespace (``./scanner sim --namespace /sc1``, or a node alone with
``--ros-args -r __ns:=/sc1``) has every topic under it (``/sc1/large/state``); ``/clock`` is
global, as ROS' simulated time is. Without a namespace the names are the plain ones
(``/large/state``). No ROS import here: the names are plain text, resolved as rcl resolves
them (``<namespace>/<relative name>``).
"""

from __future__ import annotations

from collections.abc import Iterable

from .actuator import MIRRORS

__all__ = [
    "CLOCK_TOPIC", "GRAPH_RELATIVE_TOPICS", "JOINT_STATES_TOPIC", "MIRROR_TOPIC_KINDS", "SCAN_IDEAL_TOPIC",
    "SCAN_POINT_TOPIC", "SCAN_TRAIL_TOPIC", "SENSING_TOPICS", "SENSING_TOPIC_KINDS", "infer_namespace", "mirror_topic",
    "relative_name", "resolve_topic", "sensing_topic",
]

CLOCK_TOPIC = "/clock"  # global: every node of every namespace follows the one simulated clock
MIRROR_TOPIC_KINDS = ("demand", "command", "controller_status", "state")
SCAN_POINT_TOPIC = "scan/point"
# Standard-type topics, for the tools that draw them (Foxglove's 3D panel, RViz).
JOINT_STATES_TOPIC = "joint_states"
SCAN_TRAIL_TOPIC = "scan/trail"
SCAN_IDEAL_TOPIC = "scan/ideal"


def mirror_topic(mirror: str, kind: str) -> str:
    """``<mirror>/<kind>`` (relative): the topics of one mirror's loop (demand, command, controller_status, state)."""
    if mirror not in MIRRORS or kind not in MIRROR_TOPIC_KINDS:
        raise ValueError(f"no topic {kind!r} for mirror {mirror!r}")
    return f"{mirror}/{kind}"


# Every topic of the graph with a relative name (the scanner's own messages first).
GRAPH_RELATIVE_TOPICS: tuple[str, ...] = (
    *(mirror_topic(m, kind) for kind in MIRROR_TOPIC_KINDS for m in MIRRORS),
    SCAN_POINT_TOPIC,
    JOINT_STATES_TOPIC,
    SCAN_TRAIL_TOPIC,
    SCAN_IDEAL_TOPIC,
)


# The topics of a mirror's sensor and estimator, which run only when the mirror's controller
# reads the estimate: a recorder records them then (by default).
SENSING_TOPIC_KINDS = ("measurement", "estimate")


def sensing_topic(mirror: str, kind: str) -> str:
    """``<mirror>/<kind>`` (relative): a mirror's measurement or estimate."""
    if mirror not in MIRRORS or kind not in SENSING_TOPIC_KINDS:
        raise ValueError(f"no sensing topic {kind!r} for mirror {mirror!r}")
    return f"{mirror}/{kind}"


SENSING_TOPICS: tuple[str, ...] = tuple(sensing_topic(m, kind) for kind in SENSING_TOPIC_KINDS for m in MIRRORS)


def resolve_topic(namespace: str, name: str) -> str:
    """The full name of topic ``name`` in ``namespace`` (``""`` or ``"/"``: the root): an absolute name stays."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def relative_name(namespace: str, full: str) -> str | None:
    """``full`` relative to ``namespace`` (``/sc1/large/state`` -> ``large/state``), None if not under it."""
    prefix = namespace.rstrip("/") + "/"
    return full[len(prefix):] if full.startswith(prefix) else None


def infer_namespace(topics: Iterable[str]) -> str:
    """The namespace a set of recorded topic names holds the graph's topics under (``""``: the root).

    The namespace of the first topic whose name ends with a relative graph topic name (``/sc1``
    for ``/sc1/large/state``); a bag that does not store its namespace is read with this one.
    """
    for full in topics:
        for name in GRAPH_RELATIVE_TOPICS:
            if full.endswith("/" + name):
                return full[: -len(name) - 1]
    return ""

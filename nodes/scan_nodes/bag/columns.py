"""Turning decoded messages of one topic into columns: numpy arrays and lists by field name.

Both decode paths (rosbags in :mod:`.reader`, mcap-ros2-support in :mod:`.reader_mcap`)
describe each message type as a list of :class:`FieldSpec` and feed the decoded message
objects (both give attribute access by field name) to a :class:`ColumnBuilder`; only the
decoding differs, so comparing the two results checks the decoding.

Column naming (one column per leaf field, by field name):

- ``log_time_ns`` (int64) and ``log_time_s`` (float64): the bag (log) time of the message;
- a top-level ``std_msgs/Header`` gives ``stamp_ns``, ``stamp_s`` and ``frame_id`` (list);
- ``rosgraph_msgs/Clock``'s ``clock`` gives ``stamp_ns`` and ``stamp_s``; any other
  ``builtin_interfaces/Time`` or ``Duration`` field ``F`` gives ``F_ns`` and ``F_s``;
- numeric and bool fields: a numpy array of the field's ROS type (``int8`` -> ``int8``, ...);
- string fields: a list of ``str``; sequence and fixed-array fields: a list of tuples (an element
  that is a message: the tuple of its fields' values);
- other nested message fields ``F`` are flattened as ``F.<column>``.

Seconds are ``ns / 1e9`` in float64 (about 0.1 us resolution after 10^6 s); use the ``_ns``
columns where exact time matters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter
from typing import Any, Literal, TypeAlias

import numpy as np

from .errors import BagError

HEADER_TYPE = "std_msgs/msg/Header"
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"

# ROS 2 primitive type -> numpy dtype; ROS 2 'char' and 'byte' are unsigned octets.
NUMPY_DTYPES: dict[str, np.dtype] = {
    "bool": np.dtype(np.bool_),
    "byte": np.dtype(np.uint8),
    "octet": np.dtype(np.uint8),
    "char": np.dtype(np.uint8),
    "int8": np.dtype(np.int8),
    "uint8": np.dtype(np.uint8),
    "int16": np.dtype(np.int16),
    "uint16": np.dtype(np.uint16),
    "int32": np.dtype(np.int32),
    "uint32": np.dtype(np.uint32),
    "int64": np.dtype(np.int64),
    "uint64": np.dtype(np.uint64),
    "float32": np.dtype(np.float32),
    "float64": np.dtype(np.float64),
}
STRING_TYPES = ("string", "wstring")

FieldKind = Literal["base", "string", "message", "sequence"]
Column: TypeAlias = "np.ndarray | list[Any]"


@dataclass(frozen=True)
class FieldSpec:
    """One field of a message type.

    ``kind`` is ``base`` (numeric/bool, ``type_name`` the ROS primitive), ``string``,
    ``message`` (``type_name`` the full ``pkg/msg/Type``) or ``sequence`` (a bounded,
    unbounded or fixed-size array; ``type_name`` its element type).
    """

    name: str
    kind: FieldKind
    type_name: str


MessageSpecs = dict[str, list[FieldSpec]]


@dataclass(frozen=True)
class _ColumnPlan:
    name: str
    getter: Callable[[Any], Any]
    # 'scalar' -> numpy array of dtype; 'time' -> *_ns/*_s pair; 'list' / 'tuple' -> lists
    form: Literal["scalar", "time", "list", "tuple"]
    dtype: np.dtype | None = None
    element: Callable[[Any], Any] | None = None  # a sequence of messages: each element as plain values


def _plain_message(typename: str, specs: MessageSpecs) -> Callable[[Any], tuple]:
    """A message of ``typename`` as the tuple of its fields' plain values (nested ones as tuples too),
    so that elements of a sequence of messages compare by value whichever decoder made them."""
    converters: list[tuple[str, Callable[[Any], Any]]] = []
    for field in specs[typename]:
        if field.kind == "message":
            converters.append((field.name, _plain_message(field.type_name, specs)))
        elif field.kind == "sequence" and field.type_name in specs:
            converters.append((field.name, _plain_sequence(_plain_message(field.type_name, specs))))
        elif field.kind == "sequence":
            converters.append((field.name, _as_tuple))
        else:
            converters.append((field.name, _itself))

    def plain(message: Any) -> tuple:
        return tuple(convert(getattr(message, name)) for name, convert in converters)

    return plain


def _plain_sequence(element: Callable[[Any], tuple]) -> Callable[[Any], tuple]:
    def plain(values: Any) -> tuple:
        return tuple(map(element, values))

    return plain


def _itself(value: Any) -> Any:
    return value


def _time_ns(value: Any) -> int:
    return int(value.sec) * 1_000_000_000 + int(value.nanosec)


def _as_tuple(value: Any) -> tuple:
    # rosbags gives numpy arrays for numeric sequences, mcap-ros2 lists (or bytes for uint8).
    if isinstance(value, np.ndarray):
        return tuple(value.tolist())
    return tuple(value)


def _plan_columns(msgtype: str, specs: MessageSpecs) -> list[_ColumnPlan]:
    plans: list[_ColumnPlan] = []

    def walk(typename: str, attr_path: str, prefix: str, depth: int) -> None:
        if typename not in specs:
            raise BagError(f"message type {typename} has no definition in the bag's schemas")
        if depth > 32:
            raise BagError(f"message type {msgtype} nests deeper than 32 levels")
        for field in specs[typename]:
            path = f"{attr_path}{field.name}"
            if field.kind == "base":
                if field.type_name not in NUMPY_DTYPES:
                    raise BagError(f"field {path} of {typename}: unknown type {field.type_name}")
                plans.append(
                    _ColumnPlan(prefix + field.name, attrgetter(path), "scalar",
                                NUMPY_DTYPES[field.type_name])
                )
            elif field.kind == "string":
                plans.append(_ColumnPlan(prefix + field.name, attrgetter(path), "list"))
            elif field.kind == "sequence":
                element = _plain_message(field.type_name, specs) if field.type_name in specs else None
                plans.append(_ColumnPlan(prefix + field.name, attrgetter(path), "tuple", element=element))
            elif field.type_name == HEADER_TYPE:
                plans.append(_ColumnPlan(prefix + "stamp", attrgetter(f"{path}.stamp"), "time"))
                plans.append(
                    _ColumnPlan(prefix + "frame_id", attrgetter(f"{path}.frame_id"), "list")
                )
            elif field.type_name in TIME_TYPES:
                top_level_clock = typename == CLOCK_TYPE and depth == 0 and field.name == "clock"
                name = "stamp" if top_level_clock else prefix + field.name
                plans.append(_ColumnPlan(name, attrgetter(path), "time"))
            else:
                walk(field.type_name, f"{path}.", f"{prefix}{field.name}.", depth + 1)

    walk(msgtype, "", "", 0)
    names = [p.name for p in plans]
    duplicates = sorted({n for n in names if names.count(n) > 1} | ({"log_time"} & set(names)))
    if duplicates:
        raise BagError(f"message type {msgtype} maps several fields to columns {duplicates}")
    return plans


class ColumnBuilder:
    """Accumulates decoded messages of one topic and returns their columns."""

    def __init__(self, msgtype: str, specs: MessageSpecs) -> None:
        self.msgtype = msgtype
        self._plans = _plan_columns(msgtype, specs)
        self._log_times: list[int] = []
        self._values: list[list[Any]] = [[] for _ in self._plans]

    def add(self, log_time_ns: int, message: Any) -> None:
        """Append one decoded message received at bag time ``log_time_ns``."""
        self._log_times.append(log_time_ns)
        for plan, values in zip(self._plans, self._values, strict=True):
            value = plan.getter(message)
            if plan.form == "time":
                values.append(_time_ns(value))
            elif plan.form == "tuple":
                values.append(_as_tuple(value) if plan.element is None else tuple(map(plan.element, value)))
            else:
                values.append(value)

    def finish(self) -> dict[str, Column]:
        """Columns in bag-time order (stable: equal times keep their arrival order)."""
        log_ns = np.asarray(self._log_times, dtype=np.int64)
        order = np.argsort(log_ns, kind="stable")
        in_order = bool(np.all(order == np.arange(len(order))))
        columns: dict[str, Column] = {
            "log_time_ns": log_ns[order],
            "log_time_s": log_ns[order] / 1e9,
        }
        for plan, values in zip(self._plans, self._values, strict=True):
            if not in_order:
                values = [values[i] for i in order]
            if plan.form == "scalar":
                columns[plan.name] = np.asarray(values, dtype=plan.dtype)
            elif plan.form == "time":
                stamps = np.asarray(values, dtype=np.int64)
                columns[f"{plan.name}_ns"] = stamps
                columns[f"{plan.name}_s"] = stamps / 1e9
            else:
                columns[plan.name] = list(values)
        return columns


def _same_value(left: Any, right: Any) -> bool:
    # Bitwise for floats, so NaN equals the same NaN and -0.0 differs from 0.0.
    if isinstance(left, float) or isinstance(right, float):
        return (
            isinstance(left, float)
            and isinstance(right, float)
            and np.float64(left).tobytes() == np.float64(right).tobytes()
        )
    if isinstance(left, tuple) and isinstance(right, tuple):
        return len(left) == len(right) and all(map(_same_value, left, right))
    return type(left) is type(right) and left == right


def compare_columns(
    left: dict[str, dict[str, Column]], right: dict[str, dict[str, Column]]
) -> list[str]:
    """Differences between two ``BagData.topics`` (empty list: identical, bit for bit).

    Arrays must agree in dtype, shape and bytes (so NaNs compare equal to themselves);
    lists element by element, floats inside them bitwise.
    """
    differences: list[str] = []
    if set(left) != set(right):
        differences.append(f"topics differ: {sorted(set(left) ^ set(right))}")
    for topic in sorted(set(left) & set(right)):
        a, b = left[topic], right[topic]
        if list(a) != list(b):
            differences.append(f"{topic}: columns differ: {list(a)} vs {list(b)}")
            continue
        for name in a:
            x, y = a[name], b[name]
            if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
                if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                    differences.append(f"{topic}.{name}: arrays differ ({x.dtype} vs {y.dtype})")
            elif isinstance(x, list) and isinstance(y, list):
                if len(x) != len(y):
                    differences.append(f"{topic}.{name}: lengths {len(x)} vs {len(y)}")
                else:
                    bad = [i for i, (p, q) in enumerate(zip(x, y, strict=True)) if not _same_value(p, q)]
                    if bad:
                        differences.append(f"{topic}.{name}: {len(bad)} differ, first at {bad[0]}")
            else:
                differences.append(f"{topic}.{name}: {type(x).__name__} vs {type(y).__name__}")
    return differences

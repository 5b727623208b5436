"""Comparing two recordings of the same topics, message by message, bit for bit. No ROS.

:func:`compare_topic` pairs one topic's messages of two bags by log time (several at one instant
by their order) and compares every field of the decoded columns (:func:`.reader.load_bag`)
bit for bit: a :class:`TopicComparison` with, per differing field, a :class:`FieldDifference`
(how many differ, from when, the largest difference in the field's SI unit). Fields that hold
wall-clock measurements (:data:`WALL_CLOCK_FIELDS`) are never compared.
``scan_nodes.sim.replay_into`` compares a replay's bag with the recorded one through it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .columns import Column

__all__ = ["WALL_CLOCK_FIELDS", "FieldDifference", "TopicComparison", "compare_topic"]

# Fields that hold wall-clock measurements, not simulated values: never equal from run to run.
WALL_CLOCK_FIELDS: frozenset[str] = frozenset({"solve_time"})


@dataclass(frozen=True)
class FieldDifference:
    """How one field of one output topic differs between the replay and the recording.

    ``differing``: messages (paired by log time) whose value differs; ``largest``: the largest
    absolute difference of a numeric field (element-wise for numeric sequences; ``inf`` where
    one side is not finite or a sequence changed length; ``None`` for text fields), at
    ``largest_at_ns``; ``first_at_ns``: log time of the first differing message.
    """

    field: str
    differing: int
    first_at_ns: int
    largest: float | None
    largest_at_ns: int | None


@dataclass(frozen=True)
class TopicComparison:
    """One output topic of a replayed node: the replay's messages against the recorded ones.

    Messages are paired by log time (the simulated instant of the step they were published
    in; several in one step by their order). ``equal`` counts pairs equal in every compared
    field, bit for bit; an unpaired message on either side is a difference at its log time.
    """

    topic: str
    node: str
    recorded: int
    replayed: int
    equal: int
    first_difference_ns: int | None
    fields: tuple[FieldDifference, ...]

    @property
    def identical(self) -> bool:
        return self.first_difference_ns is None


def _pair_by_log_time(a_ns: np.ndarray, b_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Indices of paired messages in ``a`` and ``b``, and the log times of the unpaired ones."""

    def keyed(log_ns: np.ndarray) -> dict[tuple[int, int], int]:
        keys: dict[tuple[int, int], int] = {}
        rank: dict[int, int] = {}
        for i, t in enumerate(log_ns.tolist()):
            r = rank.get(t, 0)
            rank[t] = r + 1
            keys[(t, r)] = i
        return keys

    ka, kb = keyed(a_ns), keyed(b_ns)
    pairs = [(i, kb[key]) for key, i in ka.items() if key in kb]
    unpaired = [key[0] for key in ka.keys() - kb.keys()] + [key[0] for key in kb.keys() - ka.keys()]
    ia = np.asarray([p[0] for p in pairs], dtype=np.intp)
    ib = np.asarray([p[1] for p in pairs], dtype=np.intp)
    return ia, ib, unpaired


def _bitwise_equal(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Element-wise equality of the stored bits (NaN equals the same NaN; -0.0 differs from 0.0)."""
    if x.dtype != y.dtype:
        return np.zeros(len(x), dtype=bool)
    width = x.dtype.itemsize
    xb = np.ascontiguousarray(x).view(np.uint8).reshape(len(x), width)
    yb = np.ascontiguousarray(y).view(np.uint8).reshape(len(y), width)
    return np.all(xb == yb, axis=1)


def _same(p: Any, q: Any) -> bool:
    if isinstance(p, float) or isinstance(q, float):
        return isinstance(p, float) and isinstance(q, float) and np.float64(p).tobytes() == np.float64(q).tobytes()
    if isinstance(p, tuple) and isinstance(q, tuple):
        return len(p) == len(q) and all(map(_same, p, q))
    return type(p) is type(q) and p == q


def _magnitude(p: Any, q: Any) -> float | None:
    """|p - q| for numbers, the largest element-wise one for numeric sequences; None for text."""
    if isinstance(p, tuple) and isinstance(q, tuple):
        if len(p) != len(q):
            return math.inf
        return max((m for m in map(_magnitude, p, q) if m is not None), default=None)
    if isinstance(p, str) or isinstance(q, str):
        return None
    diff = abs(float(p) - float(q))
    return diff if math.isfinite(diff) else math.inf


def _compare_field(name: str, x: Column, y: Column, log_ns: np.ndarray) -> tuple[np.ndarray, FieldDifference | None]:
    """Per-pair equality of one column (already paired), and its difference summary."""
    if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
        equal = _bitwise_equal(x, y)
        if equal.all():
            return equal, None
        bad = np.flatnonzero(~equal)
        if x.dtype.kind in "biuf" and y.dtype.kind in "biuf":
            with np.errstate(invalid="ignore", over="ignore"):
                diff = np.abs(x[bad].astype(np.float64) - y[bad].astype(np.float64))
            diff[~np.isfinite(diff)] = math.inf
            k = int(np.argmax(diff))
            largest, at = float(diff[k]), int(log_ns[bad[k]])
        else:
            largest, at = None, None
    else:
        equal = np.fromiter((_same(p, q) for p, q in zip(x, y, strict=True)), dtype=bool, count=len(x))
        if equal.all():
            return equal, None
        bad = np.flatnonzero(~equal)
        largest, at = None, None
        for i in bad:
            m = _magnitude(x[i], y[i])
            if m is not None and (largest is None or m > largest):
                largest, at = m, int(log_ns[i])
    return equal, FieldDifference(name, len(bad), int(log_ns[bad[0]]), largest, at)


def _compared_columns(columns: Mapping[str, Column]) -> list[str]:
    """Columns that carry a message's values: derived seconds and wall-clock fields left out."""
    names = []
    for name in columns:
        if name.endswith("_s") and f"{name[:-2]}_ns" in columns:
            continue  # seconds derived from the integer-ns column beside it
        if name == "log_time_ns" or name in WALL_CLOCK_FIELDS:
            continue
        names.append(name)
    return names


def _take(column: Column, index: np.ndarray) -> Column:
    return column[index] if isinstance(column, np.ndarray) else [column[i] for i in index]


def compare_topic(topic: str, node: str, recorded: Mapping[str, Column], replayed: Mapping[str, Column]) -> TopicComparison:
    """Compare one topic's decoded columns (as :func:`scan_nodes.bag.load_bag` gives them)."""
    a_ns, b_ns = np.asarray(recorded["log_time_ns"]), np.asarray(replayed["log_time_ns"])
    ia, ib, unpaired = _pair_by_log_time(a_ns, b_ns)
    log_ns = a_ns[ia]
    all_equal = np.ones(len(ia), dtype=bool)
    fields: list[FieldDifference] = []
    names = _compared_columns(recorded)
    extra = sorted(set(_compared_columns(replayed)) - set(names))
    for name in names + extra:
        if name not in recorded or name not in replayed:
            all_equal[:] = False
            if len(ia):
                fields.append(FieldDifference(name, len(ia), int(log_ns[0]), None, None))
            continue
        xs, ys = _take(recorded[name], ia), _take(replayed[name], ib)
        if isinstance(xs, np.ndarray) != isinstance(ys, np.ndarray):
            xs, ys = list(xs), list(ys)
        equal, difference = _compare_field(name, xs, ys, log_ns)
        all_equal &= equal
        if difference is not None:
            fields.append(difference)
    first = [int(log_ns[i]) for i in np.flatnonzero(~all_equal)[:1]] + unpaired
    return TopicComparison(
        topic=topic,
        node=node,
        recorded=len(a_ns),
        replayed=len(b_ns),
        equal=int(all_equal.sum()),
        first_difference_ns=min(first) if first else None,
        fields=tuple(fields),
    )

"""Bounded per-process caches keyed by a node's values, for work that is a pure function of them.

A study's points share most of their nodes' values, so checking a node's parameters
(:mod:`scan_nodes.sim.graph`) and building its core configuration (:mod:`scan_nodes.sim.reference`)
are done once per distinct configuration. A value is keyed by its type and repr, not by itself:
1, 1.0 and True are equal dict keys, and so are 0.0 and -0.0, but a node may be given any of them
(and refuse some).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")
KEPT = 4096  # entries per cache before it starts afresh (a bound on memory, never reached by a study's few configurations)


def values_key(name: str, values: Mapping[str, Any]) -> tuple[str, tuple[tuple[str, type, str], ...]]:
    """The cache key of ``values`` given to ``name`` (a node or a node kind)."""
    return name, tuple((k, type(v), repr(v)) for k, v in values.items())


def memoized(cache: dict[Any, T], key: Any, make: Callable[[], T]) -> T:
    """``cache[key]``, made by ``make()`` the first time (the cache cleared once it holds :data:`KEPT`)."""
    found = cache.get(key)
    if found is None:
        found = make()
        if len(cache) >= KEPT:
            cache.clear()
        cache[key] = found
    return found

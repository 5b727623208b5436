"""The decorator of every numba kernel of the package: ``njit(cache=True)``, loaded lean.

numba's cache, before it rebuilds a function from its cached object code, refreshes the CPU
target: it imports and installs the typing and lowering of every numba feature (arrays, typed
containers, random, linalg, unicode, ...; about a quarter of a second of CPU, a tenth of each
node's start-up), which only *compiling* needs. Rebuilding needs the NRT (the memory runtime the
object code links against) and nothing else. :class:`_LoadingCache` is numba's
``FunctionCache`` with that refresh cut to the NRT: a warm cache loads as before, the same object
code, so the same values; a cold cache (or a stale one) still compiles through numba's compiler,
which refreshes the target itself first.

numba also imports ``coverage`` when it is installed (to report compiled lines to a running
measurement; a tenth of a second). Unless ``coverage`` is already imported, that is unless a
measurement may be running, numba is imported here without it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

__all__ = ["jit"]

# No coverage measurement without coverage imported: numba need not load it (None in sys.modules
# makes ``import coverage`` fail, which numba takes as "not installed"), and it is unblocked after.
_WITHOUT_COVERAGE = "coverage" not in sys.modules
if _WITHOUT_COVERAGE:
    sys.modules["coverage"] = None  # type: ignore[assignment]  # the documented import blocker
try:  # numba is a locked dependency; its absence keeps pure-Python debugging possible
    from numba import njit
    from numba.core.caching import FunctionCache
    from numba.core.runtime import rtsys
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False
else:
    HAVE_NUMBA = True

    class _LoadingCache(FunctionCache):
        """numba's function cache; loading initialises the NRT only, not the whole CPU target."""

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            rtsys.initialize(target_context)  # what the cached code calls (allocation, refcounts)
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)

finally:
    if _WITHOUT_COVERAGE and sys.modules.get("coverage", False) is None:
        del sys.modules["coverage"]


def jit(function: Callable[..., Any]) -> Any:
    """``numba.njit(cache=True)(function)``, its cache a :class:`_LoadingCache`; uncached when no
    cache directory is writable (where numba refuses ``cache=True``)."""
    if not HAVE_NUMBA:  # pragma: no cover
        return function
    dispatcher: Any = njit(function)
    if not hasattr(dispatcher, "enable_caching"):  # NUMBA_DISABLE_JIT=1: the Python function itself
        return dispatcher
    try:
        dispatcher._cache = _LoadingCache(function)  # what cache=True sets (Dispatcher.enable_caching)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        pass
    return dispatcher

"""The simulation package's errors: one root, :class:`SimError`, so callers catch one type.

Every failure the ``sim`` package raises on purpose is a :class:`SimError` subclass: a run that
cannot be described (:class:`GraphError`, :class:`~scan_nodes.sim.paramfile.ParamFileError`),
cannot be isolated (:class:`~scan_nodes.sim.isolation.IsolationError`), or fails while it runs
(:class:`~scan_nodes.sim.inprocess.RunFailure`, :class:`~scan_nodes.sim.engine.EngineError`,
:class:`~scan_nodes.sim.lockstep.LockstepError`). Each keeps the builtin base it had
(``ValueError`` for bad input, ``RuntimeError`` for a failed run), so ``except ValueError`` still
holds where a caller relies on it. ``tests/test_error_roots.py`` checks that no class escapes.
"""

from __future__ import annotations


class SimError(Exception):
    """A run that cannot be described, started or completed; the message says why, in one line."""


class GraphError(SimError, ValueError):
    """A graph description that cannot run (unknown node or parameter, bad value, inconsistent periods)."""

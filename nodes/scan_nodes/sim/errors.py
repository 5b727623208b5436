"""The simulation package's error: a run that cannot be described or started as given."""

from __future__ import annotations


class GraphError(ValueError):
    """A graph description that cannot run (unknown node or parameter, bad value, inconsistent periods)."""

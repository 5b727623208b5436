"""A module imported at its first attribute access: the kernels, for modules most of whose callers never step.

The parameter tables live beside the code they configure (``SensorConfig`` beside ``Sensor``,
``ControllerConfig`` beside ``TrackingController``), and checking a run description builds those
configurations: the ``--processes`` coordinator, the study's check, ``./scanner analyze``. Importing
a kernel module imports numba (about 0.4 s of CPU per process: ``python -X importtime``), which only
stepping needs. A module that imports its kernels through :func:`deferred_module` pays that at the
first step (or ``warm_up``) instead; a caller that only checks never does::

    if TYPE_CHECKING:
        from . import _sensing_kernel as _sk
    else:
        _sk = deferred_module("scan_nodes.core._sensing_kernel")

After the first access the object is a plain module holding the real one's attributes (no hook
left on the stepping path). Thread-safe: concurrent first accesses all go through Python's import
lock, and each copies the same attributes.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType
from typing import Any

__all__ = ["deferred_module"]


class _DeferredModule(ModuleType):
    """Stands for module ``__name__`` until an attribute is asked for; then becomes a copy of it."""

    def __getattr__(self, name: str) -> Any:  # only called for attributes not (yet) in __dict__
        module = importlib.import_module(self.__name__)
        self.__dict__.update(module.__dict__)
        self.__class__ = ModuleType  # type: ignore[assignment]  # a plain module from now on: no hook on later look-ups
        return getattr(module, name)


def deferred_module(name: str) -> ModuleType:
    """Module ``name`` (absolute), imported when one of its attributes is first asked for
    (at once if it is imported already)."""
    loaded = sys.modules.get(name)
    return loaded if loaded is not None else _DeferredModule(name)

"""rosbag2 bags with MCAP storage for the scanner: write, read, verify, inspect, repair. No rclpy.

- :class:`BagWriter`: context manager writing raw CDR (``write``) or message objects
  (``write_message``), each completed chunk flushed at once (see :mod:`.writer` for the
  durability guarantee), with chunk, data-section and summary CRCs, chunk compression
  (:data:`COMPRESSIONS`) and run metadata.
- :func:`load_bag` / :class:`BagReader` / :func:`iter_raw`: decode to per-topic numpy
  columns (rosbags), or raw CDR in bag-time order for replay; :func:`load_bag_mcap`: the same
  columns through mcap + mcap-ros2-support, an independent decoder.
- :func:`verify_mcap`: check a file against its CRCs, each damage named by its file offset.
- :func:`bag_info` / :func:`format_bag_info`: ``ros2 bag info``-like summary, with integrity.
- :func:`repair_bag`: keep the chunks that verify of a damaged bag or one whose recorder was
  killed, rebuild ``metadata.yaml``; :func:`recovered_copy`: the same into a temporary copy,
  for readers, which never write into a bag.
- :func:`bag_run_metadata`: the run metadata given to the writer; :func:`bag_namespace`: the
  namespace the bag's graph topics are under.
- :func:`scanner_typestore`, :data:`SCAN_TOPICS`: the scan_msgs types and the graph's topics.

Every failure is a :class:`BagError`.

Each name is imported from its module on first use: a node importing the writer (the recorder)
or :mod:`.errors` does not load the readers, the repair and their libraries (a tenth of a
second of every start-up).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .errors import BagError
    from .info import bag_info, format_bag_info
    from .integrity import IntegrityReport, verify_mcap
    from .layout import BagLayout, inspect_layout
    from .mcapfile import COMPRESSIONS
    from .metadata import bag_run_metadata
    from .reader import BagData, BagReader, RawMessage, bag_msgtypes, bag_namespace, iter_raw, load_bag
    from .reader_mcap import load_bag_mcap
    from .repair import RepairReport, recovered_copy, repair_bag
    from .typesys import SCAN_TOPICS, scan_msgs_msg_dir, scanner_typestore
    from .writer import DEFAULT_COMPRESSION, RUN_METADATA_RECORD, BagWriter

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_COMPRESSION",
    "RUN_METADATA_RECORD",
    "SCAN_TOPICS",
    "BagData",
    "BagError",
    "BagLayout",
    "BagReader",
    "BagWriter",
    "IntegrityReport",
    "RawMessage",
    "RepairReport",
    "bag_info",
    "bag_msgtypes",
    "bag_namespace",
    "bag_run_metadata",
    "format_bag_info",
    "inspect_layout",
    "iter_raw",
    "load_bag",
    "load_bag_mcap",
    "recovered_copy",
    "repair_bag",
    "scan_msgs_msg_dir",
    "scanner_typestore",
    "verify_mcap",
]

# name -> the module of this package that defines it
_MODULES: dict[str, str] = {
    "BagData": ".reader",
    "BagError": ".errors",
    "BagLayout": ".layout",
    "BagReader": ".reader",
    "BagWriter": ".writer",
    "COMPRESSIONS": ".mcapfile",
    "DEFAULT_COMPRESSION": ".writer",
    "IntegrityReport": ".integrity",
    "RUN_METADATA_RECORD": ".writer",
    "RawMessage": ".reader",
    "RepairReport": ".repair",
    "SCAN_TOPICS": ".typesys",
    "bag_info": ".info",
    "bag_msgtypes": ".reader",
    "bag_namespace": ".reader",
    "bag_run_metadata": ".metadata",
    "format_bag_info": ".info",
    "inspect_layout": ".layout",
    "iter_raw": ".reader",
    "load_bag": ".reader",
    "load_bag_mcap": ".reader_mcap",
    "recovered_copy": ".repair",
    "repair_bag": ".repair",
    "scan_msgs_msg_dir": ".typesys",
    "scanner_typestore": ".typesys",
    "verify_mcap": ".integrity",
}


def __getattr__(name: str) -> Any:
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value  # found directly from now on
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

"""rosbag2 bags with MCAP storage for the scanner: write, read, inspect, repair. No rclpy.

- :class:`BagWriter`: context manager writing raw CDR (``write``) or message objects
  (``write_message``), each completed chunk flushed at once (see :mod:`.writer` for the
  durability guarantee).
- :func:`load_bag` / :class:`BagReader` / :func:`iter_raw`: decode to per-topic numpy
  columns (rosbags), or raw CDR in bag-time order for replay; :func:`load_bag_mcap`: the same
  columns through mcap + mcap-ros2-support, an independent decoder.
- :func:`bag_info` / :func:`format_bag_info`: ``ros2 bag info``-like summary.
- :func:`repair_bag`: recover the complete chunks of a bag whose recorder was killed.
- :func:`scanner_typestore`, :data:`SCAN_TOPICS`: the scan_msgs types and the graph's topics.

Every failure is a :class:`BagError`.
"""

from __future__ import annotations

from .errors import BagError
from .info import bag_info, format_bag_info
from .layout import BagLayout, inspect_layout
from .reader import BagData, BagReader, RawMessage, bag_msgtypes, iter_raw, load_bag
from .reader_mcap import load_bag_mcap
from .repair import RepairReport, repair_bag
from .typesys import SCAN_TOPICS, scan_msgs_msg_dir, scanner_typestore
from .writer import BagWriter

__all__ = [
    "SCAN_TOPICS",
    "BagData",
    "BagError",
    "BagLayout",
    "BagReader",
    "BagWriter",
    "RawMessage",
    "RepairReport",
    "bag_info",
    "bag_msgtypes",
    "format_bag_info",
    "inspect_layout",
    "iter_raw",
    "load_bag",
    "load_bag_mcap",
    "repair_bag",
    "scan_msgs_msg_dir",
    "scanner_typestore",
]

"""The message types of the scanner's bags: a rosbags typestore with scan_msgs registered.

The ``.msg`` files are the single source of truth for the interfaces.  At run time they are
installed with the interface package at ``<prefix>/share/scan_msgs/msg/*.msg`` (found through
the ament index); in a source checkout without an install they are taken from the
``scan_msgs/msg`` directory of the repository, located relative to this file.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .errors import BagError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

SCAN_MSGS_PACKAGE = "scan_msgs"

# The scanner's own topics (as in the root namespace; under a run's namespace NS each but /clock
# is NS + name) and their message types.
SCAN_TOPICS: dict[str, str] = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/large/demand": "scan_msgs/msg/MirrorDemand",
    "/small/demand": "scan_msgs/msg/MirrorDemand",
    "/large/command": "scan_msgs/msg/MirrorCommand",
    "/small/command": "scan_msgs/msg/MirrorCommand",
    "/large/controller_status": "scan_msgs/msg/ControllerStatus",
    "/small/controller_status": "scan_msgs/msg/ControllerStatus",
    "/large/state": "scan_msgs/msg/MirrorState",
    "/small/state": "scan_msgs/msg/MirrorState",
    "/scan/point": "scan_msgs/msg/ScanPoint",
}
# The graph's topics of standard types, beside the scanner's own, for the tools that draw them
# (Foxglove's 3D panel, RViz); recorded too.
STANDARD_TOPICS: dict[str, str] = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/scan/trail": "sensor_msgs/msg/PointCloud2",
    "/scan/ideal": "sensor_msgs/msg/PointCloud2",
}
# Every topic the graph publishes, and its type.
GRAPH_TOPIC_TYPES: dict[str, str] = {**SCAN_TOPICS, **STANDARD_TOPICS}
# The topics of a mirror's sensor and estimator, which run only when its controller reads the
# estimate (named relative to the run's namespace, as every graph topic; here at the root).
SENSING_TOPICS: dict[str, str] = {
    "/large/measurement": "scan_msgs/msg/MirrorMeasurement",
    "/small/measurement": "scan_msgs/msg/MirrorMeasurement",
    "/large/estimate": "scan_msgs/msg/MirrorEstimate",
    "/small/estimate": "scan_msgs/msg/MirrorEstimate",
}
# The scanner's own topics, with their scan_msgs types.
SCANNER_TOPICS: dict[str, str] = {**SCAN_TOPICS, **SENSING_TOPICS}
# The standard topics of every ROS 2 graph (logs, parameter changes): recorded when asked for.
ROS_TOPICS: dict[str, str] = {
    "/rosout": "rcl_interfaces/msg/Log",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}
# Every topic the recorder can record, with its message type.
RECORDABLE_TOPICS: dict[str, str] = {**GRAPH_TOPIC_TYPES, **SENSING_TOPICS, **ROS_TOPICS}

# The scan_msgs message names; a missing file is an error, not a silently smaller typestore.
SCAN_MSG_NAMES = ("ControllerStatus", "MirrorCommand", "MirrorDemand", "MirrorEstimate", "MirrorMeasurement", "MirrorState", "ScanPoint")


def _source_tree_msg_dir() -> Path:
    # bag/typesys.py -> bag -> scan_nodes -> nodes -> repository root
    return Path(__file__).resolve().parents[3] / SCAN_MSGS_PACKAGE / "msg"


def _installed_msg_dir() -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        share = get_package_share_directory(SCAN_MSGS_PACKAGE)
    except (KeyError, LookupError, OSError, ValueError):
        # PackageNotFoundError is a KeyError; OSError/ValueError: AMENT_PREFIX_PATH unset/bad.
        return None
    msg_dir = Path(share) / "msg"
    return msg_dir if msg_dir.is_dir() else None


def scan_msgs_msg_dir() -> Path:
    """Return the directory holding the scan_msgs ``.msg`` files.

    Order: the installed package (ament index), then the repository's source tree.

    Raises:
        BagError: neither location holds the ``.msg`` files.
    """
    candidates = [d for d in (_installed_msg_dir(), _source_tree_msg_dir()) if d is not None]
    for msg_dir in candidates:
        if all((msg_dir / f"{name}.msg").is_file() for name in SCAN_MSG_NAMES):
            return msg_dir
    tried = ", ".join(str(d) for d in candidates)
    raise BagError(
        f"cannot find the scan_msgs .msg files ({', '.join(SCAN_MSG_NAMES)}); tried: {tried}. "
        "Install the scan_msgs package (and set AMENT_PREFIX_PATH) or run from the source tree."
    )


def scan_msgs_types(msg_dir: Path | str | None = None) -> dict:
    """Parse the scan_msgs ``.msg`` files into a rosbags types dict (name -> field defs)."""
    directory = Path(msg_dir) if msg_dir is not None else scan_msgs_msg_dir()
    types: dict = {}
    for name in SCAN_MSG_NAMES:
        msg_path = directory / f"{name}.msg"
        try:
            text = msg_path.read_text(encoding="utf-8")
        except OSError as err:
            raise BagError(f"cannot read message definition {msg_path}: {err.strerror}") from err
        types.update(get_types_from_msg(text, f"{SCAN_MSGS_PACKAGE}/msg/{name}"))
    return types


@lru_cache(maxsize=4)
def _cached_typestore(msg_dir: str) -> Typestore:
    typestore = get_typestore(Stores.ROS2_JAZZY)
    typestore.register(scan_msgs_types(msg_dir))
    return typestore


def scanner_typestore(msg_dir: Path | str | None = None) -> Typestore:
    """Return the ROS 2 Jazzy typestore with the scan_msgs types registered (cached).

    Args:
        msg_dir: directory of the scan_msgs ``.msg`` files; default: :func:`scan_msgs_msg_dir`.

    The same object is returned on every call with the same directory: do not register
    further types on it (build your own typestore for that).
    """
    directory = Path(msg_dir) if msg_dir is not None else scan_msgs_msg_dir()
    return _cached_typestore(os.fspath(directory.resolve()))

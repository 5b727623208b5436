"""A summary of a bag like ``ros2 bag info`` (which has no wheel on this platform), and its integrity.

Read from ``metadata.yaml`` (what ``ros2 bag info`` reads too), after checking the MCAP file
against its CRCs (:func:`~.integrity.verify_mcap`).  A bag that needs repair (recorder killed,
a damaged chunk) is summarised as :func:`~.repair.repair_bag` would leave it, from a
temporary copy outside the bag: the bag itself is never written.  The summary says so, and
:attr:`BagInfo`'s ``intact`` is False.
Times are printed in UTC so that the text does not depend on the machine's time zone; the
scanner records simulated time, so its bags start near the epoch.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .errors import BagError
from .integrity import IntegrityReport, verify_mcap
from .layout import inspect_layout, read_metadata_file
from .repair import RepairReport, recovered_copy


def _nested(mapping: dict, *keys: str, default: Any = None) -> Any:
    value: Any = mapping
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return default
        value = value[key]
    return value


def _facts(bag_dir: Path) -> dict[str, Any]:
    info = read_metadata_file(bag_dir / "metadata.yaml")
    files = [str(name) for name in info.get("relative_file_paths") or []]
    size = 0
    for name in files:
        file_path = bag_dir / name
        if not file_path.is_file():
            raise BagError(f"bag {bag_dir}: file {name} listed in metadata.yaml is missing")
        size += file_path.stat().st_size
    start_ns = int(_nested(info, "starting_time", "nanoseconds_since_epoch", default=0))
    duration_ns = int(_nested(info, "duration", "nanoseconds", default=0))
    message_count = int(info.get("message_count", 0))
    topics = [
        {
            "name": str(_nested(entry, "topic_metadata", "name")),
            "type": str(_nested(entry, "topic_metadata", "type")),
            "count": int(entry.get("message_count", 0)),
            "serialization_format": str(
                _nested(entry, "topic_metadata", "serialization_format", default="")
            ),
        }
        for entry in info.get("topics_with_message_count") or []
    ]
    return {
        "files": files,
        "bag_size_bytes": size,
        "storage_id": str(info.get("storage_identifier", "")),
        "ros_distro": str(info.get("ros_distro", "")),
        "duration_ns": duration_ns,
        # An empty bag has no meaningful start; rosbags then stores the int64 maximum.
        "start_ns": start_ns if message_count else 0,
        "end_ns": start_ns + duration_ns if message_count else 0,
        "message_count": message_count,
        "topics": topics,
        "custom_data": dict(info.get("custom_data") or {}),
    }


def bag_info(path: Path | str, *, repair: bool = True) -> dict[str, Any]:
    """Facts about the bag at ``path``; never writes into the bag.

    Keys: ``path``, ``files`` (names), ``bag_size_bytes``, ``storage_id``, ``ros_distro``,
    ``duration_ns``, ``start_ns``, ``end_ns``, ``message_count``, ``topics`` (list of dicts
    with ``name``, ``type``, ``count``, ``serialization_format``), ``custom_data``,
    ``integrity`` (the :class:`~.integrity.IntegrityReport` of the MCAP file, None if it is
    truncated), ``repair`` (the preview :class:`RepairReport` if the bag needs repair, else
    None) and ``intact`` (True: complete, CRCs matching, nothing to repair).

    For a bag that needs repair the facts are those of what the repair would recover; the
    files and size are those of the bag as it is.

    Args:
        repair: show what a repair would recover for a bag that needs one (default); False
            raises :class:`BagError` instead.

    Raises:
        BagError: no bag, not MCAP, or a ``metadata.yaml`` that is not valid (one line).
    """
    layout = inspect_layout(path)
    layout.require_metadata()
    integrity: IntegrityReport | None = (
        verify_mcap(layout.mcap_path) if layout.mcap_complete else None
    )
    if not layout.needs_repair and integrity is not None and integrity.ok:
        facts = _facts(layout.bag_dir)
        return {"path": layout.bag_dir, **facts, "integrity": integrity, "repair": None,
                "intact": True}
    if not repair:
        problems = layout.problems() + (integrity.problems if integrity is not None else [])
        raise BagError(f"bag {layout.bag_dir} is incomplete or damaged: {'; '.join(problems)}")
    with recovered_copy(layout.bag_dir, verify=True) as (readable, report):
        facts = _facts(readable)
    size = layout.mcap_path.stat().st_size + (
        layout.metadata_path.stat().st_size if layout.has_metadata else 0
    )
    facts.update(files=[layout.mcap_path.name], bag_size_bytes=size)
    return {"path": layout.bag_dir, **facts, "integrity": integrity, "repair": report,
            "intact": False}


def format_size(size_bytes: int) -> str:
    """``ros2 bag info`` style size: B, KiB, MiB, GiB with one decimal."""
    value = float(size_bytes)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{size_bytes} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def format_time(time_ns: int) -> str:
    """``Jan  1 1970 00:00:01.500000000 (1.500000000)``, UTC."""
    seconds, nanoseconds = divmod(time_ns, 1_000_000_000)
    moment = datetime.fromtimestamp(seconds, tz=UTC)
    return (
        f"{moment.strftime('%b')} {moment.day:2d} {moment.strftime('%Y %H:%M:%S')}"
        f".{nanoseconds:09d} ({seconds}.{nanoseconds:09d})"
    )


def format_bag_info(info: dict[str, Any]) -> str:
    """The ``ros2 bag info``-like text of :func:`bag_info`'s result."""
    label = 19  # width of ros2 bag info's label column
    seconds, nanoseconds = divmod(info["duration_ns"], 1_000_000_000)
    lines: list[str] = []
    report: RepairReport | None = info.get("repair")
    if report is not None and report.repaired:
        lines += [report.summary(), ""]
    integrity: IntegrityReport | None = info.get("integrity")
    lines += [
        f"{'Files:':<{label}}{(chr(10) + ' ' * label).join(info['files'])}",
        f"{'Bag size:':<{label}}{format_size(info['bag_size_bytes'])}",
        f"{'Storage id:':<{label}}{info['storage_id']}",
        f"{'ROS Distro:':<{label}}{info['ros_distro']}",
        f"{'Duration:':<{label}}{seconds}.{nanoseconds:09d}s",
        f"{'Start:':<{label}}{format_time(info['start_ns'])}",
        f"{'End:':<{label}}{format_time(info['end_ns'])}",
        f"{'Messages:':<{label}}{info['message_count']}",
    ]
    topics = info["topics"]
    if topics:
        name_width = max(len(t["name"]) for t in topics)
        type_width = max(len(t["type"]) for t in topics)
        count_width = max(len(str(t["count"])) for t in topics)
        for index, topic in enumerate(topics):
            prefix = "Topic information: " if index == 0 else " " * label
            lines.append(
                f"{prefix}Topic: {topic['name']:<{name_width}} | Type: {topic['type']:<{type_width}}"
                f" | Count: {topic['count']:>{count_width}}"
                f" | Serialization Format: {topic['serialization_format']}"
            )
    else:
        lines.append("Topic information: ")
    for key, value in info.get("custom_data", {}).items():
        lines.append(f"{'Custom data:':<{label}}{key}: {value}")
    integrity_lines = integrity.summary_lines() if integrity is not None else [
        "DAMAGED: the MCAP file is truncated (no footer)"
    ]
    for index, line in enumerate(integrity_lines):
        lines.append(f"{'Integrity:' if index == 0 else '':<{label}}{line}")
    return "\n".join(lines)

"""A bag's metadata: ``metadata.yaml`` rebuilt from the MCAP summary, and the run metadata.

- :func:`metadata_from_summary`: the ``metadata.yaml`` document of a complete MCAP file,
  computed from its summary section (schemas, channels with their QoS, statistics) and its
  ``rosbag2`` Metadata record (``custom_data``), field for field what rosbags' writer writes.
  :func:`~.repair.repair_bag` uses it when only ``metadata.yaml`` is missing or damaged.
- :func:`bag_run_metadata`: the run metadata a :class:`~.writer.BagWriter` was given
  (``run_metadata``), read from the MCAP Metadata record written on open, so it is there even
  in a bag whose recorder was killed, and after any repair.
- :func:`schema_type_hash`: the RIHS01 type hash of an embedded ``ros2msg`` schema;
  :func:`channel_type_hash`: the one a channel stores (``topic_type_hash``), else that.
"""

from __future__ import annotations

import os
from io import StringIO
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from ruamel.yaml import YAML, YAMLError

from .errors import BagError, McapFormatError
from .layout import METADATA_ROOT, inspect_layout, mcap_is_complete
from .mcapfile import OP_METADATA, RawRecord, RecordScan, parse_metadata
from .writer import ROSBAG2_VERSION, RUN_METADATA_RECORD

ROSBAG2_RECORD = "rosbag2"  # the Metadata record rosbag2 (and rosbags) write on close
_EMPTY_START = 2**63 - 1  # rosbags' start time of a bag without messages


def schema_type_hash(schema_name: str, schema_text: str) -> str:
    """RIHS01 hash of ``schema_name`` from its ``ros2msg`` text (dependencies included).

    Raises:
        BagError: the text does not parse as message definitions.
    """
    typestore = get_typestore(Stores.EMPTY)
    try:
        typestore.register(get_types_from_msg(schema_text, schema_name))
        return typestore.hash_rihs01(schema_name)
    except (TypesysError, KeyError) as err:
        raise BagError(f"cannot parse the schema of {schema_name}: {err}") from err


def channel_type_hash(channel_metadata: dict[str, str], schema_name: str, schema_text: str) -> str:
    """The RIHS01 hash a channel stores (``topic_type_hash``, as rosbag2 writes it), else computed."""
    stored = channel_metadata.get("topic_type_hash", "")
    if stored.startswith("RIHS01_"):
        return stored
    return schema_type_hash(schema_name, schema_text)


def qos_list(channel_metadata: dict[str, str]) -> list:
    """The offered QoS profiles a channel stores (rosbags ``Qos``); [] when absent or bad."""
    try:
        return parse_qos(channel_metadata.get("offered_qos_profiles", ""))
    except ReaderError:
        return []  # QoS is informative only; a bad entry must not stop a rebuild or recovery


def rosbag2_record_info(text: str) -> dict[str, Any]:
    """The mapping a ``rosbag2`` Metadata record serialises ({} if it does not parse)."""
    try:
        info = YAML(typ="safe").load(text)
    except YAMLError:
        return {}
    return info if isinstance(info, dict) else {}


def metadata_from_summary(mcap_path: Path) -> dict[str, Any]:
    """The ``metadata.yaml`` document of the complete MCAP file at ``mcap_path``.

    Raises:
        BagError: the file has no readable summary section.
    """
    try:
        with mcap_path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            records = list(reader.iter_metadata()) if summary is not None else []
    except (OSError, McapError, ValueError) as err:
        raise BagError(f"cannot read the summary of {mcap_path}: {err}") from err
    if summary is None or summary.statistics is None:
        raise BagError(f"{mcap_path} has no summary section with statistics")
    custom: dict[str, str] = {}
    for record in records:
        if record.name == ROSBAG2_RECORD:
            info = rosbag2_record_info(record.metadata.get("serialized_metadata", ""))
            stored = info.get("custom_data")
            if isinstance(stored, dict):
                custom.update({str(k): str(v) for k, v in stored.items()})
        elif record.name == RUN_METADATA_RECORD:
            custom.update(record.metadata)
    stats = summary.statistics
    start = stats.message_start_time if stats.message_count else _EMPTY_START
    duration = max(0, stats.message_end_time - start) if stats.message_count else 0
    topics = []
    for channel in sorted(summary.channels.values(), key=lambda c: c.id):
        schema = summary.schemas.get(channel.schema_id)
        if schema is None:
            raise BagError(f"{mcap_path}: channel {channel.topic} has no schema in the summary")
        topics.append({
            "topic_metadata": {
                "name": channel.topic,
                "type": schema.name,
                "serialization_format": channel.message_encoding,
                "offered_qos_profiles": dump_qos_v9(qos_list(channel.metadata)),
                "type_description_hash": channel_type_hash(channel.metadata, schema.name, schema.data.decode()),
            },
            "message_count": stats.channel_message_counts.get(channel.id, 0),
        })
    return {
        METADATA_ROOT: {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [mcap_path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": stats.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "files": [{
                "path": mcap_path.name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": stats.message_count,
            }],
            "custom_data": custom or None,
            "ros_distro": "rosbags",
        }
    }


def write_metadata_file(path: Path, document: dict[str, Any]) -> None:
    """Write ``document`` to ``path`` as rosbags does (block style), atomically."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump(document, text)
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(text.getvalue(), encoding="utf-8")
    os.replace(temporary, path)


def _metadata_records(stream, size: int) -> list[tuple[str, dict[str, str]]]:
    found = []
    scan = RecordScan(stream, stop=size)
    scan.read_magic()
    for item in scan.records():
        if isinstance(item, RawRecord) and item.opcode == OP_METADATA:
            try:
                found.append(parse_metadata(item.body))
            except McapFormatError:
                continue  # a damaged record is not run metadata; repair reports it
    return found


def bag_run_metadata(path: Path | str) -> dict[str, str]:
    """The run metadata of the bag at ``path`` (``{}`` if it was written without any).

    Read from the MCAP file only, without writing anything: complete files through the
    summary's metadata index, truncated ones by a scan of their records.

    Raises:
        BagError: no bag at ``path``, or its file is not MCAP or cannot be read.
    """
    layout = inspect_layout(path)
    values: dict[str, str] = {}
    try:
        with layout.mcap_path.open("rb") as stream:
            if mcap_is_complete(layout.mcap_path):
                reader = make_reader(stream)
                if reader.get_summary() is not None:
                    for record in reader.iter_metadata():
                        if record.name == RUN_METADATA_RECORD:
                            values.update(record.metadata)
                    return values
                stream.seek(0)
            for name, record_values in _metadata_records(stream, layout.mcap_path.stat().st_size):
                if name == RUN_METADATA_RECORD:
                    values.update(record_values)
    except OSError as err:
        raise BagError(f"cannot read {layout.mcap_path}: {err.strerror}") from err
    except (McapError, ValueError) as err:
        raise BagError(f"cannot read the metadata records of {layout.mcap_path}: {err}") from err
    return values

"""An independent decoder of the scanner's bags over mcap + mcap-ros2-support.

Shares nothing with the rosbags path but the column layout (:mod:`.columns`): the MCAP
file is read with ``mcap``'s reader, the CDR is decoded by ``mcap_ros2``, and the field
types come from this module's own parse of the embedded ``ros2msg`` schema text.  Tests
compare :func:`load_bag_mcap` with :func:`.reader.load_bag` value for value.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from .columns import NUMPY_DTYPES, STRING_TYPES, ColumnBuilder, FieldSpec, MessageSpecs
from .errors import BagError
from .layout import inspect_layout
from .reader import BagData, require_intact

_SCHEMA_SEPARATOR = re.compile(r"^={10,}\s*$", re.MULTILINE)
# "float64[]", "float64[3]", "float64[<=3]", "string<=10", "pkg/Type", "Type"
_FIELD_TYPE = re.compile(r"^(?P<base>[A-Za-z0-9_/]+?)(?:<=\d+)?(?P<array>\[(?:<=)?\d*\])?$")


def _full_type_name(type_name: str, package: str) -> str:
    parts = type_name.split("/")
    if len(parts) == 3:
        return type_name
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if type_name == "Header":  # ROS 1 shorthand, still accepted in ROS 2 definitions
        return "std_msgs/msg/Header"
    return f"{package}/msg/{type_name}"


def _parse_fields(text: str, package: str) -> list[FieldSpec]:
    fields: list[FieldSpec] = []
    for raw_line in text.splitlines():
        line = raw_line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2:
            raise BagError(f"cannot parse schema line {raw_line!r}")
        type_text, name = parts[0], parts[1]
        if "=" in name or (len(parts) > 2 and parts[2].startswith("=")):
            continue  # a constant, not a field
        match = _FIELD_TYPE.match(type_text)
        if match is None:
            raise BagError(f"cannot parse field type {type_text!r} in schema line {raw_line!r}")
        base = match.group("base")
        element = base if base in NUMPY_DTYPES or base in STRING_TYPES else _full_type_name(
            base, package
        )
        if match.group("array"):
            fields.append(FieldSpec(name, "sequence", element))
        elif base in STRING_TYPES:
            fields.append(FieldSpec(name, "string", base))
        elif base in NUMPY_DTYPES:
            fields.append(FieldSpec(name, "base", base))
        else:
            fields.append(FieldSpec(name, "message", element))
    return fields


def parse_ros2msg_schema(schema_name: str, schema_text: str) -> MessageSpecs:
    """Field specs of a ``ros2msg`` schema (the main type plus its ``MSG:`` dependencies)."""
    sections = _SCHEMA_SEPARATOR.split(schema_text)
    specs: MessageSpecs = {}
    main_name = _full_type_name(schema_name, schema_name.split("/")[0])
    specs[main_name] = _parse_fields(sections[0], main_name.split("/")[0])
    for section in sections[1:]:
        header, _, body = section.strip("\n").partition("\n")
        if not header.startswith("MSG: "):
            raise BagError(f"schema {schema_name}: unexpected section header {header!r}")
        name = _full_type_name(header[len("MSG: "):].strip(), "")
        specs[name] = _parse_fields(body, name.split("/")[0])
    return specs


def load_bag_mcap(path: Path | str, topics: Iterable[str] | None = None) -> BagData:
    """Decode the bag at ``path`` into per-topic columns with mcap + mcap-ros2-support."""
    layout = inspect_layout(path)
    if not layout.mcap_complete:
        raise BagError(f"bag {layout.bag_dir}: {layout.mcap_path.name} is truncated; repair it")
    require_intact(layout.mcap_path, layout.bag_dir)
    wanted = None if topics is None else list(dict.fromkeys(topics))
    try:
        with layout.mcap_path.open("rb") as stream:
            # CRC validation on: a chunk that does not match its CRC fails the read.
            reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None:
                raise BagError(f"{layout.mcap_path} has no summary section")
            msgtypes: dict[str, str] = {}
            builders: dict[str, ColumnBuilder] = {}
            for channel in sorted(summary.channels.values(), key=lambda c: c.id):
                schema = summary.schemas[channel.schema_id]
                if schema.encoding != "ros2msg":
                    raise BagError(
                        f"topic {channel.topic}: schema encoding {schema.encoding} unsupported"
                    )
                if wanted is not None and channel.topic not in wanted:
                    continue
                msgtypes[channel.topic] = schema.name
                specs = parse_ros2msg_schema(schema.name, schema.data.decode("utf-8"))
                builders[channel.topic] = ColumnBuilder(schema.name, specs)
            if wanted is not None and (missing := [t for t in wanted if t not in msgtypes]):
                raise BagError(f"topics {missing} are not in bag {layout.bag_dir}")
            # File order; ColumnBuilder sorts each topic stably by log time.
            for _schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=list(builders), log_time_order=False
            ):
                builders[channel.topic].add(message.log_time, decoded)
    except (McapError, ValueError, KeyError, struct.error, RuntimeError, OverflowError,
            zstandard.ZstdError) as err:  # damage no CRC covers (bags written before the CRCs)
        raise BagError(f"cannot read {layout.mcap_path}: {err}") from err
    return BagData(
        path=layout.bag_dir,
        msgtypes=msgtypes,
        topics={topic: builder.finish() for topic, builder in builders.items()},
    )

"""scan_msgs and Clock round-trip through CDR with identical values (rosbags and mcap-ros2).

The custom types are registered from the .msg files (scan_nodes.bag.typesys).  Values
include negatives, 1e300, the smallest subnormal, -0.0, +-inf, NaN (compared bitwise: the
CDR carries IEEE-754 bits unchanged, so NaN must come back as the same NaN), integer
extremes, empty and non-empty sequences, empty and non-ASCII strings.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from scan_nodes.bag import SCAN_TOPICS, scanner_typestore
from scan_nodes.bag.samples import SPECIAL_FLOATS, sample_message
from scan_nodes.bag.typesys import SCAN_MSG_NAMES, scan_msgs_types

MSGTYPES = sorted(set(SCAN_TOPICS.values()))
# 22 indices: every sample value (cycles of 2..11) at least twice.
INDICES = range(22)
REPO = Path(__file__).resolve().parents[1]


def message_fields(message: object) -> list[str]:
    """Field names of a rosbags message (its dataclass fields minus ``__msgtype__``)."""
    return [f.name for f in dataclasses.fields(message) if not f.name.startswith("__")]


def assert_same(left: object, right: object, where: str = "msg") -> None:
    """Recursive equality; floats and float arrays bitwise, dtypes must match."""
    if dataclasses.is_dataclass(left):
        assert type(left) is type(right), where
        for name in message_fields(left):
            assert_same(getattr(left, name), getattr(right, name), f"{where}.{name}")
    elif isinstance(left, np.ndarray):
        assert isinstance(right, np.ndarray), where
        assert left.dtype == right.dtype and left.shape == right.shape, where
        assert left.tobytes() == right.tobytes(), where
    elif isinstance(left, float):
        assert isinstance(right, float), where
        assert struct.pack("<d", left) == struct.pack("<d", right), f"{where}: {left} != {right}"
    else:
        assert type(left) is type(right) and left == right, f"{where}: {left!r} != {right!r}"


def as_plain(value: object) -> object:
    """A rosbags message as nested dicts/lists (the form mcap-ros2's encoder takes)."""
    if dataclasses.is_dataclass(value):
        return {name: as_plain(getattr(value, name)) for name in message_fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def assert_same_plain(rosbags_value: object, decoded: object, where: str = "msg") -> None:
    """A rosbags message equals an mcap-ros2 decoded message (attribute objects, lists)."""
    if dataclasses.is_dataclass(rosbags_value):
        for name in message_fields(rosbags_value):
            assert_same_plain(getattr(rosbags_value, name), getattr(decoded, name),
                              f"{where}.{name}")
    elif isinstance(rosbags_value, np.ndarray):
        assert len(rosbags_value) == len(decoded), where
        for i, (a, b) in enumerate(zip(rosbags_value.tolist(), decoded, strict=True)):
            assert_same_plain(a, b, f"{where}[{i}]")
    elif isinstance(rosbags_value, float):
        assert struct.pack("<d", rosbags_value) == struct.pack("<d", decoded), where
    else:
        assert rosbags_value == decoded and type(rosbags_value) is type(decoded), where


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_rosbags_round_trip_is_identical(msgtype: str) -> None:
    typestore = scanner_typestore()
    for index in INDICES:
        message = sample_message(msgtype, index)
        cdr = typestore.serialize_cdr(message, msgtype)
        # Little-endian CDR encapsulation header: what rclpy publishes.
        assert bytes(cdr[:4]) == b"\x00\x01\x00\x00"
        assert_same(message, typestore.deserialize_cdr(cdr, msgtype), f"{msgtype}[{index}]")


@pytest.mark.parametrize("msgtype", MSGTYPES)
def test_mcap_ros2_decodes_and_encodes_the_same_values(msgtype: str) -> None:
    """An independent CDR implementation agrees with rosbags in both directions."""
    typestore = scanner_typestore()
    schema_text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    decode = generate_dynamic(msgtype, schema_text)[msgtype]
    encode = serialize_dynamic(msgtype, schema_text)[msgtype]
    for index in INDICES:
        message = sample_message(msgtype, index)
        cdr = bytes(typestore.serialize_cdr(message, msgtype))
        assert_same_plain(message, decode(cdr), f"{msgtype}[{index}]")
        reencoded = encode(as_plain(message))
        assert_same(message, typestore.deserialize_cdr(reencoded, msgtype), f"{msgtype}[{index}]")


def test_nan_survives_bitwise() -> None:
    """A NaN with a payload (not the default quiet NaN) keeps its bits through CDR."""
    typestore = scanner_typestore()
    payload_nan = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]
    message = sample_message("scan_msgs/msg/MirrorState", 0)
    message.velocity = payload_nan
    message.header.stamp.sec = 2**31 - 1  # int32 maximum
    back = typestore.deserialize_cdr(
        typestore.serialize_cdr(message, "scan_msgs/msg/MirrorState"), "scan_msgs/msg/MirrorState"
    )
    assert struct.pack("<d", back.velocity) == struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF)
    assert back.header.stamp.sec == 2**31 - 1


def test_samples_cover_the_special_values() -> None:
    """The sample generator really produces the awkward values the tests rely on."""
    seen = {struct.pack("<d", sample_message("scan_msgs/msg/MirrorState", i).velocity)
            for i in INDICES}
    assert {struct.pack("<d", v) for v in SPECIAL_FLOATS} <= seen
    lengths = {len(sample_message("scan_msgs/msg/ControllerStatus", i).intervals) for i in INDICES}
    assert lengths == {0, 1, 2, 3}


def _msg_field_names(msg_path: Path) -> list[str]:
    names = []
    for line in msg_path.read_text(encoding="utf-8").splitlines():
        code = line.split("#", 1)[0].split()
        if len(code) >= 2 and "=" not in code[1]:
            names.append(code[1])
    return names


@pytest.mark.parametrize("name", SCAN_MSG_NAMES)
def test_typestore_fields_follow_the_msg_files(name: str) -> None:
    typestore = scanner_typestore()
    _, fields = typestore.fielddefs[f"scan_msgs/msg/{name}"]
    assert [f for f, _ in fields] == _msg_field_names(REPO / "scan_msgs" / "msg" / f"{name}.msg")


def test_msg_dir_falls_back_to_the_source_tree() -> None:
    # Without an ament prefix the source tree's package finds the checkout's .msg files. Run in
    # a subprocess on the source tree: the suite itself imports the installed copy.
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "AMENT_PREFIX_PATH"}
    env["PYTHONPATH"] = str(REPO / "nodes")
    code = "from scan_nodes.bag.typesys import scan_msgs_msg_dir; print(scan_msgs_msg_dir())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(REPO / "scan_msgs" / "msg")


def test_types_from_explicit_directory_and_missing_file(tmp_path: Path) -> None:
    types = scan_msgs_types(REPO / "scan_msgs" / "msg")
    assert {f"scan_msgs/msg/{n}" for n in SCAN_MSG_NAMES} <= set(types)
    from scan_nodes.bag import BagError

    with pytest.raises(BagError, match="MirrorState.msg"):
        for name in SCAN_MSG_NAMES:
            if name != "MirrorState":
                (tmp_path / f"{name}.msg").write_text("float64 x\n")
        scan_msgs_types(tmp_path)
